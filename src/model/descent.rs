//! Polishing on a fitted cell's exact fade (docs/model.md §3.4, step 3): a coordinate
//! descent on each group's target SOC, speed and C-rate (in paper mode the plan's one of
//! each), costed by the cell's exact fade over one horizon plus the delay term. A move is
//! kept only when that objective falls, so the result is never above its start.

use super::budget::Budget;
use super::scoring::Scoring;
use super::simulate::{simulate_timed, GroupDecision};
use super::types::{ChargeTiming, DecisionMode, PlanRequest};

/// Passes over every coordinate at most.
const PASSES: usize = 4;

/// The decision a move changes.
#[derive(Debug, Clone, Copy)]
enum Field {
    Target,
    Speed,
    CRate,
}

/// The descent from `start` (start SOC, decisions, timing), within the budget's work
/// deadline; `soc_lo` is each group's least target (`milp::soc_lower_bounds`).
pub fn descend(
    req: &PlanRequest,
    scoring: &Scoring,
    soc_lo: &[f64],
    budget: &Budget,
    start: (f64, Vec<GroupDecision>, ChargeTiming),
) -> (f64, Vec<GroupDecision>, ChargeTiming) {
    let (mut s0, mut plan, timing) = start;
    let v = &req.vehicle;
    let paper = req.decisions == DecisionMode::Paper;
    let cost = |s0: f64, d: &[GroupDecision]| {
        let sim = simulate_timed(req, &scoring.phys, s0, d, timing);
        scoring.objective(req, &sim).total_ah
    };
    let mut best = cost(s0, &plan);
    // Every move, in the order they are tried: each coordinate by a big then a small
    // step, down then up.
    let speed = v.speed_mps.max - v.speed_mps.min;
    let c_rate = v.c_rate.max - v.c_rate.min;
    let mut moves = Vec::new();
    for (field, sizes) in [
        (Field::Target, [0.04, 0.01]),
        (Field::Speed, [0.1 * speed, 0.02 * speed]),
        (Field::CRate, [0.1 * c_rate, 0.02 * c_rate]),
    ] {
        for size in sizes {
            moves.extend([(field, -size), (field, size)]);
        }
    }
    let groups = if paper { 1 } else { plan.len() };
    for _ in 0..PASSES {
        let mut improved = false;
        for i in 0..groups {
            // In paper mode a move changes every group's one decision.
            let targets = if paper { 0..plan.len() } else { i..i + 1 };
            for &(field, step) in &moves {
                if budget.passed(budget.work_deadline()) {
                    return (s0, plan, timing);
                }
                let mut trial = plan.clone();
                let mut ok = true;
                for j in targets.clone() {
                    let d = &mut trial[j];
                    match field {
                        Field::Target => {
                            d.target_soc += step;
                            ok &= d.target_soc >= soc_lo[j] - 1e-12
                                && d.target_soc <= v.max_soc + 1e-12;
                        }
                        Field::Speed => {
                            d.speed_mps =
                                (d.speed_mps + step).clamp(v.speed_mps.min, v.speed_mps.max);
                        }
                        Field::CRate => {
                            d.c_rate = (d.c_rate + step).clamp(v.c_rate.min, v.c_rate.max);
                        }
                    }
                }
                if !ok || trial == plan {
                    continue;
                }
                // In paper mode the robot starts charged to the plan's target.
                let trial_s0 = if paper { trial[0].target_soc } else { s0 };
                let c = cost(trial_s0, &trial);
                if c < best {
                    best = c;
                    plan = trial;
                    s0 = trial_s0;
                    improved = true;
                }
            }
        }
        if !improved {
            break;
        }
    }
    (s0, plan, timing)
}
