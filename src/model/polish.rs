//! Local improvement of a per-group plan on the *true* objective (docs/model.md §4 with exact
//! products and the charge term at each event's actual swing and level), after the MILP.
//!
//! Two exact steps alternate until a round gains nothing:
//!
//! - **times**: with the target SOCs fixed, every bracket is a constant and the objective
//!   is an LP in the drive, charge, idle and delay times (exact up to the tangent planes
//!   of the C-rate perspective);
//! - **SOCs**: with the drive times and the delays that reach each group fixed, the
//!   objective is a chain Σ_i f_i(S̄_{i−1}, S̄_i), solved by dynamic programming over a
//!   SOC grid, then again on a finer grid around that answer. Each pair's charge takes
//!   the slot the drive leaves in the window at the slowest C-rate that fits it (a slower
//!   charge costs less cycling, and time spent charging costs less calendar aging than
//!   idling at the charged level), so the step also chooses the C-rates and may add or
//!   drop a charge.
//!
//! A candidate is kept only when its simulated true objective is lower, so polishing
//! never returns a plan worse than the one it was given.
//!
//! Polishing works against a stop time (the solve's deadline, docs/model.md §10): the
//! DP checks it after every group and the LP gets what is left of it as HiGHS's time
//! limit. A step that the stop time cuts short yields nothing, and the best plan so far
//! is returned.

use good_lp::{variable, Expression, ProblemVariables, Solution};
use highs::{HighsModelStatus, HighsSolutionStatus};

use super::budget::Budget;
use super::degradation::Physics;
use std::time::Instant;

use super::lp::{highs_model, perspective_cuts, seconds_until, tangent_points, Columns};
use super::simulate::{exact_objective, simulate, GroupDecision, Simulation, NO_CHARGE_SOC};
use super::types::{CalendarForm, PlanRequest};

/// Most rounds of (times LP, SOC DP).
const MAX_ROUNDS: usize = 6;
/// Tangent planes of the C-rate perspective in the times LP.
const CUTS: usize = 32;
/// A round that gains less than this (relative) ends the polishing.
const MIN_GAIN: f64 = 1e-9;
/// Points of the coarse SOC grid of each group, [lo_i, S_max] both included.
const COARSE_POINTS: usize = 25;
/// The fine grid spans ± this many coarse steps around the coarse answer …
const FINE_SPAN: f64 = 1.5;
/// … in steps of a coarse step divided by this.
const FINE_DIVISIONS: f64 = 8.0;

fn exact(req: &PlanRequest, phys: &Physics, decisions: &[GroupDecision]) -> f64 {
    let sim = simulate(req, phys, req.vehicle.initial_soc, decisions);
    exact_objective(req, phys, &sim).total_ah
}

/// When polishing must stop: a point in time, or earlier if the solve is abandoned.
#[derive(Clone, Copy)]
pub struct Stop<'b, 'o> {
    /// The point in time.
    pub at: Instant,
    /// The solve's budget, which knows whether it was abandoned.
    pub budget: &'b Budget<'o>,
}

impl Stop<'_, '_> {
    fn reached(&self) -> bool {
        self.budget.passed(self.at)
    }
}

/// What [`polish`] did.
#[derive(Debug, Clone)]
pub struct Polished {
    /// The best decisions found (the input when nothing improved).
    pub decisions: Vec<GroupDecision>,
    /// Rounds started (each one SOC step and one times step).
    pub rounds: usize,
    /// Steps whose candidate was kept.
    pub improved: usize,
    /// Whether the stop time ended polishing before a round gained nothing.
    pub cut_short: bool,
}

/// Improves per-group decisions by alternating the two exact steps until a round gains
/// nothing, [`MAX_ROUNDS`] have run, or `stop` passes.
pub fn polish(
    req: &PlanRequest,
    phys: &Physics,
    soc_lo: &[f64],
    decisions: Vec<GroupDecision>,
    stop: Stop,
) -> Polished {
    let mut best = decisions;
    let mut best_obj = exact(req, phys, &best);
    let mut out = Polished {
        decisions: Vec::new(),
        rounds: 0,
        improved: 0,
        cut_short: false,
    };
    for _ in 0..MAX_ROUNDS {
        let before = best_obj;
        if stop.reached() {
            out.cut_short = true;
            break;
        }
        out.rounds += 1;
        for step in [socs_dp, times_lp] {
            if stop.reached() {
                out.cut_short = true;
                break;
            }
            if let Some(candidate) = step(req, phys, soc_lo, &best, stop) {
                let obj = exact(req, phys, &candidate);
                if obj < best_obj - MIN_GAIN * best_obj.abs() {
                    best = candidate;
                    best_obj = obj;
                    out.improved += 1;
                }
            }
        }
        if out.cut_short || best_obj >= before - MIN_GAIN * before.abs() {
            break;
        }
    }
    out.decisions = best;
    out
}

/// Solves an LP; `None` when HiGHS does not end optimal.
fn solve_lp(
    vars: ProblemVariables,
    objective: &Expression,
    rows: Vec<good_lp::Constraint>,
    read: impl FnOnce(&Columns) -> Vec<GroupDecision>,
    stop: Stop,
) -> Option<Vec<GroupDecision>> {
    let (model, index) = highs_model(vars, objective, rows, seconds_until(stop.at), 0.0).ok()?;
    let solved = model.try_solve().ok()?;
    if solved.status() != HighsModelStatus::Optimal
        || solved.primal_solution_status() != HighsSolutionStatus::Feasible
    {
        return None;
    }
    let solution = solved.get_solution();
    let cols = Columns {
        index: &index,
        values: solution.columns(),
    };
    Some(read(&cols))
}

/// The target SOCs fixed: the exact LP in drive, charge, idle and delay times. Every
/// charge's bracket is a constant at its (fixed) swing and level.
fn times_lp(
    req: &PlanRequest,
    phys: &Physics,
    _soc_lo: &[f64],
    current: &[GroupDecision],
    stop: Stop,
) -> Option<Vec<GroupDecision>> {
    let v = &req.vehicle;
    let (c_lo, c_hi) = (v.c_rate.min, v.c_rate.max);
    let cuts = tangent_points(c_lo, c_hi, CUTS);
    let mut vars = ProblemVariables::new();
    let mut rows = Vec::new();
    let mut objective = Expression::from(0.0);
    let mut drive = Vec::new();
    let mut charge: Vec<Option<(good_lp::Variable, f64)>> = Vec::new();
    let mut delay: Expression = 0.0.into();
    let whole = req.objective.calendar_aging == CalendarForm::WholeHorizon;
    let mut prev = v.initial_soc;
    for (i, g) in req.task_groups.iter().enumerate() {
        let target = current[i].target_soc;
        let low = prev - phys.delta_soc[i];
        let q = target - low;
        let t = vars.add(
            variable()
                .min(g.distance_m / v.speed_mps.max)
                .max(g.distance_m / v.speed_mps.min),
        );
        let tc: Expression = if q > NO_CHARGE_SOC {
            let tc = vars.add(variable().min(3600.0 * q / c_hi).max(3600.0 * q / c_lo));
            let k = phys.swing_coefficient(low, target);
            if k > 0.0 {
                let eta: Expression = vars.add(variable().min(0.0)).into();
                rows.extend(perspective_cuts(
                    phys.beta,
                    k,
                    &cuts,
                    &q.into(),
                    &tc.into(),
                    &eta,
                ));
                objective += eta;
            }
            charge.push(Some((tc, q)));
            tc.into()
        } else {
            charge.push(None);
            0.0.into()
        };
        let tw = vars.add(variable().min(0.0));
        let late = vars.add(variable().min(0.0));
        rows.push((late - tw).eq(delay.clone() + t + tc.clone() - g.window_s));
        if whole {
            // ∫SOC over the group: drive from prev to low, charge from low to target, idle at target.
            objective += phys.b_s
                * ((prev - phys.delta_soc[i] / 2.0) * t
                    + ((low + target) / 2.0) * tc
                    + target * tw);
        } else {
            objective += (phys.a_s + phys.b_s * target) * tw;
        }
        objective += phys.delay_ah_per_s * late;
        if whole && i + 1 == req.task_groups.len() {
            objective += phys.a_s * late;
        }
        delay = late.into();
        drive.push(t);
        prev = target;
    }
    solve_lp(
        vars,
        &(1e3 * objective),
        rows,
        |cols| {
            (0..current.len())
                .map(|i| {
                    let t = cols.value(drive[i]);
                    let c_rate = match charge[i] {
                        Some((tc, q)) => (3600.0 * q / cols.value(tc)).clamp(c_lo, c_hi),
                        None => current[i].c_rate,
                    };
                    GroupDecision {
                        target_soc: current[i].target_soc,
                        speed_mps: (req.task_groups[i].distance_m / t)
                            .clamp(v.speed_mps.min, v.speed_mps.max),
                        c_rate,
                    }
                })
                .collect()
        },
        stop,
    )
}

/// The SOC step: dynamic programming over the target SOCs with the drive times and the
/// delay reaching each group fixed (from `current`), on a coarse grid and then on a fine
/// grid around the coarse answer.
fn socs_dp(
    req: &PlanRequest,
    phys: &Physics,
    soc_lo: &[f64],
    current: &[GroupDecision],
    stop: Stop,
) -> Option<Vec<GroupDecision>> {
    let v = &req.vehicle;
    if v.c_rate.max - v.c_rate.min <= 0.0 && v.speed_mps.max - v.speed_mps.min <= 0.0 {
        // Nothing to trade: every q_i is pinned by its charge time (docs/model.md §4).
        return None;
    }
    let sim = simulate(req, phys, v.initial_soc, current);
    let n = current.len();
    let s_max = v.max_soc;
    let coarse_step: Vec<f64> = soc_lo
        .iter()
        .map(|lo| (s_max - lo).max(0.0) / (COARSE_POINTS - 1) as f64)
        .collect();
    let coarse: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            let mut pts: Vec<f64> = (0..COARSE_POINTS)
                .map(|j| soc_lo[i] + coarse_step[i] * j as f64)
                .collect();
            pts.push(s_max);
            pts.push(current[i].target_soc);
            pts
        })
        .collect();
    let first = chain_dp(req, phys, soc_lo, &sim, current, &coarse, stop)?;
    let fine: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            let step = coarse_step[i] / FINE_DIVISIONS;
            let reach = (FINE_SPAN * FINE_DIVISIONS) as i64;
            let mut pts: Vec<f64> = (-reach..=reach)
                .map(|j| first[i].target_soc + step * j as f64)
                .filter(|s| *s >= soc_lo[i] && *s <= s_max)
                .collect();
            pts.extend([soc_lo[i], s_max, first[i].target_soc, current[i].target_soc]);
            pts
        })
        .collect();
    chain_dp(req, phys, soc_lo, &sim, &first, &fine, stop).or(Some(first))
}

/// One dynamic program over the chain of target SOCs. `levels[i]` are the candidate
/// S̄_i; the SOC after a group that charges nothing (S̄_{i−1} − ΔS_i) is a candidate too,
/// for every level S̄_{i−1} of the previous group. Returns the decisions of the cheapest chain
/// (speeds from `current`), or `None` when no chain is feasible or `stop` passes first.
fn chain_dp(
    req: &PlanRequest,
    phys: &Physics,
    soc_lo: &[f64],
    sim: &Simulation,
    current: &[GroupDecision],
    levels: &[Vec<f64>],
    stop: Stop,
) -> Option<Vec<GroupDecision>> {
    let v = &req.vehicle;
    let n = levels.len();
    let (c_lo, c_hi) = (v.c_rate.min, v.c_rate.max);
    let whole = req.objective.calendar_aging == CalendarForm::WholeHorizon;
    let mut layers: Vec<Vec<State>> = Vec::with_capacity(n);
    let mut prev_layer = vec![State {
        soc: v.initial_soc,
        cost: 0.0,
        pred: 0,
        c_rate: c_lo,
        speed: v.speed_mps.max,
    }];
    let feasible = |i: usize, s: f64| s >= soc_lo[i] - 1e-12 && s <= v.max_soc + 1e-12;
    for i in 0..n {
        if stop.reached() {
            return None;
        }
        let e = &sim.schedule[i];
        let ds = phys.delta_soc[i];
        let distance = req.task_groups[i].distance_m;
        let (drive_lo, drive_hi) = (distance / v.speed_mps.max, distance / v.speed_mps.min);
        // The time the group has before the next release, given the delay reaching it.
        let window = req.task_groups[i].window_s - e.delay_s;
        let mut states: Vec<f64> = levels[i]
            .iter()
            .copied()
            .filter(|&s| feasible(i, s))
            .collect();
        // No charge after a grid level of the previous group (successors of successors
        // are left out, so that a layer stays the size of two grids).
        let skip_from: Vec<f64> = if i == 0 {
            vec![v.initial_soc]
        } else {
            levels[i - 1].clone()
        };
        states.extend(skip_from.iter().map(|p| p - ds).filter(|&s| feasible(i, s)));
        states.sort_by(f64::total_cmp);
        states.dedup_by(|a, b| (*a - *b).abs() <= 1e-12);
        let mut layer = Vec::with_capacity(states.len());
        for &s in &states {
            let mut best = (f64::INFINITY, 0, c_lo, current[i].speed_mps);
            for (j, &State { soc: p, cost, .. }) in prev_layer.iter().enumerate() {
                if !cost.is_finite() {
                    continue;
                }
                let low = p - ds;
                let q = s - low;
                if q < -1e-12 {
                    continue;
                }
                let mut speed = current[i].speed_mps;
                let k = phys.swing_coefficient(low, s);
                let t_fast = 3600.0 * q / c_hi;
                let t_slow = 3600.0 * q / c_lo;
                let fill = |drive: f64| t_slow.min((window - drive).max(t_fast));
                // (drive, charge) candidates: the current drive with the charge filling the
                // rest of the window at the slowest C-rate that fits; the fastest drive,
                // likewise; the slowest charge with the drive filling the rest; the longest
                // drive that leaves room for the fastest charge, the charge filling the rest.
                let longest = (window - t_fast).clamp(drive_lo, drive_hi);
                let candidates = [
                    (e.drive_s, fill(e.drive_s)),
                    (drive_lo, fill(drive_lo)),
                    ((window - t_slow).clamp(drive_lo, drive_hi), t_slow),
                    (longest, fill(longest)),
                ];
                let mut total = f64::INFINITY;
                let mut c_rate = current[i].c_rate;
                for (drive, charge_s) in candidates {
                    let charges = q > NO_CHARGE_SOC;
                    let charge_s = if charges { charge_s } else { 0.0 };
                    let c = if charges {
                        (3600.0 * q / charge_s).clamp(c_lo, c_hi)
                    } else {
                        current[i].c_rate
                    };
                    let fade = if charges {
                        k * q * phys.c_rate_factor(c)
                    } else {
                        0.0
                    };
                    let late = (drive + charge_s - window).max(0.0);
                    let idle = (window - drive - charge_s).max(0.0);
                    let calendar = if whole {
                        phys.b_s * (drive * (p + low) / 2.0 + charge_s * (low + s) / 2.0 + idle * s)
                            + if i + 1 == n { phys.a_s * late } else { 0.0 }
                    } else {
                        (phys.a_s + phys.b_s * s) * idle
                    };
                    let here = cost + fade + calendar + phys.delay_ah_per_s * late;
                    if here < total {
                        total = here;
                        c_rate = c;
                        speed = distance / drive;
                    }
                }
                if total < best.0 {
                    best = (total, j, c_rate, speed);
                }
            }
            layer.push(State {
                soc: s,
                cost: best.0,
                pred: best.1,
                c_rate: best.2,
                speed: best.3,
            });
        }
        layers.push(layer);
        prev_layer = layers[i].clone();
    }
    let (mut at, _) = layers[n - 1]
        .iter()
        .enumerate()
        .filter(|(_, st)| st.cost.is_finite())
        .min_by(|a, b| a.1.cost.total_cmp(&b.1.cost))?;
    let mut out = vec![current[0]; n];
    for i in (0..n).rev() {
        let st = &layers[i][at];
        out[i] = GroupDecision {
            target_soc: st.soc,
            speed_mps: st.speed.clamp(v.speed_mps.min, v.speed_mps.max),
            c_rate: st.c_rate,
        };
        at = st.pred;
    }
    Some(out)
}

/// A node of the chain: a target SOC, the cheapest cost of reaching it, its predecessor in
/// the previous layer, and the C-rate and speed of the group that ends there.
#[derive(Debug, Clone, Copy)]
struct State {
    soc: f64,
    cost: f64,
    pred: usize,
    c_rate: f64,
    speed: f64,
}
