//! The SQLite backend: WAL, foreign keys, a busy timeout, and `BEGIN IMMEDIATE`
//! for every transaction that reads before it writes (SQLite has one writer, so this
//! serialises them and no check-then-insert can race).
//!
//! A database that turns read-only (its file system remounted, its file's mode changed)
//! and writable again needs no restart: connections SQLite opened read-only are closed
//! instead of pooled, and so are those opened before the last write it refused
//! ([`ReadOnlyRefusals`]).

use chrono::{DateTime, Utc};
use std::ffi::c_int;
use std::str::FromStr;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use sqlx::pool::PoolConnectionMetadata;
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteConnection, SqliteJournalMode, SqlitePoolOptions, SqliteRow,
    SqliteSynchronous,
};
use sqlx::{Row, SqlitePool, Transaction};

use super::rows::{self, StoredRow, PLAN_COLUMNS};
use super::{
    deadline_ms, now_text, parse_time, time_text, Cancel, ClaimedJob, Delivery, DeliveryOutcome,
    Enqueued, JobOutcome, ListQuery, ListedPlan, NewPlan, NotifyState, Outage, Page, PlanRecord,
    PlanStatus, Recovered, Result, StatusCounts, StoreError,
};
use crate::model::{PlanResult, SolveError};

/// How long a statement waits for the write lock, and a caller for a free connection,
/// before it gives up with [`Outage::Locked`]. Well under the HTTP request timeout, so
/// that a client held up by a lock gets a 503 that says so, not a 408.
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

/// Makes the database file shrink when plans are deleted: `auto_vacuum = INCREMENTAL`,
/// so that `PRAGMA incremental_vacuum` after a sweep returns freed pages. The mode is
/// stored in the file and can only change through a VACUUM, which runs once, on the
/// first start with this version (a new file is empty then, so it costs nothing).
async fn reclaimable(pool: &SqlitePool) -> Result<()> {
    const INCREMENTAL: i64 = 2;
    let mut conn = pool.acquire().await?;
    let mode: i64 = sqlx::query_scalar("PRAGMA auto_vacuum")
        .fetch_one(&mut *conn)
        .await?;
    if mode != INCREMENTAL {
        sqlx::query("PRAGMA auto_vacuum = INCREMENTAL")
            .execute(&mut *conn)
            .await?;
        sqlx::query("VACUUM").execute(&mut *conn).await?;
    }
    Ok(())
}

/// A pool of connections to one SQLite file.
#[derive(Debug, Clone)]
pub(super) struct SqliteStore {
    pool: SqlitePool,
    refusals: Arc<ReadOnlyRefusals>,
}

impl SqliteStore {
    /// Opens the file with a pool of `max_connections`: WAL lets readers run beside
    /// the one writer.
    pub(super) async fn connect(url: &str, max_connections: u32) -> Result<SqliteStore> {
        let options = SqliteConnectOptions::from_str(url)?
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Normal)
            .foreign_keys(true)
            .busy_timeout(BUSY_TIMEOUT);
        let refusals = Arc::new(ReadOnlyRefusals::default());
        let before_acquire = refusals.clone();
        let pool = SqlitePoolOptions::new()
            .max_connections(max_connections)
            .acquire_timeout(BUSY_TIMEOUT)
            .after_connect(|conn, _| Box::pin(keep_wal_files(conn)))
            .before_acquire(move |_, meta| {
                let fresh = before_acquire.opened_since_last(meta);
                Box::pin(async move { Ok(fresh) })
            })
            .after_release(|conn, _| Box::pin(still_usable(conn)))
            .connect_with(options)
            .await?;
        sqlx::migrate!("./migrations/sqlite").run(&pool).await?;
        reclaimable(&pool).await?;
        Ok(SqliteStore { pool, refusals })
    }

    /// Deletes up to `batch` finished plans that finished before `before`, oldest
    /// first, with everything stored with them (as DELETE does); returns their ids.
    pub(super) async fn sweep(&self, before: DateTime<Utc>, batch: u32) -> Result<Vec<String>> {
        let ids = sqlx::query_scalar(
            "DELETE FROM plans WHERE id IN (SELECT id FROM plans \
             WHERE status IN ('succeeded', 'failed', 'cancelled') AND finished_at < ? \
               AND NOT EXISTS (SELECT 1 FROM deliveries d \
                               WHERE d.plan_id = plans.id AND d.status = 'pending') \
             ORDER BY finished_at LIMIT ?) RETURNING id",
        )
        .bind(time_text(before))
        .bind(i64::from(batch))
        .fetch_all(&self.pool)
        .await
        .map_err(|e| self.write_failed(e))?;
        Ok(ids)
    }

    async fn notify_state(&self, plan_id: &str, url: String) -> Result<NotifyState> {
        let row = sqlx::query(
            "SELECT status, attempts, last_error, delivered_at FROM deliveries WHERE plan_id = ?",
        )
        .bind(plan_id)
        .fetch_optional(&self.pool)
        .await?;
        rows::notify_state(url, row.as_ref())
    }

    pub(super) async fn due_deliveries(
        &self,
        limit: u32,
        lease: Duration,
    ) -> Result<Vec<Delivery>> {
        let now_ms = Utc::now().timestamp_millis();
        // A read first: the loop looks twice a second, and an idle outbox should cost
        // no write lock (nor a refused write while the database is read-only).
        let any: Option<i64> = sqlx::query_scalar(
            "SELECT 1 FROM deliveries WHERE status = 'pending' AND next_attempt_ms <= ? LIMIT 1",
        )
        .bind(now_ms)
        .fetch_optional(&self.pool)
        .await?;
        if any.is_none() {
            return Ok(Vec::new());
        }
        let claimed = sqlx::query(&format!(
            "UPDATE deliveries SET next_attempt_ms = ? WHERE plan_id IN \
             (SELECT plan_id FROM deliveries WHERE status = 'pending' AND next_attempt_ms <= ? \
              ORDER BY next_attempt_ms LIMIT ?) \
             RETURNING {}",
            rows::DELIVERY_COLUMNS
        ))
        .bind(now_ms + i64::try_from(lease.as_millis()).unwrap_or(i64::MAX / 4))
        .bind(now_ms)
        .bind(i64::from(limit))
        .fetch_all(&self.pool)
        .await
        .map_err(|e| self.write_failed(e))?;
        claimed.iter().map(rows::delivery).collect()
    }

    pub(super) async fn delivery_attempted(
        &self,
        plan_id: &str,
        outcome: &DeliveryOutcome,
    ) -> Result<()> {
        let (status, next_ms, error, delivered_at) = match outcome {
            DeliveryOutcome::Delivered => ("delivered", None, None, Some(now_text())),
            DeliveryOutcome::RetryAt(at, e) => ("pending", Some(*at), Some(e.as_str()), None),
            DeliveryOutcome::Failed(e) => ("failed", None, Some(e.as_str()), None),
        };
        sqlx::query(
            "UPDATE deliveries SET status = ?, attempts = attempts + 1, \
                 next_attempt_ms = COALESCE(?, next_attempt_ms), \
                 last_error = COALESCE(?, last_error), delivered_at = ? \
             WHERE plan_id = ? AND status = 'pending'",
        )
        .bind(status)
        .bind(next_ms)
        .bind(error)
        .bind(delivered_at)
        .bind(plan_id)
        .execute(&self.pool)
        .await
        .map_err(|e| self.write_failed(e))?;
        Ok(())
    }

    /// Forgets the Idempotency-Keys of plans created before `before`.
    pub(super) async fn forget_keys(&self, before: DateTime<Utc>) -> Result<u64> {
        let done = sqlx::query(
            "UPDATE plans SET idempotency_key = NULL \
             WHERE idempotency_key IS NOT NULL AND created_at < ?",
        )
        .bind(time_text(before))
        .execute(&self.pool)
        .await
        .map_err(|e| self.write_failed(e))?;
        Ok(done.rows_affected())
    }

    /// Gives the pages that deletes freed back to the file system (incremental vacuum).
    pub(super) async fn reclaim_space(&self) -> Result<()> {
        sqlx::query("PRAGMA incremental_vacuum")
            .execute(&self.pool)
            .await
            .map_err(|e| self.write_failed(e))?;
        Ok(())
    }

    async fn begin_immediate(&self) -> Result<Transaction<'static, sqlx::Sqlite>> {
        self.pool
            .begin_with("BEGIN IMMEDIATE")
            .await
            .map_err(|e| self.write_failed(e))
    }

    /// The error of a statement that starts a write, noted if SQLite refused it as
    /// read-only.
    fn write_failed(&self, e: sqlx::Error) -> StoreError {
        let e = StoreError::from(e);
        if let StoreError::Unavailable {
            outage: Outage::ReadOnly,
            ..
        } = e
        {
            self.refusals.note();
        }
        e
    }

    pub(super) async fn ping(&self) -> Result<()> {
        sqlx::query("SELECT 1").execute(&self.pool).await?;
        Ok(())
    }

    pub(super) async fn enqueue(&self, plan: NewPlan, capacity: u64) -> Result<Enqueued> {
        let request_json = rows::request_json(&plan.request)?;
        let mut tx = self.begin_immediate().await?;
        if let Some(key) = &plan.idempotency_key {
            let seen = sqlx::query("SELECT id, body_sha256 FROM plans WHERE idempotency_key = ?")
                .bind(key)
                .fetch_optional(&mut *tx)
                .await?;
            if let Some(row) = seen {
                let id: String = row.try_get("id")?;
                let hash: String = row.try_get("body_sha256")?;
                tx.rollback().await?;
                if hash != plan.body_sha256 {
                    return Ok(Enqueued::KeyReused);
                }
                let record = self.get(&id).await?;
                return record
                    .map(Enqueued::Replayed)
                    .ok_or_else(|| StoreError::Corrupt(format!("plan {id} vanished")));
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
        let created_at = now_text();
        sqlx::query(
            "INSERT INTO plans (id, status, label, request_json, idempotency_key, body_sha256, \
                                created_at, notify_url) \
             VALUES (?, 'queued', ?, ?, ?, ?, ?, ?)",
        )
        .bind(&id)
        .bind(&plan.request.label)
        .bind(&request_json)
        .bind(&plan.idempotency_key)
        .bind(&plan.body_sha256)
        .bind(&created_at)
        .bind(plan.request.notify.as_ref().map(|n| n.url.as_str()))
        .execute(&mut *tx)
        .await?;
        sqlx::query("INSERT INTO jobs (plan_id, state) VALUES (?, 'queued')")
            .bind(&id)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        // The plan as stored, not re-read: a worker may claim it the moment it commits,
        // and the client is told what it queued.
        let notify = rows::fresh_notify(&plan.request);
        Ok(Enqueued::Created(PlanRecord {
            id,
            status: PlanStatus::Queued,
            label: plan.request.label.clone(),
            created_at: parse_time(&created_at)?,
            started_at: None,
            finished_at: None,
            request: plan.request,
            result: None,
            error: None,
            attempts: 0,
            notify,
        }))
    }

    pub(super) async fn get(&self, id: &str) -> Result<Option<PlanRecord>> {
        let sql = format!(
            "SELECT {PLAN_COLUMNS} FROM plans p JOIN jobs j ON j.plan_id = p.id WHERE p.id = ?"
        );
        let Some(row) = sqlx::query(&sql)
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
        else {
            return Ok(None);
        };
        let mut record = rows::plan_record(&row)?;
        if record.status == PlanStatus::Succeeded {
            record.result = Some(self.result(id).await?);
        }
        if let Some(url) = record.request.notify.as_ref().map(|n| n.url.clone()) {
            record.notify = Some(self.notify_state(id, url).await?);
        }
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
    async fn list_rows(&self, select: &str, query: &ListQuery) -> Result<Vec<SqliteRow>> {
        Ok(sqlx::query(&format!(
            "{select} WHERE (?1 IS NULL OR p.status = ?1) AND (?2 IS NULL OR p.id < ?2) \
             ORDER BY p.id DESC LIMIT ?3"
        ))
        .bind(query.status.map(PlanStatus::as_str))
        .bind(&query.before_id)
        .bind(i64::from(query.limit) + 1)
        .fetch_all(&self.pool)
        .await?)
    }

    pub(super) async fn cancel(&self, id: &str) -> Result<Cancel> {
        let mut tx = self.begin_immediate().await?;
        let status: Option<String> = sqlx::query_scalar("SELECT status FROM plans WHERE id = ?")
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?;
        let Some(status) = status else {
            tx.rollback().await?;
            return Ok(Cancel::NotFound);
        };
        let finished = rows::parse_status(&status)?.is_final();
        if !finished {
            let now = now_text();
            sqlx::query("UPDATE plans SET status = 'cancelled', finished_at = ? WHERE id = ?")
                .bind(&now)
                .bind(id)
                .execute(&mut *tx)
                .await?;
            outbox(
                &mut tx,
                id,
                PlanStatus::Cancelled,
                &now,
                serde_json::Value::Null,
            )
            .await?;
            sqlx::query(
                "UPDATE jobs SET state = 'done', lease_owner = NULL, lease_expires_ms = NULL \
                 WHERE plan_id = ?",
            )
            .bind(id)
            .execute(&mut *tx)
            .await?;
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

    /// Removes the plan and, by `ON DELETE CASCADE`, its job, result, schedule and
    /// estimates. A worker still solving it loses its lease with the job row, so its
    /// fenced write finds nothing to update and the outcome is dropped.
    pub(super) async fn delete(&self, id: &str) -> Result<bool> {
        let deleted = sqlx::query("DELETE FROM plans WHERE id = ?")
            .bind(id)
            .execute(&self.pool)
            .await?
            .rows_affected();
        Ok(deleted > 0)
    }

    pub(super) async fn claim(&self, owner: &str, lease: Duration) -> Result<Option<ClaimedJob>> {
        let now = now_text();
        let mut tx = self.begin_immediate().await?;
        // SQLite has no SKIP LOCKED; one UPDATE … RETURNING is atomic under its single writer.
        let claimed = sqlx::query(
            "UPDATE jobs SET state = 'running', attempts = attempts + 1, lease_owner = ?, \
                             heartbeat_at = ?, lease_expires_ms = ? \
             WHERE plan_id = (SELECT plan_id FROM jobs WHERE state = 'queued' ORDER BY plan_id LIMIT 1) \
             RETURNING plan_id, attempts",
        )
        .bind(owner)
        .bind(&now)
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
            "UPDATE plans SET status = 'running', started_at = ? WHERE id = ? RETURNING request_json",
        )
        .bind(&now)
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
            "UPDATE jobs SET heartbeat_at = ?, lease_expires_ms = ? \
             WHERE plan_id = ? AND lease_owner = ? AND state = 'running'",
        )
        .bind(now_text())
        .bind(deadline_ms(lease))
        .bind(plan_id)
        .bind(owner)
        .execute(&self.pool)
        .await
        .map_err(|e| self.write_failed(e))?;
        Ok(done.rows_affected() == 1)
    }

    pub(super) async fn finish(
        &self,
        plan_id: &str,
        owner: &str,
        outcome: &JobOutcome,
    ) -> Result<bool> {
        let mut tx = self.begin_immediate().await?;
        let (job_state, last_error) = rows::job_after(outcome);
        // The fence: only the worker that still holds the lease may write an outcome.
        let held = sqlx::query(
            "UPDATE jobs SET state = ?, lease_owner = NULL, lease_expires_ms = NULL, \
                             last_error = COALESCE(?, last_error) \
             WHERE plan_id = ? AND lease_owner = ? AND state = 'running'",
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
        let now = now_text();
        match outcome {
            JobOutcome::Retry(_) => {
                sqlx::query(
                    "UPDATE plans SET status = 'queued' WHERE id = ? AND status = 'running'",
                )
                .bind(plan_id)
                .execute(&mut *tx)
                .await?;
            }
            JobOutcome::Failed(err) => {
                fail_plan(&mut tx, plan_id, err, &now).await?;
            }
            JobOutcome::Succeeded(result) => {
                sqlx::query(
                    "UPDATE plans SET status = 'succeeded', finished_at = ?, \
                                      error_code = NULL, error_detail = NULL \
                     WHERE id = ? AND status = 'running'",
                )
                .bind(&now)
                .bind(plan_id)
                .execute(&mut *tx)
                .await?;
                rows::insert_result!(sqlx::Sqlite, &mut tx, plan_id, result);
                let summary = rows::success_summary(result);
                outbox(&mut tx, plan_id, PlanStatus::Succeeded, &now, summary).await?;
            }
        }
        tx.commit().await?;
        Ok(true)
    }

    pub(super) async fn requeue_expired(&self, max_attempts: u32) -> Result<Recovered> {
        let now_ms = chrono::Utc::now().timestamp_millis();
        let mut tx = self.begin_immediate().await?;
        let expired = sqlx::query(
            "UPDATE jobs SET state = CASE WHEN attempts >= ? THEN 'done' ELSE 'queued' END, \
                             lease_owner = NULL, lease_expires_ms = NULL, \
                             last_error = 'the worker stopped heartbeating' \
             WHERE state = 'running' AND lease_expires_ms < ? \
             RETURNING plan_id, state",
        )
        .bind(i64::from(max_attempts))
        .bind(now_ms)
        .fetch_all(&mut *tx)
        .await?;
        let mut recovered = Recovered::default();
        let now = now_text();
        for row in &expired {
            let plan_id: String = row.try_get("plan_id")?;
            let state: String = row.try_get("state")?;
            if state == "queued" {
                sqlx::query(
                    "UPDATE plans SET status = 'queued' WHERE id = ? AND status = 'running'",
                )
                .bind(&plan_id)
                .execute(&mut *tx)
                .await?;
                recovered.requeued += 1;
            } else {
                let err = rows::interrupted_too_often(max_attempts);
                fail_plan(&mut tx, &plan_id, &err, &now).await?;
                recovered.failed += 1;
            }
        }
        tx.commit().await?;
        Ok(recovered)
    }

    pub(super) async fn status_counts(&self) -> Result<StatusCounts> {
        let found = sqlx::query("SELECT status, COUNT(*) AS n FROM plans GROUP BY status")
            .fetch_all(&self.pool)
            .await?;
        rows::status_counts(&found)
    }

    /// Reassembles a result from its rows.
    async fn result(&self, plan_id: &str) -> Result<PlanResult> {
        let r = sqlx::query("SELECT * FROM plan_results WHERE plan_id = ?")
            .bind(plan_id)
            .fetch_one(&self.pool)
            .await?;
        let entries = sqlx::query(
            "SELECT * FROM schedule_entries WHERE plan_id = ? ORDER BY series, position",
        )
        .bind(plan_id)
        .fetch_all(&self.pool)
        .await?;
        let estimates = sqlx::query("SELECT * FROM estimates WHERE plan_id = ?")
            .bind(plan_id)
            .fetch_all(&self.pool)
            .await?;
        rows::assemble_result(plan_id, &r, &entries, &estimates)
    }
}

/// When SQLite last refused a write as read-only.
///
/// A connection SQLite opened while the database could not be written keeps that state
/// for its life, even once the file is writable again. [`still_usable`] catches the
/// connections whose database file was opened read-only, but not all of them: SQLite
/// shares one mapping of the `-shm` file among all the connections of a process to the
/// same file, so a connection opened after the file system turned writable again, while
/// an older read-only one was still open, can get a writable database file and a
/// read-only `-shm`, and have every write refused although `sqlite3_db_readonly` says 0.
/// So any connection opened before the last refusal is closed before it is handed out.
#[derive(Debug, Default)]
struct ReadOnlyRefusals {
    last: Mutex<Option<Instant>>,
}

impl ReadOnlyRefusals {
    fn note(&self) {
        *self.last.lock().unwrap_or_else(PoisonError::into_inner) = Some(Instant::now());
    }

    /// Whether the connection was opened after the last refusal (or there was none).
    fn opened_since_last(&self, meta: PoolConnectionMetadata) -> bool {
        let last = *self.last.lock().unwrap_or_else(PoisonError::into_inner);
        last.is_none_or(|refused| meta.age < refused.elapsed())
    }
}

/// Keeps the `-wal` and `-shm` files when the last connection closes (SQLite deletes
/// them by default), so that the database can still be opened, and read, on a file
/// system that has turned read-only: SQLite cannot open a WAL database there without
/// them. sqlx closes idle connections after 10 minutes, so without this an idle service
/// would lose them too.
async fn keep_wal_files(conn: &mut SqliteConnection) -> std::result::Result<(), sqlx::Error> {
    let mut handle = conn.lock_handle().await?;
    let mut on: c_int = 1;
    // SAFETY: `lock_handle` keeps sqlx's worker thread off the connection while
    // `handle` lives, so the pointer is valid and used by this thread alone; the name
    // is NUL-terminated, and SQLITE_FCNTL_PERSIST_WAL reads and writes the one `c_int`
    // it is given, which outlives the call.
    let rc = unsafe {
        libsqlite3_sys::sqlite3_file_control(
            handle.as_raw_handle().as_ptr(),
            c"main".as_ptr(),
            libsqlite3_sys::SQLITE_FCNTL_PERSIST_WAL,
            (&raw mut on).cast(),
        )
    };
    // SQLITE_NOTFOUND for an in-memory database, which has no files to keep.
    if !matches!(
        rc,
        libsqlite3_sys::SQLITE_OK | libsqlite3_sys::SQLITE_NOTFOUND
    ) {
        tracing::warn!(rc, "SQLite would not keep the -wal and -shm files");
    }
    Ok(())
}

/// Whether a connection going back to the pool can serve the next caller.
///
/// - After SQLITE_FULL or SQLITE_IOERR, SQLite rolls the transaction back itself; the
///   ROLLBACK sqlx then sends fails, and sqlx would count the connection as inside a
///   transaction for good, so that every later `BEGIN` on it fails.
/// - SQLite opens the database file read-only, silently, when it cannot be opened for
///   writing (a read-only file system or file), and keeps it so after that clears.
///
/// Such a connection is closed, and the pool opens a new one when it needs one; while
/// the database stays read-only, each request opens its own.
async fn still_usable(conn: &mut SqliteConnection) -> std::result::Result<bool, sqlx::Error> {
    use sqlx::Connection;
    // The ping queues behind the ROLLBACK a dropped transaction sent, so the depth
    // read after it is the one that ROLLBACK left.
    conn.ping().await?;
    if conn.is_in_transaction() {
        return Ok(false);
    }
    let mut handle = conn.lock_handle().await?;
    // SAFETY: as in `keep_wal_files`; `sqlite3_db_readonly` only reads the connection's
    // state (1 read-only, 0 writable, -1 no database of that name).
    let read_only = unsafe {
        libsqlite3_sys::sqlite3_db_readonly(handle.as_raw_handle().as_ptr(), c"main".as_ptr())
    };
    Ok(read_only != 1)
}

/// The outage a SQLite result code reports, if it is one: SQLITE_BUSY and
/// SQLITE_LOCKED (past the busy timeout), SQLITE_READONLY, SQLITE_FULL, SQLITE_IOERR
/// and SQLITE_CANTOPEN, by their primary result code
/// (<https://sqlite.org/rescode.html>).
pub(super) fn outage(code: i32) -> Option<Outage> {
    // Extended result codes keep the primary code in the low byte.
    match code & 0xff {
        5 | 6 => Some(Outage::Locked), // SQLITE_BUSY, SQLITE_LOCKED
        8 => Some(Outage::ReadOnly),   // SQLITE_READONLY
        13 => Some(Outage::DiskFull),  // SQLITE_FULL
        10 | 14 => Some(Outage::Io),   // SQLITE_IOERR, SQLITE_CANTOPEN
        _ => None,
    }
}

/// Writes the webhook event of a plan that just became final, in the transaction that
/// made it so (the outbox): nothing when the request has no `notify`.
async fn outbox(
    tx: &mut Transaction<'static, sqlx::Sqlite>,
    plan_id: &str,
    status: PlanStatus,
    finished_at: &str,
    summary: serde_json::Value,
) -> Result<()> {
    let url: Option<Option<String>> =
        sqlx::query_scalar("SELECT notify_url FROM plans WHERE id = ?")
            .bind(plan_id)
            .fetch_optional(&mut **tx)
            .await?;
    let Some(url) = url.flatten() else {
        return Ok(());
    };
    let body = rows::event_body(plan_id, status, finished_at, summary);
    let now_ms = Utc::now().timestamp_millis();
    sqlx::query(
        "INSERT INTO deliveries (plan_id, event_id, url, body, status, attempts, created_ms, \
                                 next_attempt_ms) \
         VALUES (?, ?, ?, ?, 'pending', 0, ?, ?) ON CONFLICT (plan_id) DO NOTHING",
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
    tx: &mut Transaction<'static, sqlx::Sqlite>,
    plan_id: &str,
    err: &SolveError,
    now: &str,
) -> Result<()> {
    sqlx::query(
        "UPDATE plans SET status = 'failed', finished_at = ?, error_code = ?, error_detail = ? \
         WHERE id = ? AND status IN ('queued', 'running')",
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
    .await
}

impl StoredRow for SqliteRow {
    rows::stored_row_accessors!();

    fn opt_time(&self, col: &str) -> Result<Option<DateTime<Utc>>> {
        self.try_get::<Option<String>, _>(col)?
            .map(|t| parse_time(&t))
            .transpose()
    }
}
