//! Plans, written once for both backends: storing a request with its queued job,
//! reading plans and pages of them back, deleting and sweeping them, and what a
//! plan's row does at each step of its job (stored, claimed, requeued, succeeded,
//! failed, cancelled), which the plan kind (`plan_kind.rs`) does when the queue
//! (`queue.rs`) calls it in its own transaction.

use chrono::{DateTime, Utc};

use super::dialect::{args, Channel, Db, Row, Tx};
use super::kind::{JobKind, Payload};
use super::plan_kind::PlanKind;
use super::queue::{self, Enqueue};
use super::rows::{self, StoredRow, PLAN_COLUMNS};
use super::{
    now, outbox, results, Enqueued, ListQuery, ListedPlan, NewPlan, Page, PlanRecord, PlanStatus,
    PlanSummary, Result, StatusCounts, StoreError,
};
use crate::model::{PlanRequest, PlanResult, SolveError};

/// Stores a plan and its queued job in one transaction, unless the queue already
/// holds `capacity` jobs or the idempotency key says otherwise. An Idempotency-Key is
/// a unique column, and the insert is `ON CONFLICT DO NOTHING`.
pub(super) async fn enqueue(
    db: &Db,
    kind: &dyn JobKind,
    plan: NewPlan,
    capacity: u64,
) -> Result<Enqueued> {
    let mut tx = db.begin_enqueue().await?;
    if let Some(key) = &plan.idempotency_key {
        if let Some(seen) = keyed(&mut tx, key).await? {
            tx.rollback().await?;
            return replay(db, seen, &plan.body_sha256).await;
        }
    }
    let id = uuid::Uuid::now_v7().to_string();
    let created_at = now();
    let key = plan.idempotency_key.clone();
    let body_sha256 = plan.body_sha256.clone();
    let request: Payload = Box::new(StoredPlan { plan, created_at });
    match queue::enqueue(&mut tx, kind, &id, &request, capacity).await? {
        Enqueue::Queued => {}
        Enqueue::Full => {
            tx.rollback().await?;
            return Ok(Enqueued::QueueFull);
        }
        Enqueue::Conflict => {
            // Another transaction stored the key between the look-up and the insert (not
            // possible under the enqueue's lock, but the unique index is what guarantees it).
            tx.rollback().await?;
            let key = key.as_deref().unwrap_or_default();
            let mut read = db.begin_read().await?;
            let seen = keyed(&mut read, key).await?;
            read.commit().await?;
            let seen = seen.ok_or_else(|| StoreError::Corrupt(format!("key {key:?} vanished")))?;
            return replay(db, seen, &body_sha256).await;
        }
    }
    tx.commit().await?;
    let plan = request
        .downcast::<StoredPlan>()
        .map_err(|_| StoreError::Corrupt("the stored plan changed type".into()))?
        .plan;
    // The plan as stored, not re-read: a worker may claim it the moment it commits,
    // and the client is told what it queued.
    Ok(Enqueued::Created(PlanRecord {
        notify: rows::fresh_notify(plan.request.notify.as_ref()),
        summary: PlanSummary {
            id,
            status: PlanStatus::Queued,
            label: plan.request.label.clone(),
            created_at,
            started_at: None,
            finished_at: None,
        },
        request: plan.request,
        result: None,
        error: None,
        attempts: 0,
    }))
}

/// A new plan as its kind stores it ([`stored`]): the request and when it came.
pub(super) struct StoredPlan {
    /// The request, its key and its body's hash.
    pub(super) plan: NewPlan,
    /// When it was accepted.
    pub(super) created_at: DateTime<Utc>,
}

/// Stores the row of a new plan `id`; false when its Idempotency-Key is taken.
pub(super) async fn stored(tx: &mut Tx, id: &str, new: &StoredPlan) -> Result<bool> {
    let plan = &new.plan;
    let request_json = rows::request_json(&plan.request)?;
    let inserted = tx
        .fetch_optional(
            "INSERT INTO plans (id, status, label, request_json, idempotency_key, body_sha256, \
                                created_at, notify_url) \
             VALUES (?, 'queued', ?, ?, ?, ?, ?, ?) \
             ON CONFLICT (idempotency_key) DO NOTHING RETURNING id",
            args![
                id,
                &plan.request.label,
                &request_json,
                &plan.idempotency_key,
                &plan.body_sha256,
                new.created_at,
                plan.request.notify.as_ref().map(|n| n.url.as_str()),
            ],
        )
        .await?;
    Ok(inserted.is_some())
}

/// The id and body hash of the plan an Idempotency-Key made, if any.
async fn keyed(tx: &mut Tx, key: &str) -> Result<Option<(String, String)>> {
    keyed_in(tx, "plans", key).await
}

/// The id and body hash of the subject in `table` (`plans`, `fleet_plans`) an
/// Idempotency-Key made, if any.
pub(super) async fn keyed_in(
    tx: &mut Tx,
    table: &str,
    key: &str,
) -> Result<Option<(String, String)>> {
    let sql = format!("SELECT id, body_sha256 FROM {table} WHERE idempotency_key = ?");
    let seen = tx.fetch_optional(&sql, args![key]).await?;
    seen.map(|row| Ok((row.text("id")?, row.text("body_sha256")?)))
        .transpose()
}

/// What a request with `body_sha256` gets for a key that made plan `seen` (its id and
/// body hash): that plan, or a reused key.
async fn replay(db: &Db, seen: (String, String), body_sha256: &str) -> Result<Enqueued> {
    let (id, hash) = seen;
    if hash != body_sha256 {
        return Ok(Enqueued::KeyReused);
    }
    get(db, &id)
        .await?
        .map(Enqueued::Replayed)
        .ok_or_else(|| StoreError::Corrupt(format!("plan {id} vanished")))
}

/// The plan with this id, with its result or error, read in one snapshot.
pub(super) async fn get(db: &Db, id: &str) -> Result<Option<PlanRecord>> {
    let mut tx = db.begin_read().await?;
    let sql = format!(
        "SELECT {PLAN_COLUMNS} FROM plans p JOIN jobs j ON j.kind = 'plan' AND j.subject_id = p.id \
         WHERE p.id = ?"
    );
    let Some(row) = tx.fetch_optional(&sql, args![id]).await? else {
        tx.rollback().await?;
        return Ok(None);
    };
    let mut record = rows::plan_record(&row)?;
    if record.summary.status == PlanStatus::Succeeded {
        record.result = Some(results::read(&mut tx, id).await?);
    }
    if let Some(url) = record.request.notify.as_ref().map(|n| n.url.clone()) {
        record.notify = Some(outbox::notify_state(&mut tx, PlanKind::NAME, id, url).await?);
    }
    tx.commit().await?;
    Ok(Some(record))
}

/// A page of plans, newest first.
pub(super) async fn list(db: &Db, query: &ListQuery) -> Result<Page> {
    let found = list_rows(db, rows::LIST_SUMMARIES, query).await?;
    rows::page(found, query.limit, rows::summary, |p| &p.id)
}

/// The same page, each plan with its request and its result's figures.
pub(super) async fn list_figures(db: &Db, query: &ListQuery) -> Result<Page<ListedPlan>> {
    let found = list_rows(db, rows::LIST_FIGURES, query).await?;
    rows::page(found, query.limit, rows::listed, |p| &p.summary.id)
}

/// Up to `limit + 1` rows of `select` (`rows::LIST_*`, or a fleet plans' select, its
/// table as `p`), newest first.
pub(super) async fn list_rows(db: &Db, select: &str, query: &ListQuery) -> Result<Vec<Row>> {
    let sql = format!(
        "{select} WHERE (CAST(?1 AS TEXT) IS NULL OR p.status = ?1) \
           AND (CAST(?2 AS TEXT) IS NULL OR p.id < ?2) ORDER BY p.id DESC LIMIT ?3"
    );
    let status = query.status.map(PlanStatus::as_str);
    let limit = i64::from(query.limit) + 1;
    db.fetch_all(&sql, args![status, &query.before_id, limit])
        .await
}

/// Removes the plan with its job, its event and, by `ON DELETE CASCADE`, its result,
/// schedule and estimates. A worker still solving it loses its lease with the job row,
/// so its fenced write finds nothing to update and the outcome is dropped.
pub(super) async fn delete(db: &Db, id: &str) -> Result<bool> {
    delete_in(db, PlanKind::NAME, "plans", id).await
}

/// [`delete`] of a subject of kind `kind` in `table`.
pub(super) async fn delete_in(db: &Db, kind: &str, table: &str, id: &str) -> Result<bool> {
    let mut tx = db.begin_write().await?;
    // The job first (module docs of `queue.rs`).
    queue::lock_jobs(&mut tx, kind, &[id]).await?;
    let sql = format!("DELETE FROM {table} WHERE id = ?");
    let deleted = tx.execute(&sql, args![id]).await?;
    queue::remove(&mut tx, kind, &[id]).await?;
    if deleted > 0 {
        tx.notify(Channel::Finished, id).await?;
    }
    tx.commit().await?;
    Ok(deleted > 0)
}

/// Deletes in `tx` up to `batch` finished plans that finished before `before`, oldest
/// first, with their results (as DELETE does), except those whose event is still being
/// delivered; returns their ids (the store deletes their jobs and events). On
/// PostgreSQL, SKIP LOCKED: replicas sweeping at once take different plans, and a plan
/// a request is cancelling or deleting right now is left for the next sweep.
pub(super) async fn swept(
    tx: &mut Tx,
    kind: &str,
    table: &str,
    before: DateTime<Utc>,
    batch: u32,
) -> Result<Vec<String>> {
    let sql = format!(
        "DELETE FROM {table} WHERE id IN ( \
             SELECT p.id FROM {table} p JOIN jobs j ON j.kind = '{kind}' AND j.subject_id = p.id \
             WHERE p.status IN ('succeeded', 'failed', 'cancelled') AND p.finished_at < ? \
               AND NOT EXISTS (SELECT 1 FROM deliveries d \
                               WHERE d.kind = '{kind}' AND d.subject_id = p.id \
                                 AND d.status = 'pending') \
             ORDER BY p.finished_at LIMIT ? {}) \
         RETURNING id",
        tx.lock("FOR UPDATE OF j, p SKIP LOCKED")
    );
    let swept = tx.fetch_all(&sql, args![before, i64::from(batch)]).await?;
    swept.iter().map(|row| row.text("id")).collect()
}

/// Forgets the Idempotency-Keys of plans created before `before`; returns how many.
pub(super) async fn forget_keys(db: &Db, table: &str, before: DateTime<Utc>) -> Result<u64> {
    let sql = format!(
        "UPDATE {table} SET idempotency_key = NULL \
         WHERE idempotency_key IS NOT NULL AND created_at < ?"
    );
    db.execute(&sql, args![before]).await
}

/// How many subjects of `table` (`plans`, `fleet_plans`) are in each status.
pub(super) async fn status_counts(db: &Db, table: &str) -> Result<StatusCounts> {
    let sql = format!("SELECT status, COUNT(*) AS n FROM {table} GROUP BY status");
    let found = db.fetch_all(&sql, &[]).await?;
    rows::status_counts(&found)
}

/// The plan of a job a worker just claimed is running; returns its request.
pub(super) async fn claimed(tx: &mut Tx, id: &str, now: DateTime<Utc>) -> Result<PlanRequest> {
    rows::parse_request(&claimed_in(tx, "plans", id, now).await?)
}

/// The subject in `table` of a job a worker just claimed is running; returns its
/// request's JSON.
pub(super) async fn claimed_in(
    tx: &mut Tx,
    table: &str,
    id: &str,
    now: DateTime<Utc>,
) -> Result<String> {
    let sql = format!(
        "UPDATE {table} SET status = 'running', started_at = ? WHERE id = ? \
         RETURNING request_json"
    );
    let row = tx.fetch_one(&sql, args![now, id]).await?;
    row.text("request_json")
}

/// The plan of a job queued again (a retry, an expired lease) is queued.
pub(super) async fn requeued(tx: &mut Tx, table: &str, id: &str) -> Result<()> {
    let sql = format!("UPDATE {table} SET status = 'queued' WHERE id = ? AND status = 'running'");
    tx.execute(&sql, args![id]).await?;
    Ok(())
}

/// The plan of a job that solved has its result, and its event is in the outbox.
pub(super) async fn succeeded(
    tx: &mut Tx,
    kind: &dyn JobKind,
    id: &str,
    result: &PlanResult,
    now: DateTime<Utc>,
) -> Result<()> {
    tx.execute(
        "UPDATE plans SET status = 'succeeded', finished_at = ?, \
                          error_code = NULL, error_detail = NULL \
         WHERE id = ? AND status = 'running'",
        args![now, id],
    )
    .await?;
    results::insert(tx, id, result).await?;
    let summary = rows::success_summary(result);
    let url = notify_url(tx, "plans", id).await?;
    outbox::write(tx, kind, id, url, PlanStatus::Succeeded, now, summary).await
}

/// The plan of a job that failed for good fails with `err`, and its event is in the
/// outbox.
pub(super) async fn failed(
    tx: &mut Tx,
    kind: &dyn JobKind,
    table: &str,
    id: &str,
    err: &SolveError,
    now: DateTime<Utc>,
) -> Result<()> {
    let code = rows::name_of(&err.code)?;
    let sql = format!(
        "UPDATE {table} SET status = 'failed', finished_at = ?, error_code = ?, \
                          error_detail = ? \
         WHERE id = ? AND status IN ('queued', 'running')"
    );
    tx.execute(&sql, args![now, code.as_str(), &err.detail, id])
        .await?;
    let url = notify_url(tx, table, id).await?;
    outbox::write(
        tx,
        kind,
        id,
        url,
        PlanStatus::Failed,
        now,
        serde_json::Value::Null,
    )
    .await
}

/// The plan of a cancelled job is cancelled, and its event is in the outbox.
pub(super) async fn cancelled(
    tx: &mut Tx,
    kind: &dyn JobKind,
    table: &str,
    id: &str,
    now: DateTime<Utc>,
) -> Result<()> {
    let sql = format!("UPDATE {table} SET status = 'cancelled', finished_at = ? WHERE id = ?");
    tx.execute(&sql, args![now, id]).await?;
    let url = notify_url(tx, table, id).await?;
    outbox::write(
        tx,
        kind,
        id,
        url,
        PlanStatus::Cancelled,
        now,
        serde_json::Value::Null,
    )
    .await
}

/// The `notify` target of subject `id` in `table`, if its request has one.
pub(super) async fn notify_url(tx: &mut Tx, table: &str, id: &str) -> Result<Option<String>> {
    let sql = format!("SELECT notify_url FROM {table} WHERE id = ?");
    let row = tx.fetch_optional(&sql, args![id]).await?;
    Ok(row
        .map(|row| row.opt_text("notify_url"))
        .transpose()?
        .flatten())
}
