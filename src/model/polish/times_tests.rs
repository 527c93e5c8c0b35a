//! Tests of the times LP and its refit bound (`times.rs`).

use super::*;
use crate::model::budget::Budget;
use crate::model::milp::soc_lower_bounds;
use crate::model::simulate::exact_objective;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::{Duration, Instant};

/// A seeded request of `n` groups shaped like examples/paper-5.json.
fn request(rng: &mut ChaCha8Rng, n: usize, calendar: &str, delay: f64) -> PlanRequest {
    timed_request(rng, n, calendar, delay, "after_tasks")
}

/// [`request`] with `objective.charge_timing` = `timing`.
fn timed_request(
    rng: &mut ChaCha8Rng,
    n: usize,
    calendar: &str,
    delay: f64,
    timing: &str,
) -> PlanRequest {
    let groups: Vec<_> = (0..n)
        .map(|_| {
            serde_json::json!({"distance_m": rng.random_range(3000.0..19000.0),
                               "window_s": rng.random_range(5400.0..14400.0)})
        })
        .collect();
    serde_json::from_value::<PlanRequest>(serde_json::json!({
        "decisions": "per_group",
        "objective": {"calendar_aging": calendar, "delay_weight_ah_per_h": delay,
                      "charge_timing": timing},
        "task_groups": groups,
    }))
    .expect("parses")
    .normalized()
    .expect("valid")
}

/// Targets drawn in [lo_i, S_max], each group's speed and C-rate drawn in their bounds.
fn plan(rng: &mut ChaCha8Rng, req: &PlanRequest, soc_lo: &[f64]) -> Vec<GroupDecision> {
    let v = &req.vehicle;
    soc_lo
        .iter()
        .map(|&lo| GroupDecision {
            target_soc: rng.random_range(lo..=v.max_soc),
            speed_mps: rng.random_range(v.speed_mps.min..=v.speed_mps.max),
            c_rate: rng.random_range(v.c_rate.min..=v.c_rate.max),
        })
        .collect()
}

/// The refit bound is below the exact objective of its targets at every time choice
/// tried (300 drawn speeds and C-rates, and the LP's own), and within the cuts' error
/// of the LP's refit when the duals are the refit's own.
#[test]
fn refit_bound_is_below_every_time_choice() {
    let mut rng = ChaCha8Rng::seed_from_u64(20);
    let budget = Budget::unobserved(60.0, 8);
    let stop = Stop {
        at: Instant::now() + Duration::from_secs(600),
        budget: &budget,
    };
    let mut bounded = 0;
    for case in 0..40 {
        let calendar = ["whole_horizon", "idle_only"][case % 2];
        // Delay dear and cheap against idling (docs/model.md §4).
        let delay = [0.1, 1e-4][(case / 2) % 2];
        let n = 2 + case % 7;
        let req = request(&mut rng, n, calendar, delay);
        let phys = Physics::new(&req);
        let soc_lo = soc_lower_bounds(&req, &phys);
        let mut lp = TimesLp::new(&req, &phys);
        let base = plan(&mut rng, &req, &soc_lo);
        lp.solve(&req, &phys, &base, stop)
            .expect("the base plan's LP solves");
        let cost = |d: &[GroupDecision]| {
            exact_objective(
                &req,
                &phys,
                &simulate(&req, &phys, req.vehicle.initial_soc, d),
            )
            .total_ah
        };
        // A candidate near the base (the near misses are) and one anywhere.
        for candidate in [
            base.iter()
                .zip(&soc_lo)
                .map(|(d, lo)| GroupDecision {
                    target_soc: (d.target_soc + rng.random_range(-0.05..0.05))
                        .clamp(*lo, req.vehicle.max_soc),
                    ..*d
                })
                .collect::<Vec<_>>(),
            plan(&mut rng, &req, &soc_lo),
        ] {
            let sim = simulate(&req, &phys, req.vehicle.initial_soc, &candidate);
            let Some(bound) = lp.refit_bound(&req, &phys, &sim, cost(&candidate)) else {
                continue;
            };
            bounded += 1;
            let slack = 1e-12 * bound.abs();
            for _ in 0..300 {
                let mut timed = candidate.clone();
                for d in &mut timed {
                    let v = &req.vehicle;
                    d.speed_mps = rng.random_range(v.speed_mps.min..=v.speed_mps.max);
                    d.c_rate = rng.random_range(v.c_rate.min..=v.c_rate.max);
                }
                let obj = cost(&timed);
                assert!(
                    obj >= bound - slack,
                    "case {case}: {obj} below the bound {bound}"
                );
            }
            let refit = lp.solve(&req, &phys, &candidate, stop).expect("solves");
            let refit_obj = cost(&refit);
            assert!(
                refit_obj >= bound - slack,
                "case {case}: refit {refit_obj} < {bound}"
            );
            // With the refit's own duals the bound is the LP's optimum with F exact:
            // between the LP's value and the refit's, which differ by the cuts' error.
            let own = lp
                .refit_bound(
                    &req,
                    &phys,
                    &simulate(&req, &phys, req.vehicle.initial_soc, &refit),
                    refit_obj,
                )
                .expect("bounded");
            assert!(
                own <= refit_obj + slack,
                "case {case}: {own} above {refit_obj}"
            );
            assert!(
                own >= refit_obj - 1e-3 * refit_obj.abs(),
                "case {case}: own bound {own} far below the refit's {refit_obj}"
            );
        }
    }
    assert!(bounded >= 60, "only {bounded} of 80 candidates bounded");
}

/// The times step ends with no charge-time line cheaper (charge_times.rs): on 48 drawn
/// requests (both calendar forms and timings, dear and cheap delay, N = 2 … 7) and plans,
/// a scan of 401 C-rates of each charge with the rest fixed, and of 401 exchanges of
/// charge time with the next group that charges, finds no exact objective (the
/// simulation's, not the step's own timeline) below the step's plan.
#[test]
fn the_times_step_leaves_no_charge_time_line_cheaper() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let budget = Budget::unobserved(60.0, 8);
    let stop = Stop {
        at: Instant::now() + Duration::from_secs(600),
        budget: &budget,
    };
    let mut lines = 0;
    for case in 0..48 {
        let calendar = ["whole_horizon", "idle_only"][case % 2];
        let timing = ["after_tasks", "just_in_time"][(case / 2) % 2];
        let delay = [0.1, 1e-4][(case / 4) % 2];
        let req = timed_request(&mut rng, 2 + case % 6, calendar, delay, timing);
        let phys = Physics::new(&req);
        let soc_lo = soc_lower_bounds(&req, &phys);
        let mut lp = TimesLp::new(&req, &phys);
        let base = plan(&mut rng, &req, &soc_lo);
        let step = lp.solve(&req, &phys, &base, stop).expect("the LP solves");
        let cost = |d: &[GroupDecision]| {
            let sim = simulate(&req, &phys, req.vehicle.initial_soc, d);
            (exact_objective(&req, &phys, &sim).total_ah, sim)
        };
        let (best, sim) = cost(&step);
        let slack = 1e-12 * best.abs();
        let v = &req.vehicle;
        let charging: Vec<usize> = (0..step.len())
            .filter(|&i| sim.schedule[i].c_rate.is_some())
            .collect();
        let q = |i: usize| sim.schedule[i].soc_after_charge - sim.schedule[i].soc_after_tasks;
        let t_of = |i: usize, c: f64| 3600.0 * q(i) / c;
        for (k, &i) in charging.iter().enumerate() {
            for s in 0..=400 {
                let mut d = step.clone();
                d[i].c_rate = v.c_rate.min + (v.c_rate.max - v.c_rate.min) * f64::from(s) / 400.0;
                let (obj, _) = cost(&d);
                assert!(
                    obj >= best - slack,
                    "case {case} group {i}: {obj} below {best}"
                );
            }
            lines += 1;
            let Some(&j) = charging.get(k + 1) else {
                continue;
            };
            // δ from i to j, over all that keeps both charges in their boxes.
            let (ti, tj) = (t_of(i, step[i].c_rate), t_of(j, step[j].c_rate));
            let lo = (ti - t_of(i, v.c_rate.min)).max(t_of(j, v.c_rate.max) - tj);
            let hi = (ti - t_of(i, v.c_rate.max)).min(t_of(j, v.c_rate.min) - tj);
            for s in 0..=400 {
                let delta = lo + (hi - lo) * f64::from(s) / 400.0;
                let mut d = step.clone();
                d[i].c_rate = (3600.0 * q(i) / (ti - delta)).clamp(v.c_rate.min, v.c_rate.max);
                d[j].c_rate = (3600.0 * q(j) / (tj + delta)).clamp(v.c_rate.min, v.c_rate.max);
                let (obj, _) = cost(&d);
                assert!(
                    obj >= best - slack,
                    "case {case} exchange {i}→{j}: {obj} below {best}"
                );
            }
            lines += 1;
        }
    }
    assert!(lines >= 150, "only {lines} lines scanned");
}
