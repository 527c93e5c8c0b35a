//! The command line: `amr-planner solve FILE.json` and `amr-planner fleet-solve
//! FILE.json` (or `-` for stdin), and `amr-planner hash-key`.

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
    let Some(body) = read_body(path) else {
        return 1;
    };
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

/// Reads a fleet request from `path` (`-` is stdin), solves it and prints the fleet
/// result on stdout, with the exit codes of [`solve_file`] (a valid fleet request always
/// has a plan, docs/fleet.md §5). Returns the process exit code.
pub fn fleet_solve_file(path: &str) -> i32 {
    let Some(body) = read_body(path) else {
        return 1;
    };
    let problem = match model::validate::parse_body::<model::fleet::FleetRequest>(&body) {
        Ok(req) => match req.normalized() {
            Ok(req) => {
                let result = model::fleet::solve_fleet(&req);
                println!(
                    "{}",
                    serde_json::to_string_pretty(&result).expect("results serialise")
                );
                return 0;
            }
            Err(errors) => ApiError::Validation(errors),
        },
        Err(ParseError::Syntax(d)) => ApiError::MalformedJson(d),
        Err(ParseError::Invalid(errors)) => ApiError::Validation(errors),
    };
    print_problem(&problem.problem());
    EXIT_INVALID
}

/// `amr-planner simulate-shift FILE --seed S [--json]`: the shift of FILE (a fleet
/// request with `known_at_s` per group, `noise` and `replan`; docs/fleet.md §9) run in
/// simulated time under each policy on the world of seed S, printed as a table or as
/// `{"policies": {"replan": {…}, …}}`. The JSON is a function of the file and the seed
/// (the solves are work-limited); each policy's planner wall time, the machine's, goes
/// to stderr as `planner_ms POLICY MS`. `policies` names the policies to run (none: every
/// one; an unknown name is an invalid input). Exit codes as for `solve`.
pub fn simulate_shift_file(path: &str, seed: u64, json: bool, policies: &[String]) -> i32 {
    let mut chosen = Vec::with_capacity(policies.len());
    for name in policies {
        match model::shift::Policy::ALL.iter().find(|p| p.name() == name) {
            Some(&p) => chosen.push(p),
            None => {
                let known: Vec<&str> = model::shift::Policy::ALL.map(|p| p.name()).to_vec();
                eprintln!("invalid policy: {name} ({})", known.join(", "));
                return EXIT_INVALID;
            }
        }
    }
    let Some(body) = read_body(path) else {
        return 1;
    };
    let scenario = match model::shift::Scenario::parse(&body) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("invalid scenario: {e}");
            return EXIT_INVALID;
        }
    };
    let report = model::shift::simulate_policies(&scenario, seed, &chosen);
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).expect("reports serialise")
        );
        for (name, p) in &report.policies {
            eprintln!("planner_ms {name} {:.1}", p.planner_ms);
        }
    } else {
        println!(
            "{:<11} {:>12} {:>9} {:>9} {:>10} {:>8} {:>9} {:>9} {:>11}",
            "policy",
            "objective Ah",
            "fade Ah",
            "delay h",
            "life d",
            "breaches",
            "emergency",
            "revisions",
            "planner ms"
        );
        for (name, p) in &report.policies {
            println!(
                "{:<11} {:>12.5} {:>9.5} {:>9.3} {:>10.0} {:>8} {:>9} {:>9} {:>11.0}",
                name,
                p.objective.total_ah,
                p.fade_ah,
                p.delay_s / 3600.0,
                p.shortest_life_days,
                p.reserve_breaches,
                p.emergency_charges,
                p.revisions,
                p.planner_ms
            );
        }
    }
    0
}

/// What `amr-planner cell-life` reads.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct CellLifeInput {
    model: model::CellModel,
    #[serde(default = "room_temperature")]
    temperature_c: f64,
    schedule: Vec<model::ScheduleEntry>,
    years: f64,
    capacity: f64,
}

fn room_temperature() -> f64 {
    25.0
}

/// Reads a fitted model, a schedule and a stop (`years`, `capacity`) from `path` (`-` is
/// stdin), runs a new cell of that model on the schedule's repeated profile as the
/// service does (tabulated rates, many blocks at a time: `Cell::project`) until the first
/// window that ends past the years or below the capacity (BLAST-Lite's stopping rule), and
/// prints `{"q", "years", "windows"}`.
/// Returns the process exit code.
pub fn cell_life_file(path: &str) -> i32 {
    use model::cells::{profile, sim};
    let Some(body) = read_body(path) else {
        return 1;
    };
    let input: CellLifeInput = match serde_json::from_slice(&body) {
        Ok(i) => i,
        Err(e) => {
            eprintln!("cannot read the input: {e}");
            return EXIT_INVALID;
        }
    };
    let Some(fit) = input.model.fit() else {
        eprintln!("`model` must be a fitted cell, not paper");
        return EXIT_INVALID;
    };
    let Some(block) = profile::Block::of(&profile::Path::of(&input.schedule)) else {
        eprintln!("the schedule has no duration");
        return EXIT_INVALID;
    };
    let mut cell = sim::Cell::new(fit, &block, input.temperature_c);
    let stop = sim::Stop {
        days: input.years * sim::DAYS_PER_YEAR,
        capacity: input.capacity,
    };
    let out = cell.project(sim::State::default(), stop);
    let body = serde_json::json!({
        "q": out.state.capacity(fit),
        "years": out.state.days / sim::DAYS_PER_YEAR,
        "windows": out.windows,
    });
    println!("{body}");
    0
}

/// The bytes of `path` (`-` is stdin), or `None` after saying why they cannot be read.
fn read_body(path: &str) -> Option<Vec<u8>> {
    let mut body = Vec::new();
    let read = if path == "-" {
        std::io::stdin().read_to_end(&mut body).map(|_| ())
    } else {
        std::fs::read(path).map(|b| body = b)
    };
    match read {
        Ok(()) => Some(body),
        Err(e) => {
            eprintln!("cannot read {path}: {e}");
            None
        }
    }
}

/// Reads one API key from stdin (a trailing newline is dropped) and prints the line
/// that admits it in an `--api-keys-file`: its SHA-256 in hex. Returns the exit code.
pub fn hash_key_from_stdin() -> i32 {
    let mut input = String::new();
    if let Err(e) = std::io::stdin().read_to_string(&mut input) {
        eprintln!("cannot read the key from stdin: {e}");
        return 1;
    }
    let key = input.strip_suffix('\n').unwrap_or(&input);
    let key = key.strip_suffix('\r').unwrap_or(key);
    match crate::http::auth::hash_key(key) {
        Ok(line) => {
            println!("{line}");
            0
        }
        Err(reason) => {
            eprintln!("{reason}");
            EXIT_INVALID
        }
    }
}

/// The same RFC 9457 problem the service answers with, on stderr.
fn print_problem(problem: &Problem) {
    eprintln!(
        "{}",
        serde_json::to_string_pretty(problem).expect("problems serialise")
    );
}
