//! A shift's time line: every robot's segments in shift seconds (0 is the shift's
//! `starts_at`), the committed ones of earlier revisions followed by the current plan.
//! Drift is measured against it (docs/fleet.md §9).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::model::fleet::{FleetSchedule, Segment, SegmentKind};

/// One robot's segments, end to end, in shift seconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RobotLine {
    /// The robot's id.
    pub id: String,
    /// Its segments in time order, each starting where the one before ends.
    pub segments: Vec<Segment>,
}

/// Every robot's time line over the shift.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ShiftTimeline {
    /// The robots, in the shift's order.
    pub robots: Vec<RobotLine>,
}

impl ShiftTimeline {
    /// The time line of a plan that starts at shift second `offset_s` (a revision's
    /// t′; 0 for a plan of the whole shift).
    pub fn of_plan(plan: &FleetSchedule, offset_s: f64) -> ShiftTimeline {
        ShiftTimeline {
            robots: plan
                .robots
                .iter()
                .map(|r| RobotLine {
                    id: r.id.clone(),
                    segments: r.segments.iter().map(|s| moved(s, offset_s)).collect(),
                })
                .collect(),
        }
    }

    /// A shift's time line before its first plan: each of `request`'s robots idle from
    /// 0 to H at its initial SOC.
    pub fn idle(request: &crate::model::fleet::FleetRequest) -> ShiftTimeline {
        ShiftTimeline {
            robots: request
                .robots
                .iter()
                .map(|r| RobotLine {
                    id: r.id.clone(),
                    segments: vec![idle(0.0, request.horizon_s, r.vehicle.initial_soc)],
                })
                .collect(),
        }
    }

    /// Robot `id`'s line, if the shift has one for it.
    pub fn robot(&self, id: &str) -> Option<&RobotLine> {
        self.robots.iter().find(|r| r.id == id)
    }

    /// The SOC robot `id`'s line gives at shift second `at_s`: linear within a segment,
    /// the first segment's start before the line and the last one's end after it; `None`
    /// for a robot with no line or an empty one.
    pub fn soc_at(&self, id: &str, at_s: f64) -> Option<f64> {
        soc_on(&self.robot(id)?.segments, at_s)
    }
}

/// The SOC `segments` give at `at_s` (see [`ShiftTimeline::soc_at`]).
pub(super) fn soc_on(segments: &[Segment], at_s: f64) -> Option<f64> {
    let first = segments.first()?;
    if at_s <= first.start_s {
        return Some(first.soc_start);
    }
    let s = segments
        .iter()
        .find(|s| at_s < s.end_s)
        .unwrap_or(segments.last()?);
    if at_s >= s.end_s || s.end_s <= s.start_s {
        return Some(s.soc_end);
    }
    let f = (at_s - s.start_s) / (s.end_s - s.start_s);
    Some(s.soc_start + f * (s.soc_end - s.soc_start))
}

/// `s` moved later by `offset_s`.
pub(super) fn moved(s: &Segment, offset_s: f64) -> Segment {
    Segment {
        start_s: s.start_s + offset_s,
        end_s: s.end_s + offset_s,
        ..s.clone()
    }
}

/// An idle segment at `soc` over [`start_s`, `end_s`].
pub(super) fn idle(start_s: f64, end_s: f64, soc: f64) -> Segment {
    Segment {
        kind: SegmentKind::Idle,
        start_s,
        end_s,
        soc_start: soc,
        soc_end: soc,
        group: None,
        speed_mps: None,
        charger: None,
        c_rate: None,
    }
}
