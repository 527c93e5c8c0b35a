//! How build + solve time grows with N, Ns and Nt, and what each grid costs in
//! accuracy: prints a Markdown table for docs/performance.md.
//!
//! `cargo bench --bench scaling` (one solve per cell, seeded instances shaped like
//! paper-5). Accuracy is the exact objective of the plan relative to the best exact
//! objective any grid found for the same instance.

mod common;

use amr_planner::model::{solve, PlanRequest};
use serde_json::json;
use std::time::Instant;

fn instance(n: usize, mode: &str, calendar: &str, ns: u32, nt: u32, seed: u64) -> PlanRequest {
    common::request(
        n,
        seed,
        json!({
            "decisions": mode,
            "objective": {"calendar_aging": calendar},
            "linearization": {"soc_intervals": ns, "time_intervals": nt},
            "solver": {"time_limit_s": 10.0}
        }),
    )
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let sizes: &[usize] = if quick { &[5] } else { &[5, 10] };
    println!(
        "| mode | calendar | N | Ns×Nt | binaries | rows | status | gap | ms | exact obj vs best |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for calendar in ["whole_horizon", "idle_only"] {
        for &n in sizes {
            let grids: Vec<(u32, u32)> = [1, 2, 3, 4]
                .iter()
                .flat_map(|&s| [1, 2, 4, 8].map(|t| (s, t)))
                .collect();
            let mut rows = Vec::new();
            for &(ns, nt) in &grids {
                let req = instance(n, "per_group", calendar, ns, nt, 7 + n as u64);
                let t = Instant::now();
                let r = solve(&req).expect("solves");
                rows.push((ns, nt, r, t.elapsed().as_secs_f64() * 1e3));
            }
            let best = rows
                .iter()
                .map(|r| r.2.objective.total_ah)
                .fold(f64::INFINITY, f64::min);
            for (ns, nt, r, ms) in rows {
                println!(
                    "| per_group | {calendar} | {n} | {ns}×{nt} | {} | {} | {:?} | {:.1e} | {ms:.0} | +{:.3} % |",
                    r.solver.binaries,
                    r.solver.constraints,
                    r.solver.status,
                    r.solver.mip_gap,
                    100.0 * (r.objective.total_ah / best - 1.0)
                );
            }
        }
    }
}
