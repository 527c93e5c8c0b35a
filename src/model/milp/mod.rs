//! The MILP of docs/model.md §4 (the paper's eq. 22, corrected), built with good_lp and
//! solved with HiGHS, one file per part:
//!
//! - [`variables`]: the columns and their bounds, the exact time reformulations, the
//!   delay/idle balance, the warm start and the dominance bounds;
//! - [`charge`]: the charge term at each event's swing and level;
//! - [`calendar`]: the calendar term in either form;
//! - [`rectangle`]: the bilinear products by the rectangle method;
//! - [`solve`]: HiGHS's status, bound and gap, and reading the decisions.
//!
//! Every column gets a warm-start value (the fastest feasible plan, docs/model.md §6 rules at
//! the lowest feasible target SOC, polished in per-group mode) so that HiGHS always holds
//! an incumbent, even when a tiny time limit stops it early. The HiGHS model is taken out
//! of good_lp (`into_inner`) to read a truthful status, gap and dual bound.

mod builder;
mod calendar;
mod charge;
mod rectangle;
mod search;
mod variables;

use std::time::Instant;

use good_lp::ProblemVariables;

pub use charge::ChargeForm;
pub use rectangle::{cell_plane, zero_edge_plane, RectangleForm};
pub use variables::{infeasibility, lateness_is_dominated, soc_lower_bounds};

use super::budget::{Budget, HIGHS_SHARE, WARM_POLISH_SHARE};
use super::degradation::Physics;
use super::lp::tangent_points;
use super::polish::{polish, Count, How, Judging, Moves, Stop};
use super::simulate::{simulate, GroupDecision};
use super::types::{DecisionMode, PlanRequest, SolveError, SolveErrorCode, SolverStats};
use builder::Builder;

/// The objective is passed to HiGHS in mAh, so that its absolute tolerances
/// (1e-6) do not end the search early on objectives of a few Ah (docs/model.md §4).
const OBJECTIVE_SCALE: f64 = 1000.0;
/// Default number of tangent planes of the C-rate perspective cuts (docs/model.md §4).
pub const DEFAULT_TANGENT_POINTS: usize = 16;

/// Knobs of the formulation that are not part of the API: benchmarks and tests use them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MilpOptions {
    /// Form of the rectangle disjunction.
    pub rectangles: RectangleForm,
    /// How the per-group charge term represents each event's swing and level.
    pub charge: ChargeForm,
    /// Number K of tangent planes of the C-rate perspective cuts.
    pub tangent_points: usize,
    /// Whether HiGHS gets the warm start.
    pub warm_start: bool,
    /// Paper mode: fix S̄ at its lower bound S_min + max ΔS_i, where it is provably
    /// optimal (S̄ changes no time and no charge amount, and every calendar and charge
    /// term grows with it). The products with S̄ then become linear and exact, every
    /// bracket a constant, and the MILP an LP.
    pub fix_paper_soc: bool,
    /// Tighten the time bounds by dominance when lateness is costly enough (see
    /// [`lateness_is_dominated`]): a group that ends late drives and charges at full speed.
    pub dominance_bounds: bool,
    /// Per-group mode: improve plans on the true objective (`polish.rs`): the warm start
    /// before the MILP (it is the charge term's reference plan and HiGHS's incumbent),
    /// and the MILP's plan after it.
    pub polish: bool,
    /// Per-group polishing: run the exact moves (`polish.rs`) where the chain steps are
    /// stuck. They see the cycles that span several charges, which the per-event chain
    /// cannot; off only to measure what they buy (`benches/fidelity.rs`).
    pub exact_moves: bool,
    /// Let HiGHS print its log on stdout (diagnosis only).
    pub highs_log: bool,
    /// Convex-hull form: on a time axis that starts at 0 (idle, overrun), the cells of the
    /// first time interval use the plane w = S_c·X, exact on the X = 0 edge, instead of
    /// the centre plane, which is (ΔS/2)(Δτ/2) below the product there. Idle and overrun
    /// are 0 in most groups of most plans, and the MILP would otherwise "save" on a
    /// product that is really 0 by moving S̄ to a cell's lower edge.
    pub zero_edge: bool,
    /// Project the plan's and the baseline's life under every built-in model
    /// (`life_by_model`, docs/model.md §3.4); off for a fleet's robots, whose sub-plans
    /// are parts, not results.
    pub life_by_model: bool,
}

impl Default for MilpOptions {
    fn default() -> Self {
        Self {
            rectangles: RectangleForm::ConvexHull,
            charge: ChargeForm::default(),
            tangent_points: DEFAULT_TANGENT_POINTS,
            warm_start: true,
            fix_paper_soc: true,
            dominance_bounds: true,
            polish: true,
            exact_moves: true,
            highs_log: false,
            zero_edge: true,
            life_by_model: true,
        }
    }
}

/// What the MILP decided, with its statistics.
#[derive(Debug, Clone)]
pub struct MilpOutcome {
    /// One decision per group (paper mode: all the same).
    pub decisions: Vec<GroupDecision>,
    /// S̄_0 the plan starts from (paper mode: the target SOC).
    pub initial_soc: f64,
    /// Solver statistics.
    pub stats: SolverStats,
    /// Σ|w − S̄·X| / Σ|S̄·X| over the bilinear products, at the MILP solution.
    pub product_rel_error: f64,
    /// |MILP charge term − true cycling fade| / true cycling fade, at the MILP solution.
    pub charge_rel_error: f64,
    /// t_i of the MILP solution, in s.
    pub drive_s: Vec<f64>,
    /// t_ci of the MILP solution, in s.
    pub charge_s: Vec<f64>,
    /// Per-group mode with polishing: the polished warm start, a feasible plan that the
    /// reported plan must not be worse than.
    pub reference: Option<Vec<GroupDecision>>,
    /// Time spent polishing the warm start, in ms.
    pub polish_ms: f64,
    /// Rounds of that polishing.
    pub polish_rounds: usize,
    /// Whether the deadline cut that polishing short.
    pub polish_cut_short: bool,
    /// When the plan charges: the request's `charge_timing`, or, under a fitted cell when
    /// no plan charging just in time is as good as the baseline, right after the tasks
    /// (docs/model.md §3.4, step 3).
    pub timing: crate::model::ChargeTiming,
}

/// The warm start polished within [`WARM_POLISH_SHARE`] of the budget (per-group
/// mode), and what polishing took: ms, rounds, and whether it was cut short.
fn polished_warm_start(
    req: &PlanRequest,
    phys: &Physics,
    budget: &Budget,
    b: &variables::Bounds,
    start_decisions: Vec<GroupDecision>,
) -> (Vec<GroupDecision>, (f64, usize, bool)) {
    // The polished warm start is the charge term's reference plan and a far better
    // incumbent than the plain one (2 × 4, N = 10 whole_horizon: 1.2 s → 0.2 s).
    let polishing = Instant::now();
    let polished = polish(
        req,
        phys,
        &b.soc_lo,
        start_decisions,
        Stop {
            at: budget.share_from_now(WARM_POLISH_SHARE),
            budget,
        },
        // The warm start seeds the MILP, whose charge term is the per-event surrogate:
        // it is polished on that surrogate, without the exact moves (kept for the plan
        // the MILP returns). Polished on the rainflow count instead, it made HiGHS's
        // branch and bound slower (paper-5 per-group 2 × 4: 167 → 252 ms).
        How {
            moves: Moves::Off,
            count: Count::PerEvent,
            judging: Judging::Working,
        },
    );
    let took = (
        polishing.elapsed().as_secs_f64() * 1e3,
        polished.rounds,
        polished.cut_short,
    );
    (polished.decisions, took)
}

/// Builds and solves the MILP of docs/model.md §4 for a normalised request, within `budget`:
/// polishing the warm start may use [`WARM_POLISH_SHARE`] of it, HiGHS what is left
/// less the share kept for polishing its plan ([`HIGHS_SHARE`], per-group mode) and
/// the post-processing reserve.
pub fn solve_milp(
    req: &PlanRequest,
    phys: &Physics,
    opts: &MilpOptions,
    budget: &Budget,
) -> Result<MilpOutcome, SolveError> {
    if let Some(detail) = infeasibility(req, phys) {
        return Err(SolveError {
            code: SolveErrorCode::Infeasible,
            detail,
        });
    }
    let built = Instant::now();
    let v = &req.vehicle;
    let b = variables::bounds(req, phys, opts.dominance_bounds);
    let (start_soc, mut start_decisions) = variables::warm_start(req, phys, &b);
    let (s_min, s_max) = (v.reserve_soc, v.max_soc);
    let cells = req
        .linearization
        .grid(req.objective.calendar_aging, req.objective.charge_timing);
    // Complementarity of delay and idle is automatic unless delay is cheap (docs/model.md §4).
    let need_binaries = phys.delay_ah_per_s <= phys.b_s * (s_max - s_min);
    let per_group = req.decisions == DecisionMode::PerGroup;
    let mut reference = None;
    let mut warm_polish = (0.0, 0, false);
    if opts.polish && per_group {
        let (polished, took) = polished_warm_start(req, phys, budget, &b, start_decisions);
        (start_decisions, warm_polish) = (polished, took);
        reference = Some(start_decisions.clone());
    }
    let st = simulate(req, phys, start_soc, &start_decisions);
    let paper_soc_hi = if opts.fix_paper_soc {
        b.soc_lo[0]
    } else {
        s_max
    };

    let mut m = Builder {
        vars: ProblemVariables::new(),
        start: Vec::new(),
        binaries: 0,
        rows: Vec::new(),
        products: Vec::new(),
        form: opts.rectangles,
        zero_edge: opts.zero_edge,
        soc_intervals: cells.0 as usize,
        time_intervals: cells.1 as usize,
    };
    // The objective's constant part rides on a column fixed at 1, so that HiGHS's
    // objective, bound and gap are those of the whole objective.
    let one = m.var(1.0, 1.0, 1.0);
    let core = variables::core(
        &mut m,
        req,
        phys,
        &b,
        (start_soc, &st),
        paper_soc_hi,
        need_binaries,
    );
    let form = opts.charge.resolve(req.objective.calendar_aging);
    let k = charge::charge_coefficients(req, phys, &b, form, &st);
    let swing = if per_group && form == ChargeForm::Swing {
        charge::swing_cuts(req, phys)
    } else {
        Vec::new()
    };
    let cuts = tangent_points(v.c_rate.min, v.c_rate.max, opts.tangent_points);
    let charge_term = charge::charge_term(&mut m, req, phys, &core, (&k, &swing), &cuts, &st);
    let (calendar, constant) =
        calendar::calendar_term(&mut m, req, phys, &b, &core, (start_soc, &st), paper_soc_hi);
    let mut delay_sum = good_lp::Expression::from(0.0);
    for dt in &core.delay[1..] {
        delay_sum += dt.clone();
    }
    let objective = OBJECTIVE_SCALE
        * (charge_term.clone() + calendar + phys.delay_ah_per_s * delay_sum + constant * one);
    // Per-group mode keeps a share of the time for polishing HiGHS's plan.
    let highs_until = if opts.polish && per_group {
        budget.share_from_now(HIGHS_SHARE)
    } else {
        budget.work_deadline()
    };
    let mut out = search::run_highs(
        m,
        search::Assembled {
            req,
            phys,
            bounds: &b,
            core,
            objective,
            charge_term,
            built,
        },
        opts,
        (budget, highs_until),
    )?;
    out.reference = reference;
    (out.polish_ms, out.polish_rounds, out.polish_cut_short) = warm_polish;
    // build_ms is the model's: the warm start's polishing is counted in polish_ms.
    out.stats.build_ms = (out.stats.build_ms - warm_polish.0).max(0.0);
    Ok(out)
}
