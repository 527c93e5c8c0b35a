//! A resource the service plans, as one typed [`Subject`]: its kind's name, table and
//! URL root, its request and result types, what its webhook event sums up, and how its
//! request and result are kept. Everything a subject goes through on its way (stored
//! with its job, claimed, solved, requeued, succeeded, failed, cancelled, deleted,
//! swept, its Idempotency-Key forgotten, counted) is written once, for every subject,
//! in `lifecycle.rs`; a subject says what it is, not what to do at each step.
//!
//! A subject does not solve: its engine is a plain function ([`Engine`]) that the
//! composition root (`src/service.rs`) registers with it ([`Kinds::with`](super::Kinds::with)).
//! docs/service.md ("Subjects") says how to add one.

use std::fmt::Debug;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::time::Duration;

use serde::de::DeserializeOwned;
use serde::Serialize;

use super::dialect::{args, Row, Tx};
use super::records::{NotifyState, PlanSummary};
use super::rows::StoredRow;
use super::{Result, StoreError};
use crate::model::budget::Observer;
use crate::model::{NotifySettings, SolveError};

/// The future of a step in a job's transaction.
pub type StepFuture<'a, T = ()> = Pin<Box<dyn Future<Output = Result<T>> + Send + 'a>>;

/// A subject's engine: what its job runs on a worker's blocking thread, with its
/// normalised request, telling the observer where it is.
pub type Engine<S> = Arc<
    dyn Fn(&<S as Subject>::Request, Observer) -> Result<<S as Subject>::Result, SolveError>
        + Send
        + Sync,
>;

/// How long a subject's finished rows are kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Retain {
    /// As long as the service keeps finished subjects (`--retain-finished-for`).
    AsConfigured,
    /// For this long after they finish, whatever the service's setting (never longer
    /// than that setting when it is shorter).
    AtMost(Duration),
}

/// What every subject's request may say besides its own fields, by these names: its
/// `label` and its webhook target, `notify` (docs/api.md). The store and the HTTP layer
/// read them from the request's JSON, so that a subject need not say where they are.
#[derive(Debug, Clone, Default, serde::Deserialize)]
pub struct Common {
    /// The request's label.
    pub label: Option<String>,
    /// Its webhook target.
    pub notify: Option<NotifySettings>,
}

impl Common {
    /// The label and `notify` of a request, as its JSON has them.
    pub fn of<T: Serialize>(request: &T) -> Result<Common> {
        serde_json::to_value(request)
            .and_then(serde_json::from_value)
            .map_err(|e| StoreError::Corrupt(format!("a request's label or notify: {e}")))
    }
}

/// One resource, typed. Its table has the columns every subject's table has (`id`,
/// `status`, `label`, `request_json`, `idempotency_key`, `body_sha256`, `created_at`,
/// `started_at`, `finished_at`, `error_code`, `error_detail`, `notify_url`; and
/// `result_json`, unless it keeps its result elsewhere: [`Subject::keep_result`]).
pub trait Subject: Sized + Send + Sync + 'static {
    /// Its kind's name: `jobs.kind`, the prefix of its events (`plan.succeeded`) and the
    /// name of its id in them (`plan_id`). Unique among the subjects.
    const KIND: &'static str;
    /// Its table.
    const TABLE: &'static str;
    /// Where its resources live: `/plans`, so that one is `/plans/{id}`.
    const ROOT: &'static str;
    /// What a person calls one, in messages: `plan`, `fleet plan`.
    const NOUN: &'static str;
    /// How long its finished rows are kept.
    const RETAIN: Retain = Retain::AsConfigured;
    /// The column that names the resource owning one of its rows, when its rows may
    /// belong to another resource (a shift's fleet plans: `shift_id`). An owned row
    /// answers 409 to its own cancel and DELETE and is not swept: it goes with its owner.
    const OWNER: Option<&'static str> = None;

    /// The normalised request its engine solves.
    type Request: Serialize + DeserializeOwned + Clone + Debug + Send + Sync + 'static;
    /// What its engine returns.
    type Result: Serialize + DeserializeOwned + Clone + Debug + Send + Sync + 'static;

    /// The `summary` of the webhook event of a subject that succeeded with `result`.
    fn summary(result: &Self::Result) -> serde_json::Value;

    /// A request as stored in `request_json` (JSON). Override to read older forms.
    fn parse_request(json: &str) -> Result<Self::Request> {
        serde_json::from_str(json)
            .map_err(|e| StoreError::Corrupt(format!("stored {} request: {e}", Self::NOUN)))
    }

    /// Whether `result` can be kept, checked on the worker right after the engine
    /// returns it: a reason makes the job fail with it. By default, that it reads back
    /// from JSON as itself ([`readable_json`]).
    fn check_result(result: &Self::Result) -> Result<(), String> {
        readable_json(result, Self::NOUN).map(drop)
    }

    /// Keeps the result of the subject `id` that succeeded, in `tx`: by default as JSON
    /// in its `result_json` column.
    fn keep_result<'a>(tx: &'a mut Tx, id: &'a str, result: &'a Self::Result) -> StepFuture<'a> {
        Box::pin(async move {
            let json = serde_json::to_string(result)
                .map_err(|e| StoreError::Corrupt(format!("{} result: {e}", Self::NOUN)))?;
            let sql = format!("UPDATE {} SET result_json = ? WHERE id = ?", Self::TABLE);
            tx.execute(&sql, args![&json, id]).await?;
            Ok(())
        })
    }

    /// The result [`Subject::keep_result`] kept for subject `id`, whose row (every column
    /// of its table) is `row`.
    fn read_result<'a>(
        tx: &'a mut Tx,
        id: &'a str,
        row: &'a Row,
    ) -> StepFuture<'a, Option<Self::Result>> {
        let _ = (tx, id);
        Box::pin(async move {
            row.opt_text("result_json")?
                .map(|json| {
                    serde_json::from_str(&json).map_err(|e| {
                        StoreError::Corrupt(format!("stored {} result: {e}", Self::NOUN))
                    })
                })
                .transpose()
        })
    }
}

/// `value` as JSON text that reads back as itself: a non-finite number would be written
/// as `null` and could not be read back, so a value with one is refused with the reason,
/// which calls it `what` (`fleet plan`).
pub fn readable_json<T: Serialize + DeserializeOwned>(
    value: &T,
    what: &str,
) -> Result<String, String> {
    let text = serde_json::to_string(value).map_err(|e| e.to_string())?;
    match serde_json::from_str::<T>(&text) {
        Ok(_) => Ok(text),
        Err(_) => Err(format!(
            "the {} has figures too large for a number (a horizon, distance or speed \
             beyond what its times and fades can hold)",
            what
        )),
    }
}

/// A request to store with its job.
pub struct New<S: Subject> {
    /// The request with every default filled in; this is what the worker solves.
    pub request: S::Request,
    /// The client's Idempotency-Key header, when it sent one.
    pub idempotency_key: Option<String>,
    /// Hex SHA-256 of the body as received, to tell a replay from a reused key.
    pub body_sha256: String,
}

/// A stored subject: where it is, its request, and its result or error.
pub struct Record<S: Subject> {
    /// Id, status, label and times.
    pub summary: PlanSummary,
    /// The normalised request.
    pub request: S::Request,
    /// The result, once succeeded.
    pub result: Option<S::Result>,
    /// Why it failed, once failed.
    pub error: Option<SolveError>,
    /// Claims of its job so far (0 while it waits for its first).
    pub attempts: u32,
    /// The delivery of its webhook event, when the request has `notify`.
    pub notify: Option<NotifyState>,
}

// By hand, not derived: a derive would ask `S` itself (a marker type) to be `Clone` and
// `Debug`, where only its request and result need to be.
impl<S: Subject> Clone for New<S> {
    fn clone(&self) -> Self {
        New {
            request: self.request.clone(),
            idempotency_key: self.idempotency_key.clone(),
            body_sha256: self.body_sha256.clone(),
        }
    }
}

impl<S: Subject> Debug for New<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("New")
            .field("kind", &S::KIND)
            .field("request", &self.request)
            .field("idempotency_key", &self.idempotency_key)
            .field("body_sha256", &self.body_sha256)
            .finish()
    }
}

impl<S: Subject> Clone for Record<S> {
    fn clone(&self) -> Self {
        Record {
            summary: self.summary.clone(),
            request: self.request.clone(),
            result: self.result.clone(),
            error: self.error.clone(),
            attempts: self.attempts,
            notify: self.notify.clone(),
        }
    }
}

impl<S: Subject> Debug for Record<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Record")
            .field("kind", &S::KIND)
            .field("summary", &self.summary)
            .field("request", &self.request)
            .field("result", &self.result)
            .field("error", &self.error)
            .field("attempts", &self.attempts)
            .field("notify", &self.notify)
            .finish()
    }
}

/// Declares a subject: its marker type (`Debug`, `Clone`, `Copy`) and the
/// [`Subject`] impl of its names and types, with the rest of that impl (its event
/// summary, and any default it overrides) given as its items. The names are the
/// subject's data, written once, and the impl's fixed part is written here once for
/// every subject:
///
/// ```ignore
/// amr_planner::subject! {
///     /// Echoes, a stub.
///     pub struct Echoes { kind: "echo", table: "echoes", root: "/echoes", noun: "echo" }
///     Words => Shout;
///     fn summary(result: &Shout) -> serde_json::Value {
///         serde_json::json!({ "shout": result.shout })
///     }
/// }
/// ```
#[macro_export]
macro_rules! subject {
    (
        $(#[$attr:meta])*
        $vis:vis struct $name:ident {
            kind: $kind:literal, table: $table:literal, root: $root:literal, noun: $noun:literal $(,)?
        }
        $request:ty => $result:ty;
        $($items:tt)*
    ) => {
        $(#[$attr])*
        #[derive(Debug, Clone, Copy)]
        $vis struct $name;

        impl $crate::store::Subject for $name {
            const KIND: &'static str = $kind;
            const TABLE: &'static str = $table;
            const ROOT: &'static str = $root;
            const NOUN: &'static str = $noun;
            type Request = $request;
            type Result = $result;

            $($items)*
        }
    };
}
