//! Durable storage of plans, their job queue and their results.
//!
//! Every SQL statement of the crate lives under this folder. The HTTP layer and the
//! worker pool see only [`Store`] and the plain data types below. Two backends:
//! SQLite (the embedded default, one process) and PostgreSQL (any number of replicas
//! on one queue: claims with `FOR UPDATE SKIP LOCKED`, wake-ups with `LISTEN/NOTIFY`).
//!
//! Each store operation is written once, for both backends:
//!
//! - `queue.rs`: the queue's rules (enqueue capacity, claim, lease, heartbeat, fenced
//!   finish, requeue, cancel), on `jobs` alone;
//! - `kind.rs`: kinds of job ([`JobKind`]): what a job's subject does at each step of
//!   its job, how its request is solved, what its event and link are called;
//! - `plan_kind.rs`: plans, the first kind ([`PlanKind`]);
//! - `fleet_kind.rs`, `fleets.rs`: fleet plans, the second ([`FleetKind`]);
//! - `plans.rs`: the plans, and what a plan's row does at each step of its job;
//! - `results.rs`: a result's rows; `outbox.rs`: the webhook outbox;
//! - `rows.rs`: rows read back into types; `records.rs`: the plain data types.
//!
//! What differs between the backends is in `dialect.rs` (placeholders, time encoding,
//! how a transaction starts, row locks, NOTIFY), and how each connects in `sqlite.rs`
//! and `postgres.rs`.
//!
//! The queue is at-least-once with a lease: a worker claims a job, heartbeats while
//! it solves, and writes the result only while it still holds the lease, so a job
//! that was requeued after a crash never ends with two results.

mod dialect;
mod fleet_kind;
mod fleets;
mod kind;
mod outbox;
mod plan_kind;
mod plans;
mod postgres;
mod queue;
mod records;
mod results;
mod rows;
mod sqlite;

use std::sync::Arc;
use std::time::Duration;

use chrono::{DateTime, Utc};

use crate::model::PlanRequest;

pub use dialect::{Arg, Row, Tx};
pub use fleet_kind::{fleet_engine, FleetKind, FleetSolveFn};
pub use fleets::{FleetPlanRecord, NewFleetPlan};
pub use kind::{Claimed, JobKind, Outcome, Payload, StepFuture};
pub use plan_kind::{engine, PlanKind, SolveFn};
pub use records::{
    Cancel, ClaimedJob, Delivery, DeliveryOutcome, DeliveryStatus, Enqueued, JobOutcome, ListQuery,
    ListedPlan, NewPlan, NotifyState, Page, PlanRecord, PlanStatus, PlanSummary, Recovered,
    StatusCounts,
};
pub use rows::StoredRow;

/// What can go wrong in the store. Callers log it; the HTTP layer answers 503 for an
/// [`StoreError::Unavailable`] and 500 for the rest, never with its text.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The database cannot serve now, for a reason that can clear without a restart
    /// (a lock held elsewhere, a read-only or full disk): nothing was written.
    #[error("database unavailable ({outage}): {source}")]
    Unavailable {
        /// What is wrong.
        outage: Outage,
        /// The driver's error, for the log.
        source: sqlx::Error,
    },
    /// The database refused or failed a statement.
    #[error("database error: {0}")]
    Database(sqlx::Error),
    /// The schema migrations could not be applied at start.
    #[error("migration error: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    /// A stored value could not be read back (a bug or a hand-edited row).
    #[error("corrupt row: {0}")]
    Corrupt(String),
    /// The database URL names a backend this build does not have.
    #[error("unsupported database URL (expected sqlite://… or postgres://…): {0}")]
    UnsupportedUrl(String),
}

impl From<sqlx::Error> for StoreError {
    fn from(e: sqlx::Error) -> Self {
        match outage(&e) {
            Some(outage) => StoreError::Unavailable { outage, source: e },
            None => StoreError::Database(e),
        }
    }
}

/// The outage an error reports, if it is one: no connection in time, a connection
/// lost or refused, or the backend's own codes for the same.
fn outage(e: &sqlx::Error) -> Option<Outage> {
    match e {
        sqlx::Error::PoolTimedOut => Some(Outage::Locked),
        sqlx::Error::Io(_) | sqlx::Error::Tls(_) => Some(Outage::Io),
        // A server that went away mid-message, or a pool being closed under a caller.
        sqlx::Error::Protocol(_) | sqlx::Error::PoolClosed | sqlx::Error::WorkerCrashed => {
            Some(Outage::Unreachable)
        }
        sqlx::Error::Database(db) => {
            if let Some(pg) = db.try_downcast_ref::<sqlx::postgres::PgDatabaseError>() {
                postgres::outage(pg.code())
            } else {
                sqlite::outage(db.code()?.parse().ok()?)
            }
        }
        _ => None,
    }
}

/// Why the database cannot serve for now (a [`StoreError::Unavailable`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Outage {
    /// Another connection held the write lock for longer than the busy timeout.
    #[error("locked")]
    Locked,
    /// The database file, its folder or its file system is read-only.
    #[error("read-only")]
    ReadOnly,
    /// The disk (or the quota) that holds the database is full.
    #[error("disk full")]
    DiskFull,
    /// The file could not be opened, read or written; or the connection to the
    /// database server failed.
    #[error("I/O error")]
    Io,
    /// The database server is down, restarting, refusing connections or has too many.
    #[error("server unreachable")]
    Unreachable,
}

/// `Result` with [`StoreError`] as the default error.
pub type Result<T, E = StoreError> = std::result::Result<T, E>;

/// The store the HTTP layer and the workers use.
#[derive(Debug, Clone)]
pub struct Store {
    db: dialect::Db,
    /// The kinds of job this process serves: plans, and any registered with
    /// [`Store::with_kind`].
    kinds: kind::Kinds,
    /// PostgreSQL's connection for `LISTEN`, apart from the pool, so that
    /// notifications never take a connection from the requests and workers.
    listen_pool: Option<sqlx::PgPool>,
}

/// Connections each backend's pool opens at most, unless told otherwise
/// (`--max-connections`; docs/deploy.md says how to size it).
pub const DEFAULT_MAX_CONNECTIONS: u32 = 8;

/// How often idle workers look at a shared queue by themselves, in case a
/// notification was lost (PostgreSQL; a SQLite file has one process, which wakes its
/// own workers).
const SHARED_QUEUE_POLL: Duration = Duration::from_secs(2);

impl Store {
    /// Opens the database at `url` (a SQLite file is created if missing) with the
    /// default pool size, and applies the migrations.
    pub async fn connect(url: &str) -> Result<Store> {
        Store::connect_with(url, DEFAULT_MAX_CONNECTIONS).await
    }

    /// Opens the database at `url` with at most `max_connections` pooled connections,
    /// and applies the migrations: `sqlite://FILE` or `postgres://…` (also
    /// `postgresql://…`).
    pub async fn connect_with(url: &str, max_connections: u32) -> Result<Store> {
        if url.starts_with("sqlite:") {
            Ok(Store {
                db: sqlite::connect(url, max_connections).await?,
                kinds: Store::default_kinds(),
                listen_pool: None,
            })
        } else if url.starts_with("postgres://") || url.starts_with("postgresql://") {
            let (db, listen_pool) = postgres::connect(url, max_connections).await?;
            Ok(Store {
                db,
                kinds: Store::default_kinds(),
                listen_pool: Some(listen_pool),
            })
        } else {
            Err(StoreError::UnsupportedUrl(url.to_string()))
        }
    }

    /// Plans, solved by the engine.
    fn default_kinds() -> kind::Kinds {
        kind::Kinds::default()
            .with(Arc::new(PlanKind::engine()))
            .with(Arc::new(FleetKind::engine()))
    }

    /// This store serving `kind` too, in place of any kind of the same name (plans
    /// solved by another [`SolveFn`]: `PlanKind::new(solve)`).
    pub fn with_kind(mut self, kind: Arc<dyn JobKind>) -> Store {
        self.kinds = self.kinds.with(kind);
        self
    }

    /// The plan kind this store serves.
    fn plan_kind(&self) -> Result<Arc<dyn JobKind>> {
        self.kind(PlanKind::NAME)
    }

    /// The kind called `name`.
    fn kind(&self, name: &str) -> Result<Arc<dyn JobKind>> {
        self.kinds
            .get(name)
            .cloned()
            .ok_or_else(|| StoreError::Corrupt(format!("no {name} kind")))
    }

    /// The backend's name, for logs: `sqlite` or `postgres`.
    pub fn backend_name(&self) -> &'static str {
        match &self.db {
            dialect::Db::Sqlite(..) => "sqlite",
            dialect::Db::Postgres(_) => "postgres",
        }
    }

    /// How long an idle worker sleeps before it looks at the queue without being woken:
    /// `None` when every enqueue wakes it (one process owns the database).
    pub fn poll_interval(&self) -> Option<Duration> {
        match &self.db {
            dialect::Db::Sqlite(..) => None,
            dialect::Db::Postgres(_) => Some(SHARED_QUEUE_POLL),
        }
    }

    /// Relays what other processes on the same database do to this one's wake-ups
    /// until `shutdown`: a queued job signals `wake`, a plan that ended or was deleted
    /// is sent on `finished`. Returns at once on SQLite, which has no other process.
    pub async fn relay(
        &self,
        wake: std::sync::Arc<tokio::sync::Notify>,
        finished: tokio::sync::broadcast::Sender<String>,
        shutdown: tokio::sync::watch::Receiver<bool>,
    ) {
        if let Some(listen_pool) = &self.listen_pool {
            postgres::relay(listen_pool, wake, finished, shutdown).await;
        }
    }

    /// Checks that the database answers.
    pub async fn ping(&self) -> Result<()> {
        self.db.execute("SELECT 1", &[]).await.map(drop)
    }

    /// Stores a plan and its queued job in one transaction, unless the queue already
    /// holds `capacity` plans or the idempotency key says otherwise.
    pub async fn enqueue(&self, plan: NewPlan, capacity: u64) -> Result<Enqueued> {
        plans::enqueue(&self.db, &*self.plan_kind()?, plan, capacity).await
    }

    /// Stores a new subject of the kind called `kind` with `request` (the kind's own
    /// type, for its [`JobKind::stored`]) and queues its job, in one transaction,
    /// unless the queue already holds `capacity` jobs. Returns the subject's id, or
    /// `None` when the queue was full or the kind stored nothing.
    pub async fn submit(
        &self,
        kind: &str,
        request: &Payload,
        capacity: u64,
    ) -> Result<Option<String>> {
        let kind = self
            .kinds
            .get(kind)
            .cloned()
            .ok_or_else(|| StoreError::Corrupt(format!("no kind {kind:?}")))?;
        let subject_id = uuid::Uuid::now_v7().to_string();
        let mut tx = self.db.begin_enqueue().await?;
        match queue::enqueue(&mut tx, &*kind, &subject_id, request, capacity).await? {
            queue::Enqueue::Queued => {
                tx.commit().await?;
                Ok(Some(subject_id))
            }
            queue::Enqueue::Full | queue::Enqueue::Conflict => {
                tx.rollback().await?;
                Ok(None)
            }
        }
    }

    /// The plan with this id, with its result or error.
    pub async fn get(&self, id: &str) -> Result<Option<PlanRecord>> {
        plans::get(&self.db, id).await
    }

    /// A page of plans, newest first.
    pub async fn list(&self, query: &ListQuery) -> Result<Page> {
        plans::list(&self.db, query).await
    }

    /// The same page, each plan with its request and its result's figures, in one
    /// query (no schedule rows are read).
    pub async fn list_figures(&self, query: &ListQuery) -> Result<Page<ListedPlan>> {
        plans::list_figures(&self.db, query).await
    }

    /// Cancels a queued or running plan. A running plan's worker loses its lease, so
    /// its result is discarded when it arrives.
    pub async fn cancel(&self, id: &str) -> Result<Cancel> {
        let found = queue::cancel(&self.db, &*self.plan_kind()?, id).await?;
        if found == queue::Cancelled::NotFound {
            return Ok(Cancel::NotFound);
        }
        let record = plans::get(&self.db, id)
            .await?
            .ok_or_else(|| StoreError::Corrupt(format!("plan {id} vanished")))?;
        Ok(if found == queue::Cancelled::Now {
            Cancel::Cancelled(record)
        } else {
            Cancel::AlreadyFinished(record)
        })
    }

    /// Deletes a plan with its job, result and everything stored with it; false when
    /// there was no such plan. Its Idempotency-Key goes with it.
    pub async fn delete(&self, id: &str) -> Result<bool> {
        plans::delete(&self.db, id).await
    }

    /// Leases the oldest queued job of any kind this store serves to `owner` for
    /// `lease`, atomically; its kind has marked its subject running and decoded its
    /// request.
    pub async fn claim_job(&self, owner: &str, lease: Duration) -> Result<Option<Claimed>> {
        queue::claim(&self.db, &self.kinds, owner, lease).await
    }

    /// Extends `owner`'s lease on job `job_id`. False when the lease is lost (the
    /// subject was cancelled or deleted, or the job was requeued).
    pub async fn heartbeat_job(&self, job_id: &str, owner: &str, lease: Duration) -> Result<bool> {
        queue::heartbeat(&self.db, job_id, owner, lease).await
    }

    /// Records how `owner`'s attempt at job `job_id` ended, in one transaction, only
    /// if `owner` still holds the lease. False when the outcome was discarded.
    pub async fn finish_job(&self, job_id: &str, owner: &str, outcome: &Outcome) -> Result<bool> {
        queue::finish(&self.db, &self.kinds, job_id, owner, outcome).await
    }

    /// Leases the oldest queued plan job to `owner` for `lease` ([`Store::claim_job`]
    /// restricted to plans, with the plan's request as its type).
    pub async fn claim(&self, owner: &str, lease: Duration) -> Result<Option<ClaimedJob>> {
        let plans_only = kind::Kinds::default().with(self.plan_kind()?);
        let Some(job) = queue::claim(&self.db, &plans_only, owner, lease).await? else {
            return Ok(None);
        };
        let request = job
            .request
            .downcast::<PlanRequest>()
            .map_err(|_| StoreError::Corrupt("a plan job without a plan request".into()))?;
        Ok(Some(ClaimedJob {
            plan_id: job.subject_id,
            attempt: job.attempt,
            request: *request,
        }))
    }

    /// Extends `owner`'s lease on the job of plan `plan_id` ([`Store::heartbeat_job`]).
    pub async fn heartbeat(&self, plan_id: &str, owner: &str, lease: Duration) -> Result<bool> {
        match queue::job_of(&self.db, PlanKind::NAME, plan_id).await? {
            Some(job_id) => self.heartbeat_job(&job_id, owner, lease).await,
            None => Ok(false),
        }
    }

    /// Records how `owner`'s attempt at plan `plan_id` ended ([`Store::finish_job`]).
    pub async fn finish(&self, plan_id: &str, owner: &str, outcome: &JobOutcome) -> Result<bool> {
        let Some(job_id) = queue::job_of(&self.db, PlanKind::NAME, plan_id).await? else {
            return Ok(false);
        };
        let outcome = match outcome {
            JobOutcome::Succeeded(result) => Outcome::Succeeded(Box::new((**result).clone())),
            JobOutcome::Failed(err) => Outcome::Failed(err.clone()),
            JobOutcome::Retry(reason) => Outcome::Retry(reason.clone()),
        };
        self.finish_job(&job_id, owner, &outcome).await
    }

    /// Puts jobs whose lease has expired back on the queue; a job that had its
    /// `max_attempts`-th attempt fails its subject instead.
    pub async fn requeue_expired(&self, max_attempts: u32) -> Result<Recovered> {
        queue::requeue_expired(&self.db, &self.kinds, max_attempts).await
    }

    /// Deletes up to `batch` final subjects of each kind (plans: succeeded, failed,
    /// cancelled) that finished before `before`, with their jobs and events, as DELETE
    /// does; returns their ids.
    pub async fn sweep(&self, before: DateTime<Utc>, batch: u32) -> Result<Vec<String>> {
        let mut all = Vec::new();
        for kind in self.kinds.all() {
            all.extend(queue::sweep(&self.db, kind.as_ref(), before, batch).await?);
        }
        Ok(all)
    }

    /// Forgets the Idempotency-Keys of plans created before `before`; returns how many.
    pub async fn forget_keys(&self, before: DateTime<Utc>) -> Result<u64> {
        let plans = plans::forget_keys(&self.db, "plans", before).await?;
        Ok(plans + plans::forget_keys(&self.db, fleets::TABLE, before).await?)
    }

    /// Stores a fleet plan with its queued job (as [`Store::enqueue`] a plan).
    pub async fn enqueue_fleet(
        &self,
        plan: NewFleetPlan,
        capacity: u64,
    ) -> Result<Enqueued<FleetPlanRecord>> {
        fleets::enqueue(&self.db, &*self.kind(FleetKind::NAME)?, plan, capacity).await
    }

    /// The fleet plan with this id.
    pub async fn get_fleet(&self, id: &str) -> Result<Option<FleetPlanRecord>> {
        fleets::get(&self.db, id).await
    }

    /// A page of fleet plans, newest first.
    pub async fn list_fleets(&self, query: &ListQuery) -> Result<Page> {
        fleets::list(&self.db, query).await
    }

    /// Cancels a queued or running fleet plan (as [`Store::cancel`] a plan).
    pub async fn cancel_fleet(&self, id: &str) -> Result<Cancel<FleetPlanRecord>> {
        let found = queue::cancel(&self.db, &*self.kind(FleetKind::NAME)?, id).await?;
        if found == queue::Cancelled::NotFound {
            return Ok(Cancel::NotFound);
        }
        let record = fleets::get(&self.db, id)
            .await?
            .ok_or_else(|| StoreError::Corrupt(format!("fleet plan {id} vanished")))?;
        Ok(if found == queue::Cancelled::Now {
            Cancel::Cancelled(record)
        } else {
            Cancel::AlreadyFinished(record)
        })
    }

    /// Deletes a fleet plan with its job and event; false when there was none.
    pub async fn delete_fleet(&self, id: &str) -> Result<bool> {
        plans::delete_in(&self.db, FleetKind::NAME, fleets::TABLE, id).await
    }

    /// Returns the space deleted rows took to the file system, where the backend can.
    pub async fn reclaim_space(&self) -> Result<()> {
        self.db.reclaim_space().await
    }

    /// Claims up to `limit` pending deliveries that are due, for `lease` (a crash
    /// mid-attempt leaves them due again after it).
    pub async fn due_deliveries(&self, limit: u32, lease: Duration) -> Result<Vec<Delivery>> {
        outbox::due_deliveries(&self.db, limit, lease).await
    }

    /// Records the outcome of an attempt of the delivery of event `event_id`.
    pub async fn delivery_attempted(
        &self,
        event_id: &str,
        outcome: &DeliveryOutcome,
    ) -> Result<()> {
        outbox::delivery_attempted(&self.db, event_id, outcome).await
    }

    /// How many plans are in each status.
    pub async fn status_counts(&self) -> Result<StatusCounts> {
        plans::status_counts(&self.db, "plans").await
    }

    /// How many fleet plans are in each status.
    pub async fn fleet_status_counts(&self) -> Result<StatusCounts> {
        plans::status_counts(&self.db, fleets::TABLE).await
    }
}

/// Now, at the microsecond precision both backends keep (SQLite's text and
/// PostgreSQL's `TIMESTAMPTZ`), so that what a caller is told equals what it reads
/// back.
fn now() -> DateTime<Utc> {
    let t = Utc::now();
    DateTime::from_timestamp_micros(t.timestamp_micros()).unwrap_or(t)
}

/// A time in the text form the SQLite store keeps (sortable RFC 3339, microseconds, `Z`).
fn time_text(t: DateTime<Utc>) -> String {
    t.format("%Y-%m-%dT%H:%M:%S%.6fZ").to_string()
}

fn parse_time(s: &str) -> Result<DateTime<Utc>> {
    DateTime::parse_from_rfc3339(s)
        .map(|t| t.with_timezone(&Utc))
        .map_err(|e| StoreError::Corrupt(format!("time {s:?}: {e}")))
}

/// Unix milliseconds `lease` from now: the deadline of a lease.
fn deadline_ms(lease: Duration) -> i64 {
    Utc::now().timestamp_millis() + i64::try_from(lease.as_millis()).unwrap_or(i64::MAX / 2)
}
