//! The shifts' clock (docs/fleet.md §9, "The service"): every replica ticks every active
//! shift twice a second. A tick takes the shift's row lock (another replica's tick
//! skips it), reads its robots and the revision in flight in that transaction, runs the
//! pure shift machine ([`ShiftState::tick`]) and carries out what it decides; so a
//! shift is revised once per trigger, whichever replica hears the robots, and a crash
//! between ticks loses nothing (the state and the queued revision are one commit).

use std::sync::Arc;
use std::time::Duration;

use chrono::{DateTime, Utc};
use tokio::sync::{watch, Notify};
use tracing::warn;

use crate::model::robot::why_not;
use crate::model::shift::{LiveRobot, Observed, Outcome, ShiftDoc, ShiftState, Step};
use crate::store::{Lock, PlanOutcome, ShiftContext, Store};

/// How often each active shift is ticked.
pub const TICK: Duration = Duration::from_millis(500);

/// Shift seconds of `at`, for a shift whose second 0 is `starts_at`.
pub fn shift_seconds(starts_at: DateTime<Utc>, at: DateTime<Utc>) -> f64 {
    (at - starts_at).num_microseconds().unwrap_or(i64::MAX) as f64 / 1e6
}

/// The shift's robots, live, as its machine reads them at `context.now` (a robot
/// with no row or no state is not usable; states older than `stale_after_s` are stale).
pub fn live_robots(
    doc: &ShiftDoc,
    starts_at: DateTime<Utc>,
    context: &ShiftContext,
    stale_after_s: f64,
) -> Vec<LiveRobot> {
    doc.request
        .robots
        .iter()
        .zip(&context.robots)
        .map(|(robot, record)| {
            let fallback = robot
                .degradation
                .as_ref()
                .unwrap_or(&doc.request.degradation);
            let state = record.as_ref().and_then(|r| r.state.as_ref());
            let usable = record.as_ref().is_some_and(|r| {
                why_not(&r.condition(fallback), context.now, stale_after_s).is_none()
            });
            LiveRobot {
                id: robot.id.clone(),
                usable: usable && state.is_some(),
                soc: state.map_or(robot.vehicle.initial_soc, |s| s.reading.soc),
                observed_s: state.map_or(f64::NEG_INFINITY, |s| {
                    shift_seconds(starts_at, s.reading.observed_at)
                }),
            }
        })
        .collect()
}

/// One tick of shift `id` at the store's now: its steps; `None` when it does not exist
/// or another replica is ticking it. Wakes this replica's workers when a revision was
/// queued.
pub async fn tick(
    store: &Store,
    wake: &Notify,
    id: &str,
    stale_after_s: f64,
) -> crate::store::Result<Option<Vec<Step>>> {
    let steps = store
        .with_shift(id, Lock::Skip, |doc, state, context| {
            step(doc, state, context, stale_after_s)
        })
        .await?;
    if let Some(steps) = &steps {
        wake_for(wake, steps);
    }
    Ok(steps)
}

/// Wakes a worker when `steps` queued a revision's fleet plan.
pub fn wake_for(wake: &Notify, steps: &[Step]) {
    if steps.iter().any(|s| matches!(s, Step::Plan { .. })) {
        wake.notify_one();
    }
}

/// The machine's tick with what `context` read (the change [`tick`] makes; a request's
/// change runs it first, so that it acts on the shift as it is now).
pub fn step(
    doc: &mut ShiftDoc,
    state: &mut ShiftState,
    context: &ShiftContext,
    stale_after_s: f64,
) -> Vec<Step> {
    let starts_at = context.starts_at;
    let robots = live_robots(doc, starts_at, context, stale_after_s);
    let outcome = match &context.outcome {
        Some(PlanOutcome::Succeeded(result)) => Some(Outcome::Succeeded(&result.plan)),
        Some(PlanOutcome::Failed(why)) => Some(Outcome::Failed(why)),
        None => None,
    };
    state.tick(
        doc,
        Observed {
            now_s: shift_seconds(starts_at, context.now),
            robots: &robots,
            outcome,
        },
    )
}

/// One tick of every active shift.
async fn tick_all(store: &Store, wake: &Notify, stale_after_s: f64) -> crate::store::Result<()> {
    for id in store.active_shifts().await? {
        tick(store, wake, &id, stale_after_s).await?;
    }
    Ok(())
}

/// Ticks every active shift every [`TICK`] until `shutdown`.
pub async fn tick_loop(
    store: Store,
    wake: Arc<Notify>,
    stale_after_s: f64,
    mut shutdown: watch::Receiver<bool>,
) {
    let mut every = tokio::time::interval(TICK);
    every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut failing = false;
    loop {
        tokio::select! {
            _ = every.tick() => {}
            _ = shutdown.changed() => return,
        }
        if *shutdown.borrow() {
            return;
        }
        let result = tick_all(&store, &wake, stale_after_s).await;
        match result {
            Ok(()) => failing = false,
            Err(e) => {
                if !failing {
                    warn!(error = %e, "shift tick failed; retrying quietly until it works");
                }
                failing = true;
            }
        }
    }
}
