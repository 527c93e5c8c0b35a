//! When a shift is planned again (docs/fleet.md §9, "Triggers"): the shift's logic as a pure
//! state machine. The service and the simulator feed it what they hear ([`Event`]) and
//! ask it, at any moment, whether a revision starts now ([`Triggers::due`]); nothing
//! here reads a clock.
//!
//! Drift is counted only while no revision is queued or running: the one that runs read
//! the live state at its t, and the states heard meanwhile are measured against the time
//! line it replaces. A revision that starts takes every pending trigger and restarts the
//! counts.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::timeline::ShiftTimeline;
use super::ReplanSettings;

/// Why a revision was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Reason {
    /// The shift's first plan.
    Start,
    /// New task groups were added.
    GroupsAdded,
    /// A robot's live SOC left the time line's by more than `soc_tolerance`, twice in a
    /// row.
    Drift,
    /// A robot stopped being usable.
    RobotUnusable,
    /// A robot became usable.
    RobotUsable,
    /// Asked for by hand (`POST /shifts/{id}/replan`).
    Manual,
}

/// One cause of a revision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Trigger {
    /// What happened.
    pub reason: Reason,
    /// The robot it concerns (drift, usable, unusable).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<String>,
    /// The time line's SOC at the drifting state's `observed_at`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub expected_soc: Option<f64>,
    /// The drifting state's SOC.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observed_soc: Option<f64>,
    /// The groups added.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub groups: Vec<String>,
}

impl Trigger {
    fn new(reason: Reason, robot: Option<&str>) -> Trigger {
        Trigger {
            reason,
            robot: robot.map(str::to_string),
            expected_soc: None,
            observed_soc: None,
            groups: Vec::new(),
        }
    }
}

/// What the shift hears.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// A robot's live state: its SOC, observed at shift second `observed_s`.
    State {
        /// The robot.
        robot: String,
        /// When the robot observed it, in shift seconds.
        observed_s: f64,
        /// Its SOC.
        soc: f64,
    },
    /// A robot became usable (`true`) or stopped being usable (`false`).
    Usable {
        /// The robot.
        robot: String,
        /// Whether it is usable now.
        usable: bool,
    },
    /// Groups were added to the shift.
    GroupsAdded {
        /// Their ids.
        groups: Vec<String>,
    },
    /// A revision was asked for by hand.
    Manual,
}

/// A revision to start now, with what caused it.
#[derive(Debug, Clone, PartialEq)]
pub struct Start {
    /// The first trigger's reason.
    pub reason: Reason,
    /// Every trigger folded into it, in the order heard.
    pub triggers: Vec<Trigger>,
}

/// A shift's triggers: what is pending, and whether a revision may start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Triggers {
    settings: ReplanSettings,
    /// No revision starts after H − `lead_s`.
    horizon_s: f64,
    /// The t of the latest revision started: drift counts only states observed after it.
    revision_t_s: f64,
    /// A revision is queued or running.
    running: bool,
    /// When the latest revision started, in shift seconds.
    last_start_s: f64,
    /// Drifting states in a row, per robot.
    drift: BTreeMap<String, u32>,
    /// Triggers heard since the latest revision started.
    pending: Vec<Trigger>,
}

impl Triggers {
    /// A shift whose revision 0 started at shift second `t0_s` and is queued.
    pub fn new(settings: ReplanSettings, horizon_s: f64, t0_s: f64) -> Triggers {
        Triggers {
            settings,
            horizon_s,
            revision_t_s: t0_s,
            running: true,
            last_start_s: t0_s,
            drift: BTreeMap::new(),
            pending: Vec::new(),
        }
    }

    /// The triggers heard and not yet taken by a revision.
    pub fn pending(&self) -> &[Trigger] {
        &self.pending
    }

    /// Whether a revision is queued or running.
    pub fn running(&self) -> bool {
        self.running
    }

    /// Hears `event`; `timeline` is the shift's current time line (drift is measured
    /// against it).
    pub fn hear(&mut self, timeline: &ShiftTimeline, event: Event) {
        match event {
            Event::State {
                robot,
                observed_s,
                soc,
            } => self.hear_state(timeline, robot, observed_s, soc),
            Event::Usable { robot, usable } => {
                let reason = if usable {
                    Reason::RobotUsable
                } else {
                    Reason::RobotUnusable
                };
                self.drift.remove(&robot);
                self.pending.push(Trigger::new(reason, Some(&robot)));
            }
            Event::GroupsAdded { groups } => self.pending.push(Trigger {
                groups,
                ..Trigger::new(Reason::GroupsAdded, None)
            }),
            Event::Manual => self.pending.push(Trigger::new(Reason::Manual, None)),
        }
    }

    fn hear_state(&mut self, timeline: &ShiftTimeline, robot: String, observed_s: f64, soc: f64) {
        if self.running || observed_s <= self.revision_t_s {
            return;
        }
        let Some(expected) = timeline.soc_at(&robot, observed_s) else {
            return;
        };
        if (soc - expected).abs() <= self.settings.soc_tolerance {
            self.drift.remove(&robot);
            return;
        }
        let count = self.drift.entry(robot.clone()).or_insert(0);
        *count += 1;
        let known = self
            .pending
            .iter()
            .any(|t| t.reason == Reason::Drift && t.robot.as_deref() == Some(robot.as_str()));
        if *count >= 2 && !known {
            self.pending.push(Trigger {
                expected_soc: Some(expected),
                observed_soc: Some(soc),
                ..Trigger::new(Reason::Drift, Some(&robot))
            });
        }
    }

    /// The revision that starts at shift second `now_s`, if one may: triggers are
    /// pending, none is queued or running, `min_interval_s` has passed since the last
    /// one started, and `now_s` is not past H − `lead_s`. It takes the pending triggers.
    pub fn due(&mut self, now_s: f64) -> Option<Start> {
        let s = &self.settings;
        if self.running
            || self.pending.is_empty()
            || now_s < self.last_start_s + s.min_interval_s
            || now_s > self.horizon_s - s.lead_s
        {
            return None;
        }
        let triggers = std::mem::take(&mut self.pending);
        self.running = true;
        self.last_start_s = now_s;
        self.revision_t_s = now_s;
        self.drift.clear();
        Some(Start {
            reason: triggers[0].reason,
            triggers,
        })
    }

    /// The revision that was queued or running has ended (succeeded or failed).
    pub fn finished(&mut self) {
        self.running = false;
    }
}
