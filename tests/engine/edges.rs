//! Requests at the edges (issue 34): distances at a robot's reach ± a few ulps,
//! zero-length and tiny windows, equal releases, a single charger and robot. Each one
//! either validates and gets a plan that passes the independent checker, or is refused
//! with a field path; none panics. And a row that charges nothing reports
//! `soc_after_charge == soc_after_tasks` exactly.

use std::panic::{catch_unwind, AssertUnwindSafe};

use amr_planner::model::degradation::Physics;
use amr_planner::model::fleet::{solve_fleet, FleetRequest, FleetResult};
use amr_planner::model::simulate::{simulate, GroupDecision, NO_CHARGE_SOC};
use amr_planner::model::validate::parse_body;
use amr_planner::model::{solve, FieldError, PlanRequest, Vehicle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

use crate::fleet_check::check_result;

/// `x` moved by `n` ulps (x > 0).
fn ulps(x: f64, n: i64) -> f64 {
    f64::from_bits((x.to_bits() as i64 + n) as u64)
}

/// The default vehicle's reach between max_soc and reserve_soc, from its fields:
/// (S_max − S_min) / k_v with k_v = e / (C_nom · V_nom); 38 400 m.
fn default_reach() -> f64 {
    let v = Vehicle::default();
    let k_v = v.energy_kwh_per_km / (v.capacity_ah * v.nominal_voltage_v);
    (v.max_soc - v.reserve_soc) / k_v
}

/// What became of a request: a plan (checked), or the validation errors.
enum Outcome {
    Planned,
    Refused(Vec<FieldError>),
}

/// Validates and solves a fleet request; a plan must pass the independent checker,
/// and nothing may panic.
fn fleet_outcome(v: &Value) -> Outcome {
    let req = match parse_body::<FleetRequest>(v.to_string().as_bytes()) {
        Ok(r) => r,
        Err(e) => panic!("does not parse: {e:?}\nrequest: {v}"),
    };
    let req = match req.normalized() {
        Ok(r) => r,
        Err(errors) => {
            for e in &errors {
                assert!(!e.field.is_empty(), "an error without a field: {e:?}\n{v}");
            }
            return Outcome::Refused(errors);
        }
    };
    let result = catch_unwind(AssertUnwindSafe(|| solve_fleet(&req)))
        .unwrap_or_else(|_| panic!("fleet-solve panicked on a valid request: {v}"));
    let out = serde_json::to_value(&result).unwrap();
    if let Err(errors) = check_result(v, &out) {
        panic!("infeasible fleet plan: {errors:#?}\nrequest: {v}");
    }
    assert_no_charge_of_nothing(&result, v);
    Outcome::Planned
}

/// Every charge segment of the plan and its comparisons charges more than rounding.
fn assert_no_charge_of_nothing(result: &FleetResult, v: &Value) {
    let schedules = [
        &result.plan,
        &result.comparisons.dispatcher,
        &result.comparisons.charger_unaware.schedule,
        &result.comparisons.threshold,
    ];
    let robots = schedules.into_iter().flat_map(|p| &p.robots);
    for s in robots.flat_map(|r| &r.segments) {
        if s.c_rate.is_some() {
            assert!(s.soc_end - s.soc_start > 1e-12, "{s:?}\nrequest: {v}");
        }
    }
}

/// Validates and solves a plan request: a valid one has a plan.
fn plan_outcome(v: &Value) -> Outcome {
    let req: PlanRequest = serde_json::from_value(v.clone()).unwrap();
    match req.normalized() {
        Ok(req) => {
            let r = solve(&req).unwrap_or_else(|e| panic!("no plan: {e:?}\nrequest: {v}"));
            for e in &r.schedule {
                assert!(e.soc_after_tasks >= req.vehicle.reserve_soc - 1e-9, "{e:?}");
                assert!(e.soc_after_charge <= req.vehicle.max_soc + 1e-9, "{e:?}");
                if e.c_rate.is_none() {
                    assert_eq!(e.soc_after_charge, e.soc_after_tasks, "{e:?}");
                }
            }
            Outcome::Planned
        }
        Err(errors) => Outcome::Refused(errors),
    }
}

/// Whether the outcome is a plan; a refusal must name the group's distance.
fn planned(o: &Outcome, what: &str) -> bool {
    match o {
        Outcome::Planned => true,
        Outcome::Refused(errors) => {
            assert!(
                errors
                    .iter()
                    .any(|e| e.field == "task_groups[0].distance_m"
                        && e.message.contains("one charge")),
                "{what}: refused, but not for the distance: {errors:?}"
            );
            false
        }
    }
}

#[test]
fn a_group_at_the_reach_plus_or_minus_ulps_is_planned_or_refused_by_field_never_a_panic() {
    let reach = default_reach();
    assert_eq!(reach, 38_400.0);
    for initial_soc in [0.8, 1.0] {
        let mut verdicts = Vec::new();
        for n in -4..=4 {
            let d = ulps(reach, n);
            let fleet = json!({
                "horizon_s": 28_800,
                "robots": [{"id": "amr", "vehicle": {"initial_soc": initial_soc}}],
                "chargers": [{"id": "dock"}],
                "task_groups": [{"id": "far", "distance_m": d, "release_s": 0}],
            });
            let fleet_ok = planned(&fleet_outcome(&fleet), &format!("fleet, {d} m"));
            // The plan of the same group and vehicle decides by the same rule.
            let plan = json!({
                "decisions": "per_group",
                "vehicle": {"initial_soc": 1.0},
                "task_groups": [{"distance_m": d, "window_s": 28_800}],
            });
            let plan_ok = planned(&plan_outcome(&plan), &format!("plan, {d} m"));
            assert_eq!(fleet_ok, plan_ok, "{d} m: fleet and plan disagree");
            verdicts.push((d, fleet_ok));
        }
        // The boundary lies within the probes, and the accepted ones come first.
        assert!(verdicts.first().unwrap().1, "{verdicts:?}");
        assert!(!verdicts.last().unwrap().1, "{verdicts:?}");
        let first_refused = verdicts.iter().position(|v| !v.1).unwrap();
        assert!(
            verdicts[first_refused..].iter().all(|v| !v.1),
            "{verdicts:?}"
        );
    }
}

#[test]
fn the_refusal_names_the_longest_distance_that_passes() {
    let reach = default_reach();
    let group = |d: f64| {
        json!({
            "horizon_s": 28_800,
            "robots": [{"id": "amr"}],
            "chargers": [{"id": "dock"}],
            "task_groups": [{"id": "far", "distance_m": d, "release_s": 0}],
        })
    };
    let Outcome::Refused(errors) = fleet_outcome(&group(reach)) else {
        panic!("38 400 m needs ΔS = 0.8000000000000002 > 0.8: refused");
    };
    let longest = ulps(reach, -1);
    assert!(
        errors[0].message.contains(&format!("at most {longest} m")),
        "{errors:?}"
    );
    assert!(matches!(fleet_outcome(&group(longest)), Outcome::Planned));
}

/// A fleet of one or two robots and one charger at the edges: tiny or zero-length
/// windows, equal releases, releases and availability just before the horizon,
/// distances at the reach ± ulps or next to nothing.
fn edge_fleet(seed: u64) -> Value {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let reach = default_reach();
    let horizon = [1e-6, 1.0, 3600.0, 28_800.0][rng.random_range(0..4)];
    let just_before = f64::from_bits(f64::to_bits(horizon) - 1);
    let k = rng.random_range(1..=2);
    let robots: Vec<Value> = (0..k)
        .map(|i| {
            let initial = [0.2, 0.8, 1.0][rng.random_range(0..3)];
            let mut vehicle = json!({"initial_soc": initial});
            if rng.random_bool(0.3) {
                vehicle["final_soc"] = json!(1.0);
            }
            let available = [0.0, 0.0, just_before][rng.random_range(0..3)];
            json!({"id": format!("r{i}"), "vehicle": vehicle, "available_from_s": available})
        })
        .collect();
    let mut charger = if rng.random_bool(0.3) {
        json!({"id": "dock", "max_c_rate": 0.5})
    } else {
        json!({"id": "dock"})
    };
    let n = rng.random_range(1..=3);
    let mut release = 0.0;
    let groups: Vec<Value> = (0..n)
        .map(|g| {
            release = match rng.random_range(0..4) {
                0 => release,
                1 => just_before,
                2 => 0.0,
                _ => rng.random_range(0.0..horizon),
            };
            let d = match rng.random_range(0..4) {
                0 => ulps(reach, rng.random_range(-3..=3)),
                1 => 1e-9,
                2 => 1.0,
                _ => rng.random_range(1000.0..20_000.0),
            };
            let mut group = json!({"id": format!("g{g}"), "distance_m": d, "release_s": release});
            if k == 2 && rng.random_bool(0.3) {
                group["robots"] = json!(["r1"]);
            }
            group
        })
        .collect();
    // Drawn last, so that the instances before it stay what they were: a charger busy
    // until the last moment of the horizon (docs/fleet.md §1).
    if rng.random_bool(0.3) {
        charger["available_from_s"] = json!(just_before);
    }
    json!({"horizon_s": horizon, "robots": robots, "chargers": [charger], "task_groups": groups})
}

#[test]
fn fleets_at_the_edges_get_a_plan_or_a_422_never_a_panic() {
    let mut planned = 0;
    for seed in 0..40 {
        let req = edge_fleet(seed);
        match fleet_outcome(&req) {
            Outcome::Planned => planned += 1,
            Outcome::Refused(errors) => {
                // Only a distance past the reach is bad input here.
                for e in &errors {
                    assert!(
                        e.field.ends_with(".distance_m") && e.message.contains("one charge"),
                        "seed {seed}: {e:?}\n{req}"
                    );
                }
            }
        }
    }
    assert!(planned >= 30, "only {planned} of 40 planned");
}

#[test]
fn a_row_that_charges_nothing_reports_the_same_soc_after_charging_as_after_its_tasks() {
    let req: PlanRequest = serde_json::from_value(json!({
        "decisions": "per_group",
        "vehicle": {"initial_soc": 0.9},
        "task_groups": [{"distance_m": 9_600, "window_s": 7_200},
                        {"distance_m": 4_800, "window_s": 7_200},
                        {"distance_m": 4_800, "window_s": 7_200}],
    }))
    .unwrap();
    let req = req.normalized().unwrap();
    let phys = Physics::new(&req);
    let low = 0.9 - phys.delta_soc[0];
    // Targets within NO_CHARGE_SOC above the low are no charge; the last one charges.
    let decisions = [
        low + 0.5 * NO_CHARGE_SOC,
        low - phys.delta_soc[1] + 0.9 * NO_CHARGE_SOC,
        0.9,
    ]
    .map(|target_soc| GroupDecision {
        target_soc,
        speed_mps: 2.0,
        c_rate: 1.0,
    });
    let sim = simulate(&req, &phys, 0.9, &decisions);
    for e in &sim.schedule[..2] {
        assert_eq!(e.c_rate, None, "{e:?}");
        assert_eq!(e.charge_s, 0.0, "{e:?}");
        assert_eq!(e.soc_after_charge, e.soc_after_tasks, "{e:?}");
    }
    for pair in sim.schedule.windows(2) {
        assert_eq!(pair[1].soc_start, pair[0].soc_after_charge);
    }
    let last = &sim.schedule[2];
    assert_eq!(
        last.soc_after_tasks,
        low - phys.delta_soc[1] - phys.delta_soc[2]
    );
    assert_eq!(last.soc_after_charge, 0.9);
    assert!(last.c_rate.is_some());
}

#[test]
fn a_robot_that_reaches_the_reserve_exactly_drives_without_a_charge() {
    // 12 000 m is ΔS 0.25, and 0.45 − 0.25 = 0.19999999999999996 in f64: the reserve
    // and S_end, rounding aside. The threshold rule charges neither before the group nor
    // after it (a charge of 4e-17 of SOC, 0 s long); no schedule holds a charge of
    // nothing.
    let req = json!({
        "horizon_s": 14_400,
        "robots": [{"id": "amr", "vehicle": {"initial_soc": 0.45, "final_soc": 0.2}}],
        "chargers": [{"id": "dock"}],
        "task_groups": [{"id": "g1", "distance_m": 12_000, "release_s": 0}],
    });
    let (result, _) = crate::fleet::solve_checked(&req);
    let segs = &result.comparisons.threshold.robots[0].segments;
    let kinds: Vec<String> = segs
        .iter()
        .map(|s| {
            serde_json::to_value(s.kind)
                .unwrap()
                .as_str()
                .unwrap()
                .to_string()
        })
        .collect();
    assert_eq!(kinds, ["drive", "idle"], "{segs:?}");
    assert_eq!(segs[0].start_s, 0.0);
    assert_no_charge_of_nothing(&result, &req);
}
