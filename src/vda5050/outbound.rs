//! Publishing a shift's charges (docs/fleet.md §10): the shift's time line rendered into
//! its `instantActions` ([`render_shift`], the same code path as a fleet plan's
//! [`super::render`]), the rows the store keeps of each message to send
//! ([`OutboundMessage`]) and what became of each ([`OutboundRecord`]): claimed once by
//! one replica's publisher, sent at its `send_at` (a `stopCharging` earlier when the
//! robot's live SOC reaches the charge's target), withdrawn by a revision, and the
//! robot's reported `actionStatus`.

use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::actions::{render_lines, Addressee, ChargeKey, InstantActions, RobotRendering};
use super::STOP_CHARGING;
use crate::model::shift::ShiftTimeline;

/// The `scope` of a shift's `actionId`s.
pub fn shift_scope(shift_id: &str) -> String {
    format!("shift/{shift_id}")
}

/// Renders shift `shift_id`'s time line (shift seconds; 0 is `starts_at`) per robot:
/// what [`super::render`] gives a fleet plan, each charge's `actionId`s derived from the
/// shift, its robot, its charger and its start, so that a charge that a revision keeps
/// keeps them.
pub fn render_shift(
    shift_id: &str,
    timeline: &ShiftTimeline,
    starts_at: DateTime<Utc>,
    addressee: impl Fn(&str) -> Option<Addressee>,
) -> Vec<RobotRendering> {
    let lines = timeline
        .robots
        .iter()
        .map(|r| (r.id.as_str(), r.segments.as_slice()));
    render_lines(
        &shift_scope(shift_id),
        ChargeKey::Start,
        lines,
        starts_at,
        addressee,
    )
}

/// One message a shift is to send: a row of the store's outgoing messages.
#[derive(Debug, Clone, PartialEq)]
pub struct OutboundMessage {
    /// The fleet robot's id.
    pub robot: String,
    /// The action's `actionId` (one action per message).
    pub action_id: String,
    /// `startCharging` or `stopCharging`.
    pub action_type: String,
    /// When to send it.
    pub send_at: DateTime<Utc>,
    /// For a `stopCharging`: the live SOC (0 to 1) at which it goes out early.
    pub stop_soc: Option<f64>,
    /// For a `stopCharging`: its charge's start (no early stop before it).
    pub charge_start_at: Option<DateTime<Utc>>,
    /// The message; its `headerId` and `timestamp` are set when it is sent.
    pub message: InstantActions,
}

/// The messages of `robots` (a shift's rendering), each `stopCharging` with the SOC
/// and start of its charge.
pub fn outbound(robots: &[RobotRendering]) -> Vec<OutboundMessage> {
    let mut out = Vec::new();
    for robot in robots {
        for m in &robot.messages {
            let Some(action) = m.instant_actions.actions.first() else {
                continue;
            };
            let charge = robot
                .charges
                .iter()
                .find(|c| c.stop_action_id.as_deref() == Some(action.action_id.as_str()));
            let stop = action.action_type == STOP_CHARGING;
            out.push(OutboundMessage {
                robot: robot.id.clone(),
                action_id: action.action_id.clone(),
                action_type: action.action_type.clone(),
                send_at: m.send_at,
                stop_soc: charge.filter(|_| stop).map(|c| c.soc_end),
                charge_start_at: charge.filter(|_| stop).map(|c| c.start_at),
                message: m.instant_actions.clone(),
            });
        }
    }
    out
}

/// Where an outgoing message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum OutboundStatus {
    /// Waiting for its `send_at` (or, for a `stopCharging`, its target SOC).
    Pending,
    /// Claimed by one replica and published.
    Sent,
    /// A revision (or the shift's end) took it back before it was sent.
    Withdrawn,
    /// Not sent: its `send_at` was more than a minute past when a publisher found it
    /// (publishing was off, or no replica ran).
    Expired,
}

impl OutboundStatus {
    /// The status's name, as stored and shown.
    pub fn as_str(self) -> &'static str {
        match self {
            OutboundStatus::Pending => "pending",
            OutboundStatus::Sent => "sent",
            OutboundStatus::Withdrawn => "withdrawn",
            OutboundStatus::Expired => "expired",
        }
    }

    /// The status named `name`.
    pub fn parse(name: &str) -> Option<OutboundStatus> {
        [
            OutboundStatus::Pending,
            OutboundStatus::Sent,
            OutboundStatus::Withdrawn,
            OutboundStatus::Expired,
        ]
        .into_iter()
        .find(|s| s.as_str() == name)
    }
}

/// What became of one of a shift's messages, with what the robot reported of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct OutboundRecord {
    /// The fleet robot's id.
    pub robot: String,
    /// The action's `actionId`.
    pub action_id: String,
    /// `startCharging` or `stopCharging`.
    pub action_type: String,
    /// The revision that last rendered it.
    pub revision: u32,
    /// When it is (or was) to be sent.
    pub send_at: DateTime<Utc>,
    /// Where it is.
    pub status: OutboundStatus,
    /// When it was published.
    pub sent_at: Option<DateTime<Utc>>,
    /// The `headerId` it went out with (counting up per topic).
    pub header_id: Option<u32>,
    /// Whether it went out before its `send_at` because the robot reached the target.
    pub early: bool,
    /// The `actionStatus` the robot last reported for it in its `actionStates`
    /// (WAITING, INITIALIZING, RUNNING, PAUSED, FINISHED, FAILED).
    pub action_status: Option<String>,
    /// The `timestamp` of the state that reported it.
    pub action_status_at: Option<DateTime<Utc>>,
}
