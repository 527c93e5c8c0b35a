//! What the MILP and the polishing LPs share: the HiGHS settings of every solve, the
//! column values of a solution, and the tangent planes of the C-rate perspective.

use std::collections::HashMap;

use good_lp::solvers::highs::highs;
use good_lp::{Constraint, Expression, ProblemVariables, Solution, SolutionStatus};
use good_lp::{SolverModel, Variable};

use super::budget::Budget;
use super::types::{SolveError, SolveErrorCode};

/// HiGHS primal heuristics switched off on every solve (the warm start stands in for them).
const PRIMAL_HEURISTICS: &[&str] = &[
    "mip_heuristic_run_root_reduced_cost",
    "mip_heuristic_run_zi_round",
    "mip_heuristic_run_shifting",
    "mip_heuristic_run_rins",
    "mip_heuristic_run_rens",
    "mip_heuristic_run_feasibility_jump",
];
/// A range narrower than this (relative) is treated as a single value.
pub(crate) const DEGENERATE: f64 = 1e-12;

/// True when [lo, hi] is a single value up to [`DEGENERATE`].
pub(crate) fn degenerate(lo: f64, hi: f64) -> bool {
    hi - lo <= DEGENERATE * hi.abs().max(lo.abs()).max(1.0)
}

/// Column values of a HiGHS solution, readable through good_lp expressions.
pub(crate) struct Columns<'a> {
    pub(crate) index: &'a HashMap<Variable, usize>,
    pub(crate) values: &'a [f64],
}

impl Solution for Columns<'_> {
    fn status(&self) -> SolutionStatus {
        SolutionStatus::Optimal
    }
    fn value(&self, variable: Variable) -> f64 {
        self.index.get(&variable).map_or(0.0, |&i| self.values[i])
    }
}

/// ψ(c) = c·e^{β(c−1)} and ψ'(c) = e^{β(c−1)}(1 + βc).
pub(crate) fn psi(beta: f64, c: f64) -> (f64, f64) {
    let e = (beta * (c - 1.0)).exp();
    (c * e, e * (1.0 + beta * c))
}

/// Tangent points c_k evenly spaced over [c^L, c^U], both ends included.
pub(crate) fn tangent_points(c_lo: f64, c_hi: f64, k: usize) -> Vec<f64> {
    if degenerate(c_lo, c_hi) || k < 2 {
        return vec![c_lo];
    }
    (0..k)
        .map(|i| c_lo + (c_hi - c_lo) * i as f64 / (k - 1) as f64)
        .collect()
}

/// The perspective cuts of the C-rate factor at a constant charge coefficient `k` (Ah per
/// unit SOC): η ≥ k·[ψ'(c_k)·q + (ψ(c_k) − c_k ψ'(c_k))·t_c/3600] for every c_k, so that
/// η ≥ k·q·e^{β(c−1)} with c = 3600·q/t_c (docs/model.md §4), from below.
pub(crate) fn perspective_cuts(
    beta: f64,
    k: f64,
    cuts: &[f64],
    q: &Expression,
    tc: &Expression,
    eta: &Expression,
) -> Vec<Constraint> {
    cuts.iter()
        .map(|&c| {
            let (f, df) = psi(beta, c);
            ((k * df) * q.clone() + (k * (f - c * df) / 3600.0) * tc.clone()).leq(eta.clone())
        })
        .collect()
}

/// Hands a model to HiGHS with the settings every solve uses: silent, one thread
/// (set the same way every time: the service parallelises across solves, and HiGHS
/// refuses a thread change once its scheduler runs), the time limit and gap, and the
/// primal heuristics off (the warm start is the incumbent; without them the same optima
/// come about 2× faster, docs/performance.md). Returns the model and the column of
/// every variable.
pub(crate) fn highs_model(
    vars: ProblemVariables,
    objective: &Expression,
    rows: Vec<Constraint>,
    time_limit_s: f64,
    mip_rel_gap: f64,
) -> Result<(highs::Model, HashMap<Variable, usize>), SolveError> {
    let index = column_index(&vars);
    let mut problem = vars.minimise(objective.clone()).using(highs);
    for row in rows {
        problem.add_constraint(row);
    }
    let mut model = problem
        .try_into_inner()
        .map_err(|e| solver_error(&e.to_string()))?;
    configure(&mut model, time_limit_s, mip_rel_gap)?;
    Ok((model, index))
}

/// The settings every solve uses (see [`highs_model`]), on a model built by hand.
pub(crate) fn configure(
    model: &mut highs::Model,
    time_limit_s: f64,
    mip_rel_gap: f64,
) -> Result<(), SolveError> {
    let option_error = |e: highs::TrySetOptionError| solver_error(&format!("{e:?}"));
    model
        .try_set_option("output_flag", false)
        .map_err(option_error)?;
    model.try_set_option("threads", 1).map_err(option_error)?;
    model
        .try_set_option("parallel", "off")
        .map_err(option_error)?;
    model
        .try_set_option("time_limit", time_limit_s)
        .map_err(option_error)?;
    model
        .try_set_option("mip_rel_gap", mip_rel_gap)
        .map_err(option_error)?;
    for heuristic in PRIMAL_HEURISTICS {
        model
            .try_set_option(*heuristic, false)
            .map_err(option_error)?;
    }
    model
        .try_set_option("mip_heuristic_effort", 0.0)
        .map_err(option_error)?;
    Ok(())
}

/// HiGHS's time limit for what is left before `until`: at least 1 ms, since HiGHS reads
/// 0 as "stop before the first step" only in some phases. The warm start is the
/// incumbent, so a model stopped at once still has a plan.
pub(crate) fn seconds_until(until: std::time::Instant) -> f64 {
    until
        .saturating_duration_since(std::time::Instant::now())
        .as_secs_f64()
        .max(1e-3)
}

/// What HiGHS's callbacks reach: the budget to report to, the objective's scale, and
/// when to interrupt HiGHS.
struct Watch<'b, 'o> {
    budget: &'b Budget<'o>,
    scale: f64,
    until: std::time::Instant,
}

/// HiGHS's callbacks that [`solve_watched`] starts: the interrupt checks of the simplex,
/// the interior-point method and the MIP search, and each new MIP incumbent.
const CALLBACKS: [highs_sys::HighsInt; 4] = [
    highs_sys::kHighsCallbackSimplexInterrupt,
    highs_sys::kHighsCallbackIpmInterrupt,
    highs_sys::kHighsCallbackMipInterrupt,
    highs_sys::kHighsCallbackMipImprovingSolution,
];

/// HiGHS's C callback (`Highs_setCallback`). HiGHS calls it on the solving thread with
/// `data` the [`Watch`] that [`solve_watched`] registered. The interrupt callbacks come
/// every few simplex iterations or MIP nodes: past `until` (or once the solve is
/// abandoned) they ask HiGHS to stop
/// (HiGHS's own time limit is checked less often: an N = 10 000 root LP ran 1.2 s past
/// it). The MIP ones report the incumbent, bound and gap. A panic must not unwind into
/// C: it is caught and dropped.
unsafe extern "C" fn on_highs_callback(
    kind: std::os::raw::c_int,
    _message: *const std::os::raw::c_char,
    out: *const highs_sys::HighsCallbackDataOut,
    input: *mut highs_sys::HighsCallbackDataIn,
    data: *mut std::os::raw::c_void,
) {
    if out.is_null() || data.is_null() {
        return;
    }
    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        // SAFETY: `data` is the `Watch` that `solve_watched` keeps alive across the
        // solve; `out` and `input` point to HiGHS's data for this call.
        let (watch, out) = unsafe { (&*(data as *const Watch), &*out) };
        let kind = kind as highs_sys::HighsInt;
        let interrupt = kind == highs_sys::kHighsCallbackSimplexInterrupt
            || kind == highs_sys::kHighsCallbackIpmInterrupt
            || kind == highs_sys::kHighsCallbackMipInterrupt;
        if interrupt && !input.is_null() && watch.budget.passed(watch.until) {
            // SAFETY: HiGHS passes its input block to the interrupt callbacks.
            unsafe { (*input).user_interrupt = 1 };
        }
        let mip = kind == highs_sys::kHighsCallbackMipInterrupt
            || kind == highs_sys::kHighsCallbackMipImprovingSolution;
        if mip {
            watch.budget.report_mip(
                out.mip_primal_bound / watch.scale,
                out.mip_dual_bound / watch.scale,
                out.mip_gap,
                kind == highs_sys::kHighsCallbackMipImprovingSolution,
            );
        }
    }));
}

/// Solves `model`, stopping it at `until` and reporting HiGHS's incumbent, bound and
/// gap to `budget` while a MIP search runs (`scale`: HiGHS objective units per Ah). An
/// LP reports nothing: the simplex has no incumbent to give.
pub(crate) fn solve_watched(
    mut model: highs::Model,
    budget: &Budget,
    scale: f64,
    until: std::time::Instant,
) -> Result<highs::SolvedModel, SolveError> {
    let watch = Watch {
        budget,
        scale,
        until,
    };
    let ptr = model.as_mut_ptr();
    // SAFETY: `ptr` is the live Highs instance of `model`; `watch` outlives the solve,
    // and the callback is removed before `watch` goes out of scope.
    let registered = unsafe {
        highs_sys::Highs_setCallback(
            ptr,
            Some(on_highs_callback),
            &watch as *const Watch as *mut std::os::raw::c_void,
        ) == highs_sys::kHighsStatusOk
            && CALLBACKS
                .iter()
                .all(|&kind| highs_sys::Highs_startCallback(ptr, kind) == highs_sys::kHighsStatusOk)
    };
    if !registered {
        return Err(solver_error("HiGHS refused the progress callback"));
    }
    let mut solved = model
        .try_solve()
        .map_err(|e| solver_error(&format!("{e:?}")))?;
    // SAFETY: as above; a null callback unregisters it.
    unsafe {
        highs_sys::Highs_setCallback(solved.as_mut_ptr(), None, std::ptr::null_mut());
    }
    Ok(solved)
}

/// The HiGHS column of every variable: good_lp adds them in order.
pub(crate) fn column_index(vars: &ProblemVariables) -> HashMap<Variable, usize> {
    vars.iter_variables_with_def()
        .enumerate()
        .map(|(i, (var, _))| (var, i))
        .collect()
}

/// A `solver_error` problem with the solver's own words.
pub(crate) fn solver_error(detail: &str) -> SolveError {
    SolveError {
        code: SolveErrorCode::SolverError,
        detail: format!("the solver failed: {detail}"),
    }
}
