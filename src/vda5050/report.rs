//! The reports an accepted VDA 5050 message yields, and what the store did with one.
//!
//! A message is read (and rejected when it breaks the rules of docs/service.md#vda-5050-listener) before it becomes
//! a [`Report`]; the store then keeps it when the robot is registered and the report is
//! not older than what it holds ([`Ingested`]).

use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A robot's VDA 5050 identity: the `manufacturer` and `serialNumber` of its topics and
/// headers.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize, ToSchema)]
pub struct RobotKey {
    /// VDA 5050's `manufacturer`.
    pub manufacturer: String,
    /// VDA 5050's `serialNumber`.
    pub serial_number: String,
}

/// What one accepted `state` message says of the robot's battery and condition.
#[derive(Debug, Clone, PartialEq)]
pub struct StateReport {
    /// Whose state it is.
    pub robot: RobotKey,
    /// What it says.
    pub reading: StateReading,
    /// `actionStates`: each action's id and status, recorded with the messages the
    /// service sent (docs/fleet.md §10).
    pub action_states: Vec<ActionStateReport>,
}

/// What a `state` message says of a robot's battery and condition, as the listener
/// reads it and the store keeps it (docs/service.md#vda-5050-listener): a report's, and
/// a robot's newest live state's ([`crate::model::robot::LiveState`]).
#[derive(Debug, Clone, PartialEq)]
pub struct StateReading {
    /// The header's `headerId`, which breaks ties of `observed_at` (a later one wins).
    pub header_id: u64,
    /// The header's `timestamp`: when the robot observed this state (its clock).
    pub observed_at: DateTime<Utc>,
    /// `batteryState.batteryCharge / 100`, in [0, 1].
    pub soc: f64,
    /// `batteryState.batteryHealth` in percent, in [0, 100], when sent.
    pub state_of_health_pct: Option<f64>,
    /// `batteryState.charging`.
    pub charging: bool,
    /// `driving`.
    pub driving: bool,
    /// `operatingMode` as sent (AUTOMATIC, SEMIAUTOMATIC, MANUAL, SERVICE, TEACHIN).
    pub operating_mode: String,
    /// The `errorType` of every error of `errorLevel` FATAL.
    pub fatal_errors: Vec<String>,
}

/// One entry of a state's `actionStates`: an action the robot knows and where it is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ActionStateReport {
    /// `actionId`.
    pub action_id: String,
    /// `actionStatus`: WAITING, INITIALIZING, RUNNING, PAUSED, FINISHED or FAILED.
    pub action_status: String,
}

/// VDA 5050's `connectionState`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
pub enum ConnectionState {
    /// The robot is connected.
    Online,
    /// The robot went offline in an orderly way.
    Offline,
    /// The connection broke: the robot's last will, published by the broker.
    #[serde(rename = "CONNECTIONBROKEN")]
    ConnectionBroken,
}

/// What one accepted `connection` message says. Connection messages apply in the order
/// they arrive (a last will's header is older than the ONLINE it follows).
#[derive(Debug, Clone, PartialEq)]
pub struct ConnectionReport {
    /// Whose connection it is.
    pub robot: RobotKey,
    /// The header's `headerId`.
    pub header_id: u64,
    /// The header's `timestamp`.
    pub observed_at: DateTime<Utc>,
    /// `connectionState`.
    pub state: ConnectionState,
}

/// A VDA 5050 action's `blockingType`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
pub enum BlockingType {
    /// The action may run while the robot drives and does other actions.
    None,
    /// The action may run beside other actions, not while driving.
    Soft,
    /// The action runs alone, the robot standing.
    Hard,
}

/// What a factsheet's `protocolFeatures.agvActions` says of the charging actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChargingActions {
    /// The robot lists `startCharging`.
    pub start: bool,
    /// The robot lists `stopCharging`.
    pub stop: bool,
    /// The blocking type to send them with: HARD if listed or if none is listed, else
    /// SOFT, else NONE (docs/service.md#vda-5050-listener).
    pub blocking_type: BlockingType,
}

/// What one accepted `factsheet` message says, read leniently.
#[derive(Debug, Clone, PartialEq)]
pub struct FactsheetReport {
    /// Whose factsheet it is.
    pub robot: RobotKey,
    /// `physicalParameters.speedMin` in m/s, when above 0.
    pub speed_min_mps: Option<f64>,
    /// `physicalParameters.speedMax` in m/s, when `speedMin` is above 0.
    pub speed_max_mps: Option<f64>,
    /// The charging actions the robot takes.
    pub charging: ChargingActions,
}

/// One accepted message, read.
#[derive(Debug, Clone, PartialEq)]
pub enum Report {
    /// From a `state` topic.
    State(StateReport),
    /// From a `connection` topic.
    Connection(ConnectionReport),
    /// From a `factsheet` topic.
    Factsheet(FactsheetReport),
}

impl Report {
    /// Whose report it is.
    pub fn robot(&self) -> &RobotKey {
        match self {
            Report::State(s) => &s.robot,
            Report::Connection(c) => &c.robot,
            Report::Factsheet(f) => &f.robot,
        }
    }
}

/// What the store did with a report (the `outcome` label of
/// `amr_planner_vda5050_messages_total`, with `invalid` for the messages that never
/// became a report).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ingested {
    /// Kept: the robot's live state now says it.
    Accepted,
    /// A state not newer (by `timestamp`, then `headerId`) than the stored one: dropped.
    OutOfOrder,
    /// No robot is registered with that identity: counted and listed, not kept.
    Unregistered,
}

impl Ingested {
    /// The metric's `outcome` label.
    pub fn label(self) -> &'static str {
        match self {
            Ingested::Accepted => "accepted",
            Ingested::OutOfOrder => "out_of_order",
            Ingested::Unregistered => "unregistered",
        }
    }
}
