//! One-robot solves on two threads (docs/fleet.md §6, "On two threads"). The solves of a
//! step (each robot of step 1's assignment, each robot step 3's relocations changed, the
//! robots of one move) depend on their own robot and groups only, so this thread and one
//! more take them in turn, and each result lands at its job's place: the same results, in
//! the same order, as one thread gives, wherever no deadline cuts a solve (each job takes
//! its share of the same deadline, on either thread, when it starts).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::Mutex;
use std::time::Duration;

use crate::model::budget::{Budget, Watch};
use crate::model::types::Progress;

/// How often a thread that waits for another asks its watcher whether the solve is
/// abandoned.
const POLL: Duration = Duration::from_millis(1);

/// A watch for a thread beside the solve's own: it is abandoned when that thread says so.
#[derive(Default)]
pub(super) struct Abandon(AtomicBool);

impl Abandon {
    /// Tells the other thread to stop.
    pub(super) fn set(&self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

impl Watch for Abandon {
    fn report(&self, _: &Progress) {}

    fn abandoned(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// Tells the other thread to stop when dropped: at the end of this thread's work, and
/// also when that work unwinds from a panic, which would otherwise wait for the other
/// thread to run to its deadline before it went on.
pub(super) struct StopOnDrop<'a>(pub(super) &'a Abandon);

impl Drop for StopOnDrop<'_> {
    fn drop(&mut self) {
        self.0.set();
    }
}

/// What another thread holds while it works: dropped when its closure returns or
/// unwinds, which wakes [`wait_for`] at once.
pub(super) type Working = mpsc::Sender<()>;

/// A [`Working`] to move into another thread, and what [`wait_for`] waits on.
pub(super) fn working() -> (Working, mpsc::Receiver<()>) {
    mpsc::channel()
}

/// Waits until the other thread drops its [`Working`], telling it to stop (through
/// `abandon`) as soon as `budget`'s watcher abandons the solve: the watcher is asked on
/// this thread only, every [`POLL`].
pub(super) fn wait_for(done: &mpsc::Receiver<()>, budget: &Budget, abandon: &Abandon) {
    while let Err(RecvTimeoutError::Timeout) = done.recv_timeout(POLL) {
        if budget.abandoned() {
            abandon.set();
        }
    }
}

/// Whether the machine has a second core for a second thread: asked of the system once
/// (it reads the cgroup's quota on Linux, and the steps ask for every move).
pub(super) fn two_cores() -> bool {
    static TWO: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *TWO.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()) >= 2)
}

/// `solve(j, budget)` for every job j in `0..jobs`, in the jobs' order: on this thread
/// and, where there are two jobs or more and two cores, on one more, each taking the next
/// job not yet taken. `solve` is given `budget` on this thread, and on the other a budget
/// of the same deadline that is abandoned when `budget` is.
pub(super) fn solve_each<T: Send>(
    budget: &Budget,
    jobs: usize,
    solve: impl Fn(usize, &Budget) -> T + Sync,
) -> Vec<T> {
    if jobs < 2 || !two_cores() {
        return (0..jobs).map(|j| solve(j, budget)).collect();
    }
    let abandon = Abandon::default();
    let next = AtomicUsize::new(0);
    let done: Mutex<Vec<Option<T>>> = Mutex::new((0..jobs).map(|_| None).collect());
    let take = |on: &Budget| loop {
        let j = next.fetch_add(1, Ordering::Relaxed);
        if j >= jobs {
            break;
        }
        let result = solve(j, on);
        done.lock().unwrap_or_else(|e| e.into_inner())[j] = Some(result);
        if on.abandoned() {
            abandon.set();
        }
    };
    let times = budget.times();
    std::thread::scope(|scope| {
        let (abandon, take) = (&abandon, &take);
        let (busy, done) = working();
        let other = scope.spawn(move || {
            let _busy = busy;
            take(&times.watched_by(abandon));
        });
        let stop_on_panic = StopOnDrop(abandon);
        take(budget);
        wait_for(&done, budget, abandon);
        drop(stop_on_panic);
        if let Err(panic) = other.join() {
            std::panic::resume_unwind(panic);
        }
    });
    done.into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .into_iter()
        .map(|r| r.expect("every job was taken and solved"))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;
    use std::sync::atomic::AtomicU32;
    use std::time::Instant;

    /// A watch that abandons after it has been asked `after` times.
    struct AbandonAfter {
        asked: AtomicU32,
        after: u32,
    }

    impl Watch for AbandonAfter {
        fn report(&self, _: &Progress) {}

        fn abandoned(&self) -> bool {
            self.asked.fetch_add(1, Ordering::Relaxed) >= self.after
        }
    }

    #[test]
    fn every_job_is_solved_once_and_lands_at_its_place() {
        let budget = Budget::unobserved(60.0, 1);
        let runs: Vec<AtomicU32> = (0..40).map(|_| AtomicU32::new(0)).collect();
        let threads = Mutex::new(HashSet::new());
        // Uneven jobs, so that the threads take them out of step.
        let out = solve_each(&budget, 40, |j, _| {
            runs[j].fetch_add(1, Ordering::Relaxed);
            threads.lock().unwrap().insert(std::thread::current().id());
            std::thread::sleep(Duration::from_micros(200 * (j as u64 % 7)));
            j * j + 1
        });
        assert_eq!(out, (0..40).map(|j| j * j + 1).collect::<Vec<_>>());
        assert!(runs.iter().all(|r| r.load(Ordering::Relaxed) == 1));
        let threads = threads.into_inner().unwrap().len();
        assert_eq!(threads, if two_cores() { 2 } else { 1 });
    }

    #[test]
    fn the_other_thread_hears_that_the_solve_is_abandoned() {
        if !two_cores() {
            return;
        }
        // Abandoned after some 30 ms of asking, so that the other thread has taken the
        // second job by then.
        let watch = AbandonAfter {
            asked: AtomicU32::new(0),
            after: 30,
        };
        let budget = Budget::until(Instant::now(), None, 1, &watch);
        // Each job waits until its budget is abandoned (or 5 s pass): on this thread when
        // the watch says so, on the other once this thread tells it.
        let out = solve_each(&budget, 2, |_, on| {
            let since = Instant::now();
            while !on.abandoned() && since.elapsed() < Duration::from_secs(5) {
                std::thread::sleep(Duration::from_millis(1));
            }
            on.abandoned()
        });
        assert_eq!(out, vec![true, true]);
    }

    #[test]
    fn a_panic_of_a_job_reaches_the_caller() {
        let budget = Budget::unobserved(60.0, 1);
        let caught = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            solve_each(&budget, 4, |j, _| {
                assert_ne!(j, 2, "job 2 fails");
                j
            })
        }));
        assert!(caught.is_err());
    }
}
