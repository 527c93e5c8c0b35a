//! The life aim and the baseline guard (docs/model.md §3.5): paper-5's reference points of
//! §8, J recomputed from the schedule by this file's own arithmetic, the guard on seeded
//! requests, and the brute force over paper mode's decisions on J.

use amr_planner::model::degradation::Physics;
use amr_planner::model::{solve, PlanRequest, PlanResult, ScheduleEntry};
use serde_json::{json, Value};

use crate::common;
use crate::fidelity::rainflow_fade as cycle_fade;

fn request(body: Value) -> PlanRequest {
    serde_json::from_value::<PlanRequest>(body)
        .expect("request parses")
        .normalized()
        .expect("request is valid")
}

/// paper-5 (examples/paper-5.json's groups) with the given objective settings.
fn paper5(objective: Value) -> PlanRequest {
    let mut v: Value = serde_json::from_str(include_str!("../../examples/paper-5.json")).unwrap();
    v["objective"] = objective;
    request(v)
}

/// ∫SOC dt of a schedule by its segments, written here: each drive and charge linear,
/// the idle flat at the SOC the robot waits at (after the charge, or before it when the
/// charge starts after the idle, just in time).
fn soc_integral(schedule: &[ScheduleEntry]) -> f64 {
    schedule
        .iter()
        .map(|e| {
            let drive_end = e.start_s + e.drive_s;
            let waits_low = e.charge_start_s.is_some_and(|s| s > drive_end + 1e-9);
            let idle_soc = if waits_low {
                e.soc_after_tasks
            } else {
                e.soc_after_charge
            };
            e.drive_s * (e.soc_start + e.soc_after_tasks) / 2.0
                + e.charge_s * (e.soc_after_tasks + e.soc_after_charge) / 2.0
                + e.idle_s * idle_soc
        })
        .sum()
}

/// J of a schedule (docs/model.md §3.5) by this file's own arithmetic: H_tot the windows
/// plus the overrun, K = k_A'·∫SOC dt + k_B'·H_tot, Y the rainflow count, n by bisection
/// on the fade after n horizons, and J = (F_EOL − Q_0)/n + λ·delay_h. Returns (J, n,
/// delay in s).
fn life_objective(
    req: &PlanRequest,
    schedule: &[ScheduleEntry],
    total_delay_s: f64,
) -> (f64, f64, f64) {
    let phys = Physics::new(req);
    let v = &req.vehicle;
    let d = &req.degradation;
    let t_k = v.temperature_c + 273.15;
    let arrhenius = |ea: f64| (-(ea / 8.314) * (1.0 / t_k - 1.0 / 298.15)).exp();
    let k_a = d.calendar.k_a_per_s * arrhenius(d.calendar.activation_a_j_per_mol);
    let k_b = d.calendar.k_b_per_s * arrhenius(d.calendar.activation_b_j_per_mol);
    let windows: f64 = req.task_groups.iter().map(|g| g.window_s).sum();
    let rows_delay: f64 = schedule.iter().map(|e| e.delay_s).sum();
    let h_tot = windows + (total_delay_s - rows_delay);
    let k = k_a * soc_integral(schedule) + k_b * h_tot;
    let y = cycle_fade(&phys, schedule);
    let c_nom = v.capacity_ah;
    let f_eol = d.end_of_life_fade * c_nom;
    let q0 = v.capacity_fade_ah;
    let (n, _) = common::horizons_by_bisection(q0, c_nom, d.calendar.alpha, k, y, f_eol);
    let lambda = req.objective.delay_weight_ah_per_h;
    let j = (f_eol - v.capacity_fade_ah) / n + lambda * total_delay_s / 3600.0;
    (j, n, total_delay_s)
}

fn near(x: f64, y: f64, tol: f64) -> bool {
    (x - y).abs() <= tol
}

/// The plan's and the baseline's J recomputed from their schedules equal the reported
/// `objective.total_ah` (relative 1e-9).
fn check_reported_j(req: &PlanRequest, r: &PlanResult) {
    let (j, _, _) = life_objective(req, &r.schedule, r.estimate.total_delay_s);
    let rel = (j - r.objective.total_ah).abs() / j;
    assert!(
        rel <= 1e-9,
        "plan J {} vs recomputed {j}",
        r.objective.total_ah
    );
    let b = &r.baseline;
    let (jb, _, _) = life_objective(req, &b.schedule, b.estimate.total_delay_s);
    let rel = (jb - b.objective.total_ah).abs() / jb;
    assert!(
        rel <= 1e-9,
        "baseline J {} vs recomputed {jb}",
        b.objective.total_ah
    );
}

/// docs/model.md §8, `aim: life` after the tasks: the decisions stay (0.59, 1.6149, 0.5),
/// J = 0.002824 Ah against the baseline's 0.005266 Ah, life 4 721 against 2 532 days,
/// under either calendar form.
#[test]
fn paper5_after_the_tasks_under_the_life_aim_matches_the_reference() {
    for calendar in ["whole_horizon", "idle_only"] {
        let req = paper5(json!({"aim": "life", "calendar_aging": calendar}));
        let r = solve(&req).unwrap();
        let d = &r.decisions;
        let v_tight = 18_720.0 / (14_400.0 - 3600.0 * 0.39 / 0.5);
        assert!(near(d.target_soc.unwrap(), 0.59, 1e-3), "{calendar}: {d:?}");
        assert!(
            near(d.speed_mps.unwrap(), v_tight, 1e-4 * v_tight),
            "{calendar}: {d:?}"
        );
        assert!(near(d.c_rate.unwrap(), 0.5, 1e-6), "{calendar}: {d:?}");
        assert!(
            near(r.objective.total_ah, 0.002824, 5e-7),
            "{calendar}: {:?}",
            r.objective
        );
        assert!(
            near(r.baseline.objective.total_ah, 0.005266, 5e-7),
            "{calendar}: baseline {:?}",
            r.baseline.objective
        );
        assert!(
            near(r.estimate.projected_life_days, 4721.0, 0.5),
            "{calendar}: {:?}",
            r.estimate
        );
        assert!(
            near(r.baseline.estimate.projected_life_days, 2532.0, 0.5),
            "{calendar}: {:?}",
            r.baseline.estimate
        );
        check_reported_j(&req, &r);
    }
}

/// docs/model.md §8, `aim: life` just in time: (0.59, 2.0, 0.5), J = 0.002768 Ah, life
/// 4 816 days, and the horizon objective of that plan 0.009344 Ah (whole_horizon).
#[test]
fn paper5_just_in_time_under_the_life_aim_matches_the_reference() {
    let req = paper5(json!({"aim": "life", "charge_timing": "just_in_time"}));
    let r = solve(&req).unwrap();
    let d = &r.decisions;
    assert!(near(d.target_soc.unwrap(), 0.59, 1e-3), "{d:?}");
    assert!(near(d.speed_mps.unwrap(), 2.0, 1e-6), "{d:?}");
    assert!(near(d.c_rate.unwrap(), 0.5, 1e-6), "{d:?}");
    assert!(
        near(r.objective.total_ah, 0.002768, 5e-7),
        "{:?}",
        r.objective
    );
    assert!(
        near(r.estimate.projected_life_days, 4816.0, 0.5),
        "{:?}",
        r.estimate
    );
    // The horizon objective of the same plan, by this file's arithmetic: the rainflow
    // count plus a_s·H + b_s·∫SOC dt (docs/model.md §4, whole_horizon), no delay.
    let phys = Physics::new(&req);
    let windows: f64 = req.task_groups.iter().map(|g| g.window_s).sum();
    let horizon =
        cycle_fade(&phys, &r.schedule) + phys.a_s * windows + phys.b_s * soc_integral(&r.schedule);
    assert!(near(horizon, 0.009344, 5e-7), "horizon objective {horizon}");
    assert!(r.estimate.total_delay_s < 1e-6);
    check_reported_j(&req, &r);
    // The horizon aim's plan (c ≈ 0.729) lives 4 705 days (§8).
    let h = solve(&paper5(
        json!({"aim": "horizon", "charge_timing": "just_in_time"}),
    ))
    .unwrap();
    assert!(
        near(h.estimate.projected_life_days, 4705.0, 0.5),
        "{:?}",
        h.estimate
    );
}

/// The parts of J (docs/model.md §3.5): `charge_ah` is Y, the estimate's cycle fade, and
/// charge + calendar = (F_EOL − Q_0)/n with n = days · 86 400 / H for a life below 30
/// years.
#[test]
fn the_parts_of_j_are_the_cycle_fade_and_the_mean_calendar_fade() {
    let req = paper5(json!({"aim": "life"}));
    let r = solve(&req).unwrap();
    assert!(near(r.objective.charge_ah, r.estimate.cycle_fade_ah, 1e-15));
    let (_, n, _) = life_objective(&req, &r.schedule, r.estimate.total_delay_s);
    let fade = r.objective.charge_ah + r.objective.calendar_ah;
    assert!(
        (fade - 20.0 / n).abs() <= 1e-9 * fade,
        "{fade} vs {}",
        20.0 / n
    );
    let h: f64 = req.task_groups.iter().map(|g| g.window_s).sum();
    let days = n * h / 86_400.0;
    assert!(
        (days - r.estimate.projected_life_days).abs() <= 1e-6 * days,
        "{days} vs {}",
        r.estimate.projected_life_days
    );
}

/// The guard (docs/model.md §3.5) on 40 seeded per-group requests (N = 3–10, both
/// aims, both timings, robots starting at 0.5–0.9 and ending at 0.5–0.8): no plan has
/// fewer horizons to end of life than its baseline, nor more delay than the baseline's +
/// 1 s; under `life`, J reported equals J recomputed from the schedule.
#[test]
fn no_guarded_plan_lives_shorter_or_is_later_than_its_baseline() {
    let mut failures = Vec::new();
    for seed in 0..40u64 {
        let n = 3 + (seed % 8) as usize;
        let aim = if seed % 2 == 0 { "life" } else { "horizon" };
        let timing = if seed % 4 < 2 {
            "after_tasks"
        } else {
            "just_in_time"
        };
        let s0 = 0.5 + 0.1 * (seed % 5) as f64;
        let send = 0.5 + 0.1 * (seed % 4) as f64;
        let body = json!({"decisions": "per_group",
               "vehicle": {"initial_soc": s0, "final_soc": send},
               "objective": {"aim": aim, "charge_timing": timing},
               "solver": {"time_limit_s": 20},
               "task_groups": common::task_groups(n, 1000 + seed)});
        // A robot that cannot drive its first group from its start is a 422: skipped.
        let Ok(req) = serde_json::from_value::<PlanRequest>(body)
            .unwrap()
            .normalized()
        else {
            continue;
        };
        let r = solve(&req).unwrap();
        let (_, n_plan, delay) = life_objective(&req, &r.schedule, r.estimate.total_delay_s);
        let b = &r.baseline;
        let (_, n_base, base_delay) = life_objective(&req, &b.schedule, b.estimate.total_delay_s);
        if n_plan < n_base * (1.0 - 1e-9) || delay > base_delay + 1.0 {
            failures.push(format!(
                "seed {seed} ({aim}, {timing}): n {n_plan} vs {n_base}, delay {delay} vs {base_delay}"
            ));
        }
        if aim == "life" {
            check_reported_j(&req, &r);
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The life aim's plan in paper mode against an exhaustive search over (v, c) at the
/// lowest S̄ (docs/model.md §8), with the guard off, on J: the plan's J is within 0.1 %
/// of the search's best, and the search finds nothing cheaper by more than that.
#[test]
fn paper_mode_under_the_life_aim_matches_a_brute_force_on_j() {
    for (seed, timing) in [
        (7u64, "after_tasks"),
        (8, "just_in_time"),
        (9, "just_in_time"),
    ] {
        let req = common::request(
            4,
            seed,
            json!({"decisions": "paper",
                   "objective": {"aim": "life", "baseline_guard": false, "charge_timing": timing}}),
        );
        let r = solve(&req).unwrap();
        let phys = Physics::new(&req);
        let s_bar = 0.2 + phys.delta_soc.iter().cloned().fold(0.0, f64::max);
        let mut best = f64::INFINITY;
        for vi in 0..=60 {
            let v = 0.5 + 1.5 * vi as f64 / 60.0;
            for ci in 0..=60 {
                let c = 0.5 + 1.5 * ci as f64 / 60.0;
                let d = amr_planner::model::simulate::GroupDecision {
                    target_soc: s_bar,
                    speed_mps: v,
                    c_rate: c,
                };
                let sim = amr_planner::model::simulate::simulate(
                    &req,
                    &phys,
                    s_bar,
                    &vec![d; req.task_groups.len()],
                );
                let (j, _, _) = life_objective(&req, &sim.schedule, sim.total_delay_s());
                best = best.min(j);
            }
        }
        let j = r.objective.total_ah;
        assert!(
            j <= best * 1.001,
            "seed {seed} {timing}: plan J {j} vs brute force {best}"
        );
        check_reported_j(&req, &r);
    }
}
