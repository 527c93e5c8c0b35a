//! Solves a request file with HiGHS's log on, for diagnosing the MILP:
//! `cargo run --release --example highs_log -- FILE.json`.

use amr_planner::model::{parse_request, solve_with, MilpOptions};

fn main() {
    let path = std::env::args().nth(1).expect("usage: highs_log FILE.json");
    let body = std::fs::read(&path).expect("readable request");
    let req = parse_request(&body)
        .ok()
        .and_then(|r| r.normalized().ok())
        .expect("a valid request");
    let opts = MilpOptions {
        highs_log: true,
        ..MilpOptions::default()
    };
    match solve_with(&req, &opts) {
        Ok(r) => eprintln!(
            "status {:?}, exact objective {:.6} Ah, MILP {:.6} Ah, {:.0} ms",
            r.solver.status, r.objective.total_ah, r.solver.objective_ah, r.solver.solve_ms
        ),
        Err(e) => eprintln!("no plan: {e}"),
    }
}
