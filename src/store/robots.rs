//! The registered robots and what their VDA 5050 messages said (docs/service.md#robots), on both
//! backends: registering (PUT semantics), reading, listing and deleting robots; and the
//! ingestion the listener calls, which keeps a robot's newest state in ONE conditional
//! UPDATE (several replicas write concurrently; the row's own values decide), its
//! connection in arrival order and its factsheet, and lists identities that no robot is
//! registered with.
//!
//! Robots are not jobs: no queue, no events, no retention. The module is a plain store
//! module, the pattern a later resource of the same sort (shifts' robots) reuses.

use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::columns::StoredRow;
use super::dialect::{args, Db, Row, Tx};
use super::{now, Result, StoreError};
use crate::model::robot::{Condition, Factsheet, LiveConnection, LiveState, RobotRegistration};
use crate::model::DegradationParams;
use crate::vda5050::{
    BlockingType, ChargingActions, ConnectionReport, ConnectionState, FactsheetReport, Ingested,
    Report, RobotKey, StateReading, StateReport,
};

/// A registered robot as stored: its registration and what it last said.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotRecord {
    /// The robot's id (`/robots/{id}`).
    pub id: String,
    /// Its registration, as normalised.
    pub registration: RobotRegistration,
    /// Its newest state; none before the first.
    pub state: Option<LiveState>,
    /// Its newest connection message; none before the first.
    pub connection: Option<LiveConnection>,
    /// Its newest factsheet; none before the first.
    pub factsheet: Option<Factsheet>,
    /// Why its last dropped message was dropped.
    pub last_error: Option<String>,
    /// When that message was received.
    pub last_error_at: Option<DateTime<Utc>>,
    /// When it was first registered.
    pub created_at: DateTime<Utc>,
    /// When its row last changed (a registration or a message).
    pub updated_at: DateTime<Utc>,
}

impl RobotRecord {
    /// Its VDA 5050 identity (the topics' `manufacturer` and `serialNumber`).
    pub fn key(&self) -> RobotKey {
        self.registration.vda5050.key()
    }

    /// The charging actions its factsheet lists, if it sent one.
    pub fn charging_actions(&self) -> Option<ChargingActions> {
        self.factsheet.map(|f| f.charging)
    }

    /// What the usable rule reads of it, with `fallback` the degradation of a robot
    /// that has none of its own (the request's or the fleet's).
    pub fn condition<'a>(&'a self, fallback: &DegradationParams) -> Condition<'a> {
        Condition {
            state: self.state.as_ref(),
            connection: self.connection.map(|c| c.state),
            vehicle: &self.registration.vehicle,
            end_of_life_fade: self.registration.end_of_life_fade(fallback),
        }
    }
}

/// What [`Store::register_robot`](super::Store::register_robot) did.
#[derive(Debug, Clone, PartialEq)]
pub enum Registered {
    /// A new robot.
    Created(RobotRecord),
    /// The robot's registration was replaced (its live state kept, unless its identity
    /// changed).
    Replaced(RobotRecord),
    /// Another robot, this one, has the same VDA 5050 identity; nothing was stored.
    IdentityTaken(String),
}

/// A page of robots in id order.
#[derive(Debug, Clone)]
pub struct RobotPage {
    /// The robots on this page.
    pub robots: Vec<RobotRecord>,
    /// The id to continue after, when there are more.
    pub next_after_id: Option<String>,
}

/// A VDA 5050 identity that sent messages while no robot was registered with it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Sighting {
    /// VDA 5050's `manufacturer`.
    pub manufacturer: String,
    /// VDA 5050's `serialNumber`.
    pub serial_number: String,
    /// When its first message was received.
    pub first_seen_at: DateTime<Utc>,
    /// When its latest message was received.
    pub last_seen_at: DateTime<Utc>,
    /// How many of its messages were received.
    pub messages: u64,
}

/// Registers robot `id`, or replaces its registration (PUT), unless another robot has
/// its identity. A changed identity forgets the live state of the old one. The
/// identity's unregistered sightings are forgotten.
pub(super) async fn register(db: &Db, id: &str, reg: &RobotRegistration) -> Result<Registered> {
    let json = serde_json::to_string(reg)
        .map_err(|e| StoreError::Corrupt(format!("robot registration: {e}")))?;
    let key = reg.vda5050.key();
    let mut tx = db.begin_write().await?;
    let taken = tx
        .fetch_optional(
            "SELECT id FROM robots WHERE manufacturer = ? AND serial_number = ? AND id <> ?",
            args![&key.manufacturer, &key.serial_number, id],
        )
        .await?;
    if let Some(row) = taken {
        tx.rollback().await?;
        return Ok(Registered::IdentityTaken(row.text("id")?));
    }
    let at = now();
    let sql = format!(
        "SELECT manufacturer, serial_number FROM robots WHERE id = ? {}",
        tx.lock("FOR UPDATE")
    );
    let existing = tx.fetch_optional(&sql, args![id]).await?;
    let created = match existing {
        Some(row) => {
            let same = row.text("manufacturer")? == key.manufacturer
                && row.text("serial_number")? == key.serial_number;
            let update = if same { REPLACE } else { REPLACE_FORGETTING };
            tx.execute(
                update,
                args![&json, &key.manufacturer, &key.serial_number, at, id],
            )
            .await?;
            false
        }
        None => {
            let inserted = tx
                .fetch_optional(
                    "INSERT INTO robots (id, registration_json, manufacturer, serial_number, \
                                         created_at, updated_at) \
                     VALUES (?, ?, ?, ?, ?, ?) ON CONFLICT DO NOTHING RETURNING id",
                    args![id, &json, &key.manufacturer, &key.serial_number, at, at],
                )
                .await?;
            if inserted.is_none() {
                // A concurrent registration took the identity (or the id) first.
                tx.rollback().await?;
                let holder = db
                    .fetch_optional(
                        "SELECT id FROM robots WHERE manufacturer = ? AND serial_number = ?",
                        args![&key.manufacturer, &key.serial_number],
                    )
                    .await?;
                let holder = match holder {
                    Some(row) => row.text("id")?,
                    None => id.to_string(),
                };
                return Ok(Registered::IdentityTaken(holder));
            }
            true
        }
    };
    tx.execute(
        "DELETE FROM vda5050_unregistered WHERE manufacturer = ? AND serial_number = ?",
        args![&key.manufacturer, &key.serial_number],
    )
    .await?;
    let record = read_in(&mut tx, id)
        .await?
        .ok_or_else(|| StoreError::Corrupt(format!("robot {id} vanished")))?;
    tx.commit().await?;
    Ok(if created {
        Registered::Created(record)
    } else {
        Registered::Replaced(record)
    })
}

/// Replaces a registration, keeping what the robot said.
const REPLACE: &str = "UPDATE robots SET registration_json = ?, manufacturer = ?, \
     serial_number = ?, updated_at = ? WHERE id = ?";

/// Replaces a registration whose identity changed: what the old identity said is not
/// this robot's.
const REPLACE_FORGETTING: &str = "UPDATE robots SET registration_json = ?, manufacturer = ?, \
     serial_number = ?, updated_at = ?, soc = NULL, state_of_health_pct = NULL, \
     charging = NULL, driving = NULL, operating_mode = NULL, fatal_errors_json = NULL, \
     observed_at = NULL, header_id = NULL, received_at = NULL, connection = NULL, \
     connection_received_at = NULL, speed_min_mps = NULL, speed_max_mps = NULL, \
     start_charging = NULL, stop_charging = NULL, charging_blocking_type = NULL, \
     factsheet_received_at = NULL, last_error = NULL, last_error_at = NULL WHERE id = ?";

/// Robot `id`, if registered.
pub(super) async fn get(db: &Db, id: &str) -> Result<Option<RobotRecord>> {
    db.fetch_optional("SELECT * FROM robots WHERE id = ?", args![id])
        .await?
        .as_ref()
        .map(record)
        .transpose()
}

/// Robot `id`'s row, read in `tx`.
pub(super) async fn read_in(tx: &mut Tx, id: &str) -> Result<Option<RobotRecord>> {
    tx.fetch_optional("SELECT * FROM robots WHERE id = ?", args![id])
        .await?
        .as_ref()
        .map(record)
        .transpose()
}

/// Up to `limit` robots in id order, after `after_id` when given.
pub(super) async fn list(db: &Db, limit: u32, after_id: Option<&str>) -> Result<RobotPage> {
    let found = db
        .fetch_all(
            "SELECT * FROM robots WHERE (CAST(?1 AS TEXT) IS NULL OR id > ?1) \
             ORDER BY id LIMIT ?2",
            args![after_id, i64::from(limit) + 1],
        )
        .await?;
    let more = found.len() > limit as usize;
    let robots = found
        .iter()
        .take(limit as usize)
        .map(record)
        .collect::<Result<Vec<_>>>()?;
    let next_after_id = if more {
        robots.last().map(|r| r.id.clone())
    } else {
        None
    };
    Ok(RobotPage {
        robots,
        next_after_id,
    })
}

/// Deletes robot `id`; false when there was none.
pub(super) async fn delete(db: &Db, id: &str) -> Result<bool> {
    Ok(db
        .execute("DELETE FROM robots WHERE id = ?", args![id])
        .await?
        > 0)
}

/// Keeps each report, in one transaction. Reports of different robots are written in
/// the order of their identities (each robot's in arrival order), so that two
/// replicas writing overlapping batches take the rows' locks in one order and never
/// deadlock; the outcomes come back in the order of `reports`.
pub(super) async fn ingest(db: &Db, reports: &[(Report, DateTime<Utc>)]) -> Result<Vec<Ingested>> {
    let mut order: Vec<usize> = (0..reports.len()).collect();
    order.sort_by(|&a, &b| reports[a].0.robot().cmp(reports[b].0.robot()));
    let mut outcomes = vec![Ingested::Unregistered; reports.len()];
    let mut tx = db.begin_write().await?;
    for i in order {
        let (report, received_at) = &reports[i];
        outcomes[i] = ingest_one(&mut tx, report, *received_at).await?;
    }
    tx.commit().await?;
    Ok(outcomes)
}

/// Keeps one report in `tx` (see [`ingest`]).
async fn ingest_one(tx: &mut Tx, report: &Report, received_at: DateTime<Utc>) -> Result<Ingested> {
    let changed = match report {
        Report::State(s) => {
            super::outgoing::record_action_states(
                tx,
                &s.robot,
                s.reading.observed_at,
                &s.action_states,
            )
            .await?;
            keep_state(tx, s, received_at).await?
        }
        Report::Connection(c) => keep_connection(tx, c, received_at).await?,
        Report::Factsheet(f) => keep_factsheet(tx, f, received_at).await?,
    };
    if changed > 0 {
        return Ok(Ingested::Accepted);
    }
    let key = report.robot();
    let known = tx
        .fetch_optional(
            "SELECT id FROM robots WHERE manufacturer = ? AND serial_number = ?",
            args![&key.manufacturer, &key.serial_number],
        )
        .await?;
    if known.is_some() {
        return Ok(Ingested::OutOfOrder);
    }
    tx.execute(
        "INSERT INTO vda5050_unregistered \
             (manufacturer, serial_number, first_seen_at, last_seen_at, messages) \
         VALUES (?, ?, ?, ?, 1) \
         ON CONFLICT (manufacturer, serial_number) DO UPDATE SET \
             messages = vda5050_unregistered.messages + 1, \
             last_seen_at = CASE WHEN excluded.last_seen_at > vda5050_unregistered.last_seen_at \
                 THEN excluded.last_seen_at ELSE vda5050_unregistered.last_seen_at END",
        args![
            &key.manufacturer,
            &key.serial_number,
            received_at,
            received_at
        ],
    )
    .await?;
    Ok(Ingested::Unregistered)
}

/// The one conditional UPDATE of a state: written only when newer than the stored one
/// by `observed_at`, then `header_id`. The row's values are compared in the statement,
/// so that of two replicas writing at once the newer state stays, whichever commits
/// last.
async fn keep_state(tx: &mut Tx, report: &StateReport, received_at: DateTime<Utc>) -> Result<u64> {
    let s = &report.reading;
    let fatal = serde_json::to_string(&s.fatal_errors)
        .map_err(|e| StoreError::Corrupt(format!("fatal errors: {e}")))?;
    let header_id = i64::try_from(s.header_id).unwrap_or(i64::MAX);
    // Both backends keep microseconds: compare what is stored with what would be.
    let observed_at = micros(s.observed_at);
    tx.execute(
        "UPDATE robots SET soc = ?, state_of_health_pct = ?, charging = ?, driving = ?, \
             operating_mode = ?, fatal_errors_json = ?, observed_at = ?, header_id = ?, \
             received_at = ?, updated_at = ? \
         WHERE manufacturer = ? AND serial_number = ? \
           AND (observed_at IS NULL OR observed_at < ? \
                OR (observed_at = ? AND header_id < ?))",
        args![
            s.soc,
            s.state_of_health_pct,
            s.charging,
            s.driving,
            &s.operating_mode,
            &fatal,
            observed_at,
            header_id,
            received_at,
            received_at,
            &report.robot.manufacturer,
            &report.robot.serial_number,
            observed_at,
            observed_at,
            header_id,
        ],
    )
    .await
}

/// A connection message: applied in arrival order (a last will's header is older than
/// the ONLINE it follows, and it still wins). Of two replicas writing the same
/// messages, a write received before the stored one's is the older and loses.
async fn keep_connection(
    tx: &mut Tx,
    c: &ConnectionReport,
    received_at: DateTime<Utc>,
) -> Result<u64> {
    tx.execute(
        "UPDATE robots SET connection = ?, connection_received_at = ?, updated_at = ? \
         WHERE manufacturer = ? AND serial_number = ? \
           AND (connection_received_at IS NULL OR connection_received_at <= ?)",
        args![
            connection_name(c.state),
            received_at,
            received_at,
            &c.robot.manufacturer,
            &c.robot.serial_number,
            received_at,
        ],
    )
    .await
}

/// A factsheet: always applied.
async fn keep_factsheet(
    tx: &mut Tx,
    f: &FactsheetReport,
    received_at: DateTime<Utc>,
) -> Result<u64> {
    tx.execute(
        "UPDATE robots SET speed_min_mps = ?, speed_max_mps = ?, start_charging = ?, \
             stop_charging = ?, charging_blocking_type = ?, factsheet_received_at = ?, \
             updated_at = ? \
         WHERE manufacturer = ? AND serial_number = ?",
        args![
            f.speed_min_mps,
            f.speed_max_mps,
            f.charging.start,
            f.charging.stop,
            blocking_name(f.charging.blocking_type),
            received_at,
            received_at,
            &f.robot.manufacturer,
            &f.robot.serial_number,
        ],
    )
    .await
}

/// Records why a message of `robot` was dropped; nothing for an unknown robot.
pub(super) async fn record_invalid(
    db: &Db,
    robot: &RobotKey,
    reason: &str,
    received_at: DateTime<Utc>,
) -> Result<()> {
    db.execute(
        "UPDATE robots SET last_error = ?, last_error_at = ? \
         WHERE manufacturer = ? AND serial_number = ?",
        args![
            reason,
            received_at,
            &robot.manufacturer,
            &robot.serial_number
        ],
    )
    .await
    .map(drop)
}

/// Up to `limit` unregistered identities, the most recently seen first.
pub(super) async fn unregistered(db: &Db, limit: u32) -> Result<Vec<Sighting>> {
    let found = db
        .fetch_all(
            "SELECT * FROM vda5050_unregistered \
             ORDER BY last_seen_at DESC, manufacturer, serial_number LIMIT ?",
            args![i64::from(limit)],
        )
        .await?;
    found
        .iter()
        .map(|row| {
            Ok(Sighting {
                manufacturer: row.text("manufacturer")?,
                serial_number: row.text("serial_number")?,
                first_seen_at: row.time("first_seen_at")?,
                last_seen_at: row.time("last_seen_at")?,
                messages: row.count("messages")?,
            })
        })
        .collect()
}

/// A robot from its row.
fn record(row: &Row) -> Result<RobotRecord> {
    let registration = serde_json::from_str(&row.text("registration_json")?)
        .map_err(|e| StoreError::Corrupt(format!("robot registration: {e}")))?;
    Ok(RobotRecord {
        id: row.text("id")?,
        registration,
        state: state(row)?,
        connection: match row.opt_text("connection")? {
            Some(name) => Some(LiveConnection {
                state: parse_connection(&name)?,
                received_at: row.time("connection_received_at")?,
            }),
            None => None,
        },
        factsheet: factsheet(row)?,
        last_error: row.opt_text("last_error")?,
        last_error_at: row.opt_time("last_error_at")?,
        created_at: row.time("created_at")?,
        updated_at: row.time("updated_at")?,
    })
}

fn state(row: &Row) -> Result<Option<LiveState>> {
    let Some(observed_at) = row.opt_time("observed_at")? else {
        return Ok(None);
    };
    let fatal_errors = serde_json::from_str(&row.text("fatal_errors_json")?)
        .map_err(|e| StoreError::Corrupt(format!("fatal errors: {e}")))?;
    Ok(Some(LiveState {
        reading: StateReading {
            header_id: row.count("header_id")?,
            observed_at,
            soc: row.real("soc")?,
            state_of_health_pct: row.opt_real("state_of_health_pct")?,
            charging: row.flag("charging")?,
            driving: row.flag("driving")?,
            operating_mode: row.text("operating_mode")?,
            fatal_errors,
        },
        received_at: row.time("received_at")?,
    }))
}

fn factsheet(row: &Row) -> Result<Option<Factsheet>> {
    let Some(received_at) = row.opt_time("factsheet_received_at")? else {
        return Ok(None);
    };
    let blocking = row.text("charging_blocking_type")?;
    Ok(Some(Factsheet {
        speed_min_mps: row.opt_real("speed_min_mps")?,
        speed_max_mps: row.opt_real("speed_max_mps")?,
        charging: ChargingActions {
            start: row.flag("start_charging")?,
            stop: row.flag("stop_charging")?,
            blocking_type: parse_blocking(&blocking)?,
        },
        received_at,
    }))
}

/// `t` at the microsecond precision both backends keep.
fn micros(t: DateTime<Utc>) -> DateTime<Utc> {
    DateTime::from_timestamp_micros(t.timestamp_micros()).unwrap_or(t)
}

fn connection_name(s: ConnectionState) -> &'static str {
    match s {
        ConnectionState::Online => "ONLINE",
        ConnectionState::Offline => "OFFLINE",
        ConnectionState::ConnectionBroken => "CONNECTIONBROKEN",
    }
}

fn parse_connection(s: &str) -> Result<ConnectionState> {
    serde_json::from_value(serde_json::Value::String(s.to_string()))
        .map_err(|_| StoreError::Corrupt(format!("connection {s:?}")))
}

fn blocking_name(b: BlockingType) -> &'static str {
    match b {
        BlockingType::None => "NONE",
        BlockingType::Soft => "SOFT",
        BlockingType::Hard => "HARD",
    }
}

fn parse_blocking(s: &str) -> Result<BlockingType> {
    serde_json::from_value(serde_json::Value::String(s.to_string()))
        .map_err(|_| StoreError::Corrupt(format!("blocking type {s:?}")))
}
