//! The incoming messages of VDA 5050 2.1 as far as the service reads them (docs/service.md#vda-5050-listener),
//! typed from the standard's text (VDA5050_EN.md §6.10 `state`, §6.14 `connection`,
//! §6.15 `factsheet`) and its JSON schemas (tag 2.1.0). Fields are spelled as the
//! standard spells them (`camelCase` on the wire); every field the service does not
//! read is left out, and unknown fields are ignored, since robots send much more
//! (`orderId`, `nodeStates`, `agvPosition`, …).
//!
//! A field the 2.1 schema requires and the service reads is required here, so that a
//! message without it does not deserialize. The factsheet is read leniently: 2.1.0's
//! own schema gives `blockingTypes` as an array with a string `enum`, which no list of
//! blocking types validates against, so it is taken as any JSON value and read by
//! [`AgvAction::blocking_types`].

use chrono::{DateTime, Utc};
use serde::Deserialize;

use super::report::ConnectionState;

/// A `state` message (VDA 5050 2.1 §6.10), the fields read.
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct State {
    /// `headerId` (uint32): counts up by one per message sent on the topic; breaks ties
    /// of `timestamp` when ordering states.
    pub header_id: u32,
    /// `timestamp` (ISO 8601, UTC): when the robot observed this state.
    pub timestamp: DateTime<Utc>,
    /// `version` of the protocol, `Major.Minor.Patch`; required by the schema, not read.
    pub version: Option<String>,
    /// `manufacturer`: must match the topic's.
    pub manufacturer: String,
    /// `serialNumber`: must match the topic's.
    pub serial_number: String,
    /// `batteryState`: the SOC and health the planner starts from.
    pub battery_state: BatteryState,
    /// `driving`: the robot drives or rotates. Required by the schema, but not among
    /// the fields docs/service.md#vda-5050-listener needs to plan, so a state without it reads as `false`.
    #[serde(default)]
    pub driving: bool,
    /// `operatingMode`: a robot is usable only in AUTOMATIC or SEMIAUTOMATIC.
    pub operating_mode: OperatingMode,
    /// `errors`: every active error; a FATAL one makes the robot unusable.
    pub errors: Vec<Error>,
    /// `actionStates`: the robot's actions and their status (the instant actions the
    /// service sent among them). Required by the schema; read as empty when missing.
    #[serde(default)]
    pub action_states: Vec<ActionState>,
}

/// `actionState` (§6.10.4), the fields read.
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct ActionState {
    /// `actionId`.
    pub action_id: String,
    /// `actionStatus`: WAITING, INITIALIZING, RUNNING, PAUSED, FINISHED, FAILED.
    pub action_status: String,
}

/// `batteryState` (§6.10.5), the fields read.
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct BatteryState {
    /// `batteryCharge`: state of charge in percent (robots that only know good and bad
    /// send 80 and 20). Checked to lie in [0, 100] by the reader.
    pub battery_charge: f64,
    /// `batteryHealth`: state of health in percent, optional. Checked to lie in
    /// [0, 100] by the reader.
    pub battery_health: Option<f64>,
    /// `charging`: a charge is in progress.
    pub charging: bool,
}

/// `operatingMode` (§6.10.6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
pub enum OperatingMode {
    /// Master control is in full control.
    Automatic,
    /// Master control plans; speeds are set by hand on the robot.
    Semiautomatic,
    /// Driven by hand; master control does not control the robot.
    Manual,
    /// Under service; master control does not control the robot.
    Service,
    /// Being taught (a map, a path); master control does not control the robot.
    Teachin,
}

impl OperatingMode {
    /// The mode as VDA 5050 spells it.
    pub fn as_str(self) -> &'static str {
        match self {
            OperatingMode::Automatic => "AUTOMATIC",
            OperatingMode::Semiautomatic => "SEMIAUTOMATIC",
            OperatingMode::Manual => "MANUAL",
            OperatingMode::Service => "SERVICE",
            OperatingMode::Teachin => "TEACHIN",
        }
    }
}

/// One of `errors` (§6.10.7), the fields read.
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Error {
    /// `errorType`: the error's name, shown as the robot's `fatal_errors`.
    pub error_type: String,
    /// `errorLevel`.
    pub error_level: ErrorLevel,
}

/// `errorLevel`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
pub enum ErrorLevel {
    /// The robot can still run (a maintenance reminder and the like).
    Warning,
    /// The robot cannot run until someone intervenes.
    Fatal,
}

/// A `connection` message (§6.14): the robot's ONLINE, its orderly OFFLINE, or its last
/// will CONNECTIONBROKEN, all retained by the broker.
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Connection {
    /// `headerId` (uint32). A last will's is older than the ONLINE it follows (it was
    /// set when the robot connected), so connection messages apply in arrival order.
    pub header_id: u32,
    /// `timestamp`: as old as the connection for a last will.
    pub timestamp: DateTime<Utc>,
    /// `version`; required by the schema, not read.
    pub version: Option<String>,
    /// `manufacturer`: must match the topic's.
    pub manufacturer: String,
    /// `serialNumber`: must match the topic's.
    pub serial_number: String,
    /// `connectionState`.
    pub connection_state: ConnectionState,
}

/// A `factsheet` message (§6.15), read leniently: only the robot's identity is
/// required, and each part read may be absent.
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Factsheet {
    /// `manufacturer`: must match the topic's.
    pub manufacturer: String,
    /// `serialNumber`: must match the topic's.
    pub serial_number: String,
    /// `physicalParameters`: the speed bounds.
    pub physical_parameters: Option<PhysicalParameters>,
    /// `protocolFeatures`: the actions the robot takes.
    pub protocol_features: Option<ProtocolFeatures>,
}

/// `physicalParameters` (§6.15.3), the fields read.
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct PhysicalParameters {
    /// `speedMin`: the least controlled continuous speed, in m/s.
    pub speed_min: Option<f64>,
    /// `speedMax`: the top speed, in m/s.
    pub speed_max: Option<f64>,
}

/// `protocolFeatures` (§6.15.5), the field read.
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct ProtocolFeatures {
    /// `agvActions`: every action the robot takes, standard or its own.
    #[serde(default)]
    pub agv_actions: Vec<AgvAction>,
}

/// One of `agvActions`, the fields read.
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct AgvAction {
    /// `actionType`, as `action.actionType` (`startCharging`, `stopCharging`, …).
    pub action_type: String,
    /// `blockingTypes`: the blocking types the action may be sent with. Taken as any
    /// value (2.1.0's schema cannot validate it); see [`AgvAction::blocking_types`].
    #[serde(default)]
    pub blocking_types: serde_json::Value,
}

impl AgvAction {
    /// The blocking types listed: every string of an array, or a lone string; nothing
    /// for anything else.
    pub fn blocking_types(&self) -> Vec<&str> {
        match &self.blocking_types {
            serde_json::Value::String(s) => vec![s.as_str()],
            serde_json::Value::Array(items) => items.iter().filter_map(|v| v.as_str()).collect(),
            _ => Vec::new(),
        }
    }
}
