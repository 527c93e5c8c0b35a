//! One revision of a shift at time t (docs/fleet.md §9, "A revision"): what the current time
//! line commits before t′ = t + `lead_s`, each robot's live SOC carried through its
//! commitments, and the fleet request over [t′, H] (shifted so that t′ is 0) that the
//! fleet engine plans; then that plan merged back into the shift's time line.
//!
//! Where docs/service.md leaves a choice, this file makes it (docs/fleet.md "Shifts"):
//! - a robot whose carried SOC is short of its reserve (by more than rounding, the
//!   engine's one "below") is given its first charge here, at the charger that ends it
//!   soonest, at that charger's fastest rate for it, up to the reserve: the fleet engine
//!   plans from S_0 ≥ S_min only, and plans the rest; a carried SOC below the reserve by
//!   rounding enters as the reserve;
//! - a carried SOC above `max_soc` enters the request as `max_soc` (the robot has at
//!   least that much);
//! - while a robot's live SOC is above a committed charge's `soc_end`, the charge ends
//!   at its live SOC (the robot is told to stop at `soc_end`; it does not discharge).

use std::collections::{HashMap, HashSet};

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::timeline::{idle, moved, soc_on, RobotLine, ShiftTimeline};
use crate::model::fleet::robots::short_of;
use crate::model::fleet::{
    Charger, FleetGroup, FleetRequest, FleetRobot, FleetSchedule, Segment, SegmentKind, WarmRobot,
    WarmStart,
};

/// A robot's live state as a revision reads it.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveRobot {
    /// The robot's id in the shift.
    pub id: String,
    /// Whether it may be planned (docs/service.md#vda-5050-listener, "Usable").
    pub usable: bool,
    /// Its newest SOC.
    pub soc: f64,
    /// When that SOC was observed, in shift seconds.
    pub observed_s: f64,
}

/// Where a group of the shift is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum GroupState {
    /// In the current plan, not started before its revision's t′.
    Planned,
    /// Its drive starts before t′: kept, with its robot, as planned.
    Committed,
    /// Its drive ended before t.
    Done,
    /// Committed to a robot that is no longer usable, or no present robot may serve it.
    AtRisk,
}

/// One group's state after a revision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct GroupStatus {
    /// The group's id.
    pub id: String,
    /// Where it is.
    pub state: GroupState,
    /// The robot it is committed or planned to (none for a group at risk that no robot
    /// holds, or planned in a plan not merged yet).
    pub robot: Option<String>,
}

/// A revision, before its plan is made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Revision {
    /// t: when the live state was read, in shift seconds.
    pub t_s: f64,
    /// t′ = t + `lead_s`: where the new plan starts, in shift seconds.
    pub start_s: f64,
    /// Every robot's committed segments, their SOC carried from its live state.
    pub committed: ShiftTimeline,
    /// The fleet request over [t′, H], shifted so that t′ is 0, warm-started from the
    /// current plan (when it plans any of the open groups); `None` when no group is left to plan, or no robot or charger to
    /// plan it with (then the revision is its committed segments alone).
    pub request: Option<FleetRequest>,
    /// Every group of the shift (planned ones with no robot until merged).
    pub groups: Vec<GroupStatus>,
    /// The shift's horizon H, in shift seconds.
    pub horizon_s: f64,
}

/// One robot's state at the end of its commitments.
struct Carried {
    segments: Vec<Segment>,
    soc: f64,
    free_s: f64,
    usable: bool,
}

/// Revision at t = `t_s` of `shift` (every group known so far, normalised, in shift
/// seconds) whose time line is `timeline`, from the robots' `live` states; the plan
/// starts at t + `lead_s` (0 for revision 0) and its solve gets at most `lead_s`/2.
pub fn revise(
    shift: &FleetRequest,
    timeline: &ShiftTimeline,
    live: &[LiveRobot],
    t_s: f64,
    lead_s: f64,
) -> Revision {
    let start = t_s + lead_s;
    let horizon = shift.horizon_s;
    let live_of: HashMap<&str, &LiveRobot> = live.iter().map(|l| (l.id.as_str(), l)).collect();
    let mut charger_free: Vec<f64> = shift.chargers.iter().map(|c| c.available_from_s).collect();
    let mut carried: Vec<Carried> = shift
        .robots
        .iter()
        .map(|r| carry_robot(r, timeline, live_of.get(r.id.as_str()).copied(), start))
        .collect();
    let mut drives: HashMap<&str, (usize, f64)> = HashMap::new();
    for (k, c) in carried.iter().enumerate() {
        for s in &c.segments {
            match s.kind {
                SegmentKind::Charge => {
                    if let Some(j) = charger_index(shift, s) {
                        charger_free[j] = charger_free[j].max(s.end_s);
                    }
                }
                SegmentKind::Drive => {
                    if let Some(g) = &s.group {
                        drives.insert(g.as_str(), (k, s.end_s));
                    }
                }
                SegmentKind::Idle => {}
            }
        }
    }
    let mut groups = Vec::with_capacity(shift.task_groups.len());
    let mut open: Vec<&FleetGroup> = Vec::new();
    for g in &shift.task_groups {
        let id = g.id.clone().unwrap_or_default();
        match drives.get(id.as_str()) {
            Some(&(k, end)) => {
                let state = if end <= t_s {
                    GroupState::Done
                } else if carried[k].usable {
                    GroupState::Committed
                } else {
                    GroupState::AtRisk
                };
                groups.push(status(id, state, Some(shift.robots[k].id.clone())));
            }
            None => open.push(g),
        }
    }
    for (k, c) in carried.iter_mut().enumerate() {
        let reserve = shift.robots[k].vehicle.reserve_soc;
        if !c.usable || c.free_s >= horizon {
            continue;
        }
        if short_of(c.soc, reserve) {
            first_charge(shift, k, c, &mut charger_free);
        } else {
            // Rounding below the reserve is the reserve (the engine's one "below").
            c.soc = c.soc.max(reserve);
        }
    }
    let present: Vec<usize> = (0..shift.robots.len())
        .filter(|&k| carried[k].usable && carried[k].free_s < horizon)
        .collect();
    let chargers: Vec<usize> = (0..shift.chargers.len())
        .filter(|&j| charger_free[j] < horizon)
        .collect();
    let mut planned = Vec::new();
    for g in open {
        let id = g.id.clone().unwrap_or_default();
        let servable =
            !chargers.is_empty() && present.iter().any(|&k| shift.robots[k].may_serve(g));
        if servable {
            planned.push(g);
            groups.push(status(id, GroupState::Planned, None));
        } else {
            groups.push(status(id, GroupState::AtRisk, None));
        }
    }
    let request = (!planned.is_empty()).then(|| {
        let inputs = Inputs {
            shift,
            timeline,
            carried: &carried,
            present: &present,
            chargers: &chargers,
            charger_free: &charger_free,
            start,
            lead_s,
        };
        inputs.request(&planned)
    });
    let committed = ShiftTimeline {
        robots: shift
            .robots
            .iter()
            .zip(carried)
            .map(|(r, c)| RobotLine {
                id: r.id.clone(),
                segments: c.segments,
            })
            .collect(),
    };
    Revision {
        t_s,
        start_s: start,
        committed,
        request,
        groups,
        horizon_s: horizon,
    }
}

fn status(id: String, state: GroupState, robot: Option<String>) -> GroupStatus {
    GroupStatus { id, state, robot }
}

/// The index of the charger a charge segment uses.
fn charger_index(shift: &FleetRequest, s: &Segment) -> Option<usize> {
    let id = s.charger.as_deref()?;
    shift.chargers.iter().position(|c| c.id == id)
}

/// Robot `r`'s committed segments (those of its line that start before `start`, an idle
/// one cut there), their SOC carried from its live state, and where that leaves it.
fn carry_robot(
    r: &FleetRobot,
    timeline: &ShiftTimeline,
    live: Option<&LiveRobot>,
    start: f64,
) -> Carried {
    let line = timeline.robot(&r.id).map_or(&[][..], |l| &l.segments[..]);
    let mut segments: Vec<Segment> = line
        .iter()
        .filter(|s| s.start_s < start)
        .map(|s| {
            let mut s = s.clone();
            if s.kind == SegmentKind::Idle {
                s.end_s = s.end_s.min(start);
            }
            s
        })
        .collect();
    let usable = live.is_some_and(|l| l.usable);
    let mut soc = r.vehicle.initial_soc;
    if let Some(l) = live {
        soc = l.soc;
        if let Some(planned) = soc_on(line, l.observed_s) {
            carry_soc(&mut segments, l.soc - planned, l.observed_s);
        }
    }
    if let Some(last) = segments.last() {
        soc = last.soc_end;
    }
    let free_s = segments
        .last()
        .map_or(start, |s| s.end_s.max(start))
        .max(r.available_from_s);
    Carried {
        segments,
        soc,
        free_s,
        usable,
    }
}

/// Moves the SOC of the segments that end after `observed_s` by `delta` (the live SOC
/// less the planned one at `observed_s`): a drive or an idle segment by `delta`; a charge
/// ends at its `soc_end`, or at its start's SOC when that is higher, and passes on what
/// is left of `delta`.
fn carry_soc(segments: &mut [Segment], mut delta: f64, observed_s: f64) {
    for s in segments.iter_mut().filter(|s| s.end_s > observed_s) {
        let from = (s.soc_start + delta).clamp(0.0, 1.0);
        let to = if s.kind == SegmentKind::Charge {
            from.max((s.soc_end + delta.min(0.0)).clamp(0.0, 1.0))
        } else {
            (s.soc_end + delta).clamp(0.0, 1.0)
        };
        delta = to - s.soc_end;
        s.soc_start = from;
        s.soc_end = to;
    }
}

/// Gives robot `k`, whose carried SOC is short of its reserve, its first charge: at the
/// charger that ends it soonest, at that charger's fastest rate for it, up to the
/// reserve. The fleet engine plans the rest from there (it plans from S_0 ≥ S_min, and
/// charges before the first group what that group needs), so that a robot a little
/// below its reserve holds a charger for what it lacks, not for a full charge.
fn first_charge(shift: &FleetRequest, k: usize, c: &mut Carried, charger_free: &mut [f64]) {
    let v = &shift.robots[k].vehicle;
    let level = v.reserve_soc;
    let best = shift
        .chargers
        .iter()
        .enumerate()
        .filter_map(|(j, ch)| {
            let rate = ch.rate_for(v)?;
            let from = c.free_s.max(charger_free[j]);
            Some((j, rate, from, from + 3600.0 * (level - c.soc) / rate))
        })
        .min_by(|a, b| a.3.total_cmp(&b.3));
    let Some((j, rate, from, end)) = best else {
        return;
    };
    if from > c.free_s {
        c.segments.push(idle(c.free_s, from, c.soc));
    }
    c.segments.push(Segment {
        kind: SegmentKind::Charge,
        start_s: from,
        end_s: end,
        soc_start: c.soc,
        soc_end: level,
        group: None,
        speed_mps: None,
        charger: Some(shift.chargers[j].id.clone()),
        c_rate: Some(rate),
    });
    charger_free[j] = end;
    c.free_s = end;
    c.soc = level;
}

/// What the revision's fleet request is made from.
struct Inputs<'a> {
    shift: &'a FleetRequest,
    timeline: &'a ShiftTimeline,
    carried: &'a [Carried],
    present: &'a [usize],
    chargers: &'a [usize],
    charger_free: &'a [f64],
    start: f64,
    lead_s: f64,
}

impl Inputs<'_> {
    /// The fleet request over [t′, H] for the `planned` groups.
    fn request(&self, planned: &[&FleetGroup]) -> FleetRequest {
        let shift = self.shift;
        let present: HashSet<&str> = self
            .present
            .iter()
            .map(|&k| shift.robots[k].id.as_str())
            .collect();
        let planned_ids: HashSet<&str> = planned.iter().filter_map(|g| g.id.as_deref()).collect();
        let robots = self
            .present
            .iter()
            .map(|&k| {
                let r = &shift.robots[k];
                let mut vehicle = r.vehicle.clone();
                vehicle.initial_soc = self.carried[k].soc.min(vehicle.max_soc);
                FleetRobot {
                    id: r.id.clone(),
                    vehicle,
                    available_from_s: (self.carried[k].free_s - self.start).max(0.0),
                    degradation: r.degradation.clone(),
                    // The revision's robot is its carried state, written out in full.
                    live: false,
                    live_source: None,
                }
            })
            .collect();
        let chargers = self
            .chargers
            .iter()
            .map(|&j| Charger {
                available_from_s: (self.charger_free[j] - self.start).max(0.0),
                ..shift.chargers[j].clone()
            })
            .collect();
        let task_groups = planned
            .iter()
            .map(|g| FleetGroup {
                id: g.id.clone(),
                distance_m: g.distance_m,
                release_s: (g.release_s - self.start).max(0.0),
                robots: g.robots.as_ref().map(|l| {
                    l.iter()
                        .filter(|r| present.contains(r.as_str()))
                        .cloned()
                        .collect()
                }),
            })
            .collect();
        let warm: Vec<WarmRobot> = self
            .present
            .iter()
            .map(|&k| WarmRobot {
                id: shift.robots[k].id.clone(),
                groups: self.later_drives(&shift.robots[k].id, &planned_ids),
                segments: None,
            })
            .collect();
        let mut solver = shift.solver.clone();
        if self.lead_s > 0.0 {
            solver.time_limit_s = solver.time_limit_s.min(self.lead_s / 2.0);
        }
        FleetRequest {
            label: shift.label.clone(),
            horizon_s: shift.horizon_s - self.start,
            robots,
            chargers,
            task_groups,
            objective: shift.objective.clone(),
            baseline: shift.baseline.clone(),
            degradation: shift.degradation.clone(),
            solver,
            notify: None,
            warm_start: warm
                .iter()
                .any(|w| !w.groups.is_empty())
                .then_some(WarmStart { robots: warm }),
        }
    }

    /// The groups robot `id` drives from t′ on in the current time line, in its order,
    /// among `planned`: where the search starts.
    fn later_drives(&self, id: &str, planned: &HashSet<&str>) -> Vec<String> {
        let line = self.timeline.robot(id).map_or(&[][..], |l| &l.segments[..]);
        line.iter()
            .filter(|s| s.kind == SegmentKind::Drive && s.start_s >= self.start)
            .filter_map(|s| s.group.clone())
            .filter(|g| planned.contains(g.as_str()))
            .collect()
    }
}

impl Revision {
    /// The shift's time line once the revision's `plan` (of [`Revision::request`]; `None`
    /// when it has none, or its solve failed and the committed part is all there is) is
    /// made: each robot's committed segments, then its part of the plan moved back by t′
    /// (from the end of its commitments), or an idle segment to H; and every group's
    /// state with its robot.
    pub fn merged(&self, plan: Option<&FleetSchedule>) -> (ShiftTimeline, Vec<GroupStatus>) {
        let robots = self
            .committed
            .robots
            .iter()
            .map(|line| {
                let mut segments = line.segments.clone();
                let end = segments.last().map_or(self.start_s, |s| s.end_s);
                let soc = segments.last().map(|s| s.soc_end);
                match plan.and_then(|p| p.robots.iter().find(|r| r.id == line.id)) {
                    Some(planned) => segments.extend(
                        planned
                            .segments
                            .iter()
                            .map(|s| moved(s, self.start_s))
                            .filter(|s| s.end_s > end)
                            .map(|mut s| {
                                s.start_s = s.start_s.max(end);
                                s
                            }),
                    ),
                    None => {
                        if let (true, Some(soc)) = (end < self.horizon_s, soc) {
                            segments.push(idle(end, self.horizon_s, soc));
                        }
                    }
                }
                RobotLine {
                    id: line.id.clone(),
                    segments,
                }
            })
            .collect();
        let groups = self
            .groups
            .iter()
            .map(|g| match (g.state, plan) {
                (GroupState::Planned, Some(p)) => GroupStatus {
                    robot: p
                        .groups
                        .iter()
                        .find(|a| a.id == g.id)
                        .map(|a| a.robot.clone()),
                    ..g.clone()
                },
                _ => g.clone(),
            })
            .collect();
        (ShiftTimeline { robots }, groups)
    }
}
