//! Telling the robots (docs/service.md "Telling the robots"): VDA 5050 2.1's outgoing
//! `instantActions` message as typed structs written from the standard's text (§6.9,
//! the `action` object of §6.6), and the one pure function that renders a fleet plan
//! into the messages it implies, per robot, at wall-clock times.
//!
//! VDA 5050 cannot command a target SOC or a C-rate: `startCharging` and
//! `stopCharging` take no parameters (§6.8.1). So a charge becomes two instant actions
//! at its start and its end, and what the plan meant by it (its `soc_end`, its C-rate,
//! its charger) is said beside the messages, in [`ChargeCommand`], not inside them.

use chrono::{DateTime, SecondsFormat, Utc};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use utoipa::ToSchema;

use super::report::{BlockingType, ChargingActions, RobotKey};
use crate::model::fleet::{FleetResult, Segment, SegmentKind};

/// The protocol version every rendered message carries ([Major].[Minor].[Patch]).
pub const VERSION: &str = "2.1.0";
/// VDA 5050's predefined action that starts charging (§6.8.1).
pub const START_CHARGING: &str = "startCharging";
/// VDA 5050's predefined action that stops charging (§6.8.1).
pub const STOP_CHARGING: &str = "stopCharging";

/// VDA 5050 2.1's `instantActions` message (§6.9), from master control to the robot on
/// `interfaceName/v2/manufacturer/serialNumber/instantActions`: actions to run at once,
/// outside the robot's order. Field names and types are the standard's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "camelCase", deny_unknown_fields)]
pub struct InstantActions {
    /// `headerId` (uint32): counts up by one with each message sent on the topic. In a
    /// rendering, the message's place in its robot's sequence, from 0; a publisher
    /// numbers what it sends with its own per-topic counter.
    pub header_id: u32,
    /// `timestamp`: ISO 8601 in UTC, `YYYY-MM-DDTHH:mm:ss.fffZ`; when the message is to
    /// be sent.
    #[schema(format = DateTime, example = "2026-12-16T22:00:00.000Z")]
    pub timestamp: String,
    /// `version`: the protocol's, [`VERSION`].
    #[schema(example = "2.1.0")]
    pub version: String,
    /// `manufacturer`: the robot's, as in its topics.
    pub manufacturer: String,
    /// `serialNumber`: the robot's, as in its topics.
    pub serial_number: String,
    /// `actions`: what the robot is to do now.
    pub actions: Vec<Action>,
}

/// VDA 5050 2.1's `action` (§6.6): an action the robot can perform.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "camelCase", deny_unknown_fields)]
pub struct Action {
    /// `actionType`: the action's name in the standard's table of predefined actions
    /// (`startCharging`, `stopCharging`).
    pub action_type: String,
    /// `actionId`: unique, so that the robot's `actionStates` can be matched to it; a
    /// UUID, as the standard suggests.
    pub action_id: String,
    /// `actionDescription` (optional): additional information for people.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_description: Option<String>,
    /// `blockingType`: NONE (driving and other actions allowed), SOFT (other actions
    /// allowed, not driving) or HARD (the only action at that time).
    pub blocking_type: BlockingType,
    /// `actionParameters` (optional): none for the charging actions, which take none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub action_parameters: Vec<ActionParameter>,
}

/// VDA 5050 2.1's `actionParameter` (§6.6, §7.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "camelCase", deny_unknown_fields)]
pub struct ActionParameter {
    /// `key`: the parameter's name.
    pub key: String,
    /// `value`: an array, boolean, number, string or object.
    #[schema(value_type = Object)]
    pub value: serde_json::Value,
}

/// Who a fleet robot is on the wire: what the robots registry knows of it.
#[derive(Debug, Clone, PartialEq)]
pub struct Addressee {
    /// Its VDA 5050 identity (the topics' manufacturer and serial number).
    pub key: RobotKey,
    /// What its factsheet says of the charging actions; `None` before any factsheet.
    pub charging: Option<ChargingActions>,
}

/// Why a robot of the plan has messages, or has none.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum RenderStatus {
    /// Registered with a VDA 5050 identity: its messages are rendered.
    Rendered,
    /// No robot of that id is registered, so it has no VDA 5050 identity: no message
    /// (one without `manufacturer` and `serialNumber` is not VDA 5050, and a guessed one
    /// could reach another robot). Its charges and drives are still listed, with
    /// their times.
    Unregistered,
    /// Its factsheet lists the agvActions it takes, and `startCharging` or
    /// `stopCharging` is not among them: no message (the robot would fail it). Its
    /// charges and drives are still listed.
    NoChargingActions,
}

/// One planned charge, with what VDA 5050 cannot say: the SOC it is planned to reach
/// and the C-rate it is planned at.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ChargeCommand {
    /// The charger.
    pub charger: String,
    /// Start, in s from the plan's start.
    pub start_s: f64,
    /// End, in s from the plan's start.
    pub end_s: f64,
    /// Start, wall clock (`starts_at` + `start_s`, to the millisecond): when
    /// `startCharging` is sent.
    pub start_at: DateTime<Utc>,
    /// End, wall clock: when `stopCharging` is sent.
    pub end_at: DateTime<Utc>,
    /// SOC planned at the start.
    pub soc_start: f64,
    /// SOC planned at the end: the target VDA 5050 has no field for.
    pub soc_end: f64,
    /// `soc_end` in VDA 5050's unit: the `batteryState.batteryCharge` (%) at which a
    /// master control may stop the charge before `end_at`.
    pub stop_at_battery_charge: f64,
    /// The planned C-rate, in 1/h: the charger and robot choose the current; VDA 5050
    /// does not carry it.
    pub c_rate: Option<f64>,
    /// The `actionId` of its `startCharging`, when rendered.
    pub start_action_id: Option<String>,
    /// The `actionId` of its `stopCharging`, when rendered.
    pub stop_action_id: Option<String>,
}

/// VDA 5050's `edge` fields a drive sets (§6.6), named as the standard names them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct EdgeSpeed {
    /// `maxSpeed`, in m/s: the permitted maximum speed on the edges of the drive's
    /// order, the speed the plan's energy and times assume.
    #[serde(rename = "maxSpeed")]
    pub max_speed: f64,
}

/// One planned drive and its speed, for master control to put on its order's edges.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct DriveSpeed {
    /// The task group driven.
    pub group: Option<String>,
    /// Start, in s from the plan's start.
    pub start_s: f64,
    /// End, in s from the plan's start.
    pub end_s: f64,
    /// Start, wall clock.
    pub start_at: DateTime<Utc>,
    /// End, wall clock.
    pub end_at: DateTime<Utc>,
    /// The edge fields to set on the drive's order.
    pub edge: EdgeSpeed,
}

/// One message to send, and when.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Outgoing {
    /// When to send it (wall clock; the message's `timestamp`).
    pub send_at: DateTime<Utc>,
    /// The same, in s from the plan's start.
    pub t_s: f64,
    /// The message, as VDA 5050 2.1 defines it.
    #[serde(rename = "instantActions")]
    pub instant_actions: InstantActions,
}

/// One robot's part of a rendering.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RobotRendering {
    /// The fleet robot's id (the registered robot's, when it is one).
    pub id: String,
    /// Whether it has messages, and why not.
    pub status: RenderStatus,
    /// Its VDA 5050 identity; null when it is not registered.
    pub vda5050: Option<RobotKey>,
    /// The `blockingType` its charging actions carry: what its factsheet allows (HARD
    /// if listed or if nothing is, else SOFT, else NONE), HARD before any factsheet;
    /// null when it is not registered.
    pub blocking_type: Option<BlockingType>,
    /// Its charges in time order, each with its planned `soc_end` and C-rate.
    pub charges: Vec<ChargeCommand>,
    /// Its drives in time order, each with its planned speed.
    pub drives: Vec<DriveSpeed>,
    /// Its `instantActions` messages in the order to send them: one per action, a
    /// charge's `stopCharging` before a `startCharging` at the same time.
    pub messages: Vec<Outgoing>,
}

/// A fleet plan told to its robots: what `GET /fleet-plans/{id}/vda5050` returns.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Rendering {
    /// The fleet plan's id.
    pub fleet_plan: String,
    /// The wall-clock time of the plan's 0 s.
    pub starts_at: DateTime<Utc>,
    /// The VDA 5050 version of the messages, [`VERSION`].
    pub version: String,
    /// Every robot of the plan, in request order.
    pub robots: Vec<RobotRendering>,
}

/// Renders fleet plan `plan_id`'s `result` with its 0 s at `starts_at`: per robot, a
/// `startCharging` at each charge's start and a `stopCharging` at its end, and each
/// drive's speed as `maxSpeed`. `addressee` tells a robot's VDA 5050 identity and
/// factsheet by its fleet id (`None`: not registered). Pure: the same arguments render
/// the same messages, `actionId`s included (each derived from the plan, `starts_at`,
/// the robot, the charge and the action, and unique across them).
pub fn render(
    plan_id: &str,
    result: &FleetResult,
    starts_at: DateTime<Utc>,
    addressee: impl Fn(&str) -> Option<Addressee>,
) -> Rendering {
    let lines = result
        .plan
        .robots
        .iter()
        .map(|r| (r.id.as_str(), r.segments.as_slice()));
    let robots = render_lines(plan_id, ChargeKey::Ordinal, lines, starts_at, addressee);
    Rendering {
        fleet_plan: plan_id.to_string(),
        starts_at,
        version: VERSION.to_string(),
        robots,
    }
}

/// How a charge is told from the robot's other charges in its `actionId`s.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChargeKey {
    /// By its place among the robot's charges (a fleet plan, rendered whole).
    Ordinal,
    /// By its charger and its start to the millisecond, so that a charge a revision
    /// keeps (a shift's committed charge) keeps its `actionId`s.
    Start,
}

/// Renders robot lines (a fleet plan's robots, or a shift's time line): each robot's
/// id and its segments in seconds from `starts_at`, as [`render`] does. `scope` names
/// what is rendered (the fleet plan's id, or a shift's `shift/{id}`) in the
/// `actionId`s, and `key` how a charge is told from the others.
pub fn render_lines<'a>(
    scope: &str,
    key: ChargeKey,
    lines: impl IntoIterator<Item = (&'a str, &'a [Segment])>,
    starts_at: DateTime<Utc>,
    addressee: impl Fn(&str) -> Option<Addressee>,
) -> Vec<RobotRendering> {
    lines
        .into_iter()
        .map(|(id, segments)| {
            let robot = RobotLine { id, segments };
            render_robot(scope, key, robot, starts_at, addressee(id))
        })
        .collect()
}

/// One robot's segments, as [`render_lines`] takes them.
#[derive(Clone, Copy)]
struct RobotLine<'a> {
    id: &'a str,
    segments: &'a [Segment],
}

/// The wall-clock time `t_s` seconds after `starts_at`, to the millisecond (VDA 5050's
/// timestamps carry fractions of a second); `starts_at` itself if that would overflow.
pub fn wall_clock(starts_at: DateTime<Utc>, t_s: f64) -> DateTime<Utc> {
    let ms = (t_s * 1000.0).round();
    if !ms.is_finite() || ms.abs() > 1e15 {
        return starts_at;
    }
    starts_at
        .checked_add_signed(chrono::TimeDelta::milliseconds(ms as i64))
        .unwrap_or(starts_at)
}

/// Whether every time of a plan over `[0, last_s]` seconds from `starts_at` is a
/// wall-clock time chrono and RFC 3339 can write (years 0 to 9999).
pub fn fits_wall_clock(starts_at: DateTime<Utc>, last_s: f64) -> bool {
    let ms = (last_s * 1000.0).round();
    ms.is_finite()
        && ms.abs() <= 1e15
        && starts_at
            .checked_add_signed(chrono::TimeDelta::milliseconds(ms as i64))
            .is_some_and(|end| chrono::Datelike::year(&end) <= 9999)
}

/// The last moment of `result`, in s from its start: where its latest segment ends.
pub fn last_s(result: &FleetResult) -> f64 {
    result
        .plan
        .robots
        .iter()
        .flat_map(|r| r.segments.iter().map(|s| s.end_s))
        .fold(0.0, f64::max)
}

/// VDA 5050's timestamp text: ISO 8601, UTC, milliseconds, `Z`.
pub fn timestamp(at: DateTime<Utc>) -> String {
    at.to_rfc3339_opts(SecondsFormat::Millis, true)
}

/// A robot's messages are rendered when it is registered and its factsheet, if any,
/// lists both charging actions; with the blocking type they carry.
fn status_of(addressee: Option<&Addressee>) -> (RenderStatus, Option<BlockingType>) {
    match addressee {
        None => (RenderStatus::Unregistered, None),
        Some(Addressee { charging: None, .. }) => {
            (RenderStatus::Rendered, Some(BlockingType::Hard))
        }
        Some(Addressee {
            charging: Some(c), ..
        }) if c.start && c.stop => (RenderStatus::Rendered, Some(c.blocking_type)),
        Some(Addressee {
            charging: Some(c), ..
        }) => (RenderStatus::NoChargingActions, Some(c.blocking_type)),
    }
}

fn render_robot(
    plan_id: &str,
    charge_key: ChargeKey,
    robot: RobotLine<'_>,
    starts_at: DateTime<Utc>,
    addressee: Option<Addressee>,
) -> RobotRendering {
    let (status, blocking_type) = status_of(addressee.as_ref());
    let key = addressee.map(|a| a.key);
    let sends = status == RenderStatus::Rendered;
    let charging = robot
        .segments
        .iter()
        .filter(|s| s.kind == SegmentKind::Charge && s.end_s > s.start_s);
    let mut charges = Vec::new();
    // (t_s, 0 for a stop and 1 for a start, the action): sorted, the sending order.
    let mut actions: Vec<(f64, u8, Action)> = Vec::new();
    for (n, segment) in charging.enumerate() {
        let mut charge = charge_command(segment, starts_at);
        if let (true, Some(blocking)) = (sends, blocking_type) {
            let charge_part = match charge_key {
                ChargeKey::Ordinal => n.to_string(),
                ChargeKey::Start => format!(
                    "{}@{}",
                    segment.charger.as_deref().unwrap_or_default(),
                    (segment.start_s * 1000.0).round()
                ),
            };
            let scope = ActionScope {
                plan_id,
                starts_at,
                robot: robot.id,
                charge: charge_part,
            };
            let start = charge_action(&scope, START_CHARGING, blocking, &charge);
            let stop = charge_action(&scope, STOP_CHARGING, blocking, &charge);
            charge.start_action_id = Some(start.action_id.clone());
            charge.stop_action_id = Some(stop.action_id.clone());
            actions.push((segment.start_s, 1, start));
            actions.push((segment.end_s, 0, stop));
        }
        charges.push(charge);
    }
    actions.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let messages = match &key {
        Some(key) if sends => actions
            .into_iter()
            .enumerate()
            .map(|(n, (t_s, _, action))| {
                let send_at = wall_clock(starts_at, t_s);
                Outgoing {
                    send_at,
                    t_s,
                    instant_actions: InstantActions {
                        header_id: u32::try_from(n).unwrap_or(u32::MAX),
                        timestamp: timestamp(send_at),
                        version: VERSION.to_string(),
                        manufacturer: key.manufacturer.clone(),
                        serial_number: key.serial_number.clone(),
                        actions: vec![action],
                    },
                }
            })
            .collect(),
        _ => Vec::new(),
    };
    let drives = robot
        .segments
        .iter()
        .filter(|s| s.kind == SegmentKind::Drive)
        .filter_map(|s| drive_speed(s, starts_at))
        .collect();
    RobotRendering {
        id: robot.id.to_string(),
        status,
        vda5050: key,
        blocking_type,
        charges,
        drives,
        messages,
    }
}

fn charge_command(segment: &Segment, starts_at: DateTime<Utc>) -> ChargeCommand {
    ChargeCommand {
        charger: segment.charger.clone().unwrap_or_default(),
        start_s: segment.start_s,
        end_s: segment.end_s,
        start_at: wall_clock(starts_at, segment.start_s),
        end_at: wall_clock(starts_at, segment.end_s),
        soc_start: segment.soc_start,
        soc_end: segment.soc_end,
        stop_at_battery_charge: segment.soc_end * 100.0,
        c_rate: segment.c_rate,
        start_action_id: None,
        stop_action_id: None,
    }
}

/// A drive's speed as `maxSpeed`; none for a drive without a speed.
fn drive_speed(segment: &Segment, starts_at: DateTime<Utc>) -> Option<DriveSpeed> {
    Some(DriveSpeed {
        group: segment.group.clone(),
        start_s: segment.start_s,
        end_s: segment.end_s,
        start_at: wall_clock(starts_at, segment.start_s),
        end_at: wall_clock(starts_at, segment.end_s),
        edge: EdgeSpeed {
            max_speed: segment.speed_mps?,
        },
    })
}

/// What makes an `actionId` unique: the plan, its wall-clock start, the robot and the
/// charge (with the action's type).
struct ActionScope<'a> {
    plan_id: &'a str,
    starts_at: DateTime<Utc>,
    robot: &'a str,
    charge: String,
}

fn charge_action(
    scope: &ActionScope,
    action_type: &str,
    blocking_type: BlockingType,
    charge: &ChargeCommand,
) -> Action {
    let description = match action_type {
        START_CHARGING => format!(
            "amr-planner: charge at {} planned to {:.1} % at {} until {} (information only: \
             VDA 5050 takes no target)",
            charge.charger,
            charge.stop_at_battery_charge,
            charge
                .c_rate
                .map_or_else(|| "the robot's rate".to_string(), |c| format!("{c:.2} C")),
            timestamp(charge.end_at),
        ),
        _ => format!(
            "amr-planner: end of the charge at {} planned to {:.1} %",
            charge.charger, charge.stop_at_battery_charge
        ),
    };
    Action {
        action_type: action_type.to_string(),
        action_id: action_id(scope, action_type),
        action_description: Some(description),
        blocking_type,
        action_parameters: Vec::new(),
    }
}

/// A UUID (version 8, RFC 9562) from the SHA-256 of what the action is: the same on
/// every rendering of the same plan at the same `starts_at`, different for any other
/// plan, start, robot, charge or action.
fn action_id(scope: &ActionScope, action_type: &str) -> String {
    let mut hash = Sha256::new();
    for part in [
        "amr-planner/vda5050/action",
        scope.plan_id,
        &timestamp(scope.starts_at),
        scope.robot,
        &scope.charge,
        action_type,
    ] {
        // Length-prefixed, so that no two tuples hash the same text.
        hash.update((part.len() as u64).to_be_bytes());
        hash.update(part.as_bytes());
    }
    let digest = hash.finalize();
    let mut bytes = [0u8; 16];
    bytes.copy_from_slice(&digest[..16]);
    uuid::Builder::from_custom_bytes(bytes)
        .into_uuid()
        .hyphenated()
        .to_string()
}
