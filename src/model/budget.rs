//! The one deadline of a solve and the progress it reports (docs/model.md §10, "Time
//! limit").
//!
//! The deadline is set when the solve starts, at `solver.time_limit_s` (after the
//! service's clamp), and every phase works against what is left of it. The shares are
//! points in time, so a phase that ends early leaves its time to the next one:
//!
//! - the exact post-processing of one plan (simulation, estimate, baseline) is set aside
//!   from the start: [`Budget::reserve`], a few ms plus 1 µs per group, ten times what it
//!   was measured to take (1.7 ms at N = 10 000);
//! - polishing the warm start may use the first [`WARM_POLISH_SHARE`] of the rest;
//! - HiGHS gets [`HIGHS_SHARE`] of what is left when it starts, as its own
//!   `time_limit`; in per-group mode the remainder is for polishing its plan;
//! - polishing the MILP's plan runs until the deadline less the reserve.

use std::cell::Cell;
use std::time::{Duration, Instant};

use super::types::{Progress, SolvePhase};

/// Share of the time (after the reserve) that polishing the warm start may use.
pub const WARM_POLISH_SHARE: f64 = 0.25;
/// Share of the time left when HiGHS starts that it may use, in per-group mode (paper
/// mode has nothing after HiGHS but the reserve, and gives HiGHS all of it).
pub const HIGHS_SHARE: f64 = 0.6;
/// Fixed part of the post-processing reserve.
const RESERVE_FIXED: Duration = Duration::from_millis(5);
/// Per-group part of the post-processing reserve.
const RESERVE_PER_GROUP: Duration = Duration::from_micros(1);
/// HiGHS's callbacks reach the observer at most this often (an improving solution
/// always does).
const MIP_REPORT_EVERY: Duration = Duration::from_millis(100);

/// Whoever watches a running solve: the worker, which shows its progress on
/// `GET /plans/{id}` and abandons it when the plan is cancelled or deleted. A closure
/// over `&Progress` is a watch that never abandons.
pub trait Watch {
    /// Where the solve is.
    fn report(&self, progress: &Progress);
    /// Whether the solve should stop at once: its result would be thrown away.
    fn abandoned(&self) -> bool {
        false
    }
}

impl<F: Fn(&Progress)> Watch for F {
    fn report(&self, progress: &Progress) {
        self(progress)
    }
}

/// What a running solve reports to.
pub type Observer<'a> = &'a dyn Watch;

/// A budget watches the solves it gives parts of its time to (a fleet robot's sub-plan):
/// they report nothing, and are abandoned when it is, so that a cancelled fleet plan stops
/// inside its robots' solves too.
impl Watch for Budget<'_> {
    fn report(&self, _: &Progress) {}

    fn abandoned(&self) -> bool {
        Budget::abandoned(self)
    }
}

/// A budget's start, deadline and reserve ([`Budget::times`]).
#[derive(Debug, Clone, Copy)]
pub struct Times {
    started: Instant,
    deadline: Instant,
    groups: usize,
}

impl Times {
    /// A budget of these times watched by `watch`: for a thread beside the solve's own,
    /// whose watcher is asked on that thread only.
    pub fn watched_by(self, watch: Observer<'_>) -> Budget<'_> {
        Budget::until(self.started, Some(self.deadline), self.groups, watch)
    }
}

/// The deadline of one solve, and its observer.
pub struct Budget<'a> {
    started: Instant,
    deadline: Instant,
    groups: usize,
    observer: Observer<'a>,
    phase: Cell<SolvePhase>,
    last_mip_report: Cell<Option<Instant>>,
}

fn silent(_: &Progress) {}

impl<'a> Budget<'a> {
    /// A budget of `limit_s` seconds from now for a request of `groups` task groups.
    pub fn new(limit_s: f64, groups: usize, observer: Observer<'a>) -> Budget<'a> {
        let started = Instant::now();
        let limit = Duration::try_from_secs_f64(limit_s).unwrap_or(Duration::MAX);
        Budget::until(started, started.checked_add(limit), groups, observer)
    }

    /// A budget that started at `started` and ends at `deadline` (`None`: never).
    /// Tests give one that has already passed.
    pub fn until(
        started: Instant,
        deadline: Option<Instant>,
        groups: usize,
        observer: Observer<'a>,
    ) -> Budget<'a> {
        // Far enough to never come, near enough not to overflow an Instant.
        let never = started + Duration::from_secs(100 * 365 * 24 * 3600);
        Budget {
            started,
            deadline: deadline.unwrap_or(never),
            groups,
            observer,
            phase: Cell::new(SolvePhase::Building),
            last_mip_report: Cell::new(None),
        }
    }

    /// Its start, deadline and reserve, to build a budget of the same on another thread
    /// ([`Times::watched_by`]): a budget itself stays on its thread.
    pub fn times(&self) -> Times {
        Times {
            started: self.started,
            deadline: self.deadline,
            groups: self.groups,
        }
    }

    /// A budget of `limit_s` seconds that reports to nobody.
    pub fn unobserved(limit_s: f64, groups: usize) -> Budget<'static> {
        Budget::new(limit_s, groups, &silent)
    }

    /// When the solve started.
    pub fn started(&self) -> Instant {
        self.started
    }

    /// The deadline.
    pub fn deadline(&self) -> Instant {
        self.deadline
    }

    /// What the exact post-processing of one plan is given from the start.
    pub fn reserve(&self) -> Duration {
        RESERVE_FIXED + RESERVE_PER_GROUP * self.groups as u32
    }

    /// The deadline less the reserve: when polishing must stop.
    pub fn work_deadline(&self) -> Instant {
        self.deadline
            .checked_sub(self.reserve())
            .unwrap_or(self.started)
            .max(self.started)
    }

    /// `share` of the time from now to [`Budget::work_deadline`], as a point in time.
    pub fn share_from_now(&self, share: f64) -> Instant {
        let now = Instant::now();
        let left = self.work_deadline().saturating_duration_since(now);
        now + left.mul_f64(share.clamp(0.0, 1.0))
    }

    /// Time left before the deadline (zero once it has passed).
    pub fn remaining(&self) -> Duration {
        self.deadline.saturating_duration_since(Instant::now())
    }

    /// Whether `point` has passed, or the solve was abandoned.
    pub fn passed(&self, point: Instant) -> bool {
        Instant::now() >= point || self.abandoned()
    }

    /// Whether the watcher abandoned the solve (its plan was cancelled or deleted): every
    /// phase then stops as if its time had run out.
    pub fn abandoned(&self) -> bool {
        self.observer.abandoned()
    }

    /// Enters `phase` and tells the observer.
    pub fn enter(&self, phase: SolvePhase) {
        self.phase.set(phase);
        self.report(None);
    }

    /// Tells the observer where the solve is; `mip` is HiGHS's (incumbent, bound, gap) in Ah.
    fn report(&self, mip: Option<(f64, f64, f64)>) {
        let finite = |x: f64| x.is_finite().then_some(x);
        self.observer.report(&Progress {
            phase: self.phase.get(),
            elapsed_ms: self.started.elapsed().as_secs_f64() * 1e3,
            remaining_ms: self.remaining().as_secs_f64() * 1e3,
            incumbent_ah: mip.and_then(|m| finite(m.0)),
            bound_ah: mip.and_then(|m| finite(m.1)),
            gap: mip.and_then(|m| finite(m.2)),
        });
    }

    /// HiGHS's view during its search (from its MIP callbacks), throttled to one report
    /// per [`MIP_REPORT_EVERY`] unless `improved`.
    pub fn report_mip(&self, incumbent_ah: f64, bound_ah: f64, gap: f64, improved: bool) {
        let now = Instant::now();
        let due = self
            .last_mip_report
            .get()
            .is_none_or(|last| now.duration_since(last) >= MIP_REPORT_EVERY);
        if improved || due {
            self.last_mip_report.set(Some(now));
            self.report(Some((incumbent_ah, bound_ah, gap)));
        }
    }
}
