//! A shift's outgoing VDA 5050 `instantActions` (docs/fleet.md §10) on both backends:
//! one row per message, written in the transaction of the shift state whose time line
//! renders it ([`replace`], from `shifts::carry_out` when a revision becomes current),
//! so that a revision withdraws the unsent messages of the plan it replaces. Each
//! replica's publisher claims the due ones ([`Store::claim_outgoing`]: `FOR UPDATE SKIP
//! LOCKED` on PostgreSQL, the one writer on SQLite), numbers them per topic and marks
//! them sent in that transaction, then publishes them: each message is claimed once,
//! whichever replica finds it. The robot's `actionStates` are kept with the message
//! ([`record_action_states`]).

use chrono::{DateTime, Utc};

use super::dialect::{args, Row, Tx};
use super::rows::StoredRow;
use super::{now, Result, Store, StoreError};
use crate::vda5050::{
    timestamp, ActionStateReport, InstantActions, OutboundMessage, OutboundRecord, OutboundStatus,
    RobotKey,
};

/// A message past its `send_at` by more than this is not sent (it expires).
pub const EXPIRE_AFTER_S: i64 = 60;

/// A message claimed for sending: where it goes and what it says, numbered.
#[derive(Debug, Clone)]
pub struct ClaimedMessage {
    /// The shift it belongs to.
    pub shift_id: String,
    /// The robot's VDA 5050 identity (the topic's levels).
    pub robot: RobotKey,
    /// The message with its `headerId` and `timestamp` set.
    pub message: InstantActions,
    /// Whether it goes out before its `send_at` (a `stopCharging` at its target).
    pub early: bool,
}

/// Replaces the unsent messages of shift `shift_id` with `messages` (revision
/// `revision`'s rendering of the time line): every pending one is withdrawn, then each
/// of `messages` is written, or (the same `actionId`: a kept charge) brought back to
/// pending when it was withdrawn. A message sent already stays as it is.
pub(super) async fn replace(
    tx: &mut Tx,
    shift_id: &str,
    revision: u32,
    messages: &[(RobotKey, OutboundMessage)],
) -> Result<()> {
    withdraw(tx, shift_id, None).await?;
    for (key, m) in messages {
        let message = serde_json::to_string(&m.message)
            .map_err(|e| StoreError::Corrupt(format!("an instantActions message: {e}")))?;
        tx.execute(
            "INSERT INTO vda5050_outgoing (shift_id, action_id, revision, robot, manufacturer, \
                 serial_number, action_type, send_at, stop_soc, charge_start_at, message_json, \
                 status) \
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, 'pending') \
             ON CONFLICT (shift_id, action_id) DO UPDATE SET revision = excluded.revision, \
                 send_at = excluded.send_at, stop_soc = excluded.stop_soc, \
                 charge_start_at = excluded.charge_start_at, \
                 message_json = excluded.message_json, status = 'pending' \
             WHERE vda5050_outgoing.status = 'withdrawn'",
            args![
                shift_id,
                &m.action_id,
                i64::from(revision),
                &m.robot,
                &key.manufacturer,
                &key.serial_number,
                &m.action_type,
                m.send_at,
                m.stop_soc,
                m.charge_start_at,
                &message,
            ],
        )
        .await?;
    }
    Ok(())
}

/// Withdraws the unsent messages of shift `shift_id` (a revision's, or, with `after`,
/// its end's: those not due by `after`, so that a `stopCharging` at the horizon still
/// goes out).
pub(super) async fn withdraw(
    tx: &mut Tx,
    shift_id: &str,
    after: Option<DateTime<Utc>>,
) -> Result<u64> {
    const SQL: &str = "UPDATE vda5050_outgoing SET status = 'withdrawn' \
                       WHERE shift_id = ? AND status = 'pending'";
    match after {
        None => tx.execute(SQL, args![shift_id]).await,
        Some(at) => {
            let sql = format!("{SQL} AND send_at > ?");
            tx.execute(&sql, args![shift_id, at]).await
        }
    }
}

/// Keeps a state's `actionStates` with the messages sent to that robot with those
/// `actionId`s, unless a newer state reported them already.
pub(super) async fn record_action_states(
    tx: &mut Tx,
    robot: &RobotKey,
    observed_at: DateTime<Utc>,
    states: &[ActionStateReport],
) -> Result<()> {
    for s in states {
        tx.execute(
            "UPDATE vda5050_outgoing SET action_status = ?, action_status_at = ? \
             WHERE action_id = ? AND manufacturer = ? AND serial_number = ? \
               AND (action_status_at IS NULL OR action_status_at <= ?)",
            args![
                &s.action_status,
                observed_at,
                &s.action_id,
                &robot.manufacturer,
                &robot.serial_number,
                observed_at,
            ],
        )
        .await?;
    }
    Ok(())
}

impl Store {
    /// Claims up to `limit` due messages for replica `owner` and marks them sent, in one
    /// transaction: those whose `send_at` has come, and each `stopCharging` whose
    /// robot's live SOC, observed since its charge started, has reached the charge's
    /// target. Each gets the next `headerId` of its topic (`interface`'s
    /// `instantActions` topic of its robot) and the timestamp of now. Messages more than
    /// [`EXPIRE_AFTER_S`] past their `send_at` expire instead.
    pub async fn claim_outgoing(
        &self,
        owner: &str,
        interface: &str,
        limit: u32,
    ) -> Result<Vec<ClaimedMessage>> {
        let mut tx = self.db.begin_write().await?;
        let at = now();
        let expired = at - chrono::TimeDelta::seconds(EXPIRE_AFTER_S);
        tx.execute(
            "UPDATE vda5050_outgoing SET status = 'expired' \
             WHERE status = 'pending' AND send_at < ?",
            args![expired],
        )
        .await?;
        let clause = tx.lock("FOR UPDATE OF o SKIP LOCKED");
        let sql = format!(
            "SELECT o.shift_id, o.action_id, o.manufacturer, o.serial_number, o.message_json, \
                    o.send_at FROM vda5050_outgoing o LEFT JOIN robots r ON r.id = o.robot \
             WHERE o.status = 'pending' AND (o.send_at <= ? \
                OR (o.stop_soc IS NOT NULL AND o.charge_start_at <= ? \
                    AND r.observed_at >= o.charge_start_at AND r.soc >= o.stop_soc - 1e-9)) \
             ORDER BY o.send_at, o.action_id LIMIT ? {clause}"
        );
        let due = tx.fetch_all(&sql, args![at, at, i64::from(limit)]).await?;
        let mut claimed = Vec::with_capacity(due.len());
        for row in &due {
            claimed.push(claim_one(&mut tx, row, owner, interface, at).await?);
        }
        tx.commit().await?;
        Ok(claimed)
    }

    /// What became of shift `shift_id`'s messages, in the order they are to be sent.
    pub async fn outgoing_of(&self, shift_id: &str) -> Result<Vec<OutboundRecord>> {
        let found = self
            .db
            .fetch_all(
                "SELECT * FROM vda5050_outgoing WHERE shift_id = ? \
                 ORDER BY send_at, robot, action_id",
                args![shift_id],
            )
            .await?;
        found.iter().map(record).collect()
    }
}

async fn claim_one(
    tx: &mut Tx,
    row: &Row,
    owner: &str,
    interface: &str,
    at: DateTime<Utc>,
) -> Result<ClaimedMessage> {
    let robot = RobotKey {
        manufacturer: row.text("manufacturer")?,
        serial_number: row.text("serial_number")?,
    };
    let topic = topic(interface, &robot);
    let header = tx
        .fetch_one(
            "INSERT INTO vda5050_topics (topic, header_id) VALUES (?, 0) \
             ON CONFLICT (topic) DO UPDATE SET header_id = vda5050_topics.header_id + 1 \
             RETURNING header_id",
            args![&topic],
        )
        .await?
        .int("header_id")?;
    let header_id = u32::try_from(header.rem_euclid(1 << 32)).unwrap_or(0);
    let send_at = row.time("send_at")?;
    let early = at < send_at;
    let shift_id = row.text("shift_id")?;
    let action_id = row.text("action_id")?;
    tx.execute(
        "UPDATE vda5050_outgoing SET status = 'sent', claimed_by = ?, sent_at = ?, \
             header_id = ?, early = ? \
         WHERE shift_id = ? AND action_id = ?",
        args![owner, at, header, early, &shift_id, &action_id],
    )
    .await?;
    let mut message: InstantActions = serde_json::from_str(&row.text("message_json")?)
        .map_err(|e| StoreError::Corrupt(format!("an instantActions message: {e}")))?;
    message.header_id = header_id;
    message.timestamp = timestamp(at);
    Ok(ClaimedMessage {
        shift_id,
        robot,
        message,
        early,
    })
}

/// A robot's `instantActions` topic under `interface`.
pub fn topic(interface: &str, robot: &RobotKey) -> String {
    format!(
        "{interface}/v2/{}/{}/instantActions",
        robot.manufacturer, robot.serial_number
    )
}

fn record(row: &Row) -> Result<OutboundRecord> {
    let status = row.text("status")?;
    Ok(OutboundRecord {
        robot: row.text("robot")?,
        action_id: row.text("action_id")?,
        action_type: row.text("action_type")?,
        revision: u32::try_from(row.int("revision")?).unwrap_or(0),
        send_at: row.time("send_at")?,
        status: OutboundStatus::parse(&status)
            .ok_or_else(|| StoreError::Corrupt(format!("an outgoing status {status}")))?,
        sent_at: row.opt_time("sent_at")?,
        header_id: row
            .opt_int("header_id")?
            .map(|h| u32::try_from(h.rem_euclid(1 << 32)).unwrap_or(0)),
        early: row.flag("early")?,
        action_status: row.opt_text("action_status")?,
        action_status_at: row.opt_time("action_status_at")?,
    })
}
