//! Fleet plans (docs/fleet.md): several robots with their own batteries, shared
//! chargers, one plan. A pure function, as [`crate::model::solve`] is: a normalised
//! fleet request in, a fleet result out.
//!
//! - `request.rs`, `result.rs`: the types of `POST /fleet-plans` and its result;
//! - `validate.rs`: docs/fleet.md §5, with field paths;
//! - `robots.rs`: each robot's physics, and its one-robot just-in-time plan of a set of
//!   groups by the existing engine;
//! - `items.rs`: what a robot's time line is made of (items it means to do, segments),
//!   and the fast hasher of the searches' memo keys;
//! - `timeline.rs`: items booked onto the chargers, and the segments that result;
//! - `cost.rs`: the exact cost of §3;
//! - `rules.rs`: the dispatcher and threshold comparisons of §4;
//! - `lean.rs`, `search.rs`: the assignment search with a charger per robot;
//! - `orders.rs`: the places a group may take in a robot's serving order;
//! - `improve.rs`: the search on the real chargers;
//! - `searches.rs`: the two searches (own C-rates, fast charging), on two threads where
//!   two cores are free;
//! - `pool.rs`: a step's one-robot solves on two threads;
//! - `warm.rs`: the warm start, an earlier plan the search starts from;
//! - `engine.rs`: the engine's internal inputs (energy factors, a work limit);
//! - `bound/`: the proven lower bound of the objective, and the status it decides.

pub mod bound;
pub mod charges;
pub mod cost;
pub mod engine;
pub mod improve;
pub mod items;
pub mod lean;
pub mod orders;
mod pool;
pub mod request;
pub mod result;
pub mod robots;
pub mod rules;
pub mod search;
mod searches;
pub mod timeline;
pub mod validate;
pub mod warm;

pub use request::*;
pub use result::*;

use std::time::{Duration, Instant};

use crate::model::budget::{Budget, Observer};
use crate::model::types::{SolvePhase, SolverStatus, StoppedBy};
use cost::{savings, Costed};
use engine::{EngineOptions, Work};
use robots::RobotCtx;

/// Solves a normalised fleet request (see [`FleetRequest::normalized`]) within
/// `solver.time_limit_s`.
pub fn solve_fleet(req: &FleetRequest) -> FleetResult {
    let budget = Budget::unobserved(req.solver.time_limit_s, req.task_groups.len());
    solve_fleet_within(req, &budget)
}

/// [`solve_fleet`], telling `observer` where the solve is as it goes.
pub fn solve_fleet_observed(req: &FleetRequest, observer: Observer) -> FleetResult {
    let budget = Budget::new(req.solver.time_limit_s, req.task_groups.len(), observer);
    solve_fleet_within(req, &budget)
}

/// Solves a normalised fleet request within `budget`. Every request that passed
/// validation has a plan (docs/fleet.md §5): at worst a comparison's.
pub fn solve_fleet_within(req: &FleetRequest, budget: &Budget) -> FleetResult {
    solve_fleet_engine(req, budget, &EngineOptions::default()).0
}

/// Solves a normalised fleet request with the engine's internal inputs: under
/// `opts.max_moves` with no wall-time deadline (the plan is the machine's no more), else
/// within `solver.time_limit_s`.
pub fn solve_fleet_with(req: &FleetRequest, opts: &EngineOptions) -> (FleetResult, u64) {
    let limit_s = match opts.max_moves {
        Some(_) => f64::INFINITY,
        None => req.solver.time_limit_s,
    };
    let budget = Budget::unobserved(limit_s, req.task_groups.len());
    solve_fleet_engine(req, &budget, opts)
}

/// [`solve_fleet_within`] with the engine's internal inputs ([`EngineOptions`]): its
/// energy factors, and its work limit beside `budget`. A search cut by the work limit
/// is reported as one cut by the time limit. Returns the result and the moves tried.
pub fn solve_fleet_engine(
    req: &FleetRequest,
    budget: &Budget,
    opts: &EngineOptions,
) -> (FleetResult, u64) {
    let work = Work::new(opts.max_moves);
    budget.enter(SolvePhase::Building);
    let mut ctxs = RobotCtx::all_with(req, opts.energy_factors.as_deref());
    let dispatched = rules::dispatcher(req, &ctxs);
    RobotCtx::attach_judges(req, &mut ctxs, &dispatched);
    let dispatcher = Costed::new(req, &ctxs, dispatched);
    let threshold = Costed::new(req, &ctxs, rules::threshold(req, &ctxs));
    budget.enter(SolvePhase::Solving);
    // The searches work until the deadline less what the post-processing of their plan
    // takes (costing it and its comparisons with their lives, the schedules, the bound).
    let search = Budget::until(
        budget.started(),
        Some(search_deadline(req, budget)),
        req.task_groups.len(),
        budget,
    );
    let searched = searches::run(
        req,
        &ctxs,
        (budget, &search, &work),
        [&dispatcher, &threshold],
        opts.max_moves.is_none(),
    );
    let searches::Searched {
        assigned,
        planned,
        unaware,
        improved,
        cut: cut_by_search,
        fast_solves,
        fast_moves,
        bound,
    } = searched;
    budget.enter(SolvePhase::Estimating);
    // Never worse than a comparison: each is a feasible plan, the first of equals wins.
    let plan = [&unaware, &dispatcher, &threshold]
        .into_iter()
        .fold(&improved, |best, c| {
            if c.total_ah() < best.total_ah() {
                c
            } else {
                best
            }
        });
    let mut plan_view = plan.schedule(req, &ctxs);
    let lives = plan.lives_by_model(req, &ctxs, &dispatcher);
    for (robot, life) in plan_view.robots.iter_mut().zip(lives) {
        robot.life_by_model = life;
    }
    let comparisons = Comparisons {
        dispatcher: dispatcher.schedule(req, &ctxs),
        charger_unaware: ChargerUnaware {
            schedule: unaware.schedule(req, &ctxs),
            planned_robots: planned.robot_plans(req, &ctxs),
        },
        threshold: threshold.schedule(req, &ctxs),
    };
    let savings = FleetSavingsSet {
        dispatcher: savings(&plan_view, &comparisons.dispatcher),
        charger_unaware: savings(&plan_view, &comparisons.charger_unaware.schedule),
        threshold: savings(&plan_view, &comparisons.threshold),
    };
    let cut_short = assigned.cut_short || cut_by_search;
    // Made beside the first search where the fast-charging search left it the room
    // (`searches.rs`), else now, aimed at the plan's delay.
    let bound = bound.or_else(|| {
        bound::lower_bound(
            req,
            &ctxs,
            (plan.delay_s(), plan.total_ah()),
            budget.deadline(),
        )
    });
    let objective_ah = plan.total_ah();
    let gap = bound.map(|b| bound::relative_gap(objective_ah, b.total_ah));
    let result = FleetResult {
        solver: FleetSolverStats {
            status: match gap {
                Some(g) if g <= bound::OPTIMAL_GAP => SolverStatus::Optimal,
                _ => SolverStatus::Feasible,
            },
            objective_ah,
            best_bound_ah: bound.map(|b| b.total_ah),
            gap,
            total_ms: budget.started().elapsed().as_secs_f64() * 1e3,
            stopped_by: match (cut_short, assigned.method) {
                (true, _) => StoppedBy::TimeLimit,
                (false, "exhaustive") => StoppedBy::Exhaustive,
                (false, _) => StoppedBy::LocalOptimum,
            },
            method: assigned.method.to_string(),
            robot_solves: assigned.robot_solves + fast_solves,
        },
        plan: plan_view,
        comparisons,
        savings,
    };
    (result, work.done() + fast_moves)
}

/// What the post-processing of a fleet plan is given, per robot and per group: it
/// took about 3.5 ms a robot at K = 100, N = 1 000 (docs/fleet.md §8), and 1.2 ms at
/// K = 10, N = 100; this is about 1.5 times that.
pub const POST_PROCESSING_PER_ITEM: Duration = Duration::from_micros(500);

/// When the searches must stop: the deadline less [`POST_PROCESSING_PER_ITEM`] per
/// robot and group, and at least half the time limit after the start.
fn search_deadline(req: &FleetRequest, budget: &Budget) -> Instant {
    let items = (req.robots.len() + req.task_groups.len()) as u32;
    let limit = budget
        .deadline()
        .saturating_duration_since(budget.started());
    let reserve = (POST_PROCESSING_PER_ITEM * items).min(limit / 2);
    budget.deadline() - reserve
}

/// Most rounds of the charger-aware moves and charging ahead, while a round gains.
pub const CHARGE_ROUNDS: usize = 4;

/// Moves scored by the one-robot engine in step 3, per robot of the fleet.
pub const ENGINE_MOVES_PER_ROBOT: usize = 3;

/// Step 3 of the method (docs/fleet.md): the best of the charger-free plan laid out
/// latest-fit and the comparisons, relocations on the real chargers, then each robot's
/// engine plan of its final groups tried in its place. Returns the plan and whether
/// the deadline cut the search.
pub(super) fn improve_on_chargers(
    req: &FleetRequest,
    ctxs: &[RobotCtx],
    (budget, work): (&Budget, &Work),
    assigned: &search::Assigned,
    others: [&Costed; 3],
) -> (Costed, bool) {
    use improve::Candidate;
    let mut start = Candidate::of(req, ctxs, assigned.items.clone());
    for other in others {
        let c = Candidate::from_lines(req, ctxs, &other.lines);
        if c.costed.total_ah() < start.costed.total_ah() {
            start = c;
        }
    }
    let searched = improve::assignment_of(&assigned.items);
    // A warm start's robots whose plans did not change need no new moves: those of a
    // comparison the search starts from instead did (unless they serve the same groups).
    let dirty = assigned.dirty.as_ref().map(|d| {
        let start_groups = improve::assignment(&start);
        (0..ctxs.len())
            .map(|k| d[k] || start_groups[k] != searched[k])
            .collect::<Vec<bool>>()
    });
    // From a warm start the relocations on lean plans are skipped, as the lean passes
    // of step 1 are: the moves at the final plan's fidelity start from the robots it
    // changed.
    let (relocated, cut) = match &dirty {
        Some(_) => (start, false),
        None => {
            let stop = (budget.share_from_now(0.7), work.share_from_now(0.7));
            improve::relocate(req, ctxs, start, (budget, work), stop)
        }
    };
    let groups = improve::assignment(&relocated);
    // The robots the relocations changed, solved on two threads (`pool.rs`); step 1
    // solved the others' groups in their order already.
    let changed: Vec<usize> = (0..ctxs.len())
        .filter(|&k| groups[k] != searched[k])
        .collect();
    let mut solved = pool::solve_each(budget, changed.len(), |j, budget| {
        let (k, list) = (changed[j], &groups[changed[j]]);
        let left = budget
            .work_deadline()
            .saturating_duration_since(Instant::now());
        let until = Instant::now() + left / (ctxs.len() - k) as u32;
        let sub = Budget::until(Instant::now(), Some(until), list.len(), budget);
        if list.is_empty() || budget.passed(budget.work_deadline()) {
            None
        } else {
            robots::solve_robot(req, &ctxs[k], list, &sub)
        }
    })
    .into_iter();
    let alternatives: Vec<Vec<Vec<timeline::Item>>> = (0..ctxs.len())
        .map(|k| {
            if changed.contains(&k) {
                solved.next().flatten().into_iter().collect()
            } else {
                vec![assigned.items[k].clone()]
            }
        })
        .collect();
    let best = improve::swap_in(req, ctxs, relocated, &alternatives);
    let moved = dirty
        .as_ref()
        .map_or(ctxs.len(), |d| d.iter().filter(|&&x| x).count());
    let tries = ENGINE_MOVES_PER_ROBOT * moved;
    let (best, _, cut_moves) =
        improve::engine_moves(req, ctxs, best, tries, (budget, work), dirty.as_deref());
    let stop = budget.work_deadline();
    let (mut best, mut cut_charges) = (best, false);
    for _ in 0..CHARGE_ROUNDS {
        let before = best.costed.total_ah();
        let (b, c1) = charges::charge_moves(req, ctxs, best, (stop, work), dirty.as_deref());
        let (b, c2) = charges::charge_ahead(req, ctxs, b, (stop, work), dirty.as_deref());
        best = b;
        cut_charges = c1 || c2;
        if cut_charges || !cost::improves(best.costed.total_ah(), before) {
            break;
        }
    }
    let cut = cut || cut_moves || cut_charges;
    // The trials were scored without the life projection: the plan kept is costed.
    (Costed::new(req, ctxs, best.costed.lines), cut)
}
