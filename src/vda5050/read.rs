//! Reading one MQTT message into a [`Report`], or rejecting it with a reason
//! (docs/service.md#vda-5050-listener): the topic's levels, a size cap, JSON, the fields the 2.1 schema
//! requires for what is read, their types, the ranges of `batteryCharge` and
//! `batteryHealth`, and a header that names the topic's robot. Pure: no clock, no
//! broker, no database; the listener counts and stores what comes out.

use serde::de::DeserializeOwned;

use super::messages::{self, AgvAction, ErrorLevel};
use super::report::{
    ActionStateReport, BlockingType, ChargingActions, ConnectionReport, FactsheetReport, Report,
    RobotKey, StateReading, StateReport,
};

/// The largest payload read, in bytes. A state is about 1 to 10 KiB and a factsheet a
/// few tens; anything over this is dropped unread, so that one hostile message cannot
/// cost the listener more than a length check.
pub const MAX_PAYLOAD_BYTES: usize = 256 * 1024;

/// The longest `reason` a rejection keeps, in characters: a wrong type quotes the value
/// it found, which may be long.
const MAX_REASON_CHARS: usize = 240;

/// The last topic level: which kind of message it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// `state`.
    State,
    /// `connection`.
    Connection,
    /// `factsheet`.
    Factsheet,
}

impl Topic {
    /// Every topic heard, in the order subscribed.
    pub const ALL: [Topic; 3] = [Topic::State, Topic::Connection, Topic::Factsheet];

    /// The topic level, also the metric's `topic` label.
    pub fn as_str(self) -> &'static str {
        match self {
            Topic::State => "state",
            Topic::Connection => "connection",
            Topic::Factsheet => "factsheet",
        }
    }

    /// The kind of a report.
    pub fn of(report: &Report) -> Topic {
        match report {
            Report::State(_) => Topic::State,
            Report::Connection(_) => Topic::Connection,
            Report::Factsheet(_) => Topic::Factsheet,
        }
    }

    fn parse(level: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.as_str() == level)
    }
}

/// A message dropped, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Rejection {
    /// The topic's kind, when the topic has the VDA 5050 shape (the metric's label;
    /// `other` when not).
    pub topic: Option<Topic>,
    /// The robot the topic names, when it has the VDA 5050 shape: its `last_error`
    /// shows `reason`.
    pub robot: Option<RobotKey>,
    /// A short reason, for `last_error` and the log.
    pub reason: String,
}

impl Rejection {
    /// The metric's `topic` label.
    pub fn topic_label(&self) -> &'static str {
        self.topic.map_or("other", Topic::as_str)
    }
}

/// The robot and kind a topic names: `{interface}/v2/{manufacturer}/{serialNumber}/
/// {state|connection|factsheet}`, with non-empty levels; `None` for any other topic.
pub fn parse_topic(interface: &str, topic: &str) -> Option<(RobotKey, Topic)> {
    let mut levels = topic.split('/');
    let (name, major, manufacturer, serial, kind) = (
        levels.next()?,
        levels.next()?,
        levels.next()?,
        levels.next()?,
        levels.next()?,
    );
    if levels.next().is_some()
        || name != interface
        || major != "v2"
        || manufacturer.is_empty()
        || serial.is_empty()
    {
        return None;
    }
    let robot = RobotKey {
        manufacturer: manufacturer.to_string(),
        serial_number: serial.to_string(),
    };
    Some((robot, Topic::parse(kind)?))
}

/// Reads one message of topic `topic` heard on the interface `interface`.
pub fn read(interface: &str, topic: &str, payload: &[u8]) -> Result<Report, Rejection> {
    let Some((robot, kind)) = parse_topic(interface, topic) else {
        return Err(Rejection {
            topic: None,
            robot: None,
            reason: format!(
                "topic: not {interface}/v2/{{manufacturer}}/{{serialNumber}}/{{state|connection|factsheet}}"
            ),
        });
    };
    let reject = |reason: String| Rejection {
        topic: Some(kind),
        robot: Some(robot.clone()),
        reason: shortened(reason),
    };
    if payload.len() > MAX_PAYLOAD_BYTES {
        return Err(reject(format!(
            "payload: {} bytes, over the {MAX_PAYLOAD_BYTES}-byte cap (dropped unread)",
            payload.len()
        )));
    }
    let report = match kind {
        Topic::State => state(&robot, parse(payload).map_err(reject)?),
        Topic::Connection => connection(&robot, parse(payload).map_err(reject)?),
        Topic::Factsheet => factsheet(&robot, parse(payload).map_err(reject)?),
    };
    report.map_err(reject)
}

/// Deserializes `payload`, naming the field that failed (`batteryState.batteryCharge:
/// invalid type …`), or saying it is not JSON at all.
fn parse<T: DeserializeOwned>(payload: &[u8]) -> Result<T, String> {
    let mut de = serde_json::Deserializer::from_slice(payload);
    let value = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        if inner.is_syntax() || inner.is_eof() {
            format!("not JSON: {inner}")
        } else if path == "." {
            inner.to_string()
        } else {
            format!("{path}: {inner}")
        }
    })?;
    de.end().map_err(|e| format!("not JSON: {e}"))?;
    Ok(value)
}

/// The header's robot must be the topic's: a robot may not speak for another.
fn same_robot(topic: &RobotKey, manufacturer: &str, serial_number: &str) -> Result<(), String> {
    if topic.manufacturer == manufacturer && topic.serial_number == serial_number {
        Ok(())
    } else {
        Err(format!(
            "header: manufacturer/serialNumber {manufacturer}/{serial_number} differ from the topic's {}/{}",
            topic.manufacturer, topic.serial_number
        ))
    }
}

/// A percentage of `batteryState` must lie in [0, 100].
fn percent(field: &str, value: f64) -> Result<f64, String> {
    if (0.0..=100.0).contains(&value) {
        Ok(value)
    } else {
        Err(format!("batteryState.{field}: {value} is outside [0, 100]"))
    }
}

fn state(robot: &RobotKey, m: messages::State) -> Result<Report, String> {
    same_robot(robot, &m.manufacturer, &m.serial_number)?;
    let charge = percent("batteryCharge", m.battery_state.battery_charge)?;
    let health = m
        .battery_state
        .battery_health
        .map(|h| percent("batteryHealth", h))
        .transpose()?;
    Ok(Report::State(StateReport {
        robot: robot.clone(),
        reading: StateReading {
            header_id: u64::from(m.header_id),
            observed_at: m.timestamp,
            soc: charge / 100.0,
            state_of_health_pct: health,
            charging: m.battery_state.charging,
            driving: m.driving,
            operating_mode: m.operating_mode.as_str().to_string(),
            fatal_errors: m
                .errors
                .into_iter()
                .filter(|e| e.error_level == ErrorLevel::Fatal)
                .map(|e| e.error_type)
                .collect(),
        },
        action_states: m
            .action_states
            .into_iter()
            .map(|a| ActionStateReport {
                action_id: a.action_id,
                action_status: a.action_status,
            })
            .collect(),
    }))
}

fn connection(robot: &RobotKey, m: messages::Connection) -> Result<Report, String> {
    same_robot(robot, &m.manufacturer, &m.serial_number)?;
    Ok(Report::Connection(ConnectionReport {
        robot: robot.clone(),
        header_id: u64::from(m.header_id),
        observed_at: m.timestamp,
        state: m.connection_state,
    }))
}

fn factsheet(robot: &RobotKey, m: messages::Factsheet) -> Result<Report, String> {
    same_robot(robot, &m.manufacturer, &m.serial_number)?;
    // Speeds apply only when speedMin > 0 (docs/service.md#vda-5050-listener), and then only as a pair that
    // makes a range.
    let speeds = m.physical_parameters.and_then(|p| {
        let (min, max) = (p.speed_min?, p.speed_max?);
        (min > 0.0 && max.is_finite() && max >= min).then_some((min, max))
    });
    let actions = m
        .protocol_features
        .map(|f| f.agv_actions)
        .unwrap_or_default();
    Ok(Report::Factsheet(FactsheetReport {
        robot: robot.clone(),
        speed_min_mps: speeds.map(|s| s.0),
        speed_max_mps: speeds.map(|s| s.1),
        charging: charging_actions(&actions),
    }))
}

/// Whether the robot takes `startCharging` and `stopCharging`, and the blocking type
/// to send them with: HARD if either lists it or neither lists any, else SOFT if
/// listed, else NONE (docs/service.md#vda-5050-listener).
pub fn charging_actions(actions: &[AgvAction]) -> ChargingActions {
    let charging: Vec<&AgvAction> = actions
        .iter()
        .filter(|a| matches!(a.action_type.as_str(), "startCharging" | "stopCharging"))
        .collect();
    let listed: Vec<&str> = charging.iter().flat_map(|a| a.blocking_types()).collect();
    let blocking_type = if listed.is_empty() || listed.contains(&"HARD") {
        BlockingType::Hard
    } else if listed.contains(&"SOFT") {
        BlockingType::Soft
    } else if listed.contains(&"NONE") {
        BlockingType::None
    } else {
        // Only names 2.1 does not know: as if nothing were listed.
        BlockingType::Hard
    };
    ChargingActions {
        start: charging.iter().any(|a| a.action_type == "startCharging"),
        stop: charging.iter().any(|a| a.action_type == "stopCharging"),
        blocking_type,
    }
}

/// `reason`, cut to [`MAX_REASON_CHARS`] characters (by characters, never inside one).
fn shortened(reason: String) -> String {
    if reason.chars().count() <= MAX_REASON_CHARS {
        return reason;
    }
    let mut cut: String = reason.chars().take(MAX_REASON_CHARS - 1).collect();
    cut.push('…');
    cut
}

#[cfg(test)]
#[path = "read_tests.rs"]
mod tests;
