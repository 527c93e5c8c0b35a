//! The time limit bounds the whole solve (docs/model.md §10, "Time limit"): wall time of
//! whole solves of seeded per-group requests against `solver.time_limit_s`, with the
//! phases, what stopped each one, the gap and the exact objective at each limit (the
//! quality a user buys with each extra second), and the peak memory of the process.
//!
//! `cargo bench --bench deadline` (about 2 minutes; `-- --limits 1,2,5 --sizes
//! 2000,10000` are the defaults). Each row is one solve in this process, one after the
//! other, so the peak RSS column is the largest model so far.

mod common;

use std::time::Instant;

use amr_planner::model::solve;
use serde_json::json;

fn list(args: &[String], flag: &str, default: &str) -> Vec<f64> {
    let value = args
        .iter()
        .position(|a| a == flag)
        .and_then(|i| args.get(i + 1))
        .map_or(default, String::as_str);
    value
        .split(',')
        .map(|s| s.parse().expect("a number"))
        .collect()
}

/// Peak resident set size of this process so far, in MB (Linux `VmHWM`).
fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let limits = list(&args, "--limits", "1,2,5");
    let sizes = list(&args, "--sizes", "2000,10000");
    println!(
        "| N | calendar | limit s | wall s | wall / limit | build ms | HiGHS ms | polish ms | rounds | stopped_by | HiGHS status | mip_gap | exact objective Ah | peak RSS MB |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut worst: (f64, String) = (0.0, String::new());
    for &n in &sizes {
        let n = n as usize;
        for calendar in ["whole_horizon", "idle_only"] {
            for &limit in &limits {
                let req = common::request(
                    n,
                    42 + n as u64,
                    json!({"decisions": "per_group", "objective": {"calendar_aging": calendar},
                           "solver": {"time_limit_s": limit}}),
                );
                let t = Instant::now();
                let r = solve(&req).expect("solves");
                let wall = t.elapsed().as_secs_f64();
                let s = &r.solver;
                println!(
                    "| {n} | {calendar} | {limit} | {wall:.2} | {:.2} | {:.0} | {:.0} | {:.0} | {} | {} | {:?} | {:.3} | {:.6} | {:.0} |",
                    wall / limit,
                    s.build_ms,
                    s.solve_ms,
                    s.polish_ms,
                    s.polish_rounds,
                    amr_planner::model::wire_name(&s.stopped_by).unwrap_or_default(),
                    s.status,
                    s.mip_gap,
                    r.objective.total_ah,
                    peak_rss_mb()
                );
                if wall - limit > worst.0 {
                    worst = (wall - limit, format!("N = {n} {calendar} at {limit} s"));
                }
            }
        }
    }
    println!("\nworst overrun: {:.3} s ({})", worst.0, worst.1);
}
