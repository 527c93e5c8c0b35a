//! The webhook outbox, written once for both backends: an event row is written in the
//! transaction that makes its plan final, and the delivery loop (`src/webhooks.rs`)
//! claims due events with a lease and records each attempt.

use std::time::Duration;

use chrono::{DateTime, Utc};

use super::dialect::{args, Db, Tx};
use super::kind::JobKind;
use super::rows::{self, StoredRow};
use super::{now, time_text, Delivery, DeliveryOutcome, NotifyState, PlanStatus, Result};

/// Writes the webhook event of a plan that just became final, in the transaction that
/// made it so, named as its `kind` names it: nothing when the request has no `notify`.
pub(super) async fn write(
    tx: &mut Tx,
    kind: &dyn JobKind,
    plan_id: &str,
    status: PlanStatus,
    finished_at: DateTime<Utc>,
    summary: serde_json::Value,
) -> Result<()> {
    let target = tx
        .fetch_optional("SELECT notify_url FROM plans WHERE id = ?", args![plan_id])
        .await?;
    let Some(url) = target
        .map(|row| row.opt_text("notify_url"))
        .transpose()?
        .flatten()
    else {
        return Ok(());
    };
    let body = rows::event_body(kind, plan_id, status, &time_text(finished_at), summary);
    let now_ms = Utc::now().timestamp_millis();
    tx.execute(
        "INSERT INTO deliveries (plan_id, event_id, url, body, status, attempts, created_ms, \
                                 next_attempt_ms) \
         VALUES (?, ?, ?, ?, 'pending', 0, ?, ?) ON CONFLICT (plan_id) DO NOTHING",
        args![plan_id, &rows::event_id(), &url, &body, now_ms, now_ms],
    )
    .await?;
    Ok(())
}

/// The delivery state of the event of `plan_id`, whose request notifies `url`.
pub(super) async fn notify_state(tx: &mut Tx, plan_id: &str, url: String) -> Result<NotifyState> {
    let row = tx
        .fetch_optional(
            "SELECT status, attempts, last_error, delivered_at FROM deliveries \
             WHERE plan_id = ?",
            args![plan_id],
        )
        .await?;
    rows::notify_state(url, row.as_ref())
}

/// Claims up to `limit` pending deliveries that are due, for `lease`. On PostgreSQL,
/// SKIP LOCKED: replicas looking at once claim different events.
pub(super) async fn due_deliveries(db: &Db, limit: u32, lease: Duration) -> Result<Vec<Delivery>> {
    let now_ms = Utc::now().timestamp_millis();
    // A read first: the loop looks twice a second, and an idle outbox should cost no
    // write (on SQLite no write lock, nor a refused write while the database is
    // read-only).
    let any = db
        .fetch_optional(
            "SELECT 1 AS due FROM deliveries \
             WHERE status = 'pending' AND next_attempt_ms <= ? LIMIT 1",
            args![now_ms],
        )
        .await?;
    if any.is_none() {
        return Ok(Vec::new());
    }
    let sql = format!(
        "UPDATE deliveries SET next_attempt_ms = ? WHERE plan_id IN \
         (SELECT plan_id FROM deliveries WHERE status = 'pending' AND next_attempt_ms <= ? \
          ORDER BY next_attempt_ms LIMIT ? {}) \
         RETURNING {}",
        db.lock("FOR UPDATE SKIP LOCKED"),
        rows::DELIVERY_COLUMNS
    );
    let until = now_ms + i64::try_from(lease.as_millis()).unwrap_or(i64::MAX / 4);
    let claimed = db
        .fetch_all(&sql, args![until, now_ms, i64::from(limit)])
        .await?;
    claimed.iter().map(rows::delivery).collect()
}

/// Records the outcome of an attempt of `plan_id`'s delivery.
pub(super) async fn delivery_attempted(
    db: &Db,
    plan_id: &str,
    outcome: &DeliveryOutcome,
) -> Result<()> {
    let (status, next_ms, error, delivered_at) = match outcome {
        DeliveryOutcome::Delivered => ("delivered", None, None, Some(now())),
        DeliveryOutcome::RetryAt(at, e) => ("pending", Some(*at), Some(e.as_str()), None),
        DeliveryOutcome::Failed(e) => ("failed", None, Some(e.as_str()), None),
    };
    db.execute(
        "UPDATE deliveries SET status = ?, attempts = attempts + 1, \
             next_attempt_ms = COALESCE(?, next_attempt_ms), \
             last_error = COALESCE(?, last_error), delivered_at = ? \
         WHERE plan_id = ? AND status = 'pending'",
        args![status, next_ms, error, delivered_at, plan_id],
    )
    .await?;
    Ok(())
}
