//! The worker pool: claim a job, solve it on a blocking thread while heartbeating,
//! write the outcome, and put the jobs of dead workers back on the queue.
//!
//! Workers sleep on a [`Notify`] that `POST /plans` signals, so a new plan starts at
//! once. A job is at-least-once: after a crash its lease expires and another worker
//! solves it again; the store's fenced write keeps it to one result. A solved job
//! whose outcome cannot be written (the database is locked, read-only or full) is
//! kept and written when the database is back.

use std::collections::HashMap;
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::{broadcast, watch, Notify};
use tokio::task::JoinSet;
use tracing::{error, info, info_span, warn, Instrument};

use crate::model::budget::Watch;
use crate::model::{Progress, SolveError, SolveErrorCode};
use crate::store::{Claimed, Outcome, Store, StoreError};

/// Attempts a job gets (claims, counting those whose worker died) before its plan fails.
pub const MAX_ATTEMPTS: u32 = 3;

/// The solves running in this process, by subject id (a plan's id): the latest progress of each, for
/// `GET /plans/{id}`, and a flag that abandons it, for cancel and delete. It lives in
/// memory: progress changes many times a second, and a write per report would cost
/// more than the short solves it describes.
#[derive(Debug, Default)]
pub struct ProgressBoard {
    running: Mutex<HashMap<String, Running>>,
}

#[derive(Debug, Default)]
struct Running {
    progress: Option<Progress>,
    abandoned: Arc<AtomicBool>,
}

impl ProgressBoard {
    /// The latest progress of `subject_id`'s solve, if it runs here.
    pub fn get(&self, subject_id: &str) -> Option<Progress> {
        self.lock().get(subject_id).and_then(|r| r.progress.clone())
    }

    /// Stops `subject_id`'s solve, if it runs here: it was cancelled or deleted, and its
    /// result would be dropped. The solve ends within milliseconds (every phase checks
    /// the flag), which frees its worker for the next plan.
    pub fn abandon(&self, subject_id: &str) {
        if let Some(running) = self.lock().get(subject_id) {
            running.abandoned.store(true, Ordering::SeqCst);
        }
    }

    /// Registers a solve that starts; returns its abandon flag.
    fn start(&self, subject_id: &str) -> Arc<AtomicBool> {
        self.lock()
            .entry(subject_id.to_string())
            .or_default()
            .abandoned
            .clone()
    }

    fn set(&self, subject_id: &str, progress: &Progress) {
        if let Some(running) = self.lock().get_mut(subject_id) {
            match &mut running.progress {
                Some(p) => p.clone_from(progress),
                None => running.progress = Some(progress.clone()),
            }
        }
    }

    fn remove(&self, subject_id: &str) {
        self.lock().remove(subject_id);
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, Running>> {
        // A panic while holding the lock leaves a map that is still whole.
        self.running.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The worker's watch on one solve: reports go to the board, and the solve stops once
/// its flag is set (by cancel, delete or a lost lease).
struct JobWatch {
    board: Arc<ProgressBoard>,
    subject_id: String,
    abandoned: Arc<AtomicBool>,
}

impl Watch for JobWatch {
    fn report(&self, progress: &Progress) {
        self.board.set(&self.subject_id, progress);
    }

    fn abandoned(&self) -> bool {
        self.abandoned.load(Ordering::Relaxed)
    }
}

/// What the workers share.
#[derive(Clone)]
pub struct WorkerContext {
    /// Where jobs come from and outcomes go.
    pub store: Store,
    /// Signalled when a job may be waiting; workers sleep on it. Each job is solved
    /// by its kind, which the store knows.
    pub wake: Arc<Notify>,
    /// How long a claim lasts without a heartbeat.
    pub lease: Duration,
    /// Prefix of the lease-owner names, unique to this process.
    pub instance: String,
    /// Workers currently running their loop (readiness).
    pub alive: Arc<AtomicUsize>,
    /// Where running solves report their progress.
    pub progress: Arc<ProgressBoard>,
    /// Told the id of every subject (a plan's id) whose job ends: wakes the `Prefer: wait` readers.
    pub finished: broadcast::Sender<String>,
}

impl WorkerContext {
    /// How often a solving worker renews its lease: three times per lease.
    fn heartbeat_every(&self) -> Duration {
        self.lease / 3
    }
}

/// What one step of a worker did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Step {
    /// Nothing was queued.
    EmptyQueue,
    /// A job was solved and its outcome stored.
    Completed {
        /// Its subject (for a plan's job, the plan's id).
        subject_id: String,
    },
    /// A job was solved but its lease was gone (cancelled or requeued): outcome dropped.
    Discarded {
        /// Its subject (for a plan's job, the plan's id).
        subject_id: String,
    },
}

/// Starts `count` workers and the lease-recovery loop; they stop when `shutdown`
/// turns true, a worker after the job it holds.
pub fn spawn(ctx: WorkerContext, count: usize, shutdown: watch::Receiver<bool>) -> JoinSet<()> {
    let mut set = JoinSet::new();
    for index in 0..count {
        let owner = format!("{}-w{index}", ctx.instance);
        set.spawn(worker_loop(ctx.clone(), owner, shutdown.clone()));
    }
    set.spawn(recovery_loop(ctx, shutdown));
    set
}

/// Decrements the live-worker count however the loop ends.
struct AliveGuard(Arc<AtomicUsize>);

impl Drop for AliveGuard {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

/// A worker whose step failed waits this long before the next, doubling while the
/// failures go on, up to [`RETRY_CAP`].
const FIRST_RETRY: Duration = Duration::from_secs(1);
/// The longest wait between failed steps: queued plans start at most this long after
/// an outage clears (at once when a plan is accepted).
const RETRY_CAP: Duration = Duration::from_secs(10);

async fn worker_loop(ctx: WorkerContext, owner: String, mut shutdown: watch::Receiver<bool>) {
    ctx.alive.fetch_add(1, Ordering::SeqCst);
    let _alive = AliveGuard(ctx.alive.clone());
    // The wait after the last failed step, while steps keep failing.
    let mut retry: Option<Duration> = None;
    while !*shutdown.borrow() {
        let step = run_once(&ctx, &owner).await;
        if step.is_ok() && retry.take().is_some() {
            info!(worker = %owner, "worker steps succeed again");
        }
        match step {
            Ok(Step::EmptyQueue) => {
                // A shared queue is also looked at now and then, in case a wake-up
                // from another replica was lost.
                let poll = async {
                    match ctx.store.poll_interval() {
                        Some(every) => tokio::time::sleep(every).await,
                        None => std::future::pending().await,
                    }
                };
                tokio::select! {
                    _ = ctx.wake.notified() => {}
                    _ = poll => {}
                    _ = shutdown.changed() => {}
                }
            }
            Ok(_) => {}
            Err(e) => {
                let wait = retry.map_or(FIRST_RETRY, |w| (w * 2).min(RETRY_CAP));
                retry = Some(wait);
                let retry_in_ms = wait.as_millis() as u64;
                // An outage (a locked, read-only or full database) is the operator's
                // to clear, and is logged as a warning, less often the longer it lasts.
                if matches!(e, StoreError::Unavailable { .. }) {
                    warn!(worker = %owner, error = %e, retry_in_ms, "worker step failed");
                } else {
                    error!(worker = %owner, error = %e, retry_in_ms, "worker step failed");
                }
                // A plan accepted meanwhile means that the database takes writes again.
                tokio::select! {
                    _ = tokio::time::sleep(wait) => {}
                    _ = ctx.wake.notified() => {}
                    _ = shutdown.changed() => {}
                }
            }
        }
    }
}

/// Requeues expired leases at start and then every half lease. An outage is logged
/// once when it starts and once when it ends, not at every tick.
async fn recovery_loop(ctx: WorkerContext, mut shutdown: watch::Receiver<bool>) {
    let mut tick = tokio::time::interval(ctx.lease / 2);
    let mut failing = false;
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = shutdown.changed() => return,
        }
        let recovered = ctx.store.requeue_expired(MAX_ATTEMPTS).await;
        if failing && recovered.is_ok() {
            info!("lease recovery works again");
            failing = false;
        }
        match recovered {
            Ok(r) if r.requeued > 0 || r.failed > 0 => {
                info!(
                    requeued = r.requeued,
                    failed = r.failed,
                    "recovered jobs with expired leases"
                );
                metrics::counter!("amr_planner_jobs_requeued_total").increment(r.requeued);
                ctx.wake.notify_waiters();
                ctx.wake.notify_one();
            }
            Ok(_) => {}
            Err(e) if !failing => {
                error!(error = %e, "lease recovery failed; retrying quietly until it works");
                failing = true;
            }
            Err(_) => {}
        }
    }
}

/// Claims one job and runs it to a stored outcome. Tests call this to drain the
/// queue step by step.
pub async fn run_once(ctx: &WorkerContext, owner: &str) -> Result<Step, StoreError> {
    let Some(job) = ctx.store.claim(owner, ctx.lease).await? else {
        return Ok(Step::EmptyQueue);
    };
    // More jobs may be waiting: let another idle worker look.
    ctx.wake.notify_one();
    let span = info_span!("job", kind = job.kind.name(), subject_id = %job.subject_id,
                          attempt = job.attempt, worker = %owner);
    run_job(ctx, owner, job).instrument(span).await
}

async fn run_job(ctx: &WorkerContext, owner: &str, job: Claimed) -> Result<Step, StoreError> {
    info!("solving");
    let started = Instant::now();
    let Claimed {
        job_id,
        kind,
        subject_id,
        attempt,
        request,
    } = job;
    let span = tracing::Span::current();
    let watch = JobWatch {
        board: ctx.progress.clone(),
        subject_id: subject_id.clone(),
        abandoned: ctx.progress.start(&subject_id),
    };
    let abandoned = watch.abandoned.clone();
    let mut task = tokio::task::spawn_blocking(move || {
        let solved = span.in_scope(|| {
            std::panic::catch_unwind(AssertUnwindSafe(|| kind.solve(&request, &watch)))
        });
        watch.board.remove(&watch.subject_id);
        solved
    });
    let mut heartbeat = tokio::time::interval(ctx.heartbeat_every());
    heartbeat.tick().await;
    let mut lease_held = true;
    let joined = loop {
        tokio::select! {
            joined = &mut task => break joined,
            _ = heartbeat.tick(), if lease_held => {
                match ctx.store.heartbeat(&job_id, owner, ctx.lease).await {
                    Ok(true) => {}
                    Ok(false) => {
                        info!("lease lost (cancelled, deleted or requeued); the solve is abandoned");
                        lease_held = false;
                        abandoned.store(true, Ordering::SeqCst);
                    }
                    Err(e) => warn!(error = %e, "heartbeat failed"),
                }
            }
        }
    };
    let elapsed = started.elapsed();
    let outcome = match joined {
        Ok(Ok(Ok(result))) => Outcome::Succeeded(result),
        Ok(Ok(Err(err))) => match err.code {
            SolveErrorCode::SolverError if attempt < MAX_ATTEMPTS => {
                warn!(detail = %err.detail, "solver error; the job will be retried");
                Outcome::Retry(err.detail)
            }
            _ => Outcome::Failed(err),
        },
        Ok(Err(panic)) => {
            error!(
                panic = panic_text(&*panic),
                "the solve panicked; the plan fails"
            );
            Outcome::Failed(SolveError {
                code: SolveErrorCode::SolverError,
                detail: "the solver failed unexpectedly on this request".into(),
            })
        }
        Err(join) => {
            // catch_unwind leaves only cancellation (runtime shutdown): the lease will
            // expire and the job will run again.
            warn!(error = %join, "solve task did not finish");
            return Ok(Step::Discarded { subject_id });
        }
    };
    let label = match &outcome {
        Outcome::Succeeded(_) => "succeeded",
        Outcome::Failed(_) => "failed",
        Outcome::Retry(_) => "retry",
    };
    metrics::histogram!("amr_planner_solve_seconds", "outcome" => label)
        .record(elapsed.as_secs_f64());
    let stored = store_outcome(ctx, owner, &job_id, &outcome).await;
    // Waiters re-read the subject whatever happened to the write (no receiver is fine).
    let _ = ctx.finished.send(subject_id.clone());
    let stored = stored?;
    if stored {
        info!(
            outcome = label,
            solve_ms = elapsed.as_millis() as u64,
            "job done"
        );
        metrics::counter!("amr_planner_jobs_total", "outcome" => label).increment(1);
        Ok(Step::Completed { subject_id })
    } else {
        info!(
            outcome = label,
            "lease no longer held (cancelled or requeued): outcome discarded"
        );
        metrics::counter!("amr_planner_jobs_total", "outcome" => "discarded").increment(1);
        Ok(Step::Discarded { subject_id })
    }
}

/// Writes a job's outcome. While the database is unavailable (locked, read-only, full)
/// the worker keeps the outcome and tries again, backing off to a third of the lease,
/// so that an outage costs no solve. If the outage outlasts the lease, the recovery
/// loop may requeue the job first; the write is then refused and the job solved again.
async fn store_outcome(
    ctx: &WorkerContext,
    owner: &str,
    job_id: &str,
    outcome: &Outcome,
) -> Result<bool, StoreError> {
    let mut wait = Duration::from_millis(100);
    loop {
        match ctx.store.finish(job_id, owner, outcome).await {
            Err(StoreError::Unavailable { outage, source }) => {
                warn!(%outage, error = %source, retry_in_ms = wait.as_millis() as u64,
                      "cannot store the outcome yet; keeping it");
                tokio::time::sleep(wait).await;
                wait = (wait * 2).min(ctx.heartbeat_every());
            }
            stored => return stored,
        }
    }
}

fn panic_text(panic: &(dyn std::any::Any + Send)) -> &str {
    panic
        .downcast_ref::<&str>()
        .copied()
        .or_else(|| panic.downcast_ref::<String>().map(String::as_str))
        .unwrap_or("(no message)")
}
