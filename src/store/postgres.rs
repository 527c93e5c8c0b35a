//! The PostgreSQL backend: any number of replicas share one queue.
//!
//! - A claim is one `UPDATE … WHERE plan_id = (SELECT … FOR UPDATE SKIP LOCKED LIMIT 1)`,
//!   so replicas never wait on each other's claims and never claim the same job; the
//!   lease, heartbeat and fenced result write are those of the SQLite backend.
//! - Enqueues take one transaction-scoped advisory lock, so that the queue-capacity
//!   check and the insert are atomic across replicas (two concurrent `COUNT`s under
//!   READ COMMITTED would both see room). An Idempotency-Key is a unique column, and
//!   the insert is `ON CONFLICT DO NOTHING`.
//! - Every transaction that touches a job and its plan locks the `jobs` row first and
//!   the `plans` row second, so that a claim, a cancel, a delete and a finish never
//!   deadlock.
//! - Each commit that queues a job notifies [`QUEUED`], each that ends or deletes a
//!   plan notifies [`FINISHED`] with its id; [`PgStore::relay`] turns those into the
//!   wake-ups the workers, `Prefer: wait` and the webhook loop of this replica sleep
//!   on. NOTIFY is delivered at commit, so a woken worker finds the job.

use std::str::FromStr;
use std::sync::Arc;
use std::time::Duration;

use chrono::{DateTime, Utc};
use sqlx::postgres::{PgConnectOptions, PgListener, PgPool, PgPoolOptions, PgRow};
use sqlx::{Row, Transaction};
use tokio::sync::{broadcast, watch, Notify};
use tracing::{info, warn};

use super::rows::{self, StoredRow, PLAN_COLUMNS};
use super::{
    deadline_ms, time_text, Cancel, ClaimedJob, Delivery, DeliveryOutcome, Enqueued, JobOutcome,
    ListQuery, ListedPlan, NewPlan, NotifyState, Outage, Page, PlanRecord, PlanStatus, Recovered,
    Result, StatusCounts, StoreError,
};
use crate::model::{PlanResult, SolveError};

/// Channel notified when a job is queued (a new plan, a retry, a requeued lease).
pub(super) const QUEUED: &str = "amr_planner_queued";
/// Channel notified with a plan's id when it ends, is cancelled or is deleted.
pub(super) const FINISHED: &str = "amr_planner_finished";

/// Key of the transaction-scoped advisory lock that serialises enqueues (the ASCII of
/// "amrplan" as a number; any constant no other application on the database uses).
const ENQUEUE_LOCK: i64 = 0x0061_6d72_706c_616e;

/// How long a caller waits for a pooled connection (including connecting) before the
/// request is answered 503: well under the HTTP request timeout.
const ACQUIRE_TIMEOUT: Duration = Duration::from_secs(3);

/// How long the relay waits before it connects again after losing its connection.
const RELISTEN_AFTER: Duration = Duration::from_secs(1);

/// A pool of connections to one PostgreSQL database.
#[derive(Debug, Clone)]
pub(super) struct PgStore {
    pool: PgPool,
    /// The one connection `LISTEN` holds, apart from `pool`, so that notifications
    /// never take a connection from the requests and workers.
    listen_pool: PgPool,
}

impl PgStore {
    pub(super) async fn connect(url: &str, max_connections: u32) -> Result<PgStore> {
        let options = PgConnectOptions::from_str(url)?.application_name("amr-planner");
        let listen_pool = PgPoolOptions::new()
            .max_connections(1)
            .acquire_timeout(ACQUIRE_TIMEOUT)
            .connect_lazy_with(options.clone());
        let pool = PgPoolOptions::new()
            .max_connections(max_connections)
            .acquire_timeout(ACQUIRE_TIMEOUT)
            // A connection that died with its server (a restart, a failover) is found
            // out before it is handed to a caller, and replaced.
            .test_before_acquire(true)
            .connect_with(options)
            .await?;
        // sqlx holds an advisory lock while it migrates, so replicas that start
        // together apply each migration once.
        sqlx::migrate!("./migrations/postgres").run(&pool).await?;
        Ok(PgStore { pool, listen_pool })
    }

    pub(super) async fn ping(&self) -> Result<()> {
        sqlx::query("SELECT 1").execute(&self.pool).await?;
        Ok(())
    }

    pub(super) async fn enqueue(&self, plan: NewPlan, capacity: u64) -> Result<Enqueued> {
        let request_json = rows::request_json(&plan.request)?;
        let mut tx = self.pool.begin().await?;
        // Held to the commit: the count below and the insert are one step across replicas.
        sqlx::query("SELECT pg_advisory_xact_lock($1)")
            .bind(ENQUEUE_LOCK)
            .execute(&mut *tx)
            .await?;
        if let Some(key) = &plan.idempotency_key {
            if let Some(seen) = keyed(&mut *tx, key).await? {
                tx.rollback().await?;
                return self.replay(seen, &plan.body_sha256).await;
            }
        }
        let queued: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM jobs WHERE state = 'queued'")
            .fetch_one(&mut *tx)
            .await?;
        if u64::try_from(queued).unwrap_or(0) >= capacity {
            tx.rollback().await?;
            return Ok(Enqueued::QueueFull);
        }
        let id = uuid::Uuid::now_v7().to_string();
        let created_at = now();
        let inserted: Option<String> = sqlx::query_scalar(
            "INSERT INTO plans (id, status, label, request_json, idempotency_key, body_sha256, \
                                created_at, notify_url) \
             VALUES ($1, 'queued', $2, $3, $4, $5, $6, $7) \
             ON CONFLICT (idempotency_key) DO NOTHING RETURNING id",
        )
        .bind(&id)
        .bind(&plan.request.label)
        .bind(&request_json)
        .bind(&plan.idempotency_key)
        .bind(&plan.body_sha256)
        .bind(created_at)
        .bind(plan.request.notify.as_ref().map(|n| n.url.as_str()))
        .fetch_optional(&mut *tx)
        .await?;
        if inserted.is_none() {
            // Another transaction stored the key between the look-up and the insert
            // (not possible under the lock, but the unique index is what guarantees it).
            tx.rollback().await?;
            let key = plan.idempotency_key.as_deref().unwrap_or_default();
            let seen = keyed(&self.pool, key).await?;
            let seen = seen.ok_or_else(|| StoreError::Corrupt(format!("key {key:?} vanished")))?;
            return self.replay(seen, &plan.body_sha256).await;
        }
        sqlx::query("INSERT INTO jobs (plan_id, state) VALUES ($1, 'queued')")
            .bind(&id)
            .execute(&mut *tx)
            .await?;
        notify(&mut tx, QUEUED, &id).await?;
        tx.commit().await?;
        Ok(Enqueued::Created(PlanRecord {
            notify: rows::fresh_notify(&plan.request),
            id,
            status: PlanStatus::Queued,
            label: plan.request.label.clone(),
            created_at,
            started_at: None,
            finished_at: None,
            request: plan.request,
            result: None,
            error: None,
            attempts: 0,
        }))
    }

    /// What a request with `body_sha256` gets for a key that made plan `seen` (its id
    /// and body hash): that plan, or a reused key.
    async fn replay(&self, seen: (String, String), body_sha256: &str) -> Result<Enqueued> {
        let (id, hash) = seen;
        if hash != body_sha256 {
            return Ok(Enqueued::KeyReused);
        }
        self.get(&id)
            .await?
            .map(Enqueued::Replayed)
            .ok_or_else(|| StoreError::Corrupt(format!("plan {id} vanished")))
    }

    pub(super) async fn get(&self, id: &str) -> Result<Option<PlanRecord>> {
        // One snapshot for the plan and its result rows, so that a delete between the
        // reads cannot leave half a result.
        let mut tx = self
            .pool
            .begin_with("BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY")
            .await?;
        let sql = format!(
            "SELECT {PLAN_COLUMNS} FROM plans p JOIN jobs j ON j.plan_id = p.id WHERE p.id = $1"
        );
        let Some(row) = sqlx::query(&sql).bind(id).fetch_optional(&mut *tx).await? else {
            return Ok(None);
        };
        let mut record = rows::plan_record(&row)?;
        if record.status == PlanStatus::Succeeded {
            record.result = Some(result(&mut tx, id).await?);
        }
        if let Some(url) = record.request.notify.as_ref().map(|n| n.url.clone()) {
            record.notify = Some(notify_state(&mut tx, id, url).await?);
        }
        tx.commit().await?;
        Ok(Some(record))
    }

    pub(super) async fn list(&self, query: &ListQuery) -> Result<Page> {
        let found = self.list_rows(rows::LIST_SUMMARIES, query).await?;
        rows::page(found, query.limit, rows::summary, |p| &p.id)
    }

    pub(super) async fn list_figures(&self, query: &ListQuery) -> Result<Page<ListedPlan>> {
        let found = self.list_rows(rows::LIST_FIGURES, query).await?;
        rows::page(found, query.limit, rows::listed, |p| &p.summary.id)
    }

    /// Up to `limit + 1` rows of `select` (`rows::LIST_*`), newest first.
    async fn list_rows(&self, select: &str, query: &ListQuery) -> Result<Vec<PgRow>> {
        Ok(sqlx::query(&format!(
            "{select} WHERE ($1::text IS NULL OR p.status = $1) \
               AND ($2::text IS NULL OR p.id < $2) ORDER BY p.id DESC LIMIT $3"
        ))
        .bind(query.status.map(PlanStatus::as_str))
        .bind(&query.before_id)
        .bind(i64::from(query.limit) + 1)
        .fetch_all(&self.pool)
        .await?)
    }

    pub(super) async fn cancel(&self, id: &str) -> Result<Cancel> {
        let mut tx = self.pool.begin().await?;
        // The job first, then the plan: the order of every writer (module docs).
        sqlx::query("SELECT 1 FROM jobs WHERE plan_id = $1 FOR UPDATE")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        let status: Option<String> =
            sqlx::query_scalar("SELECT status FROM plans WHERE id = $1 FOR UPDATE")
                .bind(id)
                .fetch_optional(&mut *tx)
                .await?;
        let Some(status) = status else {
            tx.rollback().await?;
            return Ok(Cancel::NotFound);
        };
        let finished = rows::parse_status(&status)?.is_final();
        if !finished {
            let now = now();
            sqlx::query("UPDATE plans SET status = 'cancelled', finished_at = $1 WHERE id = $2")
                .bind(now)
                .bind(id)
                .execute(&mut *tx)
                .await?;
            outbox(
                &mut tx,
                id,
                PlanStatus::Cancelled,
                now,
                serde_json::Value::Null,
            )
            .await?;
            sqlx::query(
                "UPDATE jobs SET state = 'done', lease_owner = NULL, lease_expires_ms = NULL \
                 WHERE plan_id = $1",
            )
            .bind(id)
            .execute(&mut *tx)
            .await?;
            notify(&mut tx, FINISHED, id).await?;
        }
        tx.commit().await?;
        let record = self
            .get(id)
            .await?
            .ok_or_else(|| StoreError::Corrupt(format!("plan {id} vanished")))?;
        Ok(if finished {
            Cancel::AlreadyFinished(record)
        } else {
            Cancel::Cancelled(record)
        })
    }

    /// Removes the plan and, by `ON DELETE CASCADE`, everything stored with it. A
    /// worker still solving it loses its lease with the job row.
    pub(super) async fn delete(&self, id: &str) -> Result<bool> {
        let mut tx = self.pool.begin().await?;
        sqlx::query("SELECT 1 FROM jobs WHERE plan_id = $1 FOR UPDATE")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        let deleted = sqlx::query("DELETE FROM plans WHERE id = $1")
            .bind(id)
            .execute(&mut *tx)
            .await?
            .rows_affected();
        if deleted > 0 {
            notify(&mut tx, FINISHED, id).await?;
        }
        tx.commit().await?;
        Ok(deleted > 0)
    }

    pub(super) async fn claim(&self, owner: &str, lease: Duration) -> Result<Option<ClaimedJob>> {
        let now = now();
        let mut tx = self.pool.begin().await?;
        let claimed = sqlx::query(
            "UPDATE jobs SET state = 'running', attempts = attempts + 1, lease_owner = $1, \
                             heartbeat_at = $2, lease_expires_ms = $3 \
             WHERE plan_id = (SELECT plan_id FROM jobs WHERE state = 'queued' \
                              ORDER BY plan_id LIMIT 1 FOR UPDATE SKIP LOCKED) \
             RETURNING plan_id, attempts",
        )
        .bind(owner)
        .bind(now)
        .bind(deadline_ms(lease))
        .fetch_optional(&mut *tx)
        .await?;
        let Some(row) = claimed else {
            tx.rollback().await?;
            return Ok(None);
        };
        let plan_id: String = row.try_get("plan_id")?;
        let attempts: i64 = row.try_get("attempts")?;
        let request_json: String = sqlx::query_scalar(
            "UPDATE plans SET status = 'running', started_at = $1 WHERE id = $2 \
             RETURNING request_json",
        )
        .bind(now)
        .bind(&plan_id)
        .fetch_one(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(Some(ClaimedJob {
            request: rows::parse_request(&request_json)?,
            attempt: u32::try_from(attempts).unwrap_or(u32::MAX),
            plan_id,
        }))
    }

    pub(super) async fn heartbeat(
        &self,
        plan_id: &str,
        owner: &str,
        lease: Duration,
    ) -> Result<bool> {
        let done = sqlx::query(
            "UPDATE jobs SET heartbeat_at = $1, lease_expires_ms = $2 \
             WHERE plan_id = $3 AND lease_owner = $4 AND state = 'running'",
        )
        .bind(now())
        .bind(deadline_ms(lease))
        .bind(plan_id)
        .bind(owner)
        .execute(&self.pool)
        .await?;
        Ok(done.rows_affected() == 1)
    }

    pub(super) async fn finish(
        &self,
        plan_id: &str,
        owner: &str,
        outcome: &JobOutcome,
    ) -> Result<bool> {
        let mut tx = self.pool.begin().await?;
        let (job_state, last_error) = rows::job_after(outcome);
        // The fence: only the worker that still holds the lease may write an outcome.
        let held = sqlx::query(
            "UPDATE jobs SET state = $1, lease_owner = NULL, lease_expires_ms = NULL, \
                             last_error = COALESCE($2, last_error) \
             WHERE plan_id = $3 AND lease_owner = $4 AND state = 'running'",
        )
        .bind(job_state)
        .bind(last_error)
        .bind(plan_id)
        .bind(owner)
        .execute(&mut *tx)
        .await?;
        if held.rows_affected() != 1 {
            tx.rollback().await?;
            return Ok(false);
        }
        let now = now();
        match outcome {
            JobOutcome::Retry(_) => {
                sqlx::query(
                    "UPDATE plans SET status = 'queued' WHERE id = $1 AND status = 'running'",
                )
                .bind(plan_id)
                .execute(&mut *tx)
                .await?;
                notify(&mut tx, QUEUED, plan_id).await?;
            }
            JobOutcome::Failed(err) => {
                fail_plan(&mut tx, plan_id, err, now).await?;
            }
            JobOutcome::Succeeded(result) => {
                sqlx::query(
                    "UPDATE plans SET status = 'succeeded', finished_at = $1, \
                                      error_code = NULL, error_detail = NULL \
                     WHERE id = $2 AND status = 'running'",
                )
                .bind(now)
                .bind(plan_id)
                .execute(&mut *tx)
                .await?;
                rows::insert_result!(sqlx::Postgres, &mut tx, plan_id, result);
                let summary = rows::success_summary(result);
                outbox(&mut tx, plan_id, PlanStatus::Succeeded, now, summary).await?;
                notify(&mut tx, FINISHED, plan_id).await?;
            }
        }
        tx.commit().await?;
        Ok(true)
    }

    pub(super) async fn requeue_expired(&self, max_attempts: u32) -> Result<Recovered> {
        let now_ms = Utc::now().timestamp_millis();
        let mut tx = self.pool.begin().await?;
        // Replicas that run this at the same moment: the second waits for the first's
        // row locks, finds the rows changed and no longer expired, and leaves them.
        let expired = sqlx::query(
            "UPDATE jobs SET state = CASE WHEN attempts >= $1 THEN 'done' ELSE 'queued' END, \
                             lease_owner = NULL, lease_expires_ms = NULL, \
                             last_error = 'the worker stopped heartbeating' \
             WHERE state = 'running' AND lease_expires_ms < $2 \
             RETURNING plan_id, state",
        )
        .bind(i64::from(max_attempts))
        .bind(now_ms)
        .fetch_all(&mut *tx)
        .await?;
        let mut recovered = Recovered::default();
        let now = now();
        for row in &expired {
            let plan_id: String = row.try_get("plan_id")?;
            let state: String = row.try_get("state")?;
            if state == "queued" {
                sqlx::query(
                    "UPDATE plans SET status = 'queued' WHERE id = $1 AND status = 'running'",
                )
                .bind(&plan_id)
                .execute(&mut *tx)
                .await?;
                notify(&mut tx, QUEUED, &plan_id).await?;
                recovered.requeued += 1;
            } else {
                let err = rows::interrupted_too_often(max_attempts);
                fail_plan(&mut tx, &plan_id, &err, now).await?;
                recovered.failed += 1;
            }
        }
        tx.commit().await?;
        Ok(recovered)
    }

    pub(super) async fn sweep(&self, before: DateTime<Utc>, batch: u32) -> Result<Vec<String>> {
        // SKIP LOCKED: replicas sweeping at once take different plans, and a plan a
        // request is cancelling or deleting right now is left for the next sweep.
        let ids = sqlx::query_scalar(
            "WITH swept AS ( \
                 DELETE FROM plans WHERE id IN ( \
                     SELECT j.plan_id FROM jobs j JOIN plans p ON p.id = j.plan_id \
                     WHERE p.status IN ('succeeded', 'failed', 'cancelled') \
                       AND p.finished_at < $1 \
                       AND NOT EXISTS (SELECT 1 FROM deliveries d \
                                       WHERE d.plan_id = p.id AND d.status = 'pending') \
                     ORDER BY p.finished_at LIMIT $2 FOR UPDATE OF j, p SKIP LOCKED) \
                 RETURNING id) \
             SELECT id, pg_notify($3, id) FROM swept",
        )
        .bind(before)
        .bind(i64::from(batch))
        .bind(FINISHED)
        .fetch_all(&self.pool)
        .await?;
        Ok(ids)
    }

    pub(super) async fn forget_keys(&self, before: DateTime<Utc>) -> Result<u64> {
        let done = sqlx::query(
            "UPDATE plans SET idempotency_key = NULL \
             WHERE idempotency_key IS NOT NULL AND created_at < $1",
        )
        .bind(before)
        .execute(&self.pool)
        .await?;
        Ok(done.rows_affected())
    }

    /// Nothing to do: autovacuum makes the space of deleted rows reusable, and a
    /// `VACUUM FULL` that gave it back to the file system would lock the tables.
    pub(super) async fn reclaim_space(&self) -> Result<()> {
        Ok(())
    }

    pub(super) async fn due_deliveries(
        &self,
        limit: u32,
        lease: Duration,
    ) -> Result<Vec<Delivery>> {
        let now_ms = Utc::now().timestamp_millis();
        // SKIP LOCKED: replicas looking at once claim different events.
        let claimed = sqlx::query(&format!(
            "UPDATE deliveries SET next_attempt_ms = $1 WHERE plan_id IN \
             (SELECT plan_id FROM deliveries WHERE status = 'pending' AND next_attempt_ms <= $2 \
              ORDER BY next_attempt_ms LIMIT $3 FOR UPDATE SKIP LOCKED) \
             RETURNING {}",
            rows::DELIVERY_COLUMNS
        ))
        .bind(now_ms + i64::try_from(lease.as_millis()).unwrap_or(i64::MAX / 4))
        .bind(now_ms)
        .bind(i64::from(limit))
        .fetch_all(&self.pool)
        .await?;
        claimed.iter().map(rows::delivery).collect()
    }

    pub(super) async fn delivery_attempted(
        &self,
        plan_id: &str,
        outcome: &DeliveryOutcome,
    ) -> Result<()> {
        let (status, next_ms, error, delivered_at) = match outcome {
            DeliveryOutcome::Delivered => ("delivered", None, None, Some(now())),
            DeliveryOutcome::RetryAt(at, e) => ("pending", Some(*at), Some(e.as_str()), None),
            DeliveryOutcome::Failed(e) => ("failed", None, Some(e.as_str()), None),
        };
        sqlx::query(
            "UPDATE deliveries SET status = $1, attempts = attempts + 1, \
                 next_attempt_ms = COALESCE($2, next_attempt_ms), \
                 last_error = COALESCE($3, last_error), delivered_at = $4 \
             WHERE plan_id = $5 AND status = 'pending'",
        )
        .bind(status)
        .bind(next_ms)
        .bind(error)
        .bind(delivered_at)
        .bind(plan_id)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    pub(super) async fn status_counts(&self) -> Result<StatusCounts> {
        let found = sqlx::query("SELECT status, COUNT(*) AS n FROM plans GROUP BY status")
            .fetch_all(&self.pool)
            .await?;
        rows::status_counts(&found)
    }

    /// Relays this database's notifications to the replica's own wake-ups until
    /// `shutdown`: a queued job wakes a worker, a finished plan is sent on `finished`.
    /// The connection is re-opened whenever it is lost; since notifications sent
    /// meanwhile are gone, every worker is woken then, and the workers' slow poll
    /// covers the rest.
    pub(super) async fn relay(
        &self,
        wake: Arc<Notify>,
        finished: broadcast::Sender<String>,
        mut shutdown: watch::Receiver<bool>,
    ) {
        // Whether a connection was had and lost, or could not be had: the next one to
        // work then wakes every worker, for the notifications missed meanwhile.
        let mut lost = false;
        while !*shutdown.borrow() {
            let listening = async {
                let mut listener = PgListener::connect_with(&self.listen_pool).await?;
                listener.listen_all([QUEUED, FINISHED]).await?;
                Ok::<_, sqlx::Error>(listener)
            };
            let listener = tokio::select! {
                l = listening => l,
                _ = shutdown.changed() => return,
            };
            match listener {
                Ok(mut listener) => {
                    if lost {
                        info!("listening for notifications again");
                        wake_every_worker(&wake);
                    }
                    let e = tokio::select! {
                        e = forward(&mut listener, &wake, &finished) => e,
                        _ = shutdown.changed() => return,
                    };
                    warn!(error = %e, "lost the notification connection; reconnecting");
                    lost = true;
                }
                Err(e) if !lost => {
                    warn!(error = %e, "cannot listen for notifications; retrying");
                    lost = true;
                }
                Err(_) => {}
            }
            tokio::select! {
                _ = tokio::time::sleep(RELISTEN_AFTER) => {}
                _ = shutdown.changed() => return,
            }
        }
    }
}

/// Relays `listener`'s notifications until its connection fails for good: a queued
/// job wakes a worker, a finished plan is sent on `finished`.
async fn forward(
    listener: &mut PgListener,
    wake: &Notify,
    finished: &broadcast::Sender<String>,
) -> sqlx::Error {
    loop {
        match listener.try_recv().await {
            Ok(Some(n)) => {
                let queued = n.channel() == QUEUED;
                let channel = if queued { "queued" } else { "finished" };
                metrics::counter!("amr_planner_notifications_total", "channel" => channel)
                    .increment(1);
                if queued {
                    wake.notify_one();
                } else {
                    let _ = finished.send(n.payload().to_string());
                }
            }
            // The connection was lost and is opened again at the next call:
            // notifications sent meanwhile are gone.
            Ok(None) => wake_every_worker(wake),
            Err(e) => return e,
        }
    }
}

/// Wakes every idle worker, and the next to go idle.
fn wake_every_worker(wake: &Notify) {
    wake.notify_waiters();
    wake.notify_one();
}

impl StoredRow for PgRow {
    rows::stored_row_accessors!();

    fn opt_time(&self, col: &str) -> Result<Option<DateTime<Utc>>> {
        Ok(self.try_get(col)?)
    }
}

/// Now, at the microsecond precision `TIMESTAMPTZ` keeps, so that what a caller is
/// told equals what it reads back.
fn now() -> DateTime<Utc> {
    let t = Utc::now();
    DateTime::from_timestamp_micros(t.timestamp_micros()).unwrap_or(t)
}

/// The id and body hash of the plan an Idempotency-Key made, if any.
async fn keyed<'e>(db: impl sqlx::PgExecutor<'e>, key: &str) -> Result<Option<(String, String)>> {
    let seen = sqlx::query("SELECT id, body_sha256 FROM plans WHERE idempotency_key = $1")
        .bind(key)
        .fetch_optional(db)
        .await?;
    seen.map(|row| Ok((row.try_get("id")?, row.try_get("body_sha256")?)))
        .transpose()
}

/// Sends `payload` on `channel` when `tx` commits.
async fn notify(
    tx: &mut Transaction<'static, sqlx::Postgres>,
    channel: &str,
    payload: &str,
) -> Result<()> {
    sqlx::query("SELECT pg_notify($1, $2)")
        .bind(channel)
        .bind(payload)
        .execute(&mut **tx)
        .await?;
    Ok(())
}

async fn result(
    tx: &mut Transaction<'static, sqlx::Postgres>,
    plan_id: &str,
) -> Result<PlanResult> {
    let r = sqlx::query("SELECT * FROM plan_results WHERE plan_id = $1")
        .bind(plan_id)
        .fetch_one(&mut **tx)
        .await?;
    let entries =
        sqlx::query("SELECT * FROM schedule_entries WHERE plan_id = $1 ORDER BY series, position")
            .bind(plan_id)
            .fetch_all(&mut **tx)
            .await?;
    let estimates = sqlx::query("SELECT * FROM estimates WHERE plan_id = $1")
        .bind(plan_id)
        .fetch_all(&mut **tx)
        .await?;
    rows::assemble_result(plan_id, &r, &entries, &estimates)
}

async fn notify_state(
    tx: &mut Transaction<'static, sqlx::Postgres>,
    plan_id: &str,
    url: String,
) -> Result<NotifyState> {
    let row = sqlx::query(
        "SELECT status, attempts, last_error, delivered_at FROM deliveries WHERE plan_id = $1",
    )
    .bind(plan_id)
    .fetch_optional(&mut **tx)
    .await?;
    rows::notify_state(url, row.as_ref())
}

/// Writes the webhook event of a plan that just became final, in the transaction that
/// made it so (the outbox): nothing when the request has no `notify`.
async fn outbox(
    tx: &mut Transaction<'static, sqlx::Postgres>,
    plan_id: &str,
    status: PlanStatus,
    finished_at: DateTime<Utc>,
    summary: serde_json::Value,
) -> Result<()> {
    let url: Option<Option<String>> =
        sqlx::query_scalar("SELECT notify_url FROM plans WHERE id = $1")
            .bind(plan_id)
            .fetch_optional(&mut **tx)
            .await?;
    let Some(url) = url.flatten() else {
        return Ok(());
    };
    let body = rows::event_body(plan_id, status, &time_text(finished_at), summary);
    let now_ms = Utc::now().timestamp_millis();
    sqlx::query(
        "INSERT INTO deliveries (plan_id, event_id, url, body, status, attempts, created_ms, \
                                 next_attempt_ms) \
         VALUES ($1, $2, $3, $4, 'pending', 0, $5, $6) ON CONFLICT (plan_id) DO NOTHING",
    )
    .bind(plan_id)
    .bind(rows::event_id())
    .bind(url)
    .bind(body)
    .bind(now_ms)
    .bind(now_ms)
    .execute(&mut **tx)
    .await?;
    Ok(())
}

async fn fail_plan(
    tx: &mut Transaction<'static, sqlx::Postgres>,
    plan_id: &str,
    err: &SolveError,
    now: DateTime<Utc>,
) -> Result<()> {
    sqlx::query(
        "UPDATE plans SET status = 'failed', finished_at = $1, error_code = $2, \
                          error_detail = $3 \
         WHERE id = $4 AND status IN ('queued', 'running')",
    )
    .bind(now)
    .bind(rows::error_code_text(err.code))
    .bind(&err.detail)
    .bind(plan_id)
    .execute(&mut **tx)
    .await?;
    outbox(
        tx,
        plan_id,
        PlanStatus::Failed,
        now,
        serde_json::Value::Null,
    )
    .await?;
    notify(tx, FINISHED, plan_id).await
}

/// The outage a PostgreSQL error reports, by its SQLSTATE
/// (<https://www.postgresql.org/docs/15/errcodes-appendix.html>), if it is one.
pub(super) fn outage(code: &str) -> Option<Outage> {
    match code {
        // disk_full; insufficient_resources and out_of_memory clear by themselves.
        "53100" => Some(Outage::DiskFull),
        // too_many_connections, and the server shutting down, crashed or starting up.
        "53300" | "57P01" | "57P02" | "57P03" => Some(Outage::Unreachable),
        // read_only_sql_transaction: a standby, or default_transaction_read_only.
        "25006" => Some(Outage::ReadOnly),
        // serialization_failure, deadlock_detected, lock_not_available, query_canceled
        // (a statement or lock timeout).
        "40001" | "40P01" | "55P03" | "57014" => Some(Outage::Locked),
        _ if code.starts_with("08") => Some(Outage::Unreachable), // connection_exception
        _ if code.starts_with("53") => Some(Outage::Locked),
        _ => None,
    }
}
