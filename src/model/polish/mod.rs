//! Local improvement of a per-group plan on the *exact* objective (docs/model.md §5.3: exact
//! products, the charge term as the rainflow count of §3.1), after the MILP.
//!
//! The chain steps (SOCs, times) alternate until a round gains nothing; then one round of
//! moves and times, and the chain steps again if it gained, until neither gains:
//!
//! - **SOCs** (a proposal): with the drive times and the delays that reach each group
//!   fixed, the objective with each charge priced on its own swing (the MILP's per-event
//!   surrogate) is a chain Σ_i f_i(S̄_{i−1}, S̄_i), solved by dynamic programming over a
//!   SOC grid, then again on a finer grid around that answer. Each pair's charge takes
//!   the slot the drive leaves in the window at the slowest C-rate that fits it (a slower
//!   charge costs less cycling, and time spent charging costs less calendar aging than
//!   idling at the charged level), so the step also chooses the C-rates and may add or
//!   drop a charge. The chain cannot see a cycle that spans several charges;
//! - **moves** (exact): the rainflow count is not a chain, so charge is moved between
//!   pairs of groups i < j, raising or lowering S̄_i … S̄_{j−1} together (q_i and q_j
//!   change by ±δ, the levels between shift), in a pattern search over δ, each candidate
//!   costed on the exact objective. This is the step that merges partial charges into the
//!   deep cycle a cell lives anyway, or moves a top-up where it costs least;
//! - **times** (exact): with the target SOCs fixed, the SOC path and so its rainflow
//!   cycles are fixed, and the charge term is (C_rf/Q)·Σ_i q_i·e^{β(c_i−1)} with C_rf the
//!   cycles' cost at 1 C and Q = Σ q_i: an LP in the drive, charge, idle and delay times
//!   (exact up to the tangent planes of the C-rate perspective), then the charge times
//!   on the exact objective (charge_times.rs).
//!
//! A candidate is kept only when its simulated exact objective is lower, so polishing
//! never returns a plan worse than the one it was given.
//!
//! Polishing works against a stop time (the solve's deadline, docs/model.md §10): the
//! DP checks it after every group, the moves after every group pair's sweep, and the LP
//! gets what is left of it as HiGHS's time limit. A step that the stop time cuts short
//! yields what it had found, and the best plan so far is returned.

mod chain;
mod charge_times;
mod moves;
mod paper;
mod time_costs;
mod times;

use std::time::Instant;

use super::aim::{HorizonFade, LifeAim};
use super::budget::Budget;
use super::degradation::Physics;
use super::simulate::{
    event_cycle_fade_ah, exact_objective_with, simulate_into, CycleScratch, GroupDecision,
    Simulation,
};
use super::types::PlanRequest;
pub use moves::SHORT_PLAN;
pub use paper::refine_paper_c_rate;
use times::TimesLp;

/// Most rounds of (SOC DP or exact moves, times LP).
const MAX_ROUNDS: usize = 8;
/// A round that gains less than this (relative) ends the polishing.
const MIN_GAIN: f64 = 1e-9;

/// Most steps of [`golden_section`]: they narrow the bracket by 0.618⁶⁰ ≈ 3·10⁻¹³ of its
/// width.
const GOLDEN_STEPS: usize = 60;

/// Golden-section search for the least of a convex `f` on `[lo, hi]`: [`GOLDEN_STEPS`]
/// steps, fewer once the bracket is within `rel_tol` (if any) of its upper end. Returns
/// the better of its last two points, (argument, value); the ends are not evaluated.
fn golden_section(
    f: impl Fn(f64) -> f64,
    (lo, hi): (f64, f64),
    rel_tol: Option<f64>,
) -> (f64, f64) {
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = (lo, hi);
    let (mut x1, mut x2) = (b - g * (b - a), a + g * (b - a));
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..GOLDEN_STEPS {
        if rel_tol.is_some_and(|tol| b - a <= tol * b) {
            break;
        }
        if f1 <= f2 {
            b = x2;
            (x2, f2) = (x1, f1);
            x1 = b - g * (b - a);
            f1 = f(x1);
        } else {
            a = x1;
            (x1, f1) = (x2, f2);
            x2 = a + g * (b - a);
            f2 = f(x2);
        }
    }
    if f1 <= f2 {
        (x1, f1)
    } else {
        (x2, f2)
    }
}

/// The exact objective of decisions from the request's initial SOC, with one reusable
/// simulation so that the search loops allocate nothing per row.
struct Exact<'a> {
    req: &'a PlanRequest,
    phys: &'a Physics,
    sim: Simulation,
    scratch: CycleScratch,
    /// Count the cycling per charge event (the MILP's surrogate, [`Count::PerEvent`])
    /// instead of by rainflow.
    per_event: bool,
    /// What a candidate is judged by.
    judging: Judging<'a>,
}

/// What polishing judges a candidate by: the exact objective under the physics its steps
/// work with, or J of the life aim (docs/model.md §3.5) while its steps work with J's
/// linear surrogate.
#[derive(Debug, Clone, Copy)]
pub enum Judging<'a> {
    /// The exact objective of the steps' own physics.
    Working,
    /// J under the paper's physics `phys` (with the whole horizon's calendar term).
    Life {
        /// The paper's physics at the robot's state.
        phys: &'a Physics,
        /// The life aim.
        aim: &'a LifeAim,
    },
}

impl<'a> Exact<'a> {
    fn new(req: &'a PlanRequest, phys: &'a Physics) -> Self {
        Self::counting(req, phys, Count::Rainflow, Judging::Working)
    }

    fn counting(
        req: &'a PlanRequest,
        phys: &'a Physics,
        count: Count,
        judging: Judging<'a>,
    ) -> Self {
        Self {
            req,
            phys,
            judging,
            per_event: count == Count::PerEvent,
            scratch: CycleScratch::default(),
            sim: Simulation {
                schedule: Vec::with_capacity(req.task_groups.len()),
                overrun_s: 0.0,
                duration_s: 0.0,
            },
        }
    }

    fn cost(&mut self, decisions: &[GroupDecision]) -> f64 {
        let (req, phys) = (self.req, self.phys);
        simulate_into(
            req,
            phys,
            req.vehicle.initial_soc,
            decisions,
            false,
            &mut self.sim,
        );
        if let Judging::Life { phys, aim } = self.judging {
            let o = exact_objective_with(req, phys, &self.sim, &mut self.scratch);
            let h = HorizonFade {
                cycle_ah: o.charge_ah,
                calendar_ah: o.calendar_ah,
            };
            return aim.breakdown(h, o.delay_ah).0.total_ah;
        }
        let objective = exact_objective_with(req, phys, &self.sim, &mut self.scratch);
        if self.per_event {
            objective.total_ah - objective.charge_ah + event_cycle_fade_ah(phys, &self.sim.schedule)
        } else {
            objective.total_ah
        }
    }
}

/// Which cycle count polishing minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Count {
    /// The cycles of the SOC path by rainflow: the exact objective (docs/model.md §5.3).
    Rainflow,
    /// Every charge event on its own swing: the MILP's surrogate. A plan polished on it is
    /// one more candidate for the exact objective to judge (`model::solve_within`): the
    /// chain steps find the refill-per-group plans that the rainflow landscape, with its
    /// kinks where cycles merge, hides from them.
    PerEvent,
}

/// A polishing step: what proposes candidates from the current decisions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Step {
    /// The SOC chain ([`chain::socs_dp`]): one candidate.
    Socs,
    /// The exact moves ([`moves::pair_moves`]): the improved plan, or the near misses.
    Moves,
    /// The times LP ([`TimesLp`]): one candidate.
    Times,
}

impl Step {
    /// The step's candidates, best first (none when it has nothing to offer).
    fn candidates(
        self,
        req: &PlanRequest,
        phys: &Physics,
        soc_lo: &[f64],
        times: &mut TimesLp,
        current: &[GroupDecision],
        stop: Stop,
    ) -> Vec<Vec<GroupDecision>> {
        match self {
            Step::Socs => chain::socs_dp(req, phys, soc_lo, current, stop)
                .into_iter()
                .collect(),
            Step::Moves => moves::pair_moves(req, phys, soc_lo, current, stop).unwrap_or_default(),
            Step::Times => times.solve(req, phys, current, stop).into_iter().collect(),
        }
    }
}

/// Whether and when [`polish`] runs the exact moves ([`moves::pair_moves`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Moves {
    /// The chain steps only.
    Off,
    /// The chain steps until they gain nothing, then the moves as the escape.
    Escape,
}

/// How [`polish`] polishes.
#[derive(Debug, Clone, Copy)]
pub struct How<'a> {
    /// Whether and when the exact moves run.
    pub moves: Moves,
    /// Which cycle count the steps minimise.
    pub count: Count,
    /// What a candidate is kept by (under [`Judging::Life`], the request must price the
    /// whole horizon's calendar aging).
    pub judging: Judging<'a>,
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

impl Polished {
    /// Decisions that no polishing ran on.
    pub fn unchanged(decisions: Vec<GroupDecision>) -> Self {
        Self {
            decisions,
            rounds: 0,
            improved: 0,
            cut_short: false,
        }
    }
}

/// Improves per-group decisions: rounds of the chain steps (SOCs, times) until one gains
/// nothing, then one round of the exact moves (moves, times) and, if it gained, the chain
/// steps again, until a round gains nothing, [`MAX_ROUNDS`] have run, or `stop` passes.
/// `how` says whether the moves run, which count the steps minimise and what a candidate
/// is kept by ([`How`]).
pub fn polish(
    req: &PlanRequest,
    phys: &Physics,
    soc_lo: &[f64],
    decisions: Vec<GroupDecision>,
    stop: Stop,
    how: How,
) -> Polished {
    let How {
        moves,
        count,
        judging,
    } = how;
    let mut exact = Exact::counting(req, phys, count, judging);
    let mut times = TimesLp::new(req, phys);
    let mut best = decisions;
    let mut best_obj = exact.cost(&best);
    let mut out = Polished {
        decisions: Vec::new(),
        rounds: 0,
        improved: 0,
        cut_short: false,
    };
    // The chain steps until they gain nothing, then the exact moves as the escape: they
    // cost O(N²) evaluations, so they run only where the cheap steps are stuck.
    let (mut escape, mut escaped) = (false, false);
    for _ in 0..MAX_ROUNDS {
        let before = best_obj;
        if stop.reached() {
            out.cut_short = true;
            break;
        }
        out.rounds += 1;
        // Each step's candidates, and whether a candidate that the exact count rejects is
        // tried again at its best times (the times step).
        let steps: [(Step, bool); 2] = if escape {
            [(Step::Moves, true), (Step::Times, false)]
        } else {
            [(Step::Socs, true), (Step::Times, false)]
        };
        for (step, refit_rejected) in steps {
            if stop.reached() {
                out.cut_short = true;
                break;
            }
            for candidate in step.candidates(req, phys, soc_lo, &mut times, &best, stop) {
                if candidate == best {
                    // The step's own fixed point: nothing to cost, nothing to refit.
                    continue;
                }
                let obj = exact.cost(&candidate);
                if obj < best_obj - MIN_GAIN * best_obj.abs() {
                    best = candidate;
                    best_obj = obj;
                    out.improved += 1;
                    break;
                }
                if !refit_rejected || stop.reached() {
                    continue;
                }
                // The candidate's target SOCs may still win at their best times, unless a
                // lower bound on what they cost at any times says they cannot (N = 5: 104
                // of 112 refits of the bench plan; the bound is of the rainflow count).
                let threshold = best_obj - MIN_GAIN * best_obj.abs();
                // (The bound is of the steps' own objective: under the life aim, whose
                // J lies below its linear surrogate, it bounds nothing, and every
                // candidate is refitted.)
                let bound = match (count, judging) {
                    (Count::Rainflow, Judging::Working) => {
                        times.refit_bound(req, phys, &exact.sim, obj)
                    }
                    _ => None,
                };
                if bound.is_some_and(|b| b >= threshold) {
                    continue;
                }
                if let Some(refit) = times.solve(req, phys, &candidate, stop) {
                    let obj = exact.cost(&refit);
                    if obj < best_obj - MIN_GAIN * best_obj.abs() {
                        best = refit;
                        best_obj = obj;
                        out.improved += 1;
                        break;
                    }
                }
            }
        }
        let gained = best_obj < before - MIN_GAIN * before.abs();
        if out.cut_short || (escape && !gained) || (!gained && (moves == Moves::Off || escaped)) {
            break;
        }
        // After an escape that gained, the chain steps again; after a chain round that
        // gained nothing, the escape: as often as it gains on a short plan, once on a
        // long one (its O(N²) evaluations).
        escaped |= escape && req.task_groups.len() > SHORT_PLAN;
        escape = !escape && !gained;
    }
    out.decisions = best;
    out
}
