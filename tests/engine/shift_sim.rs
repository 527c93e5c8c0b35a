//! The shift simulator (docs/fleet.md §9, `model::shift::simulate_shift`): with no noise and
//! every group known at 0 the world follows each plan exactly, so the simulated
//! `dispatcher` and `threshold` equal docs/fleet.md §4's comparisons of the same request, and
//! `replan` makes one revision and costs what the fleet plan costs; the world's energy
//! factors are the documented seeded normals.

use amr_planner::model::budget::Budget;
use amr_planner::model::fleet::engine::EngineOptions;
use amr_planner::model::fleet::{
    solve_fleet, solve_fleet_engine, solve_fleet_with, solve_fleet_within, FleetRequest,
    FleetSchedule, SegmentKind,
};
use amr_planner::model::shift::{
    energy_factors, simulate_policy, simulate_shift, Policy, PolicyReport, Scenario, SIM_MAX_MOVES,
};
use amr_planner::model::types::StoppedBy;
use serde_json::json;

use crate::common::fleet::random_fleet;
use crate::fleet::two_robot_fleet;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1e-3)
}

/// `v` with every group known at 0 and no noise, as a scenario.
fn known_at_start(v: &serde_json::Value) -> Scenario {
    let mut v = v.clone();
    for g in v["task_groups"].as_array_mut().unwrap() {
        g["known_at_s"] = json!(0.0);
    }
    let scenario = Scenario::parse(v.to_string().as_bytes()).unwrap();
    assert_eq!(scenario.energy_sigma, 0.0);
    scenario
}

fn assert_costs(name: &str, got: &PolicyReport, expected: &FleetSchedule, seed: u64) {
    assert!(
        close(got.objective.total_ah, expected.objective.total_ah),
        "seed {seed} {name}: {} simulated, {} planned",
        got.objective.total_ah,
        expected.objective.total_ah
    );
    assert!(
        close(got.delay_s, expected.estimate.total_delay_s),
        "seed {seed} {name}"
    );
    assert_eq!(got.revisions, 1, "seed {seed} {name}: one revision");
    assert_eq!(got.emergency_charges, 0, "seed {seed} {name}");
    assert_eq!(got.unserved_groups, 0, "seed {seed} {name}");
}

#[test]
fn with_no_noise_and_every_group_known_the_rules_cost_what_fleet_md_4_gives() {
    for seed in [4u64, 11, 19] {
        let mut v = random_fleet(seed);
        v["solver"] = json!({"time_limit_s": 1.0});
        let scenario = known_at_start(&v);
        let report = simulate_shift(&scenario, 1);
        let planned = solve_fleet(&scenario.request);
        let c = &planned.comparisons;
        assert_costs(
            "dispatcher",
            &report.policies["dispatcher"],
            &c.dispatcher,
            seed,
        );
        assert_costs(
            "threshold",
            &report.policies["threshold"],
            &c.threshold,
            seed,
        );
    }
}

/// Small fleets, whose searches end by themselves (not by the clock), so that the
/// simulator's revision 0 and this test's solve make the same plan.
#[test]
fn with_no_noise_and_every_group_known_replan_costs_what_its_fleet_plan_costs() {
    for seed in [2u64, 5, 9] {
        let mut v = two_robot_fleet(seed, 6, 12_000.0, 0.8);
        v["solver"] = json!({"time_limit_s": 60.0});
        let scenario = known_at_start(&v);
        let planned = solve_fleet(&scenario.request);
        assert_ne!(
            planned.solver.stopped_by,
            StoppedBy::TimeLimit,
            "seed {seed}"
        );
        let report = simulate_shift(&scenario, 1);
        assert_costs("replan", &report.policies["replan"], &planned.plan, seed);
        assert_costs("static", &report.policies["static"], &planned.plan, seed);
    }
}

#[test]
fn noisy_worlds_serve_every_group_and_replan_hears_of_new_groups() {
    let mut v = random_fleet(7);
    v["solver"] = json!({"time_limit_s": 2.0});
    v["noise"] = json!({"energy_sigma": 0.15});
    for g in v["task_groups"].as_array_mut().unwrap() {
        let r = g["release_s"].as_f64().unwrap();
        g["known_at_s"] = json!((r - 1800.0).max(0.0));
    }
    let scenario = Scenario::parse(v.to_string().as_bytes()).unwrap();
    let later = scenario.known_at_s.iter().filter(|&&k| k > 0.0).count();
    let report = simulate_shift(&scenario, 3);
    for (name, p) in &report.policies {
        assert_eq!(p.unserved_groups, 0, "{name}");
        if name == "hindsight" {
            // One plan at 0 of every group: it hears of nothing later.
            assert_eq!(p.revisions, 1, "{name}: {p:?}");
        } else {
            assert!(
                p.revisions >= 2 && p.revisions as usize <= 1 + later,
                "{name}: {p:?}"
            );
        }
        assert!(p.objective.total_ah.is_finite() && p.objective.total_ah > 0.0);
    }
    let again = simulate_shift(&scenario, 3);
    for (name, p) in &report.policies {
        assert_eq!(
            p.objective, again.policies[name].objective,
            "{name}: repeatable"
        );
    }
}

#[test]
fn energy_factors_are_seeded_normals_clipped_at_three_sigma() {
    let f = energy_factors(42, 400, 50, 0.1);
    assert_eq!(
        f,
        energy_factors(42, 400, 50, 0.1),
        "the same seed, the same world"
    );
    assert_ne!(f, energy_factors(43, 400, 50, 0.1));
    let all: Vec<f64> = f.iter().flatten().map(|x| x - 1.0).collect();
    let n = all.len() as f64;
    let mean = all.iter().sum::<f64>() / n;
    let sd = (all.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n).sqrt();
    // 20 000 draws: the mean within 5 standard errors (0.1/√20 000 = 7e-4) of 0, the
    // deviation within 3 % of σ (clipping at 3σ takes 1.3 % of it).
    assert!(mean.abs() < 5.0 * 0.1 / n.sqrt(), "mean {mean}");
    assert!((sd - 0.1).abs() < 0.003, "sd {sd}");
    assert!(all.iter().all(|e| e.abs() <= 0.3 + 1e-15));
    let clipped = all.iter().filter(|e| e.abs() >= 0.3 - 1e-15).count() as f64 / n;
    assert!(clipped < 0.006, "P(|z| > 3) = 0.27 %: {clipped}");
    assert!(energy_factors(1, 3, 3, 0.0)
        .iter()
        .flatten()
        .all(|&x| x == 1.0));
}

fn normalized(v: &serde_json::Value) -> FleetRequest {
    amr_planner::model::validate::parse_body::<FleetRequest>(v.to_string().as_bytes())
        .unwrap()
        .normalized()
        .unwrap()
}

/// With every energy factor 1 the engine plans what it plans without factors, bit for
/// bit: small fleets under the clock (their searches end by themselves), random fleets
/// under the work limit (no clock at all).
#[test]
fn energy_factors_of_one_change_no_plan() {
    for seed in [2u64, 5, 9] {
        let mut v = two_robot_fleet(seed, 6, 12_000.0, 0.8);
        v["solver"] = json!({"time_limit_s": 60.0});
        let req = normalized(&v);
        let ones = vec![vec![1.0; req.robots.len()]; req.task_groups.len()];
        let budget = Budget::unobserved(60.0, req.task_groups.len());
        let plain = solve_fleet_within(&req, &budget);
        assert_ne!(plain.solver.stopped_by, StoppedBy::TimeLimit, "seed {seed}");
        let opts = EngineOptions {
            energy_factors: Some(ones),
            max_moves: None,
        };
        let budget = Budget::unobserved(60.0, req.task_groups.len());
        let (factored, _) = solve_fleet_engine(&req, &budget, &opts);
        assert_eq!(
            serde_json::to_value(&plain.plan).unwrap(),
            serde_json::to_value(&factored.plan).unwrap(),
            "seed {seed}"
        );
    }
    for seed in [3u64, 8] {
        let req = normalized(&random_fleet(seed));
        let ones = vec![vec![1.0; req.robots.len()]; req.task_groups.len()];
        let plain = EngineOptions {
            energy_factors: None,
            max_moves: Some(SIM_MAX_MOVES),
        };
        let factored = EngineOptions {
            energy_factors: Some(ones),
            ..plain.clone()
        };
        let (a, moves_a) = solve_fleet_with(&req, &plain);
        let (b, moves_b) = solve_fleet_with(&req, &factored);
        assert_eq!(moves_a, moves_b, "seed {seed}");
        assert_eq!(
            serde_json::to_value(&a.plan).unwrap(),
            serde_json::to_value(&b.plan).unwrap(),
            "seed {seed}"
        );
    }
}

/// A plan made with energy factors: every drive falls by k_v·d·f (k_v from the
/// request's vehicle, by hand), no SOC below the reserve, and every other rule of the
/// independent checker holds (its own ΔS is the model's, so only its drive-SOC findings
/// are left to the line above).
#[test]
fn a_factored_plan_drives_with_the_factored_energy() {
    for seed in [4u64, 11] {
        let v = random_fleet(seed);
        let req = normalized(&v);
        let factors = energy_factors(seed, req.task_groups.len(), req.robots.len(), 0.1);
        let opts = EngineOptions {
            energy_factors: Some(factors.clone()),
            max_moves: Some(SIM_MAX_MOVES),
        };
        let (result, _) = solve_fleet_with(&req, &opts);
        let plan = serde_json::to_value(&result.plan).unwrap();
        let request = serde_json::to_value(&req).unwrap();
        if let Err(errs) = crate::fleet_check::check(&request, &plan) {
            let other: Vec<&String> = errs.iter().filter(|e| !e.contains(" uses ")).collect();
            assert!(other.is_empty(), "seed {seed}: {other:?}");
        }
        let mut drives = 0;
        for (k, r) in req.robots.iter().enumerate() {
            let veh = &r.vehicle;
            let kv = veh.energy_kwh_per_km / (veh.capacity_ah * veh.nominal_voltage_v);
            let robot = &result.plan.robots[k];
            assert_eq!(robot.id, r.id);
            for s in &robot.segments {
                assert!(s.soc_end >= veh.reserve_soc - 1e-9, "seed {seed}: {s:?}");
                if s.kind != SegmentKind::Drive {
                    continue;
                }
                let gid = s.group.as_deref().unwrap();
                let g = req
                    .task_groups
                    .iter()
                    .position(|x| x.id.as_deref() == Some(gid))
                    .unwrap();
                let want = kv * req.task_groups[g].distance_m * factors[g][k];
                assert!(
                    (s.soc_start - s.soc_end - want).abs() < 1e-9,
                    "seed {seed} {gid}: falls {}, k_v·d·f = {want}",
                    s.soc_start - s.soc_end
                );
                drives += 1;
            }
        }
        assert_eq!(drives, req.task_groups.len());
    }
}

fn noisy(seed: u64, sigma: f64, limit_s: f64) -> Scenario {
    let mut v = random_fleet(seed);
    v["solver"] = json!({"time_limit_s": limit_s});
    v["noise"] = json!({"energy_sigma": sigma});
    for g in v["task_groups"].as_array_mut().unwrap() {
        let r = g["release_s"].as_f64().unwrap();
        g["known_at_s"] = json!((r - 1800.0).max(0.0));
    }
    Scenario::parse(v.to_string().as_bytes()).unwrap()
}

/// Hindsight is given the factors: in a noisy world its one plan is not its plan of the
/// noiseless one, and, knowing every drive's true energy, its robots never fall below
/// their reserve nor charge in an emergency.
#[test]
fn hindsight_plans_with_the_worlds_energy() {
    let quiet = simulate_policy(&noisy(7, 0.0, 2.0), 3, Policy::Hindsight);
    let loud = simulate_policy(&noisy(7, 0.15, 2.0), 3, Policy::Hindsight);
    assert_eq!(quiet.revisions, 1);
    assert_eq!(loud.revisions, 1);
    assert_ne!(quiet.objective, loud.objective);
    assert_ne!(quiet.fade_ah, loud.fade_ah);
    for p in [&quiet, &loud] {
        assert_eq!(p.reserve_breaches, 0, "{p:?}");
        assert_eq!(p.emergency_charges, 0, "{p:?}");
        assert_eq!(p.unserved_groups, 0, "{p:?}");
    }
}

/// The simulator's solves are work-limited: a time limit of 1 ms (which would cut every
/// search under the clock) and one of 30 s give the same JSON, and so do two runs.
#[test]
fn a_run_is_the_same_whatever_the_clock_allows() {
    let json_of =
        |limit_s: f64| serde_json::to_string(&simulate_shift(&noisy(7, 0.15, limit_s), 3)).unwrap();
    let slow = json_of(30.0);
    assert_eq!(slow, json_of(0.001));
    assert_eq!(slow, json_of(30.0));
    let report: serde_json::Value = serde_json::from_str(&slow).unwrap();
    assert_eq!(report["policies"].as_object().unwrap().len(), 5);
    assert!(
        report["policies"]["replan"]["planner_moves"]
            .as_u64()
            .unwrap()
            > 0
    );
    assert!(report["policies"]["replan"].get("planner_ms").is_none());
}

/// `static` hears of new groups and not of the batteries: its revisions read the SOC its
/// time line expects. With drift revisions turned off (a tolerance of 1), `replan` and
/// `static` revise at the same moments; in a noiseless world they then cost the same,
/// and in a noisy one they do not, since only `replan` reads the true SOC.
#[test]
fn static_reads_its_own_time_line_and_replan_the_batteries() {
    let blind = |sigma: f64| {
        let mut s = noisy(7, sigma, 2.0);
        s.replan.soc_tolerance = 1.0;
        let replan = simulate_policy(&s, 3, Policy::Replan);
        let fixed = simulate_policy(&s, 3, Policy::Static);
        assert_eq!(replan.revisions, fixed.revisions, "σ = {sigma}");
        (replan, fixed)
    };
    let (replan, fixed) = blind(0.0);
    assert_eq!(replan.objective, fixed.objective);
    let (replan, fixed) = blind(0.15);
    assert_ne!(replan.objective, fixed.objective);
}
