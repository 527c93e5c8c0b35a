//! The command line: `amr-planner solve FILE.json` (or `-` for stdin).

use std::io::Read;

use crate::http::error::{ApiError, Problem};
use crate::model::{self, ParseError};

/// Exit code for input the planner rejects.
pub const EXIT_INVALID: i32 = 2;
/// Exit code for a request that was valid but produced no plan (infeasible, no solution in time).
pub const EXIT_NO_PLAN: i32 = 3;

/// Reads a request from `path` (`-` is stdin), solves it and prints the result on
/// stdout. Returns the process exit code.
pub fn solve_file(path: &str) -> i32 {
    let mut body = Vec::new();
    let read = if path == "-" {
        std::io::stdin().read_to_end(&mut body).map(|_| ())
    } else {
        std::fs::read(path).map(|b| body = b)
    };
    if let Err(e) = read {
        eprintln!("cannot read {path}: {e}");
        return 1;
    }
    let problem = match model::parse_request(&body) {
        Ok(req) => match req.normalized() {
            Ok(req) => {
                return match model::solve(&req) {
                    Ok(result) => {
                        println!(
                            "{}",
                            serde_json::to_string_pretty(&result).expect("results serialise")
                        );
                        0
                    }
                    Err(err) => {
                        print_problem(&Problem::from_solve_error(&err));
                        EXIT_NO_PLAN
                    }
                };
            }
            Err(errors) => ApiError::Validation(errors),
        },
        Err(ParseError::Syntax(d)) => ApiError::MalformedJson(d),
        Err(ParseError::Invalid(errors)) => ApiError::Validation(errors),
    };
    print_problem(&problem.problem());
    EXIT_INVALID
}

/// The same RFC 9457 problem the service answers with, on stderr.
fn print_problem(problem: &Problem) {
    eprintln!(
        "{}",
        serde_json::to_string_pretty(problem).expect("problems serialise")
    );
}
