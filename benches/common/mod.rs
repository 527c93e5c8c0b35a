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
