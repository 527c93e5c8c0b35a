//! Calendar aging: the closed form of docs/model.md §3.2 against a numerical (RK4)
//! integration of eq. 2a, and the lifetime projection (§3.3) against a direct
//! repeat-until-end-of-life loop.

use amr_planner::model::degradation::{soc_integral, Physics};
use amr_planner::model::{solve, PlanRequest};
use serde_json::json;

fn request(extra: serde_json::Value) -> PlanRequest {
    let mut v: serde_json::Value =
        serde_json::from_str(include_str!("../../examples/paper-5.json")).unwrap();
    if let serde_json::Value::Object(m) = extra {
        for (k, x) in m {
            v[k] = x;
        }
    }
    serde_json::from_value::<PlanRequest>(v)
        .unwrap()
        .normalized()
        .unwrap()
}

/// RK4 of dQ/dt = C_nom·κ(T, SOC(t))·(1 + Q/C_nom)^{−α} over piecewise-linear SOC
/// segments (duration, soc_from, soc_to), written from eq. 2a, not from the closed form.
fn rk4_fade(phys: &Physics, q0: f64, segments: &[(f64, f64, f64)], steps: usize) -> f64 {
    let c = phys.c_nom;
    let rate = |soc: f64, q: f64| c * (phys.k_a * soc + phys.k_b) * (1.0 + q / c).powf(-phys.alpha);
    let mut q = q0;
    for &(dur, s0, s1) in segments {
        if dur <= 0.0 {
            continue;
        }
        let h = dur / steps as f64;
        let soc = |t: f64| s0 + (s1 - s0) * t / dur;
        for k in 0..steps {
            let t = k as f64 * h;
            let k1 = rate(soc(t), q);
            let k2 = rate(soc(t + h / 2.0), q + h / 2.0 * k1);
            let k3 = rate(soc(t + h / 2.0), q + h / 2.0 * k2);
            let k4 = rate(soc(t + h), q + h * k3);
            q += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        }
    }
    q - q0
}

#[test]
fn closed_form_matches_rk4_on_a_plan_schedule() {
    // An aged, hot battery so that (1 + Q/C)^{−α} and the Arrhenius factors matter.
    let req = request(json!({"vehicle": {"capacity_fade_ah": 8.0, "temperature_c": 40.0}}));
    let r = solve(&req).unwrap();
    let phys = Physics::new(&req);
    let segments: Vec<(f64, f64, f64)> = r
        .schedule
        .iter()
        .flat_map(|e| {
            [
                (e.drive_s, e.soc_start, e.soc_after_tasks),
                (e.charge_s, e.soc_after_tasks, e.soc_after_charge),
                (e.idle_s, e.soc_after_charge, e.soc_after_charge),
            ]
        })
        .collect();
    let duration: f64 = segments.iter().map(|s| s.0).sum();
    let closed = phys.calendar_fade_ah(phys.u0, soc_integral(&r.schedule), duration);
    let numeric = rk4_fade(&phys, req.vehicle.capacity_fade_ah, &segments, 2000);
    assert!(
        (closed - numeric).abs() <= 1e-9 * numeric,
        "closed {closed} vs RK4 {numeric}"
    );
    assert!((closed - r.estimate.calendar_fade_ah).abs() <= 1e-12 * closed);
}

#[test]
fn closed_form_matches_rk4_over_ten_years_of_cycling_soc() {
    // Long enough for the fade to slow itself down (u^{−α} far from 1).
    let req = request(json!({}));
    let phys = Physics::new(&req);
    let day = 86_400.0;
    let segments: Vec<(f64, f64, f64)> = (0..3650)
        .flat_map(|_| [(day / 2.0, 0.9, 0.3), (day / 2.0, 0.3, 0.9)])
        .collect();
    let integral: f64 = segments.iter().map(|(d, a, b)| d * (a + b) / 2.0).sum();
    let closed = phys.calendar_fade_ah(phys.u0, integral, 3650.0 * day);
    let numeric = rk4_fade(&phys, 0.0, &segments, 40);
    assert!(closed > 5.0, "ten years should fade several Ah: {closed}");
    assert!(
        (closed - numeric).abs() <= 1e-9 * numeric,
        "closed {closed} vs RK4 {numeric}"
    );
}

/// Repeats the horizon one at a time: calendar fade from the carried state u,
/// plus the cycling fade of each repeat. Returns the first repeat count at which the
/// total fade reaches end of life.
fn repeats_until_end_of_life(phys: &Physics, horizon_s: f64, integral: f64, cycle_ah: f64) -> u64 {
    let mut u = phys.u0;
    let mut cycle_total = 0.0;
    let mut n = 0u64;
    loop {
        n += 1;
        u += phys.calendar_fade_ah(u, integral, horizon_s) / phys.c_nom;
        cycle_total += cycle_ah;
        let total = phys.q0_ah + phys.c_nom * (u - phys.u0) + cycle_total;
        if total >= phys.end_of_life_ah {
            return n;
        }
    }
}

#[test]
fn projected_life_matches_a_repeat_until_end_of_life_loop() {
    for extra in [
        json!({}),
        json!({"vehicle": {"capacity_fade_ah": 12.0, "temperature_c": 35.0}}),
        json!({"decisions": "per_group", "degradation": {"end_of_life_fade": 0.15}}),
    ] {
        let req = request(extra.clone());
        let r = solve(&req).unwrap();
        let phys = Physics::new(&req);
        for (schedule, est) in [
            (&r.schedule, &r.estimate),
            (&r.baseline.schedule, &r.baseline.estimate),
        ] {
            let horizon: f64 = schedule
                .iter()
                .map(|e| e.drive_s + e.charge_s + e.idle_s)
                .sum();
            let n = repeats_until_end_of_life(
                &phys,
                horizon,
                soc_integral(schedule),
                est.cycle_fade_ah,
            );
            let days_per_repeat = horizon / 86_400.0;
            let life = est.projected_life_days;
            assert!(
                life > (n - 1) as f64 * days_per_repeat - 1e-9
                    && life <= n as f64 * days_per_repeat + 1e-9,
                "{extra}: life {life} days, loop ended after {n} repeats of {days_per_repeat} days"
            );
        }
    }
}

#[test]
fn projected_life_is_capped_at_thirty_years_and_zero_at_end_of_life() {
    let req = request(json!({"degradation": {"end_of_life_fade": 1.0}}));
    let r = solve(&req).unwrap();
    assert_eq!(r.estimate.projected_life_days, 30.0 * 365.25);
    // A battery at end of life has no life left: 0 days from the projection, and a
    // request for it is refused at its field (docs/model.md §3.5).
    let mut worn = request(json!({}));
    worn.vehicle.capacity_fade_ah = 20.0;
    let phys = Physics::new(&worn);
    assert_eq!(phys.projected_life_days(57_600.0, 30_000.0, 0.001), 0.0);
    for fade in [20.0, 25.0] {
        let mut v: serde_json::Value =
            serde_json::from_str(include_str!("../../examples/paper-5.json")).unwrap();
        v["vehicle"] = json!({"capacity_fade_ah": fade});
        let errors = serde_json::from_value::<PlanRequest>(v)
            .unwrap()
            .normalized()
            .unwrap_err();
        assert!(
            errors.iter().any(|e| e.field == "vehicle.capacity_fade_ah"),
            "{fade} Ah: {errors:?}"
        );
    }
    let just_short = request(json!({"vehicle": {"capacity_fade_ah": 19.99}}));
    assert!(solve(&just_short).unwrap().estimate.projected_life_days > 0.0);
}
