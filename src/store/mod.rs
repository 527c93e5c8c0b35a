//! Durable storage of the subjects (plans, fleet plans), their job queue and their
//! results.
//!
//! Every SQL statement of the crate lives under this folder. The HTTP layer and the
//! worker pool see only [`Store`] and the plain data types below. Two backends:
//! SQLite (the embedded default, one process) and PostgreSQL (any number of replicas
//! on one queue: claims with `FOR UPDATE SKIP LOCKED`, wake-ups with `LISTEN/NOTIFY`).
//!
//! Each store operation is written once, for both backends and every subject:
//!
//! - `subject.rs`: a resource as one typed [`Subject`] (its kind's name, table, URL
//!   root, request and result types, event summary);
//! - `kind.rs`: the one adapter from a subject and its [`Engine`] to a [`JobKind`], and
//!   the registry of kinds ([`Kinds`]);
//! - `subjects.rs`: any subject's rows (the one enqueue, get, list, delete);
//! - `lifecycle.rs`: any subject's life (its state at each step of its job, written
//!   once) and the duties every kind gets alike (events, retention, forgotten keys,
//!   counts);
//! - `queue.rs`: the queue's rules (capacity, claim, lease, heartbeat, fenced finish,
//!   requeue, cancel), on `jobs` alone;
//! - `plans.rs` ([`Plans`]) and `fleets.rs` ([`FleetPlans`]): the two subjects;
//!   `results.rs`: a plan's result as rows; `outbox.rs`: the webhook outbox;
//! - `shifts.rs`: shifts (docs/fleet.md §9), each a row with its document and state and
//!   its revisions' fleet plans; not a subject (the shift machine decides, it keeps);
//! - `robots.rs`: the registered robots and their live state (docs/service.md#robots), with
//!   the ingestion of the VDA 5050 listener's reports; not a subject (no job);
//! - `rows.rs`: rows read back into types; `columns.rs`: a row by column name;
//!   `records.rs`: the plain data types.
//!
//! What differs between the backends is in `dialect.rs` (placeholders, time encoding,
//! how a transaction starts, row locks, NOTIFY), and how each connects in `sqlite.rs`
//! and `postgres.rs`.
//!
//! The queue is at-least-once with a lease: a worker claims a job, heartbeats while
//! it solves, and writes the result only while it still holds the lease, so a job
//! that was requeued after a crash never ends with two results.

mod columns;
mod dialect;
mod fleets;
mod kind;
mod lifecycle;
mod outbox;
mod plans;
mod postgres;
mod queue;
mod records;
mod results;
mod robots;
mod rows;
mod shifts;
mod sqlite;
mod subject;
mod subjects;

use std::time::Duration;

use chrono::{DateTime, Utc};

use crate::model::robot::RobotRegistration;
use crate::vda5050::{Ingested, Report, RobotKey};

pub use columns::StoredRow;
pub use dialect::{Arg, Row, Tx};
pub use fleets::{FleetPlanRecord, FleetPlans, NewFleetPlan};
pub use kind::{Claimed, JobKind, Kind, Kinds, Outcome, Payload};
pub use plans::{NewPlan, PlanRecord, Plans};
pub use records::{
    Cancel, Delivery, DeliveryOutcome, DeliveryStatus, Enqueued, ListQuery, ListedPlan,
    NotifyState, Page, PlanStatus, PlanSummary, Recovered, StatusCounts,
};
pub use robots::{Registered, RobotPage, RobotRecord, Sighting};
pub use shifts::{Lock, NewShift, PlanOutcome, ShiftContext, ShiftRecord, ShiftSummary};
pub use subject::{readable_json, Common, Engine, New, Record, Retain, StepFuture, Subject};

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
    /// The kinds of job this process serves ([`Store::with_kinds`]).
    kinds: Kinds,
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
    /// default pool size, and applies the migrations. It serves no kind of job until
    /// it is given some ([`Store::with_kinds`]).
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
                kinds: Kinds::default(),
                listen_pool: None,
            })
        } else if url.starts_with("postgres://") || url.starts_with("postgresql://") {
            let (db, listen_pool) = postgres::connect(url, max_connections).await?;
            Ok(Store {
                db,
                kinds: Kinds::default(),
                listen_pool: Some(listen_pool),
            })
        } else {
            Err(StoreError::UnsupportedUrl(url.to_string()))
        }
    }

    /// This store serving `kinds` (the registry `src/service.rs` fills): their jobs
    /// are claimed, and their subjects swept, counted and cancelled.
    pub fn with_kinds(mut self, kinds: Kinds) -> Store {
        self.kinds = kinds;
        self
    }

    /// The kinds this store serves.
    pub fn kinds(&self) -> &Kinds {
        &self.kinds
    }

    /// The registered kind of subject `S`.
    fn kind_of<S: Subject>(&self) -> Result<&std::sync::Arc<dyn JobKind>> {
        self.kinds
            .get(S::KIND)
            .ok_or_else(|| StoreError::Corrupt(format!("no {} kind is registered", S::KIND)))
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
    /// until `shutdown`: a queued job signals `wake`, a subject that ended or was
    /// deleted is sent on `finished`. Returns at once on SQLite, which has no other
    /// process.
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

    /// Stores a subject and its queued job in one transaction, unless the queue already
    /// holds `capacity` jobs (of any kind) or the Idempotency-Key says otherwise: the
    /// one enqueue.
    pub async fn enqueue<S: Subject>(
        &self,
        new: New<S>,
        capacity: u64,
    ) -> Result<Enqueued<Record<S>>> {
        subjects::enqueue(&self.db, new, capacity).await
    }

    /// The subject with this id, with its result or error.
    pub async fn get<S: Subject>(&self, id: &str) -> Result<Option<Record<S>>> {
        subjects::get(&self.db, id).await
    }

    /// A page of subjects, newest first.
    pub async fn list<S: Subject>(&self, query: &ListQuery) -> Result<Page> {
        subjects::list::<S>(&self.db, query).await
    }

    /// A page of plans, each with its request and its result's figures, in one query
    /// (no schedule rows are read): the plan list of the pages for people.
    pub async fn list_figures(&self, query: &ListQuery) -> Result<Page<ListedPlan>> {
        plans::list_figures(&self.db, query).await
    }

    /// Cancels a queued or running subject. A running one's worker loses its lease, so
    /// its result is discarded when it arrives.
    pub async fn cancel<S: Subject>(&self, id: &str) -> Result<Cancel<Record<S>>> {
        let found = queue::cancel(&self.db, &**self.kind_of::<S>()?, id).await?;
        if found == queue::Cancelled::NotFound {
            return Ok(Cancel::NotFound);
        }
        let record = subjects::get::<S>(&self.db, id)
            .await?
            .ok_or_else(|| StoreError::Corrupt(format!("{} {id} vanished", S::NOUN)))?;
        Ok(if found == queue::Cancelled::Now {
            Cancel::Cancelled(record)
        } else {
            Cancel::AlreadyFinished(record)
        })
    }

    /// The resource that owns subject `id` ([`Subject::OWNER`]: a shift owns its
    /// revisions' fleet plans), if one does.
    pub async fn owner_of<S: Subject>(&self, id: &str) -> Result<Option<String>> {
        subjects::owner::<S>(&self.db, id).await
    }

    /// Deletes a subject with its job, result and everything stored with it; false
    /// when there was none. Its Idempotency-Key goes with it.
    pub async fn delete<S: Subject>(&self, id: &str) -> Result<bool> {
        subjects::delete::<S>(&self.db, id).await
    }

    /// Leases the oldest queued job of any kind this store serves to `owner` for
    /// `lease`, atomically: the one claim. Its subject is running, and its request
    /// decoded by its kind.
    pub async fn claim(&self, owner: &str, lease: Duration) -> Result<Option<Claimed>> {
        queue::claim(&self.db, &self.kinds, owner, lease).await
    }

    /// Extends `owner`'s lease on job `job_id`. False when the lease is lost (the
    /// subject was cancelled or deleted, or the job was requeued).
    pub async fn heartbeat(&self, job_id: &str, owner: &str, lease: Duration) -> Result<bool> {
        queue::heartbeat(&self.db, job_id, owner, lease).await
    }

    /// Records how `owner`'s attempt at job `job_id` ended, in one transaction, only
    /// if `owner` still holds the lease. False when the outcome was discarded.
    pub async fn finish(&self, job_id: &str, owner: &str, outcome: &Outcome) -> Result<bool> {
        queue::finish(&self.db, &self.kinds, job_id, owner, outcome).await
    }

    /// Puts jobs whose lease has expired back on the queue; a job that had its
    /// `max_attempts`-th attempt fails its subject instead.
    pub async fn requeue_expired(&self, max_attempts: u32) -> Result<Recovered> {
        queue::requeue_expired(&self.db, &self.kinds, max_attempts).await
    }

    /// Deletes up to `batch` final subjects of each kind (succeeded, failed, cancelled)
    /// that finished longer ago than the kind keeps them (`retain`, the service's
    /// setting, unless the kind keeps them less: [`Subject::RETAIN`]), with their jobs
    /// and events, as DELETE does; returns their ids.
    pub async fn sweep(
        &self,
        now: DateTime<Utc>,
        retain: Duration,
        batch: u32,
    ) -> Result<Vec<String>> {
        let mut all = Vec::new();
        for kind in self.kinds.all() {
            let kept = chrono::Duration::from_std(kind.retained_for(retain))
                .unwrap_or(chrono::Duration::MAX);
            let before = now
                .checked_sub_signed(kept)
                .unwrap_or(DateTime::<Utc>::MIN_UTC);
            all.extend(queue::sweep(&self.db, kind.as_ref(), before, batch).await?);
        }
        Ok(all)
    }

    /// Forgets the Idempotency-Keys of every kind's subjects created before `before`;
    /// returns how many.
    pub async fn forget_keys(&self, before: DateTime<Utc>) -> Result<u64> {
        let mut forgotten = 0;
        for kind in self.kinds.all() {
            forgotten += lifecycle::forget_keys(&self.db, kind.as_ref(), before).await?;
        }
        Ok(forgotten)
    }

    /// How many subjects of each kind are in each status, by kind (its table's name).
    pub async fn status_counts(&self) -> Result<Vec<(&'static str, StatusCounts)>> {
        let mut all = Vec::new();
        for kind in self.kinds.all() {
            all.push((
                kind.table(),
                lifecycle::status_counts(&self.db, kind.as_ref()).await?,
            ));
        }
        Ok(all)
    }

    /// How many jobs of any kind wait for a worker.
    pub async fn queue_depth(&self) -> Result<u64> {
        queue::depth(&self.db).await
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
}

/// The registered robots (docs/service.md#robots) and the ingestion of what they say (docs/service.md#vda-5050-listener).
impl Store {
    /// Registers robot `id`, or replaces its registration (PUT), unless another robot
    /// has the same VDA 5050 identity.
    pub async fn register_robot(
        &self,
        id: &str,
        registration: &RobotRegistration,
    ) -> Result<Registered> {
        robots::register(&self.db, id, registration).await
    }

    /// Robot `id` with what it last said, if registered.
    pub async fn get_robot(&self, id: &str) -> Result<Option<RobotRecord>> {
        robots::get(&self.db, id).await
    }

    /// Up to `limit` robots in id order, after `after_id` when given.
    pub async fn list_robots(&self, limit: u32, after_id: Option<&str>) -> Result<RobotPage> {
        robots::list(&self.db, limit, after_id).await
    }

    /// Deletes robot `id`; false when there was none.
    pub async fn delete_robot(&self, id: &str) -> Result<bool> {
        robots::delete(&self.db, id).await
    }

    /// Keeps one report (see src/vda5050/report.rs): a state only when newer than the
    /// stored one (by observed_at, then header_id) in ONE conditional UPDATE statement
    /// (several replicas write concurrently); a connection always (in arrival order); a
    /// factsheet always. An unknown identity is upserted into the unregistered
    /// sightings.
    pub async fn ingest(&self, report: &Report, received_at: DateTime<Utc>) -> Result<Ingested> {
        let batch = [(report.clone(), received_at)];
        let outcomes = robots::ingest(&self.db, &batch).await?;
        outcomes
            .first()
            .copied()
            .ok_or_else(|| StoreError::Corrupt("no outcome of an ingested report".into()))
    }

    /// The same for many reports in one transaction, in order (the listener batches
    /// bursts); the outcomes in the order of `reports`.
    pub async fn ingest_batch(&self, reports: &[(Report, DateTime<Utc>)]) -> Result<Vec<Ingested>> {
        if reports.is_empty() {
            return Ok(Vec::new());
        }
        robots::ingest(&self.db, reports).await
    }

    /// A dropped message's reason becomes the robot's `last_error` (no-op for an
    /// unknown robot).
    pub async fn record_invalid(
        &self,
        robot: &RobotKey,
        reason: &str,
        received_at: DateTime<Utc>,
    ) -> Result<()> {
        robots::record_invalid(&self.db, robot, reason, received_at).await
    }

    /// Up to `limit` unregistered sightings, newest first.
    pub async fn unregistered(&self, limit: u32) -> Result<Vec<Sighting>> {
        robots::unregistered(&self.db, limit).await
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
