//! Local improvement of a per-group plan on the *exact* objective (MODEL.md §4
//! objective with exact products), after the MILP.
//!
//! The only nonlinearity left in the exact objective is S̄_i times a time. With the
//! target SOCs fixed the rest is an LP in the times, and with the times fixed it is an
//! LP in the target SOCs; both are exact (up to the tangent planes of the C-rate
//! perspective). Alternating the two never makes the plan worse, and removes what the
//! rectangle approximation left on the table. A plan is kept only when its exact,
//! simulated objective improves.

use good_lp::{variable, Expression, ProblemVariables, Solution};
use highs::{HighsModelStatus, HighsSolutionStatus};

use super::degradation::Physics;
use super::milp::{highs_model, psi, tangent_points, Columns, DEFAULT_TANGENT_POINTS};
use super::simulate::{exact_objective, simulate, GroupDecision, NO_CHARGE_SOC};
use super::types::{CalendarForm, PlanRequest};

/// Most rounds of (times LP, SOC LP).
const MAX_ROUNDS: usize = 6;
/// Tangent planes of the C-rate perspective in the polishing LPs.
const CUTS: usize = 2 * DEFAULT_TANGENT_POINTS;
/// Time limit of one polishing LP, in s. The LPs take milliseconds (N = 10) to about a
/// second (N = 1000); the request's limit is the MILP's and does not apply to them.
const LP_TIME_LIMIT_S: f64 = 10.0;
/// A round that gains less than this (relative) ends the polishing.
const MIN_GAIN: f64 = 1e-9;

fn exact(req: &PlanRequest, phys: &Physics, decisions: &[GroupDecision]) -> f64 {
    let sim = simulate(req, phys, req.vehicle.initial_soc, decisions);
    exact_objective(req, phys, &sim).total_ah
}

/// Improves per-group decisions by alternating the two exact LPs; returns the best
/// decisions found (the input when nothing improves) and the number of improving LPs.
pub fn polish(
    req: &PlanRequest,
    phys: &Physics,
    soc_lo: &[f64],
    decisions: Vec<GroupDecision>,
) -> (Vec<GroupDecision>, usize) {
    let mut best = decisions;
    let mut best_obj = exact(req, phys, &best);
    let mut improved = 0;
    for _ in 0..MAX_ROUNDS {
        let before = best_obj;
        for step in [times_lp, socs_lp] {
            if let Some(candidate) = step(req, phys, soc_lo, &best) {
                let obj = exact(req, phys, &candidate);
                if obj < best_obj - MIN_GAIN * best_obj.abs() {
                    best = candidate;
                    best_obj = obj;
                    improved += 1;
                }
            }
        }
        if best_obj >= before - MIN_GAIN * before.abs() {
            break;
        }
    }
    (best, improved)
}

/// Charge term cut η ≥ K·[ψ'(c_k)·q + (ψ(c_k) − c_k ψ'(c_k))·t_c/3600] for every c_k.
fn charge_cuts(
    phys: &Physics,
    k: f64,
    (c_lo, c_hi): (f64, f64),
    q: Expression,
    tc: Expression,
    eta: good_lp::Variable,
    rows: &mut Vec<good_lp::Constraint>,
) {
    for c in tangent_points(c_lo, c_hi, CUTS) {
        let (f, df) = psi(phys.beta, c);
        rows.push(((k * df) * q.clone() + (k * (f - c * df) / 3600.0) * tc.clone()).leq(eta));
    }
}

/// Solves an LP; `None` when HiGHS does not end optimal.
fn solve_lp(
    vars: ProblemVariables,
    objective: &Expression,
    rows: Vec<good_lp::Constraint>,
    read: impl FnOnce(&Columns) -> Vec<GroupDecision>,
) -> Option<Vec<GroupDecision>> {
    let (model, index) = highs_model(vars, objective, rows, LP_TIME_LIMIT_S, 0.0).ok()?;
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

/// The target SOCs fixed: the exact LP in drive, charge, idle and delay times.
fn times_lp(
    req: &PlanRequest,
    phys: &Physics,
    _soc_lo: &[f64],
    current: &[GroupDecision],
) -> Option<Vec<GroupDecision>> {
    let v = &req.vehicle;
    let (c_lo, c_hi) = (v.c_rate.min, v.c_rate.max);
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
            let k = phys.charge_coefficient(v.reserve_soc, phys.delta_soc[i]);
            if k > 0.0 {
                let eta = vars.add(variable().min(0.0));
                charge_cuts(phys, k, (c_lo, c_hi), q.into(), tc.into(), eta, &mut rows);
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
    solve_lp(vars, &objective, rows, |cols| {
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
    })
}

/// The times fixed: the exact LP in the target SOCs (and so the charge amounts).
fn socs_lp(
    req: &PlanRequest,
    phys: &Physics,
    soc_lo: &[f64],
    current: &[GroupDecision],
) -> Option<Vec<GroupDecision>> {
    let v = &req.vehicle;
    let (c_lo, c_hi) = (v.c_rate.min, v.c_rate.max);
    let sim = simulate(req, phys, v.initial_soc, current);
    let whole = req.objective.calendar_aging == CalendarForm::WholeHorizon;
    let mut vars = ProblemVariables::new();
    let mut rows = Vec::new();
    let mut objective = Expression::from(0.0);
    let mut socs = Vec::new();
    let mut prev: Expression = v.initial_soc.into();
    for (i, e) in sim.schedule.iter().enumerate() {
        let s = vars.add(variable().min(soc_lo[i]).max(v.max_soc));
        let ds = phys.delta_soc[i];
        let q: Expression = Expression::from(s) - prev.clone() + ds;
        if e.charge_s > 0.0 {
            rows.push((3600.0 * q.clone()).geq(c_lo * e.charge_s));
            rows.push((3600.0 * q.clone()).leq(c_hi * e.charge_s));
            let k = phys.charge_coefficient(v.reserve_soc, ds);
            if k > 0.0 {
                let eta = vars.add(variable().min(0.0));
                charge_cuts(
                    phys,
                    k,
                    (c_lo, c_hi),
                    q.clone(),
                    e.charge_s.into(),
                    eta,
                    &mut rows,
                );
                objective += eta;
            }
        } else {
            rows.push(q.clone().eq(0.0));
        }
        if whole {
            let low = prev.clone() - ds;
            objective += phys.b_s
                * (e.drive_s * (prev.clone() - ds / 2.0)
                    + (e.charge_s / 2.0) * (low + s)
                    + e.idle_s * s);
        } else {
            objective += (phys.b_s * e.idle_s) * s;
        }
        socs.push((s, e.charge_s));
        prev = s.into();
    }
    solve_lp(vars, &objective, rows, |cols| {
        let mut before = v.initial_soc;
        socs.iter()
            .enumerate()
            .map(|(i, &(s, tc))| {
                let target = cols.value(s).clamp(soc_lo[i], v.max_soc);
                let q = target - (before - phys.delta_soc[i]);
                before = target;
                let c_rate = if tc > 0.0 && q > NO_CHARGE_SOC {
                    (3600.0 * q / tc).clamp(c_lo, c_hi)
                } else {
                    current[i].c_rate
                };
                GroupDecision {
                    target_soc: target,
                    speed_mps: current[i].speed_mps,
                    c_rate,
                }
            })
            .collect()
    })
}
