//! The fleet's lower bound (docs/fleet.md §6, "Lower bound"): never above the plan or
//! any comparison on seeded fleets under both aims and calendar forms, below a brute
//! force over assignments of one-robot plans on tiny fleets, equal to a bound worked
//! out by hand on a one-robot case, and its two lemmas (the bracket's least value, the
//! chord below a robot's life-aim fade) checked on grids.

use amr_planner::model::fleet::bound::{delay, energy, fade, lower_bound, ROUNDING_MARGIN};
use amr_planner::model::fleet::robots::RobotCtx;
use amr_planner::model::fleet::FleetResult;
use amr_planner::model::types::SolverStatus;
use serde_json::{json, Value};
use std::time::{Duration, Instant};

use crate::common::fleet::random_fleet;
use crate::fleet::{fleet, solve_checked};

/// The bound a result reports, and checks of the status and gap that go with it.
fn reported_bound(r: &FleetResult) -> f64 {
    let s = &r.solver;
    let bound = s.best_bound_ah.expect("the paper's physics has a bound");
    let gap = s.gap.expect("a bound has a gap");
    assert!(
        (gap - (s.objective_ah - bound) / s.objective_ah).abs() <= 1e-12,
        "{s:?}"
    );
    let proven = gap <= 1e-6;
    assert_eq!(s.status == SolverStatus::Optimal, proven, "{s:?}");
    bound
}

#[test]
fn the_bound_is_never_above_the_plan_or_a_comparison_on_seeded_fleets() {
    for seed in 0..24 {
        let mut req = random_fleet(seed);
        // Both aims, both calendar forms (random_fleet draws the form).
        if !seed.is_multiple_of(2) {
            req["objective"]["aim"] = json!("horizon");
        }
        let (r, _) = solve_checked(&req);
        let bound = reported_bound(&r);
        assert!(bound > 0.0, "seed {seed}: {bound}");
        let c = &r.comparisons;
        for (name, total) in [
            ("plan", r.plan.objective.total_ah),
            ("dispatcher", c.dispatcher.objective.total_ah),
            (
                "charger_unaware",
                c.charger_unaware.schedule.objective.total_ah,
            ),
            ("threshold", c.threshold.objective.total_ah),
        ] {
            assert!(
                bound <= total,
                "seed {seed}: bound {bound} above {name}'s {total}"
            );
        }
    }
}

/// A tiny fleet: two robots, 2–5 groups, a charger each, under `aim: horizon` so that a
/// robot's cost is the one-robot plan's objective plus its idle before the first release.
fn tiny_fleet(seed: u64) -> Value {
    let mut v = crate::fleet::two_robot_fleet(1000 + seed, 5, 14_000.0, 0.5);
    v["objective"]["aim"] = json!("horizon");
    v["objective"]["delay_weight_ah_per_h"] = json!(0.5);
    v
}

/// Robot `k`'s cost of serving `groups` by the one-robot engine, built from the request
/// here: idle at S_0 until the first release, then the just-in-time per-group plan whose
/// windows run from release to release and the last to H. A feasible fleet plan with a
/// charger per robot, costed exactly as the fleet's objective under `aim: horizon`.
fn one_robot_cost(req: &Value, k: usize, groups: &[usize]) -> f64 {
    let lambda = req["objective"]["delay_weight_ah_per_h"].clone();
    let objective = json!({"aim": "horizon", "baseline_guard": false,
                           "delay_weight_ah_per_h": lambda});
    crate::fleet::per_robot_optimum_under(req, k, groups, objective)
}

#[test]
fn on_tiny_fleets_the_bound_is_below_a_brute_force_over_assignments() {
    for seed in 0..6 {
        let req = tiny_fleet(seed);
        let best = crate::fleet::best_split(&req, one_robot_cost);
        let (r, _) = solve_checked(&req);
        let bound = reported_bound(&r);
        assert!(
            bound <= best,
            "seed {seed}: bound {bound} above the brute force {best}"
        );
        assert!(bound <= r.plan.objective.total_ah);
    }
}

/// One robot (the default vehicle), one charger, a horizon of 8 h, `aim: horizon`,
/// `whole_horizon`, λ = 0.1 Ah/h and k1 = 0, so that the bracket is k3·e^{k4 σ}, least
/// at σ = 0: B = k3.
fn one_robot(groups: Value) -> Value {
    json!({"horizon_s": 28800.0, "robots": [{"id": "r"}], "chargers": [{"id": "c"}],
           "task_groups": groups,
           "objective": {"aim": "horizon", "calendar_aging": "whole_horizon"},
           "degradation": {"cycle": {"k1": 0.0}}})
}

#[test]
fn a_one_robot_bound_worked_by_hand() {
    // One group of 9 600 m released at 0. k_v = 0.1 Wh/m / 4 800 Wh = 2.0833e-5 per m,
    // so ΔS = 0.2, and the SOC falls at most at k_v·2 m/s = 4.1667e-5 per s.
    // Cycling: β = C·A_cyc·k3·F(0.5) = 100 · 1 · 1.408e-5 · e^{0.149386·(0.5 − 1)}
    //   = 1.408e-3 · 0.928028 = 1.306663e-3 Ah per unit SOC; S_end = S_0, so the
    //   rise is ΔS: 2.613326e-4 Ah.
    // Calendar: a = 100 · 6.13e-10 = 6.13e-8 Ah/s, b = 100 · 1.84e-9 = 1.84e-7 Ah/s.
    //   The SOC may fall from 0.8 at t = 0 to 0.2 by 14 400 s and stay there:
    //   ∫SOC ≥ 0.8·14 400 − ½·4.1667e-5·14 400² + 0.2·14 400 = 11 520 − 4 320 + 2 880
    //   = 10 080 SOC·s, so the term is ≥ 6.13e-8·28 800 + 1.84e-7·10 080
    //   = 1.765440e-3 + 1.854720e-3 = 3.620160e-3 Ah.
    // Delay: one job released at 0 starts at 0 in the relaxation: 0.
    // Bound: (2.613326e-4 + 3.620160e-3)·(1 − 1e-9) = 3.881493e-3 Ah.
    let req = one_robot(json!([{"id": "g1", "distance_m": 9600.0, "release_s": 0.0}]));
    let (r, _) = solve_checked(&req);
    let bound = reported_bound(&r);
    assert!((bound - 3.881493e-3).abs() <= 1e-9, "{bound}");
    assert!(bound <= r.plan.objective.total_ah);
}

#[test]
fn two_jobs_at_once_on_one_robot_cost_the_bound_one_drive_of_delay() {
    // Two groups of 9 600 m released at 0 on one robot: 4 800 s each at 2 m/s. The
    // second starts at 4 800 s at the earliest, so every plan has ≥ 4 800 s of delay, and
    // the time-indexed relaxation's optimum is 4 800 s too (its LP has the mean busy
    // time bound Σ S ≥ p/2 + 3p/2 − 2·p/2 = p). The subgradient steps, aimed at the
    // plan's delay, must land within 5 % of it, and never above.
    let req = one_robot(json!([{"id": "g1", "distance_m": 9600.0, "release_s": 0.0},
                                {"id": "g2", "distance_m": 9600.0, "release_s": 0.0}]));
    let parsed = fleet(&req);
    let ctxs = RobotCtx::all(&parsed);
    let until = Instant::now() + Duration::from_secs(5);
    let least = delay::least_delay_s(&parsed, &ctxs, 4800.0, until);
    assert!(least <= 4800.0 + 1e-6, "{least}");
    assert!(least >= 0.95 * 4800.0, "{least}");
    let (r, _) = solve_checked(&req);
    let total_delay: f64 = r.plan.estimate.total_delay_s;
    assert!(total_delay >= 4800.0 - 1e-6, "{total_delay}");
    let b = lower_bound(
        &parsed,
        &ctxs,
        (total_delay, r.plan.objective.total_ah),
        until,
    )
    .unwrap();
    assert!(b.total_ah <= r.plan.objective.total_ah);
    assert!((b.total_ah - (b.fade_ah + b.delay_ah) * (1.0 - ROUNDING_MARGIN)).abs() < 1e-15);
}

#[test]
fn the_least_bracket_is_below_every_cycle_and_close_to_the_least_on_a_grid() {
    for seed in 0..12 {
        let req = fleet(&random_fleet(seed));
        let ctxs = RobotCtx::all(&req);
        let ctx = &ctxs[0];
        let v = &ctx.template.vehicle;
        let least = fade::least_bracket(&ctx.phys, v.reserve_soc, v.max_soc);
        let steps = 400;
        let mut grid = f64::INFINITY;
        for i in 0..=steps {
            for j in i..=steps {
                let span = v.max_soc - v.reserve_soc;
                let lo = v.reserve_soc + span * i as f64 / steps as f64;
                let hi = v.reserve_soc + span * j as f64 / steps as f64;
                grid = grid.min(ctx.phys.cycle_bracket(0.5 * (lo + hi), 0.5 * (hi - lo)));
            }
        }
        assert!(least <= grid, "seed {seed}: {least} above {grid}");
        assert!(
            least >= 0.99 * grid,
            "seed {seed}: {least} far below {grid}"
        );
    }
}

#[test]
fn under_the_life_aim_each_robot_line_is_below_its_fade_on_a_grid() {
    // The chord below J_k = φ(F_min·Y(E + e), least calendar), Y the robot's bound of its
    // rainflow count, needs it concave in E: checked at 200 points of [0, Ē] for every
    // robot of 12 fleets (μ = 0 there, so the lines are the fade lines).
    for seed in 0..12 {
        let mut v = random_fleet(seed);
        v["objective"]["balance_weight"] = json!(0.0);
        let req = fleet(&v);
        let ctxs = RobotCtx::all(&req);
        let lines = fade::robot_lines(&req, &ctxs);
        for (ctx, line) in ctxs.iter().zip(&lines) {
            let reach: f64 = (0..req.task_groups.len())
                .filter(|&g| ctx.allowed[g])
                .map(|g| ctx.ds[g])
                .sum();
            let phys = &ctx.phys;
            let veh = &ctx.template.vehicle;
            let least_f = phys.c_rate_factor(veh.c_rate.min).min(1.0);
            let cycles = fade::CycleBound::of(ctx);
            let rise0 = (ctx.final_soc() - ctx.initial_soc()).max(0.0);
            let calendar =
                phys.a_s * req.horizon_s + phys.b_s * fade::least_soc_integral(&req, ctx);
            let aim = amr_planner::model::aim::LifeAim::new(phys);
            for i in 0..=200 {
                let e = reach * i as f64 / 200.0;
                let h = amr_planner::model::aim::HorizonFade {
                    cycle_ah: least_f * cycles.at(e + rise0),
                    calendar_ah: calendar,
                };
                let j = aim.breakdown(h, 0.0).0.total_ah;
                let on_line = line.intercept + line.slope * e;
                assert!(
                    on_line <= j * (1.0 + 1e-12),
                    "seed {seed} robot {}: line {on_line} above J {j} at E = {e}",
                    ctx.id
                );
            }
        }
    }
}

/// A random closed SOC path of a robot: from S_0, drives (falls) and charges (rises)
/// within [S_min, S_max], then a last charge to S_end where it ended below it.
fn random_path(seed: u64, s0: f64, s_end: f64, s_min: f64, s_max: f64) -> Vec<f64> {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut path = vec![s0];
    let mut soc = s0;
    for _ in 0..(2 + (next() * 12.0) as usize) {
        // A fall of up to the whole band, or a rise of up to the headroom; at times
        // straight to a bound, so that paths touch S_min and S_max.
        soc = if next() < 0.55 {
            let to = soc - next() * (s_max - s_min);
            if next() < 0.2 {
                s_min
            } else {
                to.max(s_min)
            }
        } else {
            let to = soc + next() * (s_max - soc);
            if next() < 0.2 {
                s_max
            } else {
                to
            }
        };
        path.push(soc);
    }
    if soc < s_end {
        path.push(s_end + next() * (s_max - s_end));
    }
    path
}

#[test]
fn the_cycle_bound_is_below_the_rainflow_fade_of_random_paths() {
    // The fade bound's lemma (docs/fleet.md §6): a closed path's rainflow count, by the
    // tests' own four-point rule, never fades less at 1 C than the robot's cycle bound
    // at the path's total rise, over 400 random paths and 121 paths of one deep cycle of
    // each robot of 8 fleets; and for
    // robots far above their reserve the bound is above the least bracket's β·R.
    let mut above_least = 0;
    for seed in 0..8 {
        let req = fleet(&random_fleet(seed));
        for ctx in RobotCtx::all(&req) {
            let (phys, v) = (&ctx.phys, &ctx.template.vehicle);
            let bound = fade::CycleBound::of(&ctx);
            let scale = phys.c_nom * phys.cycle_arrhenius;
            let least = fade::least_bracket(phys, v.reserve_soc, v.max_soc) * scale;
            let (s0, s_end) = (ctx.initial_soc(), ctx.final_soc());
            // Random paths, and paths of one deep cycle S_0 → m → M → S_end (the bound's
            // own case, where it is within its boxes' width of the fade).
            let mut paths: Vec<Vec<f64>> = (0..400)
                .map(|p| random_path(seed * 1000 + p, s0, s_end, v.reserve_soc, v.max_soc))
                .collect();
            for i in 0..=10 {
                for j in 0..=10 {
                    let m = v.reserve_soc + (s0 - v.reserve_soc) * i as f64 / 10.0;
                    let top = s0.max(s_end);
                    let big = top + (v.max_soc - top) * j as f64 / 10.0;
                    paths.push(vec![s0, m, big, s_end]);
                }
            }
            for (p, path) in paths.iter().enumerate() {
                let cycles = crate::rainflow::closed_rainflow(path);
                let rise: f64 = cycles.iter().map(|(lo, hi)| hi - lo).sum();
                let fade: f64 = cycles
                    .iter()
                    .map(|&(lo, hi)| {
                        phys.cycle_bracket(0.5 * (lo + hi), 0.5 * (hi - lo)) * scale * (hi - lo)
                    })
                    .sum();
                let b = bound.at(rise);
                assert!(
                    b <= fade * (1.0 + 1e-12),
                    "seed {seed} robot {} path {p}: bound {b} above the fade {fade} of {path:?}",
                    ctx.id
                );
                assert!(b >= least * rise * (1.0 - 1e-12));
            }
            let at = |r: f64| bound.at(r) / (least * r);
            if ctx.initial_soc() > 0.8 && at(0.3) > 1.5 {
                above_least += 1;
            }
        }
    }
    assert!(
        above_least > 0,
        "no robot's bound was above the least bracket's"
    );
}

#[test]
fn a_robot_that_must_charge_first_costs_the_energy_bound_some_delay() {
    // One robot at S_0 = 0.3 (S_min 0.2), one group of 9 600 m (ΔS = 0.2) released at
    // 0: no plan drives it before charging 0.1 of SOC, which takes ≥ 3 600·0.1/2 = 180 s
    // at 2 C, so every plan's delay is ≥ 180 s. The drives alone force none (one job,
    // one robot), so their bound is 0; the relaxation with the fleet's energy must
    // find the 180 s within 5 %, and never more.
    let mut req = one_robot(json!([{"id": "g1", "distance_m": 9600.0, "release_s": 0.0}]));
    req["robots"][0]["vehicle"] = json!({"initial_soc": 0.3});
    let parsed = fleet(&req);
    let ctxs = RobotCtx::all(&parsed);
    let until = Instant::now() + Duration::from_secs(5);
    assert_eq!(delay::least_delay_s(&parsed, &ctxs, 180.0, until), 0.0);
    let least = energy::least_delay_s(&parsed, &ctxs, f64::INFINITY, until);
    assert!((0.95 * 180.0..=180.0 + 1e-6).contains(&least), "{least}");
    let (r, _) = solve_checked(&req);
    assert!(r.plan.estimate.total_delay_s >= 180.0 - 1e-6);
    assert!(reported_bound(&r) <= r.plan.objective.total_ah);
}

#[test]
fn robots_that_share_one_charger_cost_the_energy_bound_the_queue() {
    // Two robots at S_min = 0.2, one charger, two groups of 19 200 m (ΔS = 0.4) released
    // at 0. Each robot charges ≥ 0.4 before its drive, 720 s at 2 C, one after the other
    // on the one charger: the first drive starts at ≥ 720 s, the second at ≥ 1 440 s,
    // so every plan's delay is ≥ 2 160 s. With a charger each it is ≥ 1 440 s (both
    // charge at once). The bound with two chargers finds the 1 440 s within 5 %; with
    // one it is higher, and never above 2 160 s.
    let groups = json!([{"id": "g1", "distance_m": 19200.0, "release_s": 0.0},
                        {"id": "g2", "distance_m": 19200.0, "release_s": 0.0}]);
    let mut req = one_robot(groups);
    let robot = |id: &str| json!({"id": id, "vehicle": {"initial_soc": 0.2}});
    req["robots"] = json!([robot("a"), robot("b")]);
    let least = |req: &Value| {
        let parsed = fleet(req);
        let ctxs = RobotCtx::all(&parsed);
        let until = Instant::now() + Duration::from_secs(5);
        energy::least_delay_s(&parsed, &ctxs, f64::INFINITY, until)
    };
    let one = least(&req);
    let mut two = req.clone();
    two["chargers"] = json!([{"id": "c1"}, {"id": "c2"}]);
    let two = least(&two);
    assert!((0.95 * 1440.0..=1440.0 + 1e-6).contains(&two), "{two}");
    assert!(
        one > two && one <= 2160.0 + 1e-6,
        "one charger {one}, two {two}"
    );
    let (r, _) = solve_checked(&req);
    assert!(r.plan.estimate.total_delay_s >= 2160.0 - 1e-6);
    assert!(reported_bound(&r) <= r.plan.objective.total_ah);
}
