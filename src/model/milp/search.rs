//! Hands the assembled MILP to HiGHS and reads its answer: HiGHS's own status, objective,
//! dual bound and gap (the model is taken out of good_lp), the decisions (docs/model.md §5.1),
//! and the approximation errors of the rectangle products and the charge term.

use std::time::Instant;

use good_lp::{Expression, ProblemVariables, Solution};
use highs::HighsModelStatus;

use super::builder::Builder;
use super::variables::{Bounds, Core};
use super::{MilpOptions, MilpOutcome, OBJECTIVE_SCALE};
use crate::model::budget::Budget;
use crate::model::degradation::Physics;
use crate::model::lp::{
    column_index, highs_model, seconds_until, solve_watched, solver_error, Columns,
};
use crate::model::simulate::{cycle_fade_ah, simulate, GroupDecision, NO_CHARGE_SOC};
use crate::model::types::{
    CalendarForm, DecisionMode, PlanRequest, SolveError, SolveErrorCode, SolvePhase, SolverStats,
    SolverStatus, StoppedBy,
};

/// What [`solve`] needs besides the builder: the model's pieces and when building began.
pub(super) struct Assembled<'a> {
    pub(super) req: &'a PlanRequest,
    pub(super) phys: &'a Physics,
    pub(super) bounds: &'a Bounds,
    pub(super) core: Core,
    /// The objective in mAh (the constant part rides on a column fixed at 1).
    pub(super) objective: Expression,
    /// Σ η_ci in Ah.
    pub(super) charge_term: Expression,
    pub(super) built: Instant,
}

/// Solves the assembled model and reads the outcome. HiGHS's own time limit is what is
/// left before `highs_until` (never more than the request's limit), and it reports its
/// progress to the budget.
pub(super) fn run_highs(
    mut m: Builder,
    a: Assembled,
    opts: &MilpOptions,
    (budget, highs_until): (&Budget, Instant),
) -> Result<MilpOutcome, SolveError> {
    let (req, phys, b, c) = (a.req, a.phys, a.bounds, &a.core);
    let variables = m.start.len() as u64;
    let constraints = m.rows.len() as u64;
    let binaries = m.binaries;
    let start = std::mem::take(&mut m.start);
    let rows = std::mem::take(&mut m.rows);
    let vars = std::mem::replace(&mut m.vars, ProblemVariables::new());
    // What HiGHS gets. Its MIP set-up runs before its first interrupt check (0.47 s for
    // the 534 000 rows of N = 10 000 `idle_only`, presolve off): with less time than
    // that it could only hand back the warm start, so the warm start is taken at once.
    let highs_s = seconds_until(highs_until).min(req.solver.time_limit_s);
    let skip =
        opts.warm_start && (highs_s < SETUP_S_PER_ROW * constraints as f64 || budget.abandoned());
    let mut solve_ms = 0.0;
    let (solved, index) = if skip {
        budget.enter(SolvePhase::Solving);
        (None, column_index(&vars))
    } else {
        let (model, index) =
            highs_model(vars, &a.objective, rows, highs_s, req.solver.mip_rel_gap)?;
        let model = configured(model, opts, highs_s, constraints, &start)?;
        budget.enter(SolvePhase::Solving);
        let solving = Instant::now();
        let solved = solve_watched(model, budget, OBJECTIVE_SCALE, highs_until)?;
        solve_ms = solving.elapsed().as_secs_f64() * 1e3;
        (Some(solved), index)
    };
    let build_ms = a.built.elapsed().as_secs_f64() * 1e3 - solve_ms;
    let (status, values) = match &solved {
        Some(solved) => highs_outcome(req, opts, solved, start)?,
        // Skipped for lack of time: the warm start, a feasible point.
        None => (SolverStatus::TimeLimit, start),
    };
    let cols = Columns {
        index: &index,
        values: &values,
    };
    let objective_ah = cols.eval(&a.objective) / OBJECTIVE_SCALE;
    let best_bound_ah = best_bound(
        req,
        phys,
        &m,
        solved.as_ref(),
        objective_ah,
        binaries,
        status,
    );
    let mip_gap = if objective_ah.abs() > 0.0 {
        ((objective_ah - best_bound_ah) / objective_ah.abs()).max(0.0)
    } else {
        0.0
    };
    let (initial_soc, decisions) = decisions(req, phys, b, c, &cols);

    let product_rel_error = product_rel_error(&m, &cols);
    // The MILP's charge term against the true cycling fade of its own decisions.
    let milp_charge = cols.eval(&a.charge_term);
    let true_charge = cycle_fade_ah(phys, &simulate(req, phys, initial_soc, &decisions).schedule);
    let charge_rel_error = if true_charge > 0.0 {
        (milp_charge - true_charge).abs() / true_charge
    } else {
        milp_charge.abs()
    };
    Ok(MilpOutcome {
        decisions,
        initial_soc,
        stats: SolverStats {
            status,
            objective_ah,
            best_bound_ah,
            mip_gap,
            build_ms,
            solve_ms,
            // The whole solve's figures are filled in by `model::solve_within`.
            total_ms: build_ms + solve_ms,
            polish_ms: 0.0,
            polish_rounds: 0,
            stopped_by: match status {
                // `feasible` is a fleet plan's status; the MILP never reports it.
                SolverStatus::TimeLimit | SolverStatus::Feasible => StoppedBy::TimeLimit,
                SolverStatus::Optimal if mip_gap > GAP_IS_ZERO => StoppedBy::Gap,
                SolverStatus::Optimal => StoppedBy::Optimal,
            },
            variables,
            binaries,
            constraints,
        },
        product_rel_error,
        charge_rel_error,
        drive_s: c.drive.iter().map(|e| cols.eval(e)).collect(),
        charge_s: c.charge.iter().map(|e| cols.eval(e)).collect(),
        reference: None,
        polish_ms: 0.0,
        polish_rounds: 0,
        polish_cut_short: false,
        timing: req.objective.charge_timing,
    })
}

/// The HiGHS options of one search: its log when asked for, presolve off when the
/// time is short, and the warm start.
fn configured(
    mut model: highs::Model,
    opts: &MilpOptions,
    highs_s: f64,
    constraints: u64,
    start: &[f64],
) -> Result<highs::Model, SolveError> {
    if opts.highs_log {
        for flag in ["output_flag", "log_to_console"] {
            model
                .try_set_option(flag, true)
                .map_err(|e| solver_error(&format!("{e:?}")))?;
        }
    }
    // HiGHS's presolve does not stop for its time limit or our interrupt: at N = 10 000
    // (534 000 rows) it took 1.4 s of a 0.4 s limit. When the time HiGHS gets is under
    // twice what presolve is expected to take, it goes without: the simplex that
    // follows stops within milliseconds of `highs_until`.
    if highs_s < 2.0 * PRESOLVE_S_PER_ROW * constraints as f64 {
        model
            .try_set_option("presolve", "off")
            .map_err(|e| solver_error(&format!("{e:?}")))?;
    }
    if opts.warm_start {
        model
            .try_set_solution(Some(start), None, None, None)
            .map_err(|e| solver_error(&format!("{e:?}")))?;
    }
    Ok(model)
}

/// Σ|w − S̄·X| of the products at the solution, relative to the larger of Σ|S̄·X| and
/// Σ|w|: a plane that is off where the exact product is 0 (a corner of the grid)
/// counts as 100 % off, not as 0 or infinity.
fn product_rel_error(m: &Builder, cols: &Columns) -> f64 {
    let (mut err_sum, mut exact_sum, mut w_sum) = (0.0, 0.0, 0.0);
    for p in &m.products {
        let exact = cols.eval(&p.s) * cols.eval(&p.x);
        let w = cols.eval(&p.w);
        err_sum += (w - exact).abs();
        exact_sum += exact.abs();
        w_sum += w.abs();
    }
    let scale = exact_sum.max(w_sum);
    if scale > 0.0 {
        err_sum / scale
    } else {
        0.0
    }
}

/// HiGHS's status and the column values to read: its solution, or the warm start
/// `start` when a limit stopped it before it had one of its own.
fn highs_outcome(
    req: &PlanRequest,
    opts: &MilpOptions,
    solved: &highs::SolvedModel,
    start: Vec<f64>,
) -> Result<(SolverStatus, Vec<f64>), SolveError> {
    let has_solution = solved.primal_solution_status() == highs::HighsSolutionStatus::Feasible;
    let status = match solved.status() {
        HighsModelStatus::Optimal => SolverStatus::Optimal,
        HighsModelStatus::ReachedTimeLimit
        | HighsModelStatus::ReachedIterationLimit
        | HighsModelStatus::ReachedSolutionLimit
        | HighsModelStatus::ReachedInterrupt
        | HighsModelStatus::ReachedMemoryLimit => {
            if has_solution || opts.warm_start {
                // Without a HiGHS solution (a limit before its first one, or an LP stopped
                // mid-simplex) the warm start is the best plan known: a feasible point.
                SolverStatus::TimeLimit
            } else {
                return Err(SolveError {
                    code: SolveErrorCode::NoSolutionInTimeLimit,
                    detail: format!(
                        "no feasible plan was found within the time limit of {} s",
                        req.solver.time_limit_s
                    ),
                });
            }
        }
        HighsModelStatus::Infeasible | HighsModelStatus::UnboundedOrInfeasible => {
            return Err(SolveError {
                code: SolveErrorCode::Infeasible,
                detail: "HiGHS proved that no plan satisfies the SOC bounds and the charge constraints together".into(),
            })
        }
        other => return Err(solver_error(&format!("HiGHS ended with status {other:?}"))),
    };
    if has_solution {
        Ok((status, solved.get_solution().columns().to_vec()))
    } else if status == SolverStatus::TimeLimit {
        Ok((status, start))
    } else {
        Err(solver_error("HiGHS reported no primal solution"))
    }
}

/// HiGHS's MIP set-up time per row before its first interrupt check, presolve off,
/// measured on the development machine (0.47 s for 533 900 rows), rounded up.
const SETUP_S_PER_ROW: f64 = 1.0e-6;

/// HiGHS presolve time per row, measured on the development machine (1.40 s for the
/// 533 900 rows of an N = 10 000 `idle_only` model).
const PRESOLVE_S_PER_ROW: f64 = 2.6e-6;

/// A gap at or below this is a proof of optimality, not a stop at `mip_rel_gap`.
const GAP_IS_ZERO: f64 = 1e-9;

/// The best bound in Ah: HiGHS's `mip_dual_bound` when finite, never below a bound that
/// holds without HiGHS: every term is ≥ 0 but the calendar term, whose ∫SOC dt is
/// ≥ S_min·H exactly and loses at most the rectangle error of each product.
fn best_bound(
    req: &PlanRequest,
    phys: &Physics,
    m: &Builder,
    solved: Option<&highs::SolvedModel>,
    objective_ah: f64,
    binaries: u64,
    status: SolverStatus,
) -> f64 {
    let horizon: f64 = req.task_groups.iter().map(|g| g.window_s).sum();
    let rectangle_slack: f64 = m.products.iter().map(|p| p.max_error).sum();
    let analytic_bound = if req.objective.calendar_aging == CalendarForm::WholeHorizon {
        phys.a_s * horizon + phys.b_s * (req.vehicle.reserve_soc * horizon - rectangle_slack)
    } else {
        -phys.b_s * rectangle_slack
    };
    if binaries == 0 && status == SolverStatus::Optimal {
        return objective_ah;
    }
    let highs_bound = solved
        .and_then(|s| s.double_info_value(c"mip_dual_bound").ok())
        .map_or(f64::NEG_INFINITY, |b| b / OBJECTIVE_SCALE);
    // HiGHS has no finite bound when the limit stops it before the root LP, or when it
    // did not run.
    if highs_bound.is_finite() {
        highs_bound.max(analytic_bound).min(objective_ah)
    } else {
        analytic_bound.min(objective_ah)
    }
}

/// Reads the decisions (docs/model.md §5.1): S̄_i, v_i = d_i/t_i, c_i = 3600·q_i/t_ci, clamped
/// into their ranges (solver tolerances). Returns S̄_0 and one decision per group.
fn decisions(
    req: &PlanRequest,
    phys: &Physics,
    b: &Bounds,
    c: &Core,
    cols: &Columns,
) -> (f64, Vec<GroupDecision>) {
    let v = &req.vehicle;
    let s_max = v.max_soc;
    let clamp_v = |x: f64| x.clamp(v.speed_mps.min, v.speed_mps.max);
    let clamp_c = |x: f64| x.clamp(v.c_rate.min, v.c_rate.max);
    if req.decisions == DecisionMode::Paper {
        let s = cols.eval(&c.soc[0]).clamp(b.soc_lo[0], s_max);
        let speed = clamp_v(1.0 / cols.value(c.pace.expect("paper mode has a pace")));
        let cr = clamp_c(1.0 / cols.value(c.hours_per_c.expect("paper mode has a charge pace")));
        let d = GroupDecision {
            target_soc: s,
            speed_mps: speed,
            c_rate: cr,
        };
        return (s, vec![d; req.task_groups.len()]);
    }
    let mut prev = v.initial_soc;
    let decisions = req
        .task_groups
        .iter()
        .enumerate()
        .map(|(i, g)| {
            let s = cols.eval(&c.soc[i]).clamp(b.soc_lo[i], s_max);
            let t = cols.eval(&c.drive[i]);
            let tc = cols.eval(&c.charge[i]);
            let q = s - (prev - phys.delta_soc[i]);
            prev = s;
            let cr = if q > NO_CHARGE_SOC && tc > 0.0 {
                clamp_c(3600.0 * q / tc)
            } else {
                v.c_rate.min
            };
            GroupDecision {
                target_soc: s,
                speed_mps: clamp_v(g.distance_m / t),
                c_rate: cr,
            }
        })
        .collect();
    (v.initial_soc, decisions)
}
