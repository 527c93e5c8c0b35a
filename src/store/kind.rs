//! Kinds of job: the one generic adapter ([`Kind`]) that turns a typed [`Subject`] and
//! its [`Engine`] into what the queue (`queue.rs`) and the workers (`src/worker.rs`)
//! work on, a [`JobKind`] behind a name. As River's `Worker[T]` does, the adapter
//! decodes a job's request once, at its claim, into the subject's own type, and hands
//! the engine's result, typed, to the subject's [`Subject::keep_result`]; a subject
//! never sees a `dyn Any`. The queue knows jobs; each step of a job's subject is
//! written once for every kind in `lifecycle.rs`.
//!
//! docs/service.md ("Subjects") says why a trait and a registry, not an enum.

use std::any::Any;
use std::fmt;
use std::marker::PhantomData;
use std::sync::Arc;
use std::time::Duration;

use super::dialect::Tx;
use super::subject::{Engine, Retain, StepFuture, Subject};
use super::{Result, StoreError};
use crate::model::budget::Observer;
use crate::model::{SolveError, SolveErrorCode};

/// A request or result on its way through the queue, as the adapter of its kind made
/// it: only that adapter reads it back (by downcasting to its subject's type).
pub type Payload = Box<dyn Any + Send + Sync>;

/// A kind of job as the queue and the workers see it: a [`Subject`] with its engine,
/// behind a name. Implemented once, by [`Kind`].
pub trait JobKind: Send + Sync + 'static {
    /// The kind's name in `jobs.kind` ([`Subject::KIND`]).
    fn name(&self) -> &'static str;

    /// Its subjects' table ([`Subject::TABLE`]).
    fn table(&self) -> &'static str;

    /// The path of subject `id`'s resource (`/plans/{id}`), for its webhook event.
    fn link(&self, subject_id: &str) -> String;

    /// How long its finished subjects are kept, when the service keeps finished
    /// subjects for `configured`.
    fn retained_for(&self, configured: Duration) -> Duration;

    /// The column naming its rows' owner ([`Subject::OWNER`]).
    fn owner_column(&self) -> Option<&'static str>;

    /// Decodes a request as stored in `request_json`, once, when its job is claimed.
    fn decode(&self, request_json: &str) -> Result<Payload>;

    /// Solves a request [`JobKind::decode`] returned, on a blocking thread.
    fn solve(&self, request: &Payload, observer: Observer<'_>) -> Result<Payload, SolveError>;

    /// Keeps a result [`JobKind::solve`] returned for subject `id`, in `tx`; returns the
    /// `summary` of its webhook event.
    fn keep<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        result: &'a Payload,
    ) -> StepFuture<'a, serde_json::Value>;
}

/// The one adapter from a [`Subject`] and its engine to a [`JobKind`].
pub struct Kind<S: Subject> {
    engine: Engine<S>,
    subject: PhantomData<fn() -> S>,
}

impl<S: Subject> Kind<S> {
    /// `S`, solved by `engine`.
    pub fn new(engine: Engine<S>) -> Kind<S> {
        Kind {
            engine,
            subject: PhantomData,
        }
    }
}

/// A payload of another type than the kind's own: a bug.
fn foreign(kind: &str, what: &str) -> String {
    format!("a {kind} job was handed a {what} of another kind")
}

impl<S: Subject> JobKind for Kind<S> {
    fn name(&self) -> &'static str {
        S::KIND
    }

    fn table(&self) -> &'static str {
        S::TABLE
    }

    fn link(&self, subject_id: &str) -> String {
        format!("{}/{subject_id}", S::ROOT)
    }

    fn retained_for(&self, configured: Duration) -> Duration {
        match S::RETAIN {
            Retain::AsConfigured => configured,
            Retain::AtMost(own) => own.min(configured),
        }
    }

    fn owner_column(&self) -> Option<&'static str> {
        S::OWNER
    }

    fn decode(&self, request_json: &str) -> Result<Payload> {
        Ok(Box::new(S::parse_request(request_json)?))
    }

    fn solve(&self, request: &Payload, observer: Observer<'_>) -> Result<Payload, SolveError> {
        let failed = |detail: String| SolveError {
            code: SolveErrorCode::SolverError,
            detail,
        };
        let request = request
            .downcast_ref::<S::Request>()
            .ok_or_else(|| failed(foreign(S::KIND, "request")))?;
        let result = (self.engine)(request, observer)?;
        S::check_result(&result).map_err(failed)?;
        Ok(Box::new(result))
    }

    fn keep<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        result: &'a Payload,
    ) -> StepFuture<'a, serde_json::Value> {
        Box::pin(async move {
            let result = result
                .downcast_ref::<S::Result>()
                .ok_or_else(|| StoreError::Corrupt(foreign(S::KIND, "result")))?;
            S::keep_result(tx, subject_id, result).await?;
            Ok(S::summary(result))
        })
    }
}

/// The kinds a store serves, by name: the registry the composition root
/// (`src/service.rs`) fills. A job of a kind this process does not know (one that a
/// newer replica queued) is left for a replica that does.
#[derive(Clone, Default)]
pub struct Kinds(Vec<Arc<dyn JobKind>>);

impl Kinds {
    /// These kinds with `S` solved by `engine`, in place of any kind of the same name.
    pub fn with<S: Subject>(self, engine: Engine<S>) -> Kinds {
        self.with_kind(Arc::new(Kind::<S>::new(engine)))
    }

    fn with_kind(mut self, kind: Arc<dyn JobKind>) -> Kinds {
        self.0.retain(|k| k.name() != kind.name());
        self.0.push(kind);
        self
    }

    /// The kind called `name`.
    pub(super) fn get(&self, name: &str) -> Option<&Arc<dyn JobKind>> {
        self.0.iter().find(|k| k.name() == name)
    }

    /// Every kind.
    pub fn all(&self) -> &[Arc<dyn JobKind>] {
        &self.0
    }

    /// Every kind's name.
    pub fn names(&self) -> Vec<&'static str> {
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
    /// The request, as its kind decoded it.
    pub request: Payload,
}

impl Claimed {
    /// The request, when the job is of subject `S` (a test's look at what it claimed).
    pub fn request_of<S: Subject>(&self) -> Option<&S::Request> {
        if self.kind.name() != S::KIND {
            return None;
        }
        self.request.downcast_ref::<S::Request>()
    }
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

impl Outcome {
    /// A success of subject `S` with `result` (as its engine would return it).
    pub fn succeeded<S: Subject>(result: S::Result) -> Outcome {
        Outcome::Succeeded(Box::new(result))
    }

    /// The job's state after this outcome, and the error it keeps.
    pub(super) fn job_after(&self) -> (&'static str, Option<&str>) {
        match self {
            Outcome::Retry(reason) => ("queued", Some(reason.as_str())),
            Outcome::Failed(err) => ("done", Some(err.detail.as_str())),
            Outcome::Succeeded(_) => ("done", None),
        }
    }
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
