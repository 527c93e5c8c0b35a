//! One timed solve of a seeded per-group bench instance (benches/common), for the N = 1000
//! rows of docs/performance.md: `cargo run --release --example one_solve -- N CALENDAR`.
#[path = "../benches/common/mod.rs"]
mod common;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1000);
    let calendar = args.get(2).map_or("idle_only", String::as_str);
    let req = common::request(
        n,
        42 + n as u64,
        serde_json::json!({"decisions": "per_group", "objective": {"calendar_aging": calendar},
                           "solver": {"time_limit_s": 60.0}}),
    );
    let t = Instant::now();
    let r = amr_planner::model::solve(&req).expect("solves");
    println!(
        "per_group {calendar} N={n}: {:.2} s, status {:?}, gap {:.1e}, exact objective {:.6}, charge_rel_error {:.3}, fade saved {:.1} %, life {:+.0} days",
        t.elapsed().as_secs_f64(),
        r.solver.status,
        r.solver.mip_gap,
        r.objective.total_ah,
        r.approximation.charge_rel_error,
        r.savings.fade_pct,
        r.savings.life_days
    );
}
