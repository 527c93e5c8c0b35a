//! The webhook outbox, written once for both backends: an event row is written in the
//! transaction that makes its subject (of any kind) final, and the delivery loop
//! (`src/webhooks.rs`) claims due events with a lease and records each attempt. A
//! subject's event goes with it when it is deleted or swept (`queue::remove`).

use std::time::Duration;

use chrono::{DateTime, Utc};

use super::dialect::{args, Db, Tx};
use super::kind::JobKind;
use super::rows;
use super::{now, time_text, Delivery, DeliveryOutcome, NotifyState, PlanStatus, Result};

/// Writes the webhook event of a subject that just became final, in the transaction that
/// made it so, named as its `kind` names it and sent to `url` (the subject's `notify`
/// target; nothing when it has none).
pub(super) async fn write(
    tx: &mut Tx,
    kind: &dyn JobKind,
    subject_id: &str,
    url: Option<String>,
    status: PlanStatus,
    finished_at: DateTime<Utc>,
    summary: serde_json::Value,
) -> Result<()> {
    let Some(url) = url else {
        return Ok(());
    };
    let body = event_body(kind, subject_id, status, &time_text(finished_at), summary);
    insert(tx, kind.name(), subject_id, &url, &body).await
}

/// Writes an event with `body` to `url` under (`kind`, `subject_id`), due now; nothing
/// when that pair has one already (an event is written once).
pub(super) async fn insert(
    tx: &mut Tx,
    kind: &str,
    subject_id: &str,
    url: &str,
    body: &str,
) -> Result<()> {
    let now_ms = Utc::now().timestamp_millis();
    tx.execute(
        "INSERT INTO deliveries (kind, subject_id, event_id, url, body, status, attempts, \
                                 created_ms, next_attempt_ms) \
         VALUES (?, ?, ?, ?, ?, 'pending', 0, ?, ?) ON CONFLICT (kind, subject_id) DO NOTHING",
        args![kind, subject_id, &event_id(), url, body, now_ms, now_ms],
    )
    .await?;
    Ok(())
}

/// The delivery state of the event of `kind`'s subject `subject_id`, whose request
/// notifies `url`.
pub(super) async fn notify_state(
    tx: &mut Tx,
    kind: &str,
    subject_id: &str,
    url: String,
) -> Result<NotifyState> {
    let row = tx
        .fetch_optional(
            "SELECT status, attempts, last_error, delivered_at FROM deliveries \
             WHERE kind = ? AND subject_id = ?",
            args![kind, subject_id],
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
        "UPDATE deliveries SET next_attempt_ms = ? WHERE event_id IN \
         (SELECT event_id FROM deliveries WHERE status = 'pending' AND next_attempt_ms <= ? \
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

/// Records the outcome of an attempt of the delivery of event `event_id`.
pub(super) async fn delivery_attempted(
    db: &Db,
    event_id: &str,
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
         WHERE event_id = ? AND status = 'pending'",
        args![status, next_ms, error, delivered_at, event_id],
    )
    .await?;
    Ok(())
}

/// The webhook event of a subject that just became final, as the outbox stores it:
/// its type and link as its kind names them.
pub(super) fn event_body(
    kind: &dyn JobKind,
    subject_id: &str,
    status: PlanStatus,
    finished_at: &str,
    summary: serde_json::Value,
) -> String {
    let name = kind.name();
    let mut links = serde_json::Map::new();
    links.insert(name.to_string(), kind.link(subject_id).into());
    let mut body = serde_json::Map::new();
    body.insert("type".into(), format!("{name}.{}", status.as_str()).into());
    body.insert(format!("{name}_id"), subject_id.into());
    body.insert("status".into(), status.as_str().into());
    body.insert("finished_at".into(), finished_at.into());
    body.insert("summary".into(), summary);
    body.insert("links".into(), links.into());
    serde_json::Value::Object(body).to_string()
}

/// A new webhook event id (`webhook-id`).
pub(super) fn event_id() -> String {
    format!("evt_{}", uuid::Uuid::now_v7().simple())
}
