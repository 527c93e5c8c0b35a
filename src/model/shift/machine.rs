//! A shift's life as the service runs it (docs/fleet.md §9, "The service"): one pure
//! function of (the shift, its state, what was observed) → what to do. The service calls it
//! under the shift row's lock, on every replica alike, and writes back the state it
//! returns; the simulator drives the same `revise` and `Triggers` in simulated time.
//!
//! A tick takes, in this order: the outcome of the revision whose plan was being made
//! (merged into the time line, or kept as failed with the previous plan current), the
//! robots' live states (a robot that became usable or not, a state observed after the
//! last one seen: drift is judged by `Triggers`), the end of the shift at its horizon,
//! and a revision, if one is due.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::revise::{revise, GroupState, GroupStatus, LiveRobot, Revision};
use super::timeline::ShiftTimeline;
use super::triggers::{Event, Reason, Start, Trigger, Triggers};
use super::ReplanSettings;
use crate::model::fleet::{FleetGroup, FleetRequest, FleetSchedule};
use crate::model::FieldError;

/// Whether a shift tells its robots its charges itself (docs/fleet.md §10).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct Dispatch {
    /// Publish each charge's `startCharging` and `stopCharging` to the robot at their
    /// times (with the server's `--vda5050-publish`). Default false: VDA 5050 assumes one
    /// master control per robot.
    pub vda5050: bool,
}

/// What a shift plans: its fleet request (every group known so far, releases in shift
/// seconds), how it plans again, and whether it tells its robots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShiftDoc {
    /// The fleet request, normalised, its robots' vehicles as read at the shift's start.
    pub request: FleetRequest,
    /// When and how it plans again.
    pub replan: ReplanSettings,
    /// Whether it publishes its charges.
    pub dispatch: Dispatch,
}

/// Where a revision's plan is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum RevisionStatus {
    /// Its fleet plan waits for a worker.
    Queued,
    /// Its fleet plan is being solved.
    Running,
    /// Its plan is merged into the shift's time line.
    Succeeded,
    /// Its fleet plan failed: the plan before it stays current.
    Failed,
}

/// One revision, as its shift keeps it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RevisionRecord {
    /// 0 for the shift's first plan, then 1, 2, …
    pub revision: u32,
    /// Its fleet plan's id; none when it had nothing to plan (only its committed segments).
    pub fleet_plan: Option<String>,
    /// Where it is (the tick's view: the fleet plan's own status is fresher while queued).
    pub status: RevisionStatus,
    /// t: when it read the live state, in shift seconds.
    pub t_s: f64,
    /// t′ = t + `lead_s`: where its plan starts, in shift seconds.
    pub start_s: f64,
    /// The first trigger's reason (`start` for revision 0).
    pub reason: Reason,
    /// Every trigger folded into it.
    pub triggers: Vec<Trigger>,
    /// Why it failed.
    pub error: Option<String>,
    /// The revision before its plan is merged; dropped once it is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pending: Option<Revision>,
}

/// One group of a shift, and where it is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ShiftGroup {
    /// The group's id.
    pub id: String,
    /// Its release, in shift seconds.
    pub release_s: f64,
    /// Where it is.
    pub state: GroupState,
    /// The robot it is planned or committed to.
    pub robot: Option<String>,
    /// The revision that last placed it; none before any did.
    pub revision: Option<u32>,
}

/// What a tick last saw of a robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Seen {
    usable: bool,
    observed_s: Option<f64>,
}

/// Where a shift is: what the service stores beside its [`ShiftDoc`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShiftState {
    /// Its triggers.
    pub triggers: Triggers,
    /// Its time line: the committed segments of earlier revisions and the current plan.
    pub timeline: ShiftTimeline,
    /// Its groups, in the order they were given.
    pub groups: Vec<ShiftGroup>,
    /// Its revisions, oldest first.
    pub revisions: Vec<RevisionRecord>,
    /// The latest revision that succeeded (0 until one has).
    pub current: u32,
    /// Whether it has ended.
    pub ended: bool,
    seen: BTreeMap<String, Seen>,
}

/// The outcome of the fleet plan of the revision being made.
#[derive(Debug, Clone, Copy)]
pub enum Outcome<'a> {
    /// It succeeded with this plan.
    Succeeded(&'a FleetSchedule),
    /// It failed (or was cancelled), for this reason.
    Failed(&'a str),
}

/// What the service observed for a tick.
#[derive(Debug, Clone, Copy)]
pub struct Observed<'a> {
    /// Now, in shift seconds.
    pub now_s: f64,
    /// Every robot of the shift, live.
    pub robots: &'a [LiveRobot],
    /// The outcome of the latest revision's fleet plan, once it is final.
    pub outcome: Option<Outcome<'a>>,
}

/// What a tick (or the shift's start) decided.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    /// Queue this fleet request (normalised) as revision `revision`'s fleet plan.
    Plan {
        /// The revision.
        revision: u32,
        /// Its fleet request, over [t′, H] shifted so that t′ is 0.
        request: Box<FleetRequest>,
    },
    /// Revision `revision` is the shift's current plan now (`shift.replanned`).
    Replanned {
        /// The revision.
        revision: u32,
    },
    /// The shift ended (`shift.ended`).
    Ended,
}

impl ShiftState {
    /// A shift's state at its start, at shift second `t0_s`, with its robots' live
    /// states: every robot idle to H, and revision 0 begun (its plan to queue, or
    /// merged at once when there is nothing to plan).
    pub fn start(doc: &ShiftDoc, robots: &[LiveRobot], t0_s: f64) -> (ShiftState, Vec<Step>) {
        let h = doc.request.horizon_s;
        let timeline = ShiftTimeline::idle(&doc.request);
        let mut state = ShiftState {
            triggers: Triggers::new(doc.replan, h, t0_s),
            timeline,
            groups: doc.request.task_groups.iter().map(new_group).collect(),
            revisions: Vec::new(),
            current: 0,
            ended: false,
            seen: robots
                .iter()
                .map(|l| {
                    let seen = Seen {
                        usable: l.usable,
                        observed_s: Some(l.observed_s),
                    };
                    (l.id.clone(), seen)
                })
                .collect(),
        };
        let start = Start {
            reason: Reason::Start,
            triggers: Vec::new(),
        };
        let steps = state.begin(doc, robots, t0_s, 0.0, start);
        (state, steps)
    }

    /// One tick at `observed.now_s` (see the module's docs).
    pub fn tick(&mut self, doc: &ShiftDoc, observed: Observed<'_>) -> Vec<Step> {
        let mut steps = Vec::new();
        if self.ended {
            return steps;
        }
        if let Some(outcome) = observed.outcome {
            steps.extend(self.finish(outcome));
        }
        for live in observed.robots {
            self.hear_robot(live);
        }
        if observed.now_s >= doc.request.horizon_s {
            self.ended = true;
            steps.push(Step::Ended);
            return steps;
        }
        if let Some(start) = self.triggers.due(observed.now_s) {
            let lead = doc.replan.lead_s;
            steps.extend(self.begin(doc, observed.robots, observed.now_s, lead, start));
        }
        steps
    }

    /// The latest revision whose plan is being made (queued or running), if any.
    pub fn in_flight(&self) -> Option<&RevisionRecord> {
        self.revisions
            .last()
            .filter(|r| matches!(r.status, RevisionStatus::Queued | RevisionStatus::Running))
    }

    /// Records revision `revision`'s fleet plan id.
    pub fn planned_as(&mut self, revision: u32, fleet_plan: String) {
        if let Some(r) = self.revisions.get_mut(revision as usize) {
            r.fleet_plan = Some(fleet_plan);
        }
    }

    /// Groups were added to `doc` (already in its request): they are known, and a
    /// `groups_added` trigger is pending.
    pub fn groups_added(&mut self, added: &[FleetGroup]) {
        self.groups.extend(added.iter().map(new_group));
        let ids = added.iter().map(|g| g.id.clone().unwrap_or_default());
        self.triggers.hear(
            &self.timeline,
            Event::GroupsAdded {
                groups: ids.collect(),
            },
        );
    }

    /// A revision was asked for by hand.
    pub fn manual(&mut self) {
        self.triggers.hear(&self.timeline, Event::Manual);
    }

    /// The shift is ended by hand; false when it had ended already.
    pub fn end(&mut self) -> bool {
        !std::mem::replace(&mut self.ended, true)
    }

    fn hear_robot(&mut self, live: &LiveRobot) {
        let seen = self.seen.entry(live.id.clone()).or_insert(Seen {
            usable: live.usable,
            observed_s: None,
        });
        let mut events = Vec::new();
        if seen.usable != live.usable {
            seen.usable = live.usable;
            events.push(Event::Usable {
                robot: live.id.clone(),
                usable: live.usable,
            });
        }
        if live.usable && seen.observed_s.is_none_or(|o| live.observed_s > o) {
            seen.observed_s = Some(live.observed_s);
            events.push(Event::State {
                robot: live.id.clone(),
                observed_s: live.observed_s,
                soc: live.soc,
            });
        }
        for event in events {
            self.triggers.hear(&self.timeline, event);
        }
    }

    /// The plan of the revision in flight is final.
    fn finish(&mut self, outcome: Outcome<'_>) -> Vec<Step> {
        let Some(record) = self
            .revisions
            .last_mut()
            .filter(|r| matches!(r.status, RevisionStatus::Queued | RevisionStatus::Running))
        else {
            return Vec::new();
        };
        let pending = record.pending.take();
        let revision = record.revision;
        self.triggers.finished();
        match (outcome, pending) {
            (Outcome::Succeeded(plan), Some(pending)) => {
                record.status = RevisionStatus::Succeeded;
                let (timeline, groups) = pending.merged(Some(plan));
                self.adopt(revision, timeline, groups);
                vec![Step::Replanned { revision }]
            }
            (Outcome::Succeeded(_), None) => {
                record.status = RevisionStatus::Failed;
                record.error = Some("the revision's state was lost".into());
                Vec::new()
            }
            (Outcome::Failed(why), _) => {
                record.status = RevisionStatus::Failed;
                record.error = Some(why.to_string());
                Vec::new()
            }
        }
    }

    /// Revision `revision`'s time line and groups are the shift's now.
    fn adopt(&mut self, revision: u32, timeline: ShiftTimeline, groups: Vec<GroupStatus>) {
        self.timeline = timeline;
        self.current = revision;
        for status in groups {
            if let Some(g) = self.groups.iter_mut().find(|g| g.id == status.id) {
                g.state = status.state;
                g.robot = status.robot;
                g.revision = Some(revision);
            }
        }
    }

    /// Begins a revision at `t_s` with `lead_s`, for `start`'s triggers.
    fn begin(
        &mut self,
        doc: &ShiftDoc,
        robots: &[LiveRobot],
        t_s: f64,
        lead_s: f64,
        start: Start,
    ) -> Vec<Step> {
        let revision = u32::try_from(self.revisions.len()).unwrap_or(u32::MAX);
        let rev = revise(&doc.request, &self.timeline, robots, t_s, lead_s);
        let mut record = RevisionRecord {
            revision,
            fleet_plan: None,
            status: RevisionStatus::Queued,
            t_s: rev.t_s,
            start_s: rev.start_s,
            reason: start.reason,
            triggers: start.triggers,
            error: None,
            pending: None,
        };
        let request = rev.request.clone().map(FleetRequest::normalized);
        match request {
            Some(Ok(request)) => {
                record.pending = Some(rev);
                self.revisions.push(record);
                vec![Step::Plan {
                    revision,
                    request: Box::new(request),
                }]
            }
            None => {
                record.status = RevisionStatus::Succeeded;
                self.revisions.push(record);
                self.triggers.finished();
                let (timeline, groups) = rev.merged(None);
                self.adopt(revision, timeline, groups);
                vec![Step::Replanned { revision }]
            }
            Some(Err(errors)) => {
                record.status = RevisionStatus::Failed;
                record.error = Some(describe(&errors));
                self.revisions.push(record);
                self.triggers.finished();
                Vec::new()
            }
        }
    }
}

fn new_group(g: &FleetGroup) -> ShiftGroup {
    ShiftGroup {
        id: g.id.clone().unwrap_or_default(),
        release_s: g.release_s,
        state: GroupState::Planned,
        robot: None,
        revision: None,
    }
}

/// A refused revision request's reasons, in one line.
fn describe(errors: &[FieldError]) -> String {
    let parts: Vec<String> = errors
        .iter()
        .map(|e| format!("{}: {}", e.field, e.message))
        .collect();
    format!("its fleet request was refused: {}", parts.join("; "))
}
