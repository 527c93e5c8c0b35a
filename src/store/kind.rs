//! Kinds of job. The queue (`queue.rs`, `src/worker.rs`) works on jobs alone: their
//! id, their kind's name, their subject's id, their lease. What a job is about lives
//! with its kind, a [`JobKind`]: how its subject's rows change at each step of the
//! job (claimed, requeued, succeeded, failed, cancelled), how its request is decoded
//! and solved, and what its webhook event and link are called. Plans are the first
//! kind (`plan_kind.rs`); a second kind is one more implementation registered with
//! [`Store::with_kind`](super::Store::with_kind), and adds no line to the queue.
//!
//! docs/service.md ("Kinds of job") says why a trait and not an enum.

use std::any::Any;
use std::fmt;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;

use chrono::{DateTime, Utc};

use super::dialect::Tx;
use super::{PlanStatus, Result};
use crate::model::budget::Observer;
use crate::model::SolveError;

/// A kind's request or result on its way through the queue: the kind made it, and
/// only the kind reads it (by downcasting to its own type).
pub type Payload = Box<dyn Any + Send + Sync>;

/// The future of a kind's step in the job's transaction.
pub type StepFuture<'a, T = ()> = Pin<Box<dyn Future<Output = Result<T>> + Send + 'a>>;

/// One kind of job on the one queue. Each step of the subject runs in the queue's
/// transaction (`tx`), after the queue has locked and changed the job's row: the
/// subject's rows and the job's commit together, or neither does.
pub trait JobKind: Send + Sync + 'static {
    /// The kind's name, stored in `jobs.kind`, unique among the kinds (`plan`).
    fn name(&self) -> &'static str;

    /// The path of a subject's resource (`/plans/{id}`), for its webhook event.
    fn link(&self, subject_id: &str) -> String;

    /// The type of a subject's webhook event when it ends in `status`:
    /// `{name}.{status}` (`plan.succeeded`).
    fn event_type(&self, status: PlanStatus) -> String {
        format!("{}.{}", self.name(), status.as_str())
    }

    /// A new subject with `request` (the kind's own type) is stored in `tx`, under
    /// `subject_id`; its job is queued in the same transaction unless this returns
    /// false (nothing was stored: the kind found a conflict, and rolls back).
    fn stored<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        request: &'a Payload,
    ) -> StepFuture<'a, bool>;

    /// A worker claimed the subject's job: the subject is running. Returns its
    /// request, decoded, for [`JobKind::solve`].
    fn claimed<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        now: DateTime<Utc>,
    ) -> StepFuture<'a, Payload>;

    /// Solves a request that [`JobKind::claimed`] returned, on a blocking thread,
    /// telling `observer` where it is. The result goes to [`JobKind::succeeded`].
    fn solve(&self, request: &Payload, observer: Observer<'_>) -> Result<Payload, SolveError>;

    /// The job is queued again (a retry, an expired lease): so is the subject.
    fn requeued<'a>(&'a self, tx: &'a mut Tx, subject_id: &'a str) -> StepFuture<'a>;

    /// The job solved: the subject keeps `result` (from [`JobKind::solve`]).
    fn succeeded<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        result: &'a Payload,
        now: DateTime<Utc>,
    ) -> StepFuture<'a>;

    /// The job failed for good: so does the subject, with `err`.
    fn failed<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        err: &'a SolveError,
        now: DateTime<Utc>,
    ) -> StepFuture<'a>;

    /// The job was cancelled while queued or running: so is the subject.
    fn cancelled<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        now: DateTime<Utc>,
    ) -> StepFuture<'a>;

    /// Retention: deletes in `tx` up to `batch` of the kind's final subjects that
    /// finished before `before`, except those whose event is still being delivered, and
    /// returns their ids; the store deletes their jobs and events in the same
    /// transaction. Lock the jobs' rows before the subjects' (`queue.rs`), with SKIP
    /// LOCKED on PostgreSQL. The default keeps every subject until it is deleted.
    fn swept<'a>(
        &'a self,
        tx: &'a mut Tx,
        before: DateTime<Utc>,
        batch: u32,
    ) -> StepFuture<'a, Vec<String>> {
        let _ = (tx, before, batch);
        Box::pin(async { Ok(Vec::new()) })
    }
}

/// The kinds a store serves, by name. A job of a kind this process does not know
/// (one that a newer replica queued) is left for a replica that does.
#[derive(Clone, Default)]
pub(super) struct Kinds(Vec<Arc<dyn JobKind>>);

impl Kinds {
    /// These kinds with `kind`, in place of any kind of the same name.
    pub(super) fn with(mut self, kind: Arc<dyn JobKind>) -> Kinds {
        self.0.retain(|k| k.name() != kind.name());
        self.0.push(kind);
        self
    }

    /// The kind called `name`.
    pub(super) fn get(&self, name: &str) -> Option<&Arc<dyn JobKind>> {
        self.0.iter().find(|k| k.name() == name)
    }

    /// Every kind.
    pub(super) fn all(&self) -> &[Arc<dyn JobKind>] {
        &self.0
    }

    /// Every kind's name.
    pub(super) fn names(&self) -> Vec<&'static str> {
        self.0.iter().map(|k| k.name()).collect()
    }
}

impl fmt::Debug for Kinds {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.names()).finish()
    }
}

/// A job a worker has leased, of any kind.
pub struct Claimed {
    /// The job's id.
    pub job_id: String,
    /// Its kind, which solves it.
    pub kind: Arc<dyn JobKind>,
    /// The id of its subject (a plan's id).
    pub subject_id: String,
    /// 1 for the first claim, 2 after one requeue, …
    pub attempt: u32,
    /// The request, as the kind decoded it.
    pub request: Payload,
}

impl fmt::Debug for Claimed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Claimed")
            .field("job_id", &self.job_id)
            .field("kind", &self.kind.name())
            .field("subject_id", &self.subject_id)
            .field("attempt", &self.attempt)
            .finish_non_exhaustive()
    }
}

/// How a claimed job ended, of any kind.
pub enum Outcome {
    /// The kind's solve returned its result.
    Succeeded(Payload),
    /// The subject fails for good with this reason.
    Failed(SolveError),
    /// The attempt failed in a way worth another try; the text is kept as `last_error`.
    Retry(String),
}

impl fmt::Debug for Outcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Outcome::Succeeded(_) => f.write_str("Succeeded(..)"),
            Outcome::Failed(e) => f.debug_tuple("Failed").field(e).finish(),
            Outcome::Retry(r) => f.debug_tuple("Retry").field(r).finish(),
        }
    }
}

impl Outcome {
    /// The job's state after this outcome, and the error it keeps.
    pub(super) fn job_after(&self) -> (&'static str, Option<&str>) {
        match self {
            Outcome::Retry(reason) => ("queued", Some(reason.as_str())),
            Outcome::Failed(err) => ("done", Some(err.detail.as_str())),
            Outcome::Succeeded(_) => ("done", None),
        }
    }
}
