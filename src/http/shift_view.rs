//! How a shift is shown (`GET /shifts/{id}`, its time line) and what its creation takes:
//! the types of the OpenAPI document for `/shifts` (docs/api.md "Shifts").

use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::robots::{Live, Robot};
use crate::model::fleet::{FleetGroup, FleetRequest, Segment};
use crate::model::shift::{
    Dispatch, Reason, ReplanSettings, RevisionRecord, RevisionStatus, ShiftGroup, Trigger,
};
use crate::store::{PlanStatus, RobotRecord, ShiftRecord, ShiftSummary};
use crate::vda5050::wall_clock;

/// `POST /shifts`: a fleet request whose robots are all live (`{"id": …, "live": true}`),
/// with when the shift starts and how it plans again. Releases and `horizon_s` are seconds
/// from `starts_at`.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ShiftRequest {
    /// The fleet request (every field of `POST /fleet-plans`; every robot live).
    #[serde(flatten)]
    pub fleet: FleetRequest,
    /// The wall-clock time of shift second 0 (RFC 3339). Default now; at most 60 s in
    /// the past.
    #[schema(format = DateTime, example = "2026-12-24T22:00:00Z")]
    pub starts_at: Option<String>,
    /// When and how the shift plans again.
    #[serde(default)]
    pub replan: ReplanSettings,
    /// Whether the shift publishes its charges to its robots.
    #[serde(default)]
    pub dispatch: Dispatch,
}

/// `POST /shifts/{id}/groups`: groups to add to a shift.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AddGroups {
    /// The groups, as in a fleet request; ids unique in the shift; releases in s from
    /// the shift's `starts_at` (one in the past means now).
    pub task_groups: Vec<FleetGroup>,
}

/// `active` until the shift's horizon or its end by hand, then `ended`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ShiftStatus {
    /// Its robots are planned as the day unfolds.
    Active,
    /// It plans no more.
    Ended,
}

/// The revision a shift's robots follow.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CurrentRevision {
    /// The latest revision that succeeded (0 until one has).
    pub revision: u32,
    /// Its fleet plan; null when it planned nothing (its committed segments alone).
    pub fleet_plan: Option<String>,
    /// Its status.
    pub status: RevisionStatus,
}

/// One revision of a shift.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RevisionView {
    /// 0, 1, 2, …
    pub revision: u32,
    /// Its fleet plan (`/fleet-plans/{id}`; it belongs to the shift); null when it had
    /// nothing to plan.
    pub fleet_plan: Option<String>,
    /// Where it is.
    pub status: RevisionStatus,
    /// When it read the live state (wall clock).
    pub at: DateTime<Utc>,
    /// The same, in shift seconds (t).
    pub t_s: f64,
    /// Where its plan starts, in shift seconds (t′ = t + `lead_s`).
    pub start_s: f64,
    /// Why it was made: its first trigger's reason.
    pub reason: Reason,
    /// Every trigger folded into it.
    pub triggers: Vec<Trigger>,
    /// Why it failed, when it did (the plan before it stays current).
    pub error: Option<String>,
}

/// A robot of a shift, live.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ShiftRobot {
    /// Its id.
    pub id: String,
    /// Its live state as `GET /robots/{id}` shows it; null when it is no longer registered.
    pub live: Option<Live>,
}

/// A shift: a fleet request that stays open while the day runs, with its revisions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Shift {
    /// Opaque id.
    pub id: String,
    /// Where it is.
    pub status: ShiftStatus,
    /// Its label.
    pub label: Option<String>,
    /// The wall-clock time of shift second 0.
    pub starts_at: DateTime<Utc>,
    /// H, in s from `starts_at`: it ends by itself then.
    pub horizon_s: f64,
    /// When it was accepted.
    pub created_at: DateTime<Utc>,
    /// When it ended.
    pub ended_at: Option<DateTime<Utc>>,
    /// How it plans again.
    pub replan: ReplanSettings,
    /// Whether it publishes its charges.
    pub dispatch: Dispatch,
    /// The revision its robots follow.
    pub current: CurrentRevision,
    /// Every revision, newest first.
    pub revisions: Vec<RevisionView>,
    /// Every group, in the order given, and where it is.
    pub groups: Vec<ShiftGroup>,
    /// Its robots, live.
    pub robots: Vec<ShiftRobot>,
}

impl Shift {
    /// `record` shown at `now`, its robots' rows `robots` (in its request's order).
    pub fn of(
        record: &ShiftRecord,
        robots: Vec<Option<RobotRecord>>,
        now: DateTime<Utc>,
        stale_after_s: f64,
    ) -> Shift {
        let state = &record.state;
        let plan_status = |id: &Option<String>| {
            let id = id.as_deref()?;
            record.plans.iter().find(|(p, _)| p == id).map(|(_, s)| *s)
        };
        let status_of = |r: &RevisionRecord| match (r.status, plan_status(&r.fleet_plan)) {
            (RevisionStatus::Queued | RevisionStatus::Running, Some(PlanStatus::Queued)) => {
                RevisionStatus::Queued
            }
            (RevisionStatus::Queued | RevisionStatus::Running, Some(_)) => RevisionStatus::Running,
            (status, _) => status,
        };
        let revisions: Vec<RevisionView> = state
            .revisions
            .iter()
            .rev()
            .map(|r| RevisionView {
                revision: r.revision,
                fleet_plan: r.fleet_plan.clone(),
                status: status_of(r),
                at: wall_clock(record.starts_at, r.t_s),
                t_s: r.t_s,
                start_s: r.start_s,
                reason: r.reason,
                triggers: r.triggers.clone(),
                error: r.error.clone(),
            })
            .collect();
        let current = state.revisions.get(state.current as usize).map_or(
            CurrentRevision {
                revision: 0,
                fleet_plan: None,
                status: RevisionStatus::Queued,
            },
            |r| CurrentRevision {
                revision: r.revision,
                fleet_plan: r.fleet_plan.clone(),
                status: status_of(r),
            },
        );
        let robots = record
            .doc
            .request
            .robots
            .iter()
            .zip(robots)
            .map(|(r, row)| ShiftRobot {
                id: r.id.clone(),
                live: row.map(|row| Robot::of(row, now, stale_after_s).live),
            })
            .collect();
        Shift {
            id: record.id.clone(),
            status: if state.ended {
                ShiftStatus::Ended
            } else {
                ShiftStatus::Active
            },
            label: record.label.clone(),
            starts_at: record.starts_at,
            horizon_s: record.doc.request.horizon_s,
            created_at: record.created_at,
            ended_at: record.ended_at,
            replan: record.doc.replan,
            dispatch: record.doc.dispatch,
            current,
            revisions,
            groups: state.groups.clone(),
            robots,
        }
    }
}

/// One shift in a list.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ShiftListItem {
    /// Its id.
    pub id: String,
    /// Where it is.
    pub status: ShiftStatus,
    /// Its label.
    pub label: Option<String>,
    /// Shift second 0.
    pub starts_at: DateTime<Utc>,
    /// H, in s.
    pub horizon_s: f64,
    /// When it was accepted.
    pub created_at: DateTime<Utc>,
}

impl From<ShiftSummary> for ShiftListItem {
    fn from(s: ShiftSummary) -> Self {
        ShiftListItem {
            id: s.id,
            status: if s.ended {
                ShiftStatus::Ended
            } else {
                ShiftStatus::Active
            },
            label: s.label,
            starts_at: s.starts_at,
            horizon_s: s.horizon_s,
            created_at: s.created_at,
        }
    }
}

/// One page of shifts, newest first.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct ShiftList {
    /// The shifts.
    pub shifts: Vec<ShiftListItem>,
    /// Pass as `cursor` for the next page; null on the last.
    pub next_cursor: Option<String>,
}

/// A segment of a shift's time line, in shift seconds and on the wall clock.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TimedSegment {
    /// The segment, its times in shift seconds.
    #[serde(flatten)]
    pub segment: Segment,
    /// Its start, wall clock.
    pub start_at: DateTime<Utc>,
    /// Its end, wall clock.
    pub end_at: DateTime<Utc>,
}

/// One robot's line of a shift's time line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TimelineRobot {
    /// The robot.
    pub id: String,
    /// Its segments, end to end.
    pub segments: Vec<TimedSegment>,
}

/// `GET /shifts/{id}/timeline`: the committed segments of earlier revisions, their SOC
/// following the live state, then the current plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ShiftTimelineView {
    /// The shift.
    pub shift: String,
    /// Shift second 0.
    pub starts_at: DateTime<Utc>,
    /// The revision it ends with.
    pub revision: u32,
    /// Every robot, in the shift's order.
    pub robots: Vec<TimelineRobot>,
}

impl ShiftTimelineView {
    /// `record`'s time line.
    pub fn of(record: &ShiftRecord) -> ShiftTimelineView {
        let at = |t| wall_clock(record.starts_at, t);
        ShiftTimelineView {
            shift: record.id.clone(),
            starts_at: record.starts_at,
            revision: record.state.current,
            robots: record
                .state
                .timeline
                .robots
                .iter()
                .map(|line| TimelineRobot {
                    id: line.id.clone(),
                    segments: line
                        .segments
                        .iter()
                        .map(|s| TimedSegment {
                            segment: s.clone(),
                            start_at: at(s.start_s),
                            end_at: at(s.end_s),
                        })
                        .collect(),
                })
                .collect(),
        }
    }
}
