//! A subject's life, written once for every kind: what its row does at each step of
//! its job (claimed, requeued, succeeded, failed, cancelled), which the queue
//! (`queue.rs`) calls in its own transaction after it has locked and changed the job's
//! row, and the duties every kind gets alike: its webhook event when it becomes final
//! (`outbox.rs`), the retention sweep, the forgetting of Idempotency-Keys and the
//! counts by status for the metrics.
//!
//! State is written here only. A subject's `status` is the one state of its life
//! (queued, running, succeeded, failed, cancelled) that clients read; `jobs.state`
//! (queued, running, done) is the queue's lease on it. Each step changes both in one
//! transaction, so neither is ever seen without the other; docs/service.md ("State
//! once") says why the two are kept and not one derived from the other.

use chrono::{DateTime, Utc};

use super::dialect::{args, Db, Tx};
use super::kind::{JobKind, Payload};
use super::records::{PlanStatus, StatusCounts};
use super::rows::{self, StoredRow};
use super::{outbox, Result};
use crate::model::SolveError;

/// The subject of a job a worker just claimed is running; returns its request, decoded
/// by its kind.
pub(super) async fn claimed(
    tx: &mut Tx,
    kind: &dyn JobKind,
    id: &str,
    now: DateTime<Utc>,
) -> Result<Payload> {
    let sql = format!(
        "UPDATE {} SET status = 'running', started_at = ? WHERE id = ? RETURNING request_json",
        kind.table()
    );
    let row = tx.fetch_one(&sql, args![now, id]).await?;
    kind.decode(&row.text("request_json")?)
}

/// The subject of a job queued again (a retry, an expired lease) is queued.
pub(super) async fn requeued(tx: &mut Tx, kind: &dyn JobKind, id: &str) -> Result<()> {
    let sql = format!(
        "UPDATE {} SET status = 'queued' WHERE id = ? AND status = 'running'",
        kind.table()
    );
    tx.execute(&sql, args![id]).await?;
    Ok(())
}

/// The subject of a job that solved keeps its result, and its event is in the outbox.
pub(super) async fn succeeded(
    tx: &mut Tx,
    kind: &dyn JobKind,
    id: &str,
    result: &Payload,
    now: DateTime<Utc>,
) -> Result<()> {
    let sql = format!(
        "UPDATE {} SET status = 'succeeded', finished_at = ?, error_code = NULL, \
                       error_detail = NULL \
         WHERE id = ? AND status = 'running'",
        kind.table()
    );
    tx.execute(&sql, args![now, id]).await?;
    let summary = kind.keep(tx, id, result).await?;
    event(tx, kind, id, PlanStatus::Succeeded, now, summary).await
}

/// The subject of a job that failed for good fails with `err`, and its event is in the
/// outbox.
pub(super) async fn failed(
    tx: &mut Tx,
    kind: &dyn JobKind,
    id: &str,
    err: &SolveError,
    now: DateTime<Utc>,
) -> Result<()> {
    let code = rows::name_of(&err.code)?;
    let sql = format!(
        "UPDATE {} SET status = 'failed', finished_at = ?, error_code = ?, error_detail = ? \
         WHERE id = ? AND status IN ('queued', 'running')",
        kind.table()
    );
    tx.execute(&sql, args![now, code.as_str(), &err.detail, id])
        .await?;
    event(
        tx,
        kind,
        id,
        PlanStatus::Failed,
        now,
        serde_json::Value::Null,
    )
    .await
}

/// The subject of a cancelled job is cancelled, and its event is in the outbox.
pub(super) async fn cancelled(
    tx: &mut Tx,
    kind: &dyn JobKind,
    id: &str,
    now: DateTime<Utc>,
) -> Result<()> {
    let sql = format!(
        "UPDATE {} SET status = 'cancelled', finished_at = ? WHERE id = ?",
        kind.table()
    );
    tx.execute(&sql, args![now, id]).await?;
    event(
        tx,
        kind,
        id,
        PlanStatus::Cancelled,
        now,
        serde_json::Value::Null,
    )
    .await
}

/// The webhook event of subject `id`, which just became `status`, to its `notify`
/// target (none when its request has none).
async fn event(
    tx: &mut Tx,
    kind: &dyn JobKind,
    id: &str,
    status: PlanStatus,
    now: DateTime<Utc>,
    summary: serde_json::Value,
) -> Result<()> {
    let sql = format!("SELECT notify_url FROM {} WHERE id = ?", kind.table());
    let row = tx.fetch_optional(&sql, args![id]).await?;
    let url = row
        .map(|row| row.opt_text("notify_url"))
        .transpose()?
        .flatten();
    outbox::write(tx, kind, id, url, status, now, summary).await
}

/// Retention: deletes in `tx` up to `batch` of `kind`'s final subjects that finished
/// before `before`, oldest first, except those whose event is still being delivered,
/// and returns their ids (the queue deletes their jobs and events in the same
/// transaction; a subject's own rows elsewhere go by `ON DELETE CASCADE`). On
/// PostgreSQL, SKIP LOCKED: replicas sweeping at once take different subjects, and one
/// a request is cancelling or deleting right now is left for the next sweep. The jobs'
/// rows are locked before the subjects' (`queue.rs`).
pub(super) async fn swept(
    tx: &mut Tx,
    kind: &dyn JobKind,
    before: DateTime<Utc>,
    batch: u32,
) -> Result<Vec<String>> {
    let (table, name) = (kind.table(), kind.name());
    // An owned row goes with its owner (`Subject::OWNER`).
    let unowned = kind
        .owner_column()
        .map_or(String::new(), |c| format!("AND p.{c} IS NULL"));
    let sql = format!(
        "DELETE FROM {table} WHERE id IN ( \
             SELECT p.id FROM {table} p JOIN jobs j ON j.kind = '{name}' AND j.subject_id = p.id \
             WHERE p.status IN ('succeeded', 'failed', 'cancelled') AND p.finished_at < ? {unowned} \
               AND NOT EXISTS (SELECT 1 FROM deliveries d \
                               WHERE d.kind = '{name}' AND d.subject_id = p.id \
                                 AND d.status = 'pending') \
             ORDER BY p.finished_at LIMIT ? {}) \
         RETURNING id",
        tx.lock("FOR UPDATE OF j, p SKIP LOCKED")
    );
    let swept = tx.fetch_all(&sql, args![before, i64::from(batch)]).await?;
    swept.iter().map(|row| row.text("id")).collect()
}

/// Forgets the Idempotency-Keys of `kind`'s subjects created before `before`; returns
/// how many.
pub(super) async fn forget_keys(db: &Db, kind: &dyn JobKind, before: DateTime<Utc>) -> Result<u64> {
    let sql = format!(
        "UPDATE {} SET idempotency_key = NULL \
         WHERE idempotency_key IS NOT NULL AND created_at < ?",
        kind.table()
    );
    db.execute(&sql, args![before]).await
}

/// How many of `kind`'s subjects are in each status.
pub(super) async fn status_counts(db: &Db, kind: &dyn JobKind) -> Result<StatusCounts> {
    let sql = format!(
        "SELECT status, COUNT(*) AS n FROM {} GROUP BY status",
        kind.table()
    );
    let found = db.fetch_all(&sql, &[]).await?;
    rows::status_counts(&found)
}
