//! Reference points of docs/model.md §8 and §3: the paper's case study (paper-5),
//! and the published figures of the degradation models.

use amr_planner::model::degradation::Physics;
use amr_planner::model::{solve, CalendarForm, ChargeTiming, PlanRequest, PlanResult};
use serde_json::json;

fn paper5(calendar: &str) -> PlanRequest {
    let mut v: serde_json::Value =
        serde_json::from_str(include_str!("../../examples/paper-5.json")).unwrap();
    v["objective"] = json!({ "calendar_aging": calendar, "aim": "horizon" });
    let req: PlanRequest = serde_json::from_value(v).unwrap();
    req.normalized().unwrap()
}

fn check_paper5(req: &PlanRequest, r: &PlanResult) {
    // S_min + max ΔS_i = 0.2 + 18720 m · 0.1 Wh/m / 4800 Wh = 0.59 (docs/model.md §8).
    let target = r.decisions.target_soc.unwrap();
    assert!((target - 0.59).abs() <= 0.001, "target SOC {target}");
    assert_eq!(r.baseline.target_soc, 0.8);
    assert!(!r.baseline.adjusted);
    assert_eq!(r.baseline.speed_mps, 2.0);
    assert_eq!(r.baseline.c_rate, 2.0);
    // The C-rate goes to its minimum.
    let c = r.decisions.c_rate.unwrap();
    assert!((c - 0.5).abs() < 1e-6, "c-rate {c}");
    // The tightest group (g3: 18 720 m in a 14 400 s window, ΔS = 0.39 recharged at 0.5 C
    // in 2808 s) bounds the single speed: v = 18720 / (14400 − 2808).
    let v_tight = 18_720.0 / (14_400.0 - 3600.0 * 0.39 / 0.5);
    let v = r.decisions.speed_mps.unwrap();
    assert!(
        (v - v_tight).abs() < 1e-4 * v_tight,
        "speed {v} vs {v_tight}"
    );
    // g3 has no idle and nothing is late.
    assert!(r.schedule[2].idle_s.abs() < 1e-3);
    assert!(r.estimate.total_delay_s < 1e-3);
    for e in &r.schedule {
        assert!(e.soc_after_tasks >= req.vehicle.reserve_soc - 1e-9);
    }
    assert!(r.savings.objective_pct > 0.0, "{:?}", r.savings);
    assert!(r.savings.fade_pct > 0.0, "{:?}", r.savings);
    assert!(r.objective.total_ah < r.baseline.objective.total_ah);
    assert!(r.estimate.total_fade_ah < r.baseline.estimate.total_fade_ah);
}

#[test]
fn paper5_whole_horizon_charges_to_059_at_the_slowest_fitting_speed() {
    let req = paper5("whole_horizon");
    assert_eq!(req.objective.calendar_aging, CalendarForm::WholeHorizon);
    let r = solve(&req).unwrap();
    check_paper5(&req, &r);
}

#[test]
fn paper5_idle_only_charges_to_059_at_the_slowest_fitting_speed() {
    let req = paper5("idle_only");
    assert_eq!(req.objective.calendar_aging, CalendarForm::IdleOnly);
    let r = solve(&req).unwrap();
    check_paper5(&req, &r);
}

/// docs/model.md §8 with the revised charge term: the exact objective of the plan and of the
/// baseline, and their estimated fade, to the six decimals given there.
#[test]
fn paper5_exact_objectives_and_fade_match_the_reference_values() {
    for (calendar, plan, base) in [
        ("whole_horizon", 0.010002, 0.014103),
        ("idle_only", 0.003375, 0.008232),
    ] {
        let r = solve(&paper5(calendar)).unwrap();
        let near = |x: f64, y: f64| (x - y).abs() <= 5e-7;
        assert!(
            near(r.objective.total_ah, plan),
            "{calendar}: {}",
            r.objective.total_ah
        );
        assert!(
            near(r.baseline.objective.total_ah, base),
            "{calendar}: baseline {}",
            r.baseline.objective.total_ah
        );
        assert!(
            near(r.estimate.total_fade_ah, 0.009991),
            "{calendar}: fade {}",
            r.estimate.total_fade_ah
        );
        assert!(
            near(r.baseline.estimate.total_fade_ah, 0.014084),
            "{calendar}: baseline fade {}",
            r.baseline.estimate.total_fade_ah
        );
    }
}

/// paper-5 with `objective.charge_timing` = `just_in_time`.
fn paper5_just_in_time(calendar: &str) -> PlanRequest {
    let mut req = paper5(calendar);
    req.objective.charge_timing = ChargeTiming::JustInTime;
    req
}

/// The C-rate that minimises paper-5's just-in-time `whole_horizon` objective at v = 2 m/s,
/// derived by hand (docs/model.md §16): with every group on time, a charge of t_ci =
/// 3600·ΔS_i/c seconds takes that time from the idle at L_i, which adds
/// b_s·ΔS_i·t_ci/2 to ∫SOC dt, so J(c) = const + 1800·b_s·Σ ΔS_i²/c + A·e^{β(c−1)} with
/// A = Σ K_i·ΔS_i. J is convex in c; its root of J'(c) by bisection.
fn paper5_jit_c_rate(r: &PlanResult) -> f64 {
    let b_s = r.coefficients.calendar_ah_per_soc_h / 3600.0;
    let beta = r.coefficients.c_rate_stress_per_c;
    let ds: Vec<f64> = [9000.0, 14000.0, 18720.0, 11000.0, 7000.0]
        .iter()
        .map(|d| d * 0.1 / (100.0 * 48.0))
        .collect();
    let a: f64 = ds
        .iter()
        .map(|d| {
            let (mu, sigma) = (0.59 - d / 2.0, d / 2.0);
            let bracket =
                -4.092e-4 * sigma * (-2.167 * mu).exp() + 1.408e-5 * (6.130 * sigma).exp();
            100.0 * bracket * d
        })
        .sum();
    let sq: f64 = ds.iter().map(|d| d * d).sum();
    let slope = |c: f64| -1800.0 * b_s * sq / (c * c) + a * beta * (beta * (c - 1.0)).exp();
    let (mut lo, mut hi) = (0.5, 2.0);
    assert!(slope(lo) < 0.0 && slope(hi) > 0.0);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if slope(mid) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// docs/model.md §8, just in time: under `whole_horizon` the optimum drives at v^U and
/// charges at c ≈ 0.729 (idling at the low SOC is now cheaper than driving slowly); under
/// `idle_only` the decisions stay. The baseline keeps the paper's timeline, and so its
/// figures; every charge ends at the next release.
#[test]
fn paper5_just_in_time_matches_the_reference_values() {
    let near = |x: f64, y: f64| (x - y).abs() <= 5e-7;
    let whole = solve(&paper5_just_in_time("whole_horizon")).unwrap();
    let c_star = paper5_jit_c_rate(&whole);
    assert!((c_star - 0.729).abs() < 5e-4, "derived c {c_star}");
    let d = &whole.decisions;
    assert!((d.target_soc.unwrap() - 0.59).abs() < 1e-9, "{d:?}");
    assert!((d.speed_mps.unwrap() - 2.0).abs() < 1e-9, "{d:?}");
    assert!(
        (d.c_rate.unwrap() - c_star).abs() < 1e-3,
        "{d:?} vs {c_star}"
    );
    let o = &whole.objective;
    assert!(near(o.total_ah, 0.009321), "{o:?}");
    assert!(near(o.charge_ah, 0.001443), "{o:?}");
    assert!(near(o.calendar_ah, 0.007878), "{o:?}");
    assert!(
        near(whole.estimate.total_fade_ah, 0.009311),
        "{:?}",
        whole.estimate
    );
    assert!(near(whole.baseline.objective.total_ah, 0.014103));
    assert!(near(whole.baseline.estimate.total_fade_ah, 0.014084));

    let idle = solve(&paper5_just_in_time("idle_only")).unwrap();
    let d = &idle.decisions;
    let v_tight = 18_720.0 / (14_400.0 - 3600.0 * 0.39 / 0.5);
    assert!((d.target_soc.unwrap() - 0.59).abs() < 1e-9, "{d:?}");
    assert!(
        (d.speed_mps.unwrap() - v_tight).abs() < 1e-4 * v_tight,
        "{d:?}"
    );
    assert!((d.c_rate.unwrap() - 0.5).abs() < 1e-6, "{d:?}");
    assert!(
        near(idle.objective.total_ah, 0.002899),
        "{:?}",
        idle.objective
    );
    assert!(
        near(idle.estimate.total_fade_ah, 0.009517),
        "{:?}",
        idle.estimate
    );
    assert!(near(idle.baseline.objective.total_ah, 0.008232));

    // The life projection weighs calendar aging less as the battery ages (α): under
    // whole_horizon it is 4 705 days just in time against 4 721 after the tasks, though one
    // horizon's fade is lower (docs/model.md §8, §16).
    let after = solve(&paper5("whole_horizon")).unwrap();
    assert_eq!(whole.estimate.projected_life_days.round(), 4705.0);
    assert_eq!(after.estimate.projected_life_days.round(), 4721.0);
    assert!(whole.estimate.total_fade_ah < after.estimate.total_fade_ah);

    for r in [&whole, &idle] {
        for (e, g) in r.schedule.iter().zip(&paper5("whole_horizon").task_groups) {
            let start = e.charge_start_s.expect("every paper-5 group charges");
            if e.idle_s > 0.0 {
                // The charge ends at the next release.
                let end = e.release_s + g.window_s;
                assert!((start + e.charge_s - end).abs() < 1e-6, "{e:?}");
            } else {
                assert!((start - (e.start_s + e.drive_s)).abs() < 1e-6, "{e:?}");
            }
        }
        for e in &r.baseline.schedule {
            assert_eq!(e.charge_start_s, Some(e.start_s + e.drive_s), "{e:?}");
        }
    }
}

#[test]
fn paper5_exact_objective_is_recomputed_from_the_schedule() {
    let req = paper5("whole_horizon");
    let r = solve(&req).unwrap();
    // Recompute by hand: a_s·H + b_s·∫SOC + Σ K_i·ΔS_i·e^{β(c−1)}, no delay, with K_i the
    // bracket at each charge's own swing and level (checked against the hand formula).
    let a_s = r.coefficients.calendar_ah_per_h / 3600.0;
    let b_s = r.coefficients.calendar_ah_per_soc_h / 3600.0;
    let beta = r.coefficients.c_rate_stress_per_c;
    let mut integral = 0.0;
    let mut charge = 0.0;
    for (i, e) in r.schedule.iter().enumerate() {
        integral += e.drive_s * (e.soc_start + e.soc_after_tasks) / 2.0
            + e.charge_s * (e.soc_after_tasks + e.soc_after_charge) / 2.0
            + e.idle_s * e.soc_after_charge;
        let q = e.soc_after_charge - e.soc_after_tasks;
        let (mu, sigma) = ((e.soc_after_charge + e.soc_after_tasks) / 2.0, q / 2.0);
        let bracket = -4.092e-4 * sigma * (-2.167 * mu).exp() + 1.408e-5 * (6.130 * sigma).exp();
        assert!((r.coefficients.charge_ah_per_soc[i] - 100.0 * bracket).abs() <= 1e-15);
        charge +=
            r.coefficients.charge_ah_per_soc[i] * q * (beta * (e.c_rate.unwrap() - 1.0)).exp();
    }
    let horizon: f64 = req.task_groups.iter().map(|g| g.window_s).sum();
    let total = a_s * horizon + b_s * integral + charge;
    assert!((r.objective.total_ah - total).abs() <= 1e-12 + 1e-9 * total);
    // β = B_c/(R T) = 370.3/(8.314 · 298.15) ≈ 0.149 per C (docs/model.md §3.1).
    assert!((beta - 370.3 / (8.314 * 298.15)).abs() < 1e-12);
    assert!((beta - 0.149).abs() < 0.001);
}

#[test]
fn lam_bauer_full_cycle_loses_0_0233_ah_per_100_ah() {
    let req = paper5("whole_horizon");
    let phys = Physics::new(&req);
    // A 0 → 1 charge at 1 C, 25 °C: no Arrhenius or C-rate factor (docs/model.md §3.1).
    let fade = phys.charge_event_fade_ah(0.0, 1.0, 1.0);
    assert!((fade - 0.0233).abs() < 0.00005, "fade {fade}");
    // About 860 such cycles to 20 % fade.
    let cycles = 20.0 / fade;
    assert!((cycles - 860.0).abs() < 5.0, "cycles {cycles}");
}

#[test]
fn calendar_defaults_give_the_documented_first_year_fade() {
    let req = paper5("whole_horizon");
    let phys = Physics::new(&req);
    let year = 365.25 * 86_400.0;
    // About 1.5 / 3.0 / 4.0 % in the first year at 0 / 50 / 100 % SOC (docs/model.md §3.2).
    for (soc, pct) in [(0.0, 1.5), (0.5, 3.0), (1.0, 4.0)] {
        let fade = phys.calendar_fade_ah(phys.u0, soc * year, year);
        assert!((fade - pct).abs() < 0.1, "SOC {soc}: {fade} Ah");
    }
}
