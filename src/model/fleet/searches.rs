//! The two searches of a fleet solve (docs/fleet.md §6, steps 1–3 and "Fast charging"): at
//! the robots' own C-rates, and again with every robot's lowest C-rate raised to the fastest
//! its chargers give; the cheaper plan is kept.
//!
//! Where the machine has two cores and the solve is limited by time (not by a count of
//! moves, which must give the same plan on any machine), the second search runs on a thread
//! of its own beside the first, until the same deadline. It needs one thing of the first:
//! the charger-unaware plan (the first search's step 1 laid out), which both start their
//! step 3 from; it gets it over a channel. Else the second runs after the first, in the time
//! the first left. Where neither search is cut by the deadline, both ways give the same
//! plan, bit for bit.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use super::bound::{self, FleetBound};
use super::cost::Costed;
use super::engine::Work;
use super::pool::{self, Abandon, StopOnDrop};
use super::robots::RobotCtx;
use super::search::{self, Assigned};
use super::timeline::{lay_out, Booking};
use super::{improve_on_chargers, warm, FleetRequest};
use crate::model::budget::Budget;
use crate::model::types::SolvePhase;

/// What the searches give the rest of the solve.
pub(super) struct Searched {
    /// The first search's step 1.
    pub assigned: Assigned,
    /// Step 1's plan laid out with a charger per robot (the charger-unaware comparison's
    /// robots' own plans).
    pub planned: Costed,
    /// Step 1's plan laid out on the real chargers, each charge at the back of the queue:
    /// the charger-unaware comparison.
    pub unaware: Costed,
    /// The cheaper of the two searches' plans.
    pub improved: Costed,
    /// Whether the deadline cut either search.
    pub cut: bool,
    /// One-robot solves of the fast-charging search.
    pub fast_solves: u64,
    /// Moves the fast-charging search tried on its own counter (on a thread of its own).
    pub fast_moves: u64,
    /// The lower bound, where the fast-charging search ran on a thread of its own and
    /// left it the time ([`bound_beside`]); `None` otherwise (the solve makes it at the
    /// end), or where there is none (a fitted cell).
    pub bound: Option<FleetBound>,
}

/// Time the searches' deadline must leave for the lower bound to be made beside the
/// first search: the most its delay part may take.
const BOUND_ROOM: Duration = Duration::from_millis(
    (bound::MAX_DELAY_TIME.as_millis() + bound::energy::MAX_TIME.as_millis()) as u64,
);

/// The lower bound made on the fast-charging search's thread after its plan, aimed at
/// that plan's Σ delays + overruns, by the searches' deadline `until` (so that it never
/// eats the post-processing's reserve): `None` where less than [`BOUND_ROOM`] is left or
/// the solve is abandoned, and the solve makes the bound at the end, as it does where the
/// searches run one after the other.
fn bound_beside(
    req: &FleetRequest,
    ctxs: &[RobotCtx],
    plan: &Costed,
    budget: &Budget,
    until: Instant,
) -> Option<FleetBound> {
    let room = until.saturating_duration_since(Instant::now());
    if budget.abandoned() || room < BOUND_ROOM {
        return None;
    }
    bound::lower_bound(req, ctxs, (plan.delay_s(), plan.total_ah()), until)
}

/// The fast-charging search's plan (costed under the request's own contexts), whether the
/// deadline cut it, its one-robot solves, the moves it counted on a counter of its own,
/// and the bound made after it ([`bound_beside`]).
type Fast = (Costed, bool, u64, u64, Option<FleetBound>);

/// Runs both searches: on two threads when `by_time` (no work limit) and two cores are
/// there, else one after the other. The budgets are the solve's own (its phases and its
/// watcher), the searches' (their deadline) and the work counter; `comparisons` are the
/// dispatcher's and the threshold rule's plans.
pub(super) fn run(
    req: &FleetRequest,
    ctxs: &[RobotCtx],
    (budget, search, work): (&Budget, &Budget, &Work),
    comparisons: [&Costed; 2],
    by_time: bool,
) -> Searched {
    match fast_search(req, ctxs) {
        Some(fast) if by_time && pool::two_cores() => {
            side_by_side(req, ctxs, &fast, (budget, search, work), comparisons)
        }
        fast => {
            // A warm start with time lines searches in the variant its plan came from
            // (docs/fleet.md §6); one of orders alone, at the robots' own C-rates first.
            let variant = warm_variant(req, ctxs);
            let first = variant.as_deref().unwrap_or(ctxs);
            let (assigned, planned, unaware) = step_one(req, (first, ctxs), search, work);
            budget.enter(SolvePhase::Polishing);
            let [dispatcher, threshold] = comparisons;
            let others = [&unaware, dispatcher, threshold];
            let first = step_three(req, (first, ctxs), (search, work), &assigned, others);
            let fast = fast.and_then(|f| after(req, ctxs, &f, (search, work), others));
            combine((assigned, planned, unaware), first, fast)
        }
    }
}

/// Whether every robot charges at one rate anyway (its lowest C-rate is its chargers'
/// fastest): then the two variants are one.
fn fixed(ctxs: &[RobotCtx]) -> bool {
    ctxs.iter()
        .all(|c| c.template.vehicle.c_rate.min >= c.c_max)
}

/// The robots as the fast-charging search sees them: each one's c^L raised to c_max.
fn fast_contexts(ctxs: &[RobotCtx]) -> Vec<RobotCtx> {
    ctxs.iter()
        .map(|c| {
            let mut f = c.clone();
            f.template.vehicle.c_rate.min = c.c_max;
            f
        })
        .collect()
}

/// The contexts of the fast-charging search; `None` from a warm start with time lines
/// (its one search runs in its plan's variant, [`warm_variant`]), or where every robot
/// charges at one rate anyway. A warm start of serving orders alone
/// ([`warm::orders_only`]) re-solves its robots anyway, and is searched in both
/// variants, each from those orders, as a solve from scratch is.
fn fast_search(req: &FleetRequest, ctxs: &[RobotCtx]) -> Option<Vec<RobotCtx>> {
    let both = req.warm_start.is_none() || warm::orders_only(req, ctxs);
    (both && !fixed(ctxs)).then(|| fast_contexts(ctxs))
}

/// The contexts a warm start's one search runs in, where they are not `ctxs`: the fast
/// ones ([`fast_contexts`]) when its plan came from the fast-charging search
/// ([`warm::from_fast_charging`]): a plan warm-started from the fast search's plan keeps
/// charging fast where it re-plans (its plan is costed under `ctxs`, as the fast
/// search's is). `None` from scratch, from a slow plan, and where every robot charges at
/// one rate.
fn warm_variant(req: &FleetRequest, ctxs: &[RobotCtx]) -> Option<Vec<RobotCtx>> {
    (!fixed(ctxs) && warm::from_fast_charging(req, ctxs)).then(|| fast_contexts(ctxs))
}

/// Step 1 of the first search in the contexts `searched`, and its plan laid out with a
/// charger per robot and on the real chargers (the charger-unaware comparison), costed
/// under the request's own `ctxs`.
fn step_one(
    req: &FleetRequest,
    (searched, ctxs): (&[RobotCtx], &[RobotCtx]),
    search: &Budget,
    work: &Work,
) -> (Assigned, Costed, Costed) {
    let assigned = search::assign(req, searched, search, work);
    let fastest = search::fastest_charger(req);
    let private = lay_out(req, ctxs, &assigned.items, Booking::Private { fastest }).0;
    let planned = Costed::new(req, ctxs, private);
    let appended = lay_out(req, ctxs, &assigned.items, Booking::Append).0;
    let unaware = Costed::new(req, ctxs, appended);
    (assigned, planned, unaware)
}

/// The fast-charging search after the first, in the time it left: `None` when none is
/// left.
fn after(
    req: &FleetRequest,
    ctxs: &[RobotCtx],
    fast: &[RobotCtx],
    (search, work): (&Budget, &Work),
    others: [&Costed; 3],
) -> Option<Fast> {
    if search.passed(search.work_deadline()) || work.exhausted() {
        return None;
    }
    let assigned = search::assign(req, fast, search, work);
    let (plan, cut) = step_three(req, (fast, ctxs), (search, work), &assigned, others);
    Some((plan, cut, assigned.robot_solves, 0, None))
}

/// Step 3 (docs/fleet.md §6) in the contexts `searched`, from step 1's `assigned`: its
/// plan, costed under the request's own `ctxs` where `searched` are other contexts, and
/// whether the deadline cut it or step 1.
fn step_three(
    req: &FleetRequest,
    (searched, ctxs): (&[RobotCtx], &[RobotCtx]),
    budgets: (&Budget, &Work),
    assigned: &Assigned,
    others: [&Costed; 3],
) -> (Costed, bool) {
    let (plan, cut) = improve_on_chargers(req, searched, budgets, assigned, others);
    let plan = if std::ptr::eq(searched, ctxs) {
        plan
    } else {
        Costed::new(req, ctxs, plan.lines)
    };
    (plan, cut || assigned.cut_short)
}

/// Both searches at once, the fast-charging one on a thread of its own until the searches'
/// deadline. The solve's watcher is asked on this thread only (it need not be shared); when
/// it abandons the solve, the other thread is told.
fn side_by_side(
    req: &FleetRequest,
    ctxs: &[RobotCtx],
    fast: &[RobotCtx],
    (budget, search, work): (&Budget, &Budget, &Work),
    [dispatcher, threshold]: [&Costed; 2],
) -> Searched {
    let abandon = Abandon::default();
    let times = search.times();
    let until = search.deadline();
    let abandon = &abandon;
    std::thread::scope(|scope| {
        // Inside the scope, so that a panic of this thread drops the sender before the
        // scope waits for the other thread, whose `recv` then returns.
        let (send_unaware, unaware_sent) = mpsc::sync_channel::<Costed>(1);
        let (busy, done) = pool::working();
        let second = scope.spawn(move || -> Option<Fast> {
            let _busy = busy;
            let budget = times.watched_by(abandon);
            let work = Work::new(None);
            let assigned = search::assign(req, fast, &budget, &work);
            // None only when the first thread failed before sending: its panic goes on.
            let unaware = unaware_sent.recv().ok()?;
            let others = [&unaware, dispatcher, threshold];
            let (plan, cut) = step_three(req, (fast, ctxs), (&budget, &work), &assigned, others);
            let bound = bound_beside(req, ctxs, &plan, &budget, until);
            Some((plan, cut, assigned.robot_solves, work.done(), bound))
        });
        let stop_on_panic = StopOnDrop(abandon);
        let (assigned, planned, unaware) = step_one(req, (ctxs, ctxs), search, work);
        // The receiver is gone only if the second thread panicked, which `join` reports.
        let _ = send_unaware.send(unaware.clone());
        budget.enter(SolvePhase::Polishing);
        let others = [&unaware, dispatcher, threshold];
        let first = step_three(req, (ctxs, ctxs), (search, work), &assigned, others);
        pool::wait_for(&done, budget, abandon);
        drop(stop_on_panic);
        let fast = second
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        combine((assigned, planned, unaware), first, fast)
    })
}

/// The first search's results and the cheaper of the two plans (the first's on a tie).
fn combine(
    (assigned, planned, unaware): (Assigned, Costed, Costed),
    (improved, cut): (Costed, bool),
    fast: Option<Fast>,
) -> Searched {
    let (improved, cut, fast_solves, fast_moves, bound) = match fast {
        Some((f, c, solves, moves, bound)) if f.total_ah() < improved.total_ah() => {
            (f, cut || c, solves, moves, bound)
        }
        Some((_, c, solves, moves, bound)) => (improved, cut || c, solves, moves, bound),
        None => (improved, cut, 0, 0, None),
    };
    Searched {
        assigned,
        planned,
        unaware,
        improved,
        cut,
        fast_solves,
        fast_moves,
        bound,
    }
}
