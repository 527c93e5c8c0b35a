//! Fleet plans (docs/fleet.md): every plan the tests make passes the independent
//! checker (`fleet_check.rs`), the plan is never above a comparison, a one-robot fleet
//! is never above the one-robot just-in-time plan (§6), tiny fleets with a charger per
//! robot are within 2 % of an exhaustive search over per-robot optima (§6), and the
//! calendar and delay terms re-costed from the reported coefficients match.

use amr_planner::model::fleet::engine::EngineOptions;
use amr_planner::model::fleet::{solve_fleet, solve_fleet_with, FleetRequest, FleetResult};
use amr_planner::model::validate::parse_body;
use amr_planner::model::{solve, PlanRequest};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

use crate::common::fleet::random_fleet;
use crate::fleet_check::check_result;

/// Parses and normalises a fleet request.
pub fn fleet(v: &Value) -> FleetRequest {
    parse_body::<FleetRequest>(v.to_string().as_bytes())
        .expect("parses")
        .normalized()
        .expect("valid")
}

/// Solves a fleet request and checks the plan and its comparisons with the checker.
pub fn solve_checked(v: &Value) -> (FleetResult, Value) {
    let result = solve_fleet(&fleet(v));
    let out = serde_json::to_value(&result).unwrap();
    if let Err(errors) = check_result(v, &out) {
        panic!("infeasible fleet plan: {errors:#?}\nrequest: {v}");
    }
    (result, out)
}

/// Under `aim: life` (the default), a robot's J_k of docs/fleet.md §3 from its linear
/// calendar fade `linear` (its coefficients at its state, over the whole of [0, H_k]) and
/// its cycle fade `y`, by this file's own arithmetic: n_k by bisection on the fade after
/// n repeats, and J_k's parts (Y, C_nom·(u_E − u_0)/n_k).
fn life_parts(req: &Value, robot_index: usize, linear: f64, y: f64) -> (f64, f64) {
    let v = &req["robots"][robot_index]["vehicle"];
    let c_nom = v["capacity_ah"].as_f64().unwrap_or(100.0);
    let q0 = v["capacity_fade_ah"].as_f64().unwrap_or(0.0);
    let alpha = 30.0;
    let f_eol = 0.2 * c_nom;
    let u0 = 1.0 + q0 / c_nom;
    let k = linear / (c_nom * u0.powf(-alpha));
    let (n, u_end) = crate::common::horizons_by_bisection(q0, c_nom, alpha, k, y, f_eol);
    (y, c_nom * (u_end - u0) / n)
}

/// The calendar and delay terms of a robot, re-costed from its reported coefficients
/// and segments (docs/fleet.md §3), independently of the engine's cost code; under the
/// life aim, the calendar term is J_k's ([`life_parts`]).
fn recost_calendar_and_delay(req: &Value, plan: &Value, robot: &Value) -> (f64, f64) {
    let a = robot["coefficients"]["calendar_ah_per_h"].as_f64().unwrap() / 3600.0;
    let b = robot["coefficients"]["calendar_ah_per_soc_h"]
        .as_f64()
        .unwrap()
        / 3600.0;
    let life = req["objective"]["aim"] != "horizon";
    let whole = life || req["objective"]["calendar_aging"] != "idle_only";
    let segs = robot["segments"].as_array().unwrap();
    let mut calendar = 0.0;
    for s in segs {
        let dur = s["end_s"].as_f64().unwrap() - s["start_s"].as_f64().unwrap();
        let mean = 0.5 * (s["soc_start"].as_f64().unwrap() + s["soc_end"].as_f64().unwrap());
        if whole || s["kind"] == "idle" {
            calendar += (a + b * mean) * dur;
        }
    }
    let h = req["horizon_s"].as_f64().unwrap();
    let end = segs.last().unwrap()["end_s"].as_f64().unwrap();
    let delays: f64 = plan["groups"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|g| g["robot"] == robot["id"])
        .map(|g| g["delay_s"].as_f64().unwrap())
        .sum();
    let lambda = req["objective"]["delay_weight_ah_per_h"]
        .as_f64()
        .unwrap_or(0.1);
    if life {
        let index = req["robots"]
            .as_array()
            .unwrap()
            .iter()
            .position(|r| r["id"] == robot["id"])
            .unwrap();
        let y = robot["objective"]["charge_ah"].as_f64().unwrap();
        calendar = life_parts(req, index, calendar, y).1;
    }
    (calendar, lambda * (delays + (end - h).max(0.0)) / 3600.0)
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()).max(1e-12)
}

/// Every schedule of a result: the plan and the three comparisons.
fn schedules(out: &Value) -> Vec<(&str, &Value)> {
    vec![
        ("plan", out),
        ("dispatcher", &out["comparisons"]["dispatcher"]),
        ("charger_unaware", &out["comparisons"]["charger_unaware"]),
        ("threshold", &out["comparisons"]["threshold"]),
    ]
}

#[test]
fn random_fleets_are_feasible_never_above_a_comparison_and_recost_exactly() {
    let mut worst: [f64; 3] = [f64::INFINITY; 3];
    for seed in 0..50 {
        let mut req = random_fleet(seed);
        // Both aims, across both calendar forms (the calendar form alternates by seed).
        if seed % 4 < 2 {
            req["objective"]["aim"] = json!("horizon");
        }
        let (result, out) = solve_checked(&req);
        let plan = result.plan.objective.total_ah;
        for (i, (name, other)) in schedules(&out).into_iter().skip(1).enumerate() {
            let theirs = other["objective"]["total_ah"].as_f64().unwrap();
            assert!(
                plan <= theirs,
                "seed {seed}: plan {plan} above {name} {theirs}"
            );
            worst[i] = worst[i].min(100.0 * (theirs - plan) / theirs);
        }
        for (name, sched) in schedules(&out) {
            let (mut cal, mut del) = (0.0, 0.0);
            for robot in sched["robots"].as_array().unwrap() {
                let (c, d) = recost_calendar_and_delay(&req, sched, robot);
                let o = &robot["objective"];
                assert!(
                    close(c, o["calendar_ah"].as_f64().unwrap(), 1e-9),
                    "seed {seed} {name}: calendar"
                );
                assert!(
                    close(d, o["delay_ah"].as_f64().unwrap(), 1e-9),
                    "seed {seed} {name}: delay"
                );
                cal += c;
                del += d;
            }
            let f = &sched["objective"];
            assert!(
                close(cal, f["calendar_ah"].as_f64().unwrap(), 1e-9),
                "seed {seed} {name}"
            );
            assert!(
                close(del, f["delay_ah"].as_f64().unwrap(), 1e-9),
                "seed {seed} {name}"
            );
            let sum = ["charge_ah", "calendar_ah", "delay_ah", "balance_ah"]
                .iter()
                .map(|k| f[k].as_f64().unwrap())
                .sum::<f64>();
            assert!(
                close(sum, f["total_ah"].as_f64().unwrap(), 1e-12),
                "seed {seed} {name}"
            );
        }
    }
    eprintln!("least saving over 50 fleets (dispatcher, charger_unaware, threshold): {worst:?} %");
}

/// A one-robot fleet of consecutive windows, and the plan request of the same groups.
fn one_robot_pair(seed: u64) -> (Value, Value) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = rng.random_range(2..=8);
    let windows: Vec<f64> = (0..n).map(|_| rng.random_range(5400.0..14400.0)).collect();
    let distances: Vec<f64> = (0..n).map(|_| rng.random_range(3000.0..15000.0)).collect();
    let calendar = if seed.is_multiple_of(2) {
        "whole_horizon"
    } else {
        "idle_only"
    };
    let vehicle = json!({"initial_soc": 0.9, "capacity_fade_ah": rng.random_range(0.0..15.0)});
    let mut release = 0.0;
    let mut fleet_groups = Vec::new();
    let mut plan_groups = Vec::new();
    for i in 0..n {
        fleet_groups
            .push(json!({"id": format!("g{i}"), "distance_m": distances[i], "release_s": release}));
        plan_groups.push(
            json!({"id": format!("g{i}"), "distance_m": distances[i], "window_s": windows[i]}),
        );
        release += windows[i];
    }
    let fleet = json!({
        "horizon_s": release,
        "robots": [{"id": "amr", "vehicle": vehicle}],
        "chargers": [{"id": "dock"}],
        "task_groups": fleet_groups,
        "objective": {"calendar_aging": calendar, "delay_weight_ah_per_h": 0.1},
    });
    let plan = json!({
        "decisions": "per_group",
        "vehicle": vehicle,
        "task_groups": plan_groups,
        "objective": {"calendar_aging": calendar, "delay_weight_ah_per_h": 0.1, "charge_timing": "just_in_time"},
    });
    (fleet, plan)
}

#[test]
fn a_one_robot_fleet_is_never_above_the_one_robot_just_in_time_plan() {
    for seed in 0..12 {
        let (fleet_req, plan_req) = one_robot_pair(seed);
        let (result, _) = solve_checked(&fleet_req);
        let plan: PlanRequest = serde_json::from_value(plan_req).unwrap();
        let one = solve(&plan.normalized().unwrap()).unwrap();
        let (f, o) = (result.plan.objective.total_ah, one.objective.total_ah);
        assert!(
            f <= o * (1.0 + 1e-9),
            "seed {seed}: fleet {f} above one robot {o}"
        );
    }
}

/// The tiny fleet of §6's decomposition check: two robots, N groups, a charger per
/// robot of one kind.
fn tiny_fleet(seed: u64) -> Value {
    two_robot_fleet(seed, 6, 12_000.0, 0.8)
}

/// Two robots (S_0 0.6–0.95, 0–15 Ah used), 2 to `most` groups of 3 km to `longest` m
/// released in the first `released_by` of an 8-hour shift, a charger each; `whole_horizon`
/// on even seeds, `idle_only` on odd ones.
pub fn two_robot_fleet(seed: u64, most: usize, longest: f64, released_by: f64) -> Value {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = rng.random_range(2..=most);
    let horizon = 28_800.0;
    let robots: Vec<Value> = (0..2)
        .map(|i| {
            json!({"id": format!("r{i}"), "vehicle": {
            "initial_soc": rng.random_range(0.6..0.95),
            "capacity_fade_ah": rng.random_range(0.0..15.0)}})
        })
        .collect();
    let groups: Vec<Value> = (0..n)
        .map(|g| {
            json!({"id": format!("g{g}"), "distance_m": rng.random_range(3000.0..longest),
                        "release_s": rng.random_range(0.0..released_by * horizon)})
        })
        .collect();
    let calendar = if seed.is_multiple_of(2) {
        "whole_horizon"
    } else {
        "idle_only"
    };
    json!({"horizon_s": horizon, "robots": robots,
           "chargers": [{"id": "c0"}, {"id": "c1"}], "task_groups": groups,
           "objective": {"calendar_aging": calendar}})
}

/// A robot's best fleet cost for a set of groups by the one-robot engine, built here
/// from the request (not by the fleet engine): it idles at S_0 until its first release,
/// then follows the one-robot just-in-time plan of its groups, whose windows run from
/// release to release and the last to the horizon.
fn per_robot_optimum(req: &Value, robot: usize, groups: &[usize]) -> f64 {
    per_robot_optimum_under(req, robot, groups, json!({}))
}

/// [`per_robot_optimum`] with `objective`'s fields added to the one-robot plan's
/// objective (the request's `calendar_aging` and just in time are always its own).
pub fn per_robot_optimum_under(
    req: &Value,
    robot: usize,
    groups: &[usize],
    objective: Value,
) -> f64 {
    let r = &req["robots"][robot];
    let h = req["horizon_s"].as_f64().unwrap();
    let s0 = r["vehicle"]["initial_soc"].as_f64().unwrap();
    let calendar = req["objective"]["calendar_aging"].as_str().unwrap();
    let probe: PlanRequest = serde_json::from_value(json!({"vehicle": r["vehicle"],
        "task_groups": [{"distance_m": 1.0, "window_s": 1.0}]}))
    .unwrap();
    let phys = amr_planner::model::degradation::Physics::new(&probe.normalized().unwrap());
    let lead_in_cost = |t: f64| (phys.a_s + phys.b_s * s0) * t;
    if groups.is_empty() {
        return lead_in_cost(h);
    }
    let mut gs: Vec<(f64, f64)> = groups
        .iter()
        .map(|&g| {
            let t = &req["task_groups"][g];
            (
                t["release_s"].as_f64().unwrap(),
                t["distance_m"].as_f64().unwrap(),
            )
        })
        .collect();
    gs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let windows: Vec<Value> = gs
        .iter()
        .enumerate()
        .map(|(i, &(r, d))| {
            let next = gs.get(i + 1).map_or(h, |n| n.0);
            json!({"distance_m": d, "window_s": (next - r).max(1e-3)})
        })
        .collect();
    let mut settings = json!({"calendar_aging": calendar, "charge_timing": "just_in_time"});
    for (k, v) in objective.as_object().into_iter().flatten() {
        settings[k] = v.clone();
    }
    let plan: PlanRequest = serde_json::from_value(json!({
        "decisions": "per_group", "vehicle": r["vehicle"], "task_groups": windows,
        "objective": settings}))
    .unwrap();
    let one = solve(&plan.normalized().unwrap()).unwrap();
    one.objective.total_ah + lead_in_cost(gs[0].0)
}

/// The least of `cost(robot 0, its groups) + cost(robot 1, the rest)` over every split of
/// a two-robot fleet's groups.
pub fn best_split(req: &Value, cost: impl Fn(&Value, usize, &[usize]) -> f64) -> f64 {
    let n = req["task_groups"].as_array().unwrap().len();
    let mut best = f64::INFINITY;
    for mask in 0..(1u32 << n) {
        let a: Vec<usize> = (0..n).filter(|g| mask >> g & 1 == 0).collect();
        let b: Vec<usize> = (0..n).filter(|g| mask >> g & 1 == 1).collect();
        best = best.min(cost(req, 0, &a) + cost(req, 1, &b));
    }
    best
}

#[test]
fn tiny_fleets_with_a_charger_each_are_within_2_percent_of_exhaustive_per_robot_optima() {
    for seed in 0..10 {
        let req = tiny_fleet(seed);
        let best = best_split(&req, per_robot_optimum);
        let (result, _) = solve_checked(&req);
        let got = result.plan.objective.total_ah;
        assert!(
            got <= 1.02 * best,
            "seed {seed}: {got} against the exhaustive {best}"
        );
    }
}

/// The fast-charging search runs on a thread of its own beside the first where two cores
/// are there (docs/fleet.md §6, "Fast charging"). Where no deadline cuts either search, the
/// plan is the one the two searches give one after the other, bit for bit: a work limit
/// that never binds makes the solve run them one after the other.
#[test]
fn the_searches_side_by_side_give_the_plan_they_give_one_after_the_other() {
    let sequential = EngineOptions {
        max_moves: Some(u64::MAX),
        ..EngineOptions::default()
    };
    for seed in 0..10 {
        let req = fleet(&random_fleet(seed));
        let side_by_side = solve_fleet(&req);
        let (one_after, _) = solve_fleet_with(&req, &sequential);
        let (a, b) = (&side_by_side.solver, &one_after.solver);
        assert_eq!(
            a.objective_ah.to_bits(),
            b.objective_ah.to_bits(),
            "seed {seed}: {} against {}",
            a.objective_ah,
            b.objective_ah
        );
        assert_eq!(a.robot_solves, b.robot_solves, "seed {seed}");
        assert_eq!(
            serde_json::to_value(&side_by_side.plan).unwrap(),
            serde_json::to_value(&one_after.plan).unwrap(),
            "seed {seed}"
        );
    }
}
