//! The queue's rules, written once for both backends: enqueue with a capacity, claim
//! with a lease, heartbeat, the fenced finish, the requeue of expired leases, and
//! cancel. The queue knows jobs; what a job's subject is (a plan) and how its row
//! changes at each step is `plans.rs`'s.
//!
//! The queue is at-least-once with a lease: a worker claims a job, heartbeats while it
//! solves, and writes the outcome only while it still holds the lease (the fence), so
//! a job that was requeued after a crash never ends with two results.
//!
//! On PostgreSQL, every transaction that touches a job and its subject locks the
//! `jobs` row first and the subject's row second, so that a claim, a cancel, a delete
//! and a finish never deadlock; claims take `FOR UPDATE SKIP LOCKED`, so that replicas
//! never wait on each other's claims and never claim the same job.

use std::time::Duration;

use chrono::Utc;

use super::dialect::{args, Channel, Db, Tx};
use super::rows::{self, StoredRow};
use super::{deadline_ms, now, plans, Cancel, ClaimedJob, JobOutcome, Recovered, Result};

/// Queues the job of a subject that `tx` just stored, and wakes the other replicas'
/// workers once it commits.
pub(super) async fn push(tx: &mut Tx, subject_id: &str) -> Result<()> {
    tx.execute(
        "INSERT INTO jobs (plan_id, state) VALUES (?, 'queued')",
        args![subject_id],
    )
    .await?;
    tx.notify(Channel::Queued, subject_id).await
}

/// How many jobs wait for a worker (the capacity check of an enqueue, inside its
/// transaction).
pub(super) async fn queued(tx: &mut Tx) -> Result<u64> {
    let row = tx
        .fetch_one("SELECT COUNT(*) AS n FROM jobs WHERE state = 'queued'", &[])
        .await?;
    row.count("n")
}

/// Leases the oldest queued job to `owner` for `lease`, atomically: on SQLite one
/// `UPDATE … RETURNING` under its single writer (it has no SKIP LOCKED), on PostgreSQL
/// with `FOR UPDATE SKIP LOCKED`.
pub(super) async fn claim(db: &Db, owner: &str, lease: Duration) -> Result<Option<ClaimedJob>> {
    let now = now();
    let mut tx = db.begin_write().await?;
    let sql = format!(
        "UPDATE jobs SET state = 'running', attempts = attempts + 1, lease_owner = ?, \
                         heartbeat_at = ?, lease_expires_ms = ? \
         WHERE plan_id = (SELECT plan_id FROM jobs WHERE state = 'queued' \
                          ORDER BY plan_id LIMIT 1 {}) \
         RETURNING plan_id, attempts",
        tx.lock("FOR UPDATE SKIP LOCKED")
    );
    let claimed = tx
        .fetch_optional(&sql, args![owner, now, deadline_ms(lease)])
        .await?;
    let Some(row) = claimed else {
        tx.rollback().await?;
        return Ok(None);
    };
    let plan_id = row.text("plan_id")?;
    let attempts = row.int("attempts")?;
    let request = plans::claimed(&mut tx, &plan_id, now).await?;
    tx.commit().await?;
    Ok(Some(ClaimedJob {
        request,
        attempt: u32::try_from(attempts).unwrap_or(u32::MAX),
        plan_id,
    }))
}

/// Extends `owner`'s lease on the job of `subject_id`; false when the lease is lost.
pub(super) async fn heartbeat(
    db: &Db,
    subject_id: &str,
    owner: &str,
    lease: Duration,
) -> Result<bool> {
    let done = db
        .execute(
            "UPDATE jobs SET heartbeat_at = ?, lease_expires_ms = ? \
             WHERE plan_id = ? AND lease_owner = ? AND state = 'running'",
            args![now(), deadline_ms(lease), subject_id, owner],
        )
        .await?;
    Ok(done == 1)
}

/// Records how `owner`'s attempt at `subject_id` ended, in one transaction, only if
/// `owner` still holds the lease; false when the outcome was discarded.
pub(super) async fn finish(
    db: &Db,
    subject_id: &str,
    owner: &str,
    outcome: &JobOutcome,
) -> Result<bool> {
    let mut tx = db.begin_write().await?;
    let (job_state, last_error) = rows::job_after(outcome);
    // The fence: only the worker that still holds the lease may write an outcome.
    let held = tx
        .execute(
            "UPDATE jobs SET state = ?, lease_owner = NULL, lease_expires_ms = NULL, \
                             last_error = COALESCE(?, last_error) \
             WHERE plan_id = ? AND lease_owner = ? AND state = 'running'",
            args![job_state, last_error, subject_id, owner],
        )
        .await?;
    if held != 1 {
        tx.rollback().await?;
        return Ok(false);
    }
    let now = now();
    match outcome {
        JobOutcome::Retry(_) => {
            plans::requeued(&mut tx, subject_id).await?;
            tx.notify(Channel::Queued, subject_id).await?;
        }
        JobOutcome::Failed(err) => {
            plans::failed(&mut tx, subject_id, err, now).await?;
            tx.notify(Channel::Finished, subject_id).await?;
        }
        JobOutcome::Succeeded(result) => {
            plans::succeeded(&mut tx, subject_id, result, now).await?;
            tx.notify(Channel::Finished, subject_id).await?;
        }
    }
    tx.commit().await?;
    Ok(true)
}

/// Puts jobs whose lease has expired back on the queue; a job that had its
/// `max_attempts`-th attempt fails its subject instead. Replicas that run this at the
/// same moment on PostgreSQL: the second waits for the first's row locks, finds the
/// rows changed and no longer expired, and leaves them.
pub(super) async fn requeue_expired(db: &Db, max_attempts: u32) -> Result<Recovered> {
    let now_ms = Utc::now().timestamp_millis();
    let mut tx = db.begin_write().await?;
    let expired = tx
        .fetch_all(
            "UPDATE jobs SET state = CASE WHEN attempts >= ? THEN 'done' ELSE 'queued' END, \
                             lease_owner = NULL, lease_expires_ms = NULL, \
                             last_error = 'the worker stopped heartbeating' \
             WHERE state = 'running' AND lease_expires_ms < ? \
             RETURNING plan_id, state",
            args![i64::from(max_attempts), now_ms],
        )
        .await?;
    let mut recovered = Recovered::default();
    let now = now();
    for row in &expired {
        let subject_id = row.text("plan_id")?;
        if row.text("state")? == "queued" {
            plans::requeued(&mut tx, &subject_id).await?;
            tx.notify(Channel::Queued, &subject_id).await?;
            recovered.requeued += 1;
        } else {
            let err = rows::interrupted_too_often(max_attempts);
            plans::failed(&mut tx, &subject_id, &err, now).await?;
            tx.notify(Channel::Finished, &subject_id).await?;
            recovered.failed += 1;
        }
    }
    tx.commit().await?;
    Ok(recovered)
}

/// Cancels a queued or running job and its subject. A running job's worker loses its
/// lease, so its outcome is discarded when it arrives.
pub(super) async fn cancel(db: &Db, subject_id: &str) -> Result<Cancel> {
    let mut tx = db.begin_write().await?;
    // The job first, then its subject: the order of every writer (module docs).
    let sql = format!(
        "SELECT state FROM jobs WHERE plan_id = ? {}",
        tx.lock("FOR UPDATE")
    );
    let Some(job) = tx.fetch_optional(&sql, args![subject_id]).await? else {
        tx.rollback().await?;
        return Ok(Cancel::NotFound);
    };
    let finished = job.text("state")? == "done";
    if !finished {
        plans::cancelled(&mut tx, subject_id, now()).await?;
        tx.execute(
            "UPDATE jobs SET state = 'done', lease_owner = NULL, lease_expires_ms = NULL \
             WHERE plan_id = ?",
            args![subject_id],
        )
        .await?;
        tx.notify(Channel::Finished, subject_id).await?;
    }
    tx.commit().await?;
    let record = plans::get(db, subject_id)
        .await?
        .ok_or_else(|| super::StoreError::Corrupt(format!("plan {subject_id} vanished")))?;
    Ok(if finished {
        Cancel::AlreadyFinished(record)
    } else {
        Cancel::Cancelled(record)
    })
}
