//! The command line: `amr-planner solve FILE.json` (or `-` for stdin).

use std::io::Read;

use serde_json::json;

use crate::model::{self, FieldError, ParseError};

/// Exit code for input the planner rejects.
pub const EXIT_INVALID: i32 = 2;
/// Exit code for a request that was valid but produced no plan (infeasible, no solution in time).
pub const EXIT_NO_PLAN: i32 = 3;

/// RFC 9457 problem for a body that is not JSON.
pub fn syntax_problem(detail: &str) -> serde_json::Value {
    json!({
        "type": "about:blank",
        "title": "Malformed JSON",
        "status": 400,
        "detail": detail,
    })
}

/// RFC 9457 problem for a request that breaks the schema or MODEL.md §7.
pub fn validation_problem(errors: &[FieldError]) -> serde_json::Value {
    json!({
        "type": "about:blank",
        "title": "Invalid plan request",
        "status": 422,
        "detail": format!("{} field(s) are invalid", errors.len()),
        "errors": errors,
    })
}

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
                        eprintln!(
                            "{}",
                            json!({"type": "about:blank", "title": "No plan", "status": 422,
                                   "detail": err.detail, "code": err.code})
                        );
                        EXIT_NO_PLAN
                    }
                };
            }
            Err(errors) => validation_problem(&errors),
        },
        Err(ParseError::Syntax(d)) => syntax_problem(&d),
        Err(ParseError::Invalid(errors)) => validation_problem(&errors),
    };
    eprintln!(
        "{}",
        serde_json::to_string_pretty(&problem).expect("problems serialise")
    );
    EXIT_INVALID
}
