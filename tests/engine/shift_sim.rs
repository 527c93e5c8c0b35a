//! The shift simulator (docs/fleet.md §9, `model::shift::simulate_shift`): with no noise and
//! every group known at 0 the world follows each plan exactly, so the simulated
//! `dispatcher` and `threshold` equal docs/fleet.md §4's comparisons of the same request, and
//! `replan` makes one revision and costs what the fleet plan costs; the world's energy
//! factors are the documented seeded normals.

use amr_planner::model::fleet::{solve_fleet, FleetSchedule};
use amr_planner::model::shift::{energy_factors, simulate_shift, PolicyReport, Scenario};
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
        assert!(
            p.revisions >= 2 && p.revisions as usize <= 1 + later,
            "{name}: {p:?}"
        );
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
