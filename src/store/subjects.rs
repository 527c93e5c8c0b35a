//! Any subject's rows, written once for every [`Subject`] and both backends: storing a
//! request with its queued job (the one enqueue, with its Idempotency-Key and the
//! queue's capacity), reading one back, a page of them, and deleting one with its job
//! and event.

use chrono::{DateTime, Utc};

use super::dialect::{args, Channel, Db, Row, Tx};
use super::queue;
use super::records::{Enqueued, ListQuery, Page, PlanStatus, PlanSummary};
use super::rows::{self, StoredRow};
use super::subject::{Common, New, Record, Subject};
use super::{now, outbox, Result, StoreError};

/// Stores a subject and its queued job in one transaction, unless the queue already
/// holds `capacity` jobs or the Idempotency-Key says otherwise. An Idempotency-Key is a
/// unique column, and the insert is `ON CONFLICT DO NOTHING`.
pub(super) async fn enqueue<S: Subject>(
    db: &Db,
    new: New<S>,
    capacity: u64,
) -> Result<Enqueued<Record<S>>> {
    let mut tx = db.begin_enqueue().await?;
    if let Some(key) = &new.idempotency_key {
        if let Some(seen) = keyed::<S>(&mut tx, key).await? {
            tx.rollback().await?;
            return replay(db, seen, &new.body_sha256).await;
        }
    }
    if queue::queued(&mut tx).await? >= capacity {
        tx.rollback().await?;
        return Ok(Enqueued::QueueFull);
    }
    let id = uuid::Uuid::now_v7().to_string();
    let created_at = now();
    let common = Common::of(&new.request)?;
    if !insert(&mut tx, &id, &new, &common, created_at).await? {
        // Another transaction stored the key between the look-up and the insert (not
        // possible under the enqueue's lock, but the unique index is what guarantees it).
        tx.rollback().await?;
        let key = new.idempotency_key.as_deref().unwrap_or_default();
        let mut read = db.begin_read().await?;
        let seen = keyed::<S>(&mut read, key).await?;
        read.commit().await?;
        let seen = seen.ok_or_else(|| StoreError::Corrupt(format!("key {key:?} vanished")))?;
        return replay(db, seen, &new.body_sha256).await;
    }
    queue::push(&mut tx, S::KIND, &id).await?;
    tx.commit().await?;
    // The subject as stored, not re-read: a worker may claim it the moment it commits,
    // and the client is told what it queued.
    Ok(Enqueued::Created(Record {
        notify: rows::fresh_notify(common.notify.as_ref()),
        summary: PlanSummary {
            id,
            status: PlanStatus::Queued,
            label: common.label,
            created_at,
            started_at: None,
            finished_at: None,
        },
        request: new.request,
        result: None,
        error: None,
        attempts: 0,
    }))
}

/// Stores the row of a new subject `id`; false when its Idempotency-Key is taken.
async fn insert<S: Subject>(
    tx: &mut Tx,
    id: &str,
    new: &New<S>,
    common: &Common,
    created_at: DateTime<Utc>,
) -> Result<bool> {
    let request_json = serde_json::to_string(&new.request)
        .map_err(|e| StoreError::Corrupt(format!("{} request: {e}", S::NOUN)))?;
    let sql = format!(
        "INSERT INTO {} (id, status, label, request_json, idempotency_key, body_sha256, \
                         created_at, notify_url) \
         VALUES (?, 'queued', ?, ?, ?, ?, ?, ?) \
         ON CONFLICT (idempotency_key) DO NOTHING RETURNING id",
        S::TABLE
    );
    let inserted = tx
        .fetch_optional(
            &sql,
            args![
                id,
                &common.label,
                &request_json,
                &new.idempotency_key,
                &new.body_sha256,
                created_at,
                common.notify.as_ref().map(|n| n.url.as_str()),
            ],
        )
        .await?;
    Ok(inserted.is_some())
}

/// The id and body hash of the subject an Idempotency-Key made, if any.
async fn keyed<S: Subject>(tx: &mut Tx, key: &str) -> Result<Option<(String, String)>> {
    let sql = format!(
        "SELECT id, body_sha256 FROM {} WHERE idempotency_key = ?",
        S::TABLE
    );
    let seen = tx.fetch_optional(&sql, args![key]).await?;
    seen.map(|row| Ok((row.text("id")?, row.text("body_sha256")?)))
        .transpose()
}

/// What a request with `body_sha256` gets for a key that made subject `seen` (its id
/// and body hash): that subject, or a reused key.
async fn replay<S: Subject>(
    db: &Db,
    seen: (String, String),
    body_sha256: &str,
) -> Result<Enqueued<Record<S>>> {
    let (id, hash) = seen;
    if hash != body_sha256 {
        return Ok(Enqueued::KeyReused);
    }
    get::<S>(db, &id)
        .await?
        .map(Enqueued::Replayed)
        .ok_or_else(|| StoreError::Corrupt(format!("{} {id} vanished", S::NOUN)))
}

/// The subject with this id, with its result or error, read in one snapshot.
pub(super) async fn get<S: Subject>(db: &Db, id: &str) -> Result<Option<Record<S>>> {
    let mut tx = db.begin_read().await?;
    let sql = format!(
        "SELECT p.*, j.attempts FROM {} p \
         LEFT JOIN jobs j ON j.kind = ? AND j.subject_id = p.id WHERE p.id = ?",
        S::TABLE
    );
    let Some(row) = tx.fetch_optional(&sql, args![S::KIND, id]).await? else {
        tx.rollback().await?;
        return Ok(None);
    };
    let record = read::<S>(&mut tx, id, &row).await?;
    tx.commit().await?;
    Ok(Some(record))
}

/// The record of subject `id` from its row, with its result and its event's delivery.
async fn read<S: Subject>(tx: &mut Tx, id: &str, row: &Row) -> Result<Record<S>> {
    let summary = rows::summary(row)?;
    let request = S::parse_request(&row.text("request_json")?)?;
    let result = match summary.status {
        PlanStatus::Succeeded => S::read_result(tx, id, row).await?,
        _ => None,
    };
    let notify = match row.opt_text("notify_url")? {
        Some(url) => Some(outbox::notify_state(tx, S::KIND, id, url).await?),
        None => None,
    };
    let attempts = row.opt_int("attempts")?.unwrap_or(0);
    Ok(Record {
        summary,
        request,
        result,
        error: rows::solve_error(row)?,
        attempts: u32::try_from(attempts).unwrap_or(u32::MAX),
        notify,
    })
}

/// A page of subjects, newest first.
pub(super) async fn list<S: Subject>(db: &Db, query: &ListQuery) -> Result<Page> {
    let select = format!(
        "SELECT p.id, p.status, p.label, p.created_at, p.started_at, p.finished_at FROM {} p",
        S::TABLE
    );
    let found = list_rows(db, &select, query).await?;
    rows::page(found, query.limit, rows::summary, |p| &p.id)
}

/// Up to `limit + 1` rows of `select` (its table as `p`), newest first.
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

/// Removes the subject with its job, its event and, by `ON DELETE CASCADE`, its rows
/// elsewhere. A worker still solving it loses its lease with the job row, so its fenced
/// write finds nothing to update and the outcome is dropped.
pub(super) async fn delete<S: Subject>(db: &Db, id: &str) -> Result<bool> {
    let mut tx = db.begin_write().await?;
    // The job first (module docs of `queue.rs`).
    queue::lock_jobs(&mut tx, S::KIND, &[id]).await?;
    let sql = format!("DELETE FROM {} WHERE id = ?", S::TABLE);
    let deleted = tx.execute(&sql, args![id]).await?;
    queue::remove(&mut tx, S::KIND, &[id]).await?;
    if deleted > 0 {
        tx.notify(Channel::Finished, id).await?;
    }
    tx.commit().await?;
    Ok(deleted > 0)
}

/// The owner of subject `id` ([`Subject::OWNER`]), if its row has one.
pub(super) async fn owner<S: Subject>(db: &Db, id: &str) -> Result<Option<String>> {
    let Some(column) = S::OWNER else {
        return Ok(None);
    };
    let sql = format!("SELECT {column} AS owner FROM {} WHERE id = ?", S::TABLE);
    let row = db.fetch_optional(&sql, args![id]).await?;
    Ok(row.map(|r| r.opt_text("owner")).transpose()?.flatten())
}
