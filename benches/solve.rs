//! Build + solve time of the MILP for N task groups in both decision modes, on
//! seeded random instances shaped like `examples/paper-5.json` (distances 3–19 km,
//! windows 2–4 h, the defaults of MODEL.md §1).
//!
//! `cargo bench --bench solve`; the medians go into docs/performance.md.

mod common;

use amr_planner::model::{solve, PlanRequest};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use serde_json::json;
use std::time::Duration;

/// A seeded instance of `n` groups; `time_limit_s` caps the solve.
fn instance(n: usize, mode: &str, time_limit_s: f64, seed: u64) -> PlanRequest {
    common::request(
        n,
        seed,
        json!({"decisions": mode, "solver": {"time_limit_s": time_limit_s}}),
    )
}

fn bench_solve(c: &mut Criterion) {
    for mode in ["paper", "per_group"] {
        let mut group = c.benchmark_group(format!("solve/{mode}"));
        group.sample_size(10);
        group.warm_up_time(Duration::from_millis(500));
        for n in [5usize, 10, 50, 200] {
            // Per-group solves past N = 10 run into the time limit (docs/performance.md).
            let limit = if mode == "per_group" && n > 10 {
                2.0
            } else {
                10.0
            };
            let req = instance(n, mode, limit, 42 + n as u64);
            let r = solve(&req).expect("bench instance solves");
            eprintln!(
                "{mode} N={n}: status {:?}, gap {:.2e}, {} columns, {} binaries, {} rows, exact {:.6} Ah",
                r.solver.status,
                r.solver.mip_gap,
                r.solver.variables,
                r.solver.binaries,
                r.solver.constraints,
                r.objective.total_ah
            );
            group.measurement_time(Duration::from_secs(if limit < 10.0 { 20 } else { 5 }));
            group.bench_with_input(BenchmarkId::from_parameter(n), &req, |b, req| {
                b.iter(|| solve(req).expect("bench instance solves"))
            });
        }
        group.finish();
    }
}

criterion_group!(benches, bench_solve);
criterion_main!(benches);
