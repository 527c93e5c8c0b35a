//! Seeded instances shaped like `examples/paper-5.json`, shared by the benchmarks:
//! distances 3–19 km, windows 2–4 h, every other field at its docs/model.md §1 default.

#![allow(dead_code)]

pub mod fleet;

use amr_planner::model::PlanRequest;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

/// `n` seeded task groups.
pub fn task_groups(n: usize, seed: u64) -> Vec<Value> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            json!({"distance_m": rng.random_range(3000.0..19000.0),
                   "window_s": rng.random_range(7200.0..14400.0)})
        })
        .collect()
}

/// A normalised request of `n` seeded groups with the given top-level fields.
pub fn request(n: usize, seed: u64, fields: Value) -> PlanRequest {
    let mut body = fields;
    body["task_groups"] = json!(task_groups(n, seed));
    serde_json::from_value::<PlanRequest>(body)
        .expect("bench instance parses")
        .normalized()
        .expect("bench instance is valid")
}

/// n of docs/model.md §3.5 by bisection, written apart from the engine's Newton steps:
/// the horizons after which Q_0 + C_nom·[(u_0^(α+1) + n·(α+1)·K)^(1/(α+1)) − u_0] + n·Y
/// reaches F_EOL, with u_0 = 1 + Q_0/C_nom, K = ∫κ dt of one horizon in 1/s·s and Y its
/// cycle fade in Ah. Returns (n, u at end of life).
pub fn horizons_by_bisection(
    q0: f64,
    c_nom: f64,
    alpha: f64,
    k: f64,
    y: f64,
    f_eol: f64,
) -> (f64, f64) {
    let u0 = 1.0 + q0 / c_nom;
    let p = alpha + 1.0;
    let u_after = |n: f64| (u0.powf(p) + n * p * k).powf(1.0 / p);
    let fade_after = |n: f64| q0 + c_nom * (u_after(n) - u0) + n * y;
    let (mut lo, mut hi) = (0.0, 1.0);
    while fade_after(hi) < f_eol {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if fade_after(mid) < f_eol {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let n = 0.5 * (lo + hi);
    (n, u_after(n))
}
