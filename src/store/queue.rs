//! The queue's rules, written once for both backends: enqueue with a capacity, claim
//! with a lease, heartbeat, the fenced finish, the requeue of expired leases, and
//! cancel. The queue knows jobs (an id, a kind's name, a subject's id, a lease) and
//! nothing of what their subjects are: each step of a subject is written once for every
//! kind in `lifecycle.rs`, and called in the queue's transaction.
//!
//! The queue is at-least-once with a lease: a worker claims a job, heartbeats while it
//! solves, and writes the outcome only while it still holds the lease (the fence), so
//! a job that was requeued after a crash never ends with two results.
//!
//! On PostgreSQL, every transaction that touches a job and its subject locks the
//! `jobs` row first and the subject's row second, so that a claim, a cancel, a delete
//! and a finish never deadlock; claims take `FOR UPDATE SKIP LOCKED`, so that replicas
//! never wait on each other's claims and never claim the same job.

use std::sync::Arc;
use std::time::Duration;

use chrono::Utc;

use super::dialect::{args, Arg, Channel, Db, Tx};
use super::kind::{Claimed, JobKind, Kinds, Outcome};
use super::lifecycle;
use super::rows::{self, StoredRow};
use super::{deadline_ms, now, Recovered, Result, StoreError};

/// Queues a job of `kind` for the subject that `tx` just stored (the one enqueue,
/// `subjects.rs`), and wakes the other replicas' workers once it commits. Returns the
/// job's id.
pub(super) async fn push(tx: &mut Tx, kind: &str, subject_id: &str) -> Result<String> {
    let id = uuid::Uuid::now_v7().to_string();
    tx.execute(
        "INSERT INTO jobs (id, kind, subject_id, state) VALUES (?, ?, ?, 'queued')",
        args![&id, kind, subject_id],
    )
    .await?;
    tx.notify(Channel::Queued, &id).await?;
    Ok(id)
}

/// How many jobs wait for a worker (the capacity check of an enqueue, inside its
/// transaction).
pub(super) async fn queued(tx: &mut Tx) -> Result<u64> {
    let row = tx
        .fetch_one("SELECT COUNT(*) AS n FROM jobs WHERE state = 'queued'", &[])
        .await?;
    row.count("n")
}

/// How many jobs of any kind wait for a worker (the queue-depth gauge).
pub(super) async fn depth(db: &Db) -> Result<u64> {
    let row = db
        .fetch_all("SELECT COUNT(*) AS n FROM jobs WHERE state = 'queued'", &[])
        .await?;
    row.first().map_or(Ok(0), |r| r.count("n"))
}

/// `?, ?, …`: one placeholder for each of `n` values of an `IN (…)`.
fn placeholders(n: usize) -> String {
    vec!["?"; n.max(1)].join(", ")
}

/// The kind a job names, among `kinds`.
fn kind_of(kinds: &Kinds, name: &str) -> Result<Arc<dyn JobKind>> {
    kinds
        .get(name)
        .cloned()
        .ok_or_else(|| StoreError::Corrupt(format!("a job of an unknown kind {name:?}")))
}

/// Leases the oldest queued job of one of `kinds` to `owner` for `lease`, atomically:
/// on SQLite one `UPDATE … RETURNING` under its single writer (it has no SKIP LOCKED),
/// on PostgreSQL with `FOR UPDATE SKIP LOCKED`. The job's kind marks its subject
/// running and decodes its request in the same transaction.
pub(super) async fn claim(
    db: &Db,
    kinds: &Kinds,
    owner: &str,
    lease: Duration,
) -> Result<Option<Claimed>> {
    let now = now();
    let names = kinds.names();
    let mut tx = db.begin_write().await?;
    let sql = format!(
        "UPDATE jobs SET state = 'running', attempts = attempts + 1, lease_owner = ?, \
                         heartbeat_at = ?, lease_expires_ms = ? \
         WHERE id = (SELECT id FROM jobs WHERE state = 'queued' AND kind IN ({}) \
                     ORDER BY id LIMIT 1 {}) \
         RETURNING id, kind, subject_id, attempts",
        placeholders(names.len()),
        tx.lock("FOR UPDATE SKIP LOCKED")
    );
    let mut bound: Vec<Arg<'_>> = args![owner, now, deadline_ms(lease)].to_vec();
    bound.extend(names.iter().map(|n| Arg::from(*n)));
    let Some(row) = tx.fetch_optional(&sql, &bound).await? else {
        tx.rollback().await?;
        return Ok(None);
    };
    let kind = kind_of(kinds, &row.text("kind")?)?;
    let subject_id = row.text("subject_id")?;
    let request = lifecycle::claimed(&mut tx, &*kind, &subject_id, now).await?;
    tx.commit().await?;
    Ok(Some(Claimed {
        job_id: row.text("id")?,
        kind,
        subject_id,
        attempt: u32::try_from(row.int("attempts")?).unwrap_or(u32::MAX),
        request,
    }))
}

/// Extends `owner`'s lease on job `job_id`; false when the lease is lost.
pub(super) async fn heartbeat(db: &Db, job_id: &str, owner: &str, lease: Duration) -> Result<bool> {
    let done = db
        .execute(
            "UPDATE jobs SET heartbeat_at = ?, lease_expires_ms = ? \
             WHERE id = ? AND lease_owner = ? AND state = 'running'",
            args![now(), deadline_ms(lease), job_id, owner],
        )
        .await?;
    Ok(done == 1)
}

/// Records how `owner`'s attempt at job `job_id` ended, in one transaction, only if
/// `owner` still holds the lease; false when the outcome was discarded.
pub(super) async fn finish(
    db: &Db,
    kinds: &Kinds,
    job_id: &str,
    owner: &str,
    outcome: &Outcome,
) -> Result<bool> {
    let mut tx = db.begin_write().await?;
    let (job_state, last_error) = outcome.job_after();
    // The fence: only the worker that still holds the lease may write an outcome.
    let held = tx
        .fetch_optional(
            "UPDATE jobs SET state = ?, lease_owner = NULL, lease_expires_ms = NULL, \
                             last_error = COALESCE(?, last_error) \
             WHERE id = ? AND lease_owner = ? AND state = 'running' \
             RETURNING kind, subject_id",
            args![job_state, last_error, job_id, owner],
        )
        .await?;
    let Some(held) = held else {
        tx.rollback().await?;
        return Ok(false);
    };
    let kind = kind_of(kinds, &held.text("kind")?)?;
    let subject_id = held.text("subject_id")?;
    let now = now();
    match outcome {
        Outcome::Retry(_) => {
            lifecycle::requeued(&mut tx, &*kind, &subject_id).await?;
            tx.notify(Channel::Queued, job_id).await?;
        }
        Outcome::Failed(err) => {
            lifecycle::failed(&mut tx, &*kind, &subject_id, err, now).await?;
            tx.notify(Channel::Finished, &subject_id).await?;
        }
        Outcome::Succeeded(result) => {
            lifecycle::succeeded(&mut tx, &*kind, &subject_id, result, now).await?;
            tx.notify(Channel::Finished, &subject_id).await?;
        }
    }
    tx.commit().await?;
    Ok(true)
}

/// Puts jobs of `kinds` whose lease has expired back on the queue; a job that had its
/// `max_attempts`-th attempt fails its subject instead. Replicas that run this at the
/// same moment on PostgreSQL: the second waits for the first's row locks, finds the
/// rows changed and no longer expired, and leaves them.
pub(super) async fn requeue_expired(
    db: &Db,
    kinds: &Kinds,
    max_attempts: u32,
) -> Result<Recovered> {
    let now_ms = Utc::now().timestamp_millis();
    let names = kinds.names();
    let mut tx = db.begin_write().await?;
    let sql = format!(
        "UPDATE jobs SET state = CASE WHEN attempts >= ? THEN 'done' ELSE 'queued' END, \
                         lease_owner = NULL, lease_expires_ms = NULL, \
                         last_error = 'the worker stopped heartbeating' \
         WHERE state = 'running' AND lease_expires_ms < ? AND kind IN ({}) \
         RETURNING id, kind, subject_id, state",
        placeholders(names.len())
    );
    let mut bound: Vec<Arg<'_>> = args![i64::from(max_attempts), now_ms].to_vec();
    bound.extend(names.iter().map(|n| Arg::from(*n)));
    let expired = tx.fetch_all(&sql, &bound).await?;
    let mut recovered = Recovered::default();
    let now = now();
    for row in &expired {
        let kind = kind_of(kinds, &row.text("kind")?)?;
        let subject_id = row.text("subject_id")?;
        if row.text("state")? == "queued" {
            lifecycle::requeued(&mut tx, &*kind, &subject_id).await?;
            tx.notify(Channel::Queued, &row.text("id")?).await?;
            recovered.requeued += 1;
        } else {
            let err = rows::interrupted_too_often(max_attempts);
            lifecycle::failed(&mut tx, &*kind, &subject_id, &err, now).await?;
            tx.notify(Channel::Finished, &subject_id).await?;
            recovered.failed += 1;
        }
    }
    tx.commit().await?;
    Ok(recovered)
}

/// What [`cancel`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Cancelled {
    /// The job was queued or running; it and its subject are cancelled.
    Now,
    /// The job had ended already, and was left alone.
    AlreadyFinished,
    /// The subject has no job.
    NotFound,
}

/// Cancels the queued or running job of `kind`'s subject `subject_id`, and the
/// subject. A running job's worker loses its lease, so its outcome is discarded when
/// it arrives.
pub(super) async fn cancel(db: &Db, kind: &dyn JobKind, subject_id: &str) -> Result<Cancelled> {
    let mut tx = db.begin_write().await?;
    // The job first, then its subject: the order of every writer (module docs).
    let sql = format!(
        "SELECT id, state FROM jobs WHERE kind = ? AND subject_id = ? {}",
        tx.lock("FOR UPDATE")
    );
    let Some(job) = tx
        .fetch_optional(&sql, args![kind.name(), subject_id])
        .await?
    else {
        tx.rollback().await?;
        return Ok(Cancelled::NotFound);
    };
    if job.text("state")? == "done" {
        tx.rollback().await?;
        return Ok(Cancelled::AlreadyFinished);
    }
    lifecycle::cancelled(&mut tx, kind, subject_id, now()).await?;
    tx.execute(
        "UPDATE jobs SET state = 'done', lease_owner = NULL, lease_expires_ms = NULL \
         WHERE id = ?",
        args![&job.text("id")?],
    )
    .await?;
    tx.notify(Channel::Finished, subject_id).await?;
    tx.commit().await?;
    Ok(Cancelled::Now)
}

/// Locks the jobs of `kind`'s subjects `subject_ids` (before their subjects' rows: the
/// order of every writer) on PostgreSQL, ahead of [`remove`] in the same transaction.
pub(super) async fn lock_jobs(tx: &mut Tx, kind: &str, subject_ids: &[&str]) -> Result<()> {
    if subject_ids.is_empty() || tx.lock("FOR UPDATE").is_empty() {
        return Ok(());
    }
    let sql = format!(
        "SELECT 1 FROM jobs WHERE kind = ? AND subject_id IN ({}) FOR UPDATE",
        placeholders(subject_ids.len())
    );
    let mut bound: Vec<Arg<'_>> = vec![Arg::from(kind)];
    bound.extend(subject_ids.iter().map(|id| Arg::from(*id)));
    tx.execute(&sql, &bound).await?;
    Ok(())
}

/// One retention sweep of `kind` (`lifecycle::swept`): its swept subjects' jobs and events
/// go with them ([`remove`]), and their `Prefer: wait` readers are woken. Returns their ids.
pub(super) async fn sweep(
    db: &Db,
    kind: &dyn JobKind,
    before: chrono::DateTime<Utc>,
    batch: u32,
) -> Result<Vec<String>> {
    let mut tx = db.begin_write().await?;
    let ids = lifecycle::swept(&mut tx, kind, before, batch).await?;
    let swept: Vec<&str> = ids.iter().map(String::as_str).collect();
    remove(&mut tx, kind.name(), &swept).await?;
    tx.notify_all(Channel::Finished, &ids).await?;
    tx.commit().await?;
    Ok(ids)
}

/// Deletes the jobs and the webhook events of `kind`'s subjects `subject_ids` (their
/// subjects are being deleted in `tx`; neither table has a foreign key to a kind's
/// table). A worker still solving one loses its lease with the row, so its fenced write
/// finds nothing to update and the outcome is dropped.
pub(super) async fn remove(tx: &mut Tx, kind: &str, subject_ids: &[&str]) -> Result<()> {
    remove_rows(tx, "jobs", kind, subject_ids).await?;
    remove_rows(tx, "deliveries", kind, subject_ids).await
}

/// Deletes the rows of `table` (`jobs`, `deliveries`: keyed by `kind, subject_id`) of
/// `kind`'s subjects `subject_ids`, 500 an `IN (…)`.
async fn remove_rows(tx: &mut Tx, table: &str, kind: &str, subject_ids: &[&str]) -> Result<()> {
    for chunk in subject_ids.chunks(500) {
        let sql = format!(
            "DELETE FROM {table} WHERE kind = ? AND subject_id IN ({})",
            placeholders(chunk.len())
        );
        let mut bound: Vec<Arg<'_>> = vec![Arg::from(kind)];
        bound.extend(chunk.iter().map(|id| Arg::from(*id)));
        tx.execute(&sql, &bound).await?;
    }
    Ok(())
}
