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
//!   (exact up to the tangent planes of the C-rate perspective).
//!
//! A candidate is kept only when its simulated exact objective is lower, so polishing
//! never returns a plan worse than the one it was given.
//!
//! Polishing works against a stop time (the solve's deadline, docs/model.md §10): the
//! DP checks it after every group, the moves after every group pair's sweep, and the LP
//! gets what is left of it as HiGHS's time limit. A step that the stop time cuts short
//! yields what it had found, and the best plan so far is returned.

use good_lp::{variable, Expression, ProblemVariables, Solution};
use highs::{HighsModelStatus, HighsSolutionStatus};

use super::budget::Budget;
use super::degradation::Physics;
use std::time::Instant;

use super::lp::{highs_model, perspective_cuts, seconds_until, tangent_points, Columns};
use super::simulate::{
    cycles_fade_at_1c_ah, event_cycle_fade_ah, exact_objective_with, simulate, simulate_into,
    CycleScratch, GroupDecision, Simulation, NO_CHARGE_SOC,
};
use super::types::{CalendarForm, PlanRequest};

/// Most rounds of (SOC DP or exact moves, times LP).
const MAX_ROUNDS: usize = 8;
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

/// Steps δ of the pattern search of [`pair_moves`], in SOC, largest first: every one for
/// plans of at most [`SHORT_PLAN`] groups, the last [`LONG_PLAN_STEPS`] for longer ones.
const MOVE_STEPS: [f64; 8] = [0.16, 0.08, 0.04, 0.02, 0.01, 0.005, 0.0025, 0.001];
/// Steps of a plan longer than [`SHORT_PLAN`] groups, where every sweep costs O(N²).
const LONG_PLAN_STEPS: [f64; 3] = [0.04, 0.01, 0.0025];
/// Plans of at most this many groups try a move over every pair of groups, at every step
/// of [`MOVE_STEPS`], in every escape round.
pub const SHORT_PLAN: usize = 8;
/// Most groups a move of a longer plan spans (j − i). On the bench's N = 50 and 200
/// plans of both calendar forms, 4 finds the same plans as 8 in half the time (2 does
/// not; docs/performance.md).
const LONG_PLAN_SPAN: usize = 4;
/// Most sweeps over the pairs at one step δ.
const MOVE_SWEEPS: usize = 2;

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
}

impl<'a> Exact<'a> {
    fn new(req: &'a PlanRequest, phys: &'a Physics) -> Self {
        Self::counting(req, phys, Count::Rainflow)
    }

    fn counting(req: &'a PlanRequest, phys: &'a Physics, count: Count) -> Self {
        Self {
            req,
            phys,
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

/// One polishing step: candidates from the current decisions, best first, or `None`.
type Step =
    fn(&PlanRequest, &Physics, &[f64], &[GroupDecision], Stop) -> Option<Vec<Vec<GroupDecision>>>;

/// [`socs_dp`] as a [`Step`].
fn socs_only(
    req: &PlanRequest,
    phys: &Physics,
    soc_lo: &[f64],
    current: &[GroupDecision],
    stop: Stop,
) -> Option<Vec<Vec<GroupDecision>>> {
    socs_dp(req, phys, soc_lo, current, stop).map(|c| vec![c])
}

/// [`times_lp`] as a [`Step`].
fn times_only(
    req: &PlanRequest,
    phys: &Physics,
    soc_lo: &[f64],
    current: &[GroupDecision],
    stop: Stop,
) -> Option<Vec<Vec<GroupDecision>>> {
    times_lp(req, phys, soc_lo, current, stop).map(|c| vec![c])
}

/// Whether and when [`polish`] runs the exact moves ([`pair_moves`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Moves {
    /// The chain steps only.
    Off,
    /// The chain steps until they gain nothing, then the moves as the escape.
    Escape,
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
/// `moves` says whether the moves run, and whether before the chain steps ([`Moves`]).
pub fn polish(
    req: &PlanRequest,
    phys: &Physics,
    soc_lo: &[f64],
    decisions: Vec<GroupDecision>,
    stop: Stop,
    moves: Moves,
    count: Count,
) -> Polished {
    let mut exact = Exact::counting(req, phys, count);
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
            [(pair_moves, true), (times_only, false)]
        } else {
            [(socs_only, true), (times_only, false)]
        };
        for (step, refit_rejected) in steps {
            if stop.reached() {
                out.cut_short = true;
                break;
            }
            for candidate in step(req, phys, soc_lo, &best, stop).unwrap_or_default() {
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
                // The candidate's target SOCs may still win at their best times.
                if let Some(refit) = times_lp(req, phys, soc_lo, &candidate, stop) {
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

/// Solves an LP; `None` when HiGHS does not end optimal.
fn solve_lp(
    vars: ProblemVariables,
    objective: &Expression,
    rows: Vec<good_lp::Constraint>,
    read: impl FnOnce(&Columns) -> Vec<GroupDecision>,
    stop: Stop,
) -> Option<Vec<GroupDecision>> {
    let (mut model, index) =
        highs_model(vars, objective, rows, seconds_until(stop.at), 0.0).ok()?;
    // These LPs are banded and small per group: presolve costs more than it saves (N = 200:
    // 44 ms an LP with it, 17 ms without, the same optimum; docs/performance.md).
    model.try_set_option("presolve", "off").ok()?;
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

/// The target SOCs fixed: the exact LP in drive, charge, idle and delay times. The SOC
/// path is fixed, so the rainflow cycles are, and every charge costs the same C_rf/Q per
/// unit at 1 C.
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
    // The targets fixed, so is the SOC path and its rainflow count: every charge is priced
    // at the cycles' cost per unit charged, C_rf/Q (docs/model.md §3.1: F̄ weighs each
    // charge's C-rate factor by its q), and Σ_i (C_rf/Q)·q_i·F(c_i) is the exact charge term.
    let fixed = simulate(req, phys, v.initial_soc, current);
    let charged: f64 = fixed
        .schedule
        .iter()
        .filter(|e| e.c_rate.is_some())
        .map(|e| e.soc_after_charge - e.soc_after_tasks)
        .sum();
    let per_unit = if charged > 0.0 {
        cycles_fade_at_1c_ah(phys, &fixed.schedule, &mut CycleScratch::default()) / charged
    } else {
        0.0
    };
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
            let k = per_unit;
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

/// The exact step: a pattern search over moves of charge between two groups i < j. A
/// move raises (or lowers) S̄_i … S̄_{j−1} by δ: group i charges δ more, group j δ less
/// (j = N: the plan ends δ higher), and the levels between shift. Speeds are kept, and the
/// C-rates of groups i and j either kept or set to keep their charge times (the times step
/// re-fits them all after). Every candidate within the SOC bounds is costed
/// on the exact objective, and the first that lowers it is taken; δ shrinks when a sweep
/// over every pair finds nothing. Returns the improved plan, or, when no move helped at
/// the old times, the closest moves ([`NearMisses`]), for the times step to refit.
fn pair_moves(
    req: &PlanRequest,
    phys: &Physics,
    soc_lo: &[f64],
    current: &[GroupDecision],
    stop: Stop,
) -> Option<Vec<Vec<GroupDecision>>> {
    let n = current.len();
    let v = &req.vehicle;
    let s_max = v.max_soc;
    let span = if n > SHORT_PLAN { LONG_PLAN_SPAN } else { n };
    let mut exact = Exact::new(req, phys);
    let mut best = current.to_vec();
    let mut best_obj = exact.cost(&best);
    let mut improved = false;
    let mut near_misses = NearMisses::default();
    let mut candidate = best.clone();
    // S̄_{k−1}, with S̄_{−1} = S_0, and the least S̄_k that charges nothing at k.
    let before = |d: &[GroupDecision], k: usize| {
        if k == 0 {
            req.vehicle.initial_soc
        } else {
            d[k - 1].target_soc
        }
    };
    let steps: &[f64] = if n > SHORT_PLAN {
        &LONG_PLAN_STEPS
    } else {
        &MOVE_STEPS
    };
    for &delta in steps {
        let mut found = true;
        for _ in 0..MOVE_SWEEPS {
            if !found {
                break;
            }
            found = false;
            for i in 0..n {
                if stop.reached() {
                    return improved.then_some(vec![best]);
                }
                for j in i + 1..=(i + span).min(n) {
                    for step in [delta, -delta] {
                        candidate.copy_from_slice(&best);
                        let mut ok = true;
                        for (k, d) in candidate.iter_mut().enumerate().take(j).skip(i) {
                            d.target_soc += step;
                            ok &=
                                d.target_soc >= soc_lo[k] - 1e-12 && d.target_soc <= s_max + 1e-12;
                        }
                        // No group may charge less than nothing.
                        ok &= candidate[i].target_soc
                            >= before(&candidate, i) - phys.delta_soc[i] - 1e-12;
                        if j < n {
                            ok &= candidate[j].target_soc
                                >= before(&candidate, j) - phys.delta_soc[j] - 1e-12;
                        }
                        if !ok {
                            continue;
                        }
                        // Two variants: the C-rates kept (the charge times change), and the
                        // charge times kept where the C-rate bounds allow (the C-rates change),
                        // so that a move in a full window need not make the next group late.
                        for keep_times in [false, true] {
                            if keep_times {
                                let mut changed = false;
                                for k in [i, j] {
                                    let Some(old) = best.get(k) else { continue };
                                    let q_old =
                                        old.target_soc - before(&best, k) + phys.delta_soc[k];
                                    let q_new = candidate[k].target_soc - before(&candidate, k)
                                        + phys.delta_soc[k];
                                    if q_old > NO_CHARGE_SOC && q_new > NO_CHARGE_SOC {
                                        let c = (old.c_rate * q_new / q_old)
                                            .clamp(v.c_rate.min, v.c_rate.max);
                                        changed |= c != candidate[k].c_rate;
                                        candidate[k].c_rate = c;
                                    }
                                }
                                if !changed {
                                    // The same candidate as with the C-rates kept.
                                    continue;
                                }
                            }
                            let obj = exact.cost(&candidate);
                            if obj < best_obj - MIN_GAIN * best_obj.abs() {
                                best.copy_from_slice(&candidate);
                                best_obj = obj;
                                improved = true;
                                found = true;
                                break;
                            }
                            if !improved {
                                let first = if n > SHORT_PLAN { 0 } else { i };
                                near_misses.offer((step, first), obj, &candidate);
                            }
                        }
                    }
                }
            }
        }
    }
    if improved {
        Some(vec![best])
    } else {
        Some(near_misses.into_candidates()).filter(|c| !c.is_empty())
    }
}

/// The move of each step ±δ (and, on a short plan, each first group i) that came closest
/// to the current plan without beating it at its old times: at its best times (the times
/// step) it may (a move in a full window, or into another basin of the rainflow count), so
/// the large steps get their refit too. Kept in the order first offered: largest δ first.
/// (Keyed by ±δ alone, a brute-force instance of N = 3 ended 11.7 % above the optimum,
/// where the move it needed was the near miss of its first group.)
#[derive(Default)]
struct NearMisses(Vec<((u64, usize), f64, Vec<GroupDecision>)>);

impl NearMisses {
    fn offer(&mut self, key: (f64, usize), obj: f64, candidate: &[GroupDecision]) {
        let key = (key.0.to_bits(), key.1);
        match self.0.iter_mut().find(|m| m.0 == key) {
            Some(m) if obj < m.1 => {
                m.1 = obj;
                m.2 = candidate.to_vec();
            }
            Some(_) => {}
            None => self.0.push((key, obj, candidate.to_vec())),
        }
    }

    fn into_candidates(self) -> Vec<Vec<GroupDecision>> {
        self.0.into_iter().map(|(_, _, c)| c).collect()
    }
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
    let (factor_lo, factor_hi) = (phys.c_rate_factor(c_lo), phys.c_rate_factor(c_hi));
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
                        // The bounds are the common case (a charge at the slowest C-rate
                        // that fits, or the fastest): their factors are computed once.
                        let factor = if c == c_lo {
                            factor_lo
                        } else if c == c_hi {
                            factor_hi
                        } else {
                            phys.c_rate_factor(c)
                        };
                        k * q * factor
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
    // The horizon repeats, so a plan that ends below S_0 rises back to it before the next
    // repeat (docs/model.md §3.1): priced here as one more event, so that the chain sees
    // what ending low costs.
    let closing = |end: f64| {
        let start = v.initial_soc;
        if end < start {
            phys.swing_coefficient(end, start) * (start - end)
        } else {
            0.0
        }
    };
    let (mut at, _) = layers[n - 1]
        .iter()
        .enumerate()
        .filter(|(_, st)| st.cost.is_finite())
        .min_by(|a, b| (a.1.cost + closing(a.1.soc)).total_cmp(&(b.1.cost + closing(b.1.soc))))?;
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
