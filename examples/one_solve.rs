//! One timed solve of a seeded per-group bench instance (benches/common), for the N = 1000
//! rows of docs/performance.md and the time-limit and memory figures:
//! `cargo run --release --example one_solve -- N CALENDAR`.
#[path = "../benches/common/mod.rs"]
mod common;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1000);
    let calendar = args.get(2).map_or("idle_only", String::as_str);
    // Env: TL, the time limit in s (default 60); GRID, the rectangle grid as "NsxNt"
    // (default: the calendar form's); HIGHS_LOG, HiGHS's log on stdout; NO_MOVES, polishing
    // without the exact moves; TIMING, `objective.charge_timing` (default after_tasks);
    // REPEAT, solves before the timed one.
    let limit: f64 = std::env::var("TL")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60.0);
    let timing = std::env::var("TIMING").unwrap_or_else(|_| "after_tasks".into());
    let mut fields = serde_json::json!({"decisions": "per_group",
        "objective": {"calendar_aging": calendar, "charge_timing": timing},
        "solver": {"time_limit_s": limit}});
    if let Some((ns, nt)) = std::env::var("GRID")
        .ok()
        .as_deref()
        .and_then(|g| g.split_once('x'))
    {
        fields["linearization"] = serde_json::json!({
            "soc_intervals": ns.parse::<u32>().expect("GRID is NsxNt"),
            "time_intervals": nt.parse::<u32>().expect("GRID is NsxNt"),
        });
    }
    let req = common::request(n, 42 + n as u64, fields);
    let t = Instant::now();
    let opts = amr_planner::model::MilpOptions {
        highs_log: std::env::var_os("HIGHS_LOG").is_some(),
        exact_moves: std::env::var_os("NO_MOVES").is_none(),
        ..Default::default()
    };
    // REPEAT: solve that many times first (warm caches), then time the last.
    let repeat: usize = std::env::var("REPEAT")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    for _ in 0..repeat {
        amr_planner::model::solve_with(&req, &opts).expect("solves");
    }
    let t = if repeat > 0 { Instant::now() } else { t };
    let r = amr_planner::model::solve_with(&req, &opts).expect("solves");
    let s = &r.solver;
    println!(
        "per_group {calendar} {timing} N={n}: {:.2} s (build {:.0} ms, HiGHS {:.0} ms, polish {:.0} ms in {} rounds, stopped by {:?}), status {:?}, gap {:.1e}, exact objective {:.6}, charge_rel_error {:.3}, fade saved {:.1} %, life {:+.0} days",
        t.elapsed().as_secs_f64(),
        s.build_ms,
        s.solve_ms,
        s.polish_ms,
        s.polish_rounds,
        s.stopped_by,
        r.solver.status,
        r.solver.mip_gap,
        r.objective.total_ah,
        r.approximation.charge_rel_error,
        r.savings.fade_pct,
        r.savings.life_days
    );
}
