//! Seeded fleets (docs/fleet.md): the random fleets of the quality table and the
//! tests, and the sized fleets of the speed targets.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

/// A seeded random fleet: 2–10 robots, 6–60 groups, 1–4 chargers, mixed state of
/// health and charge, some groups restricted to some robots, and a load (driving time
/// at 2 m/s over the robots' time) of 30–90 %: the mean distance follows from it (at
/// most 10 km; each group 0.5–1.5 times it, within 0.5–15 km).
pub fn random_fleet(seed: u64) -> Value {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let k = rng.random_range(2..=10);
    let n = rng.random_range(6..=60);
    let c = rng.random_range(1..=4);
    let horizon = 28_800.0;
    let robots: Vec<Value> = (0..k)
        .map(|i| {
            let mut vehicle = json!({
                "initial_soc": rng.random_range(0.35..0.95),
                "capacity_fade_ah": rng.random_range(0.0..20.0),
            });
            if rng.random_bool(0.3) {
                vehicle["c_rate"] = json!({"min": 0.5, "max": 1.0});
            }
            if rng.random_bool(0.3) {
                vehicle["final_soc"] = json!(rng.random_range(0.3..0.8));
            }
            let avail = if rng.random_bool(0.2) {
                rng.random_range(0.0..7200.0)
            } else {
                0.0
            };
            json!({"id": format!("amr-{i:02}"), "vehicle": vehicle, "available_from_s": avail})
        })
        .collect();
    let chargers: Vec<Value> = (0..c)
        .map(|j| {
            if rng.random_bool(0.4) {
                json!({"id": format!("dock-{j}"), "max_c_rate": 1.0})
            } else {
                json!({"id": format!("dock-{j}")})
            }
        })
        .collect();
    // The fleet's load u (driving time over robot time at 2 m/s) sets the mean distance.
    let load = rng.random_range(0.3..0.9);
    let mean_m = (load * k as f64 * horizon / n as f64 * 2.0).min(10_000.0);
    let groups: Vec<Value> = (0..n)
        .map(|g| {
            let mut group = json!({
                "id": format!("g{g:02}"),
                "distance_m": (mean_m * rng.random_range(0.5..1.5)).clamp(500.0, 15_000.0),
                "release_s": (rng.random_range(0.0..0.9 * horizon) / 60.0f64).floor() * 60.0,
            });
            if rng.random_bool(0.2) {
                let a = rng.random_range(0..k);
                let b = rng.random_range(0..k);
                group["robots"] = json!([format!("amr-{a:02}"), format!("amr-{b:02}")]);
            }
            group
        })
        .collect();
    json!({
        "horizon_s": horizon,
        "robots": robots,
        "chargers": chargers,
        "task_groups": groups,
        "objective": {
            "calendar_aging": if rng.random_bool(0.7) { "whole_horizon" } else { "idle_only" },
            "delay_weight_ah_per_h": 0.1,
            "balance_weight": if rng.random_bool(0.5) { 0.0 } else { 1.0 },
        },
        "solver": {"time_limit_s": 20},
    })
}

/// A fleet of `k` robots, `n` groups and `c` chargers over an 8-hour shift at a load of
/// 60 % (every robot allowed on every group): the speed targets' instances.
pub fn sized_fleet(k: usize, n: usize, c: usize, seed: u64) -> Value {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let horizon = 28_800.0;
    let robots: Vec<Value> = (0..k)
        .map(|i| {
            json!({"id": format!("amr-{i:03}"), "vehicle": {
                "initial_soc": rng.random_range(0.4..0.95),
                "capacity_fade_ah": rng.random_range(0.0..20.0)}})
        })
        .collect();
    let chargers: Vec<Value> = (0..c).map(|j| json!({"id": format!("dock-{j}")})).collect();
    let mean_m = (0.6 * k as f64 * horizon / n as f64 * 2.0).min(10_000.0);
    let groups: Vec<Value> = (0..n)
        .map(|g| {
            json!({"id": format!("g{g:04}"),
                   "distance_m": mean_m * rng.random_range(0.5..1.5),
                   "release_s": (rng.random_range(0.0..0.9 * horizon) / 60.0f64).floor() * 60.0})
        })
        .collect();
    json!({"horizon_s": horizon, "robots": robots, "chargers": chargers, "task_groups": groups,
           "solver": {"time_limit_s": 30}})
}

/// The warm start (docs/fleet.md §6) a client makes of a fleet plan's result: each
/// robot's groups and segments as the result gives them.
pub fn warm_start_of(result: &Value) -> Value {
    let robots: Vec<Value> = result["robots"]
        .as_array()
        .expect("a fleet result has robots")
        .iter()
        .map(|r| json!({"id": r["id"], "groups": r["groups"], "segments": r["segments"]}))
        .collect();
    json!({ "robots": robots })
}

/// `req` without its group at index `g`: a request one group away.
pub fn without_group(req: &Value, g: usize) -> Value {
    let mut r = req.clone();
    r["task_groups"]
        .as_array_mut()
        .expect("a fleet request has groups")
        .remove(g);
    r
}
