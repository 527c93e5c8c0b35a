//! The shift simulator's policies and what it reports of each (docs/fleet.md §9): the
//! true paths costed by docs/fleet.md §3 on the whole shift's request, a group never
//! driven counted as delayed to the end of the simulation, and the reserve breaches.

use std::collections::{BTreeMap, HashSet};

use serde::Serialize;

use crate::model::fleet::cost::Costed;
use crate::model::fleet::items::Seg;
use crate::model::fleet::robots::{RobotCtx, SOC_EPS};
use crate::model::fleet::{FleetObjectiveBreakdown, FleetRequest, SegmentKind};

/// A way to run a shift.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    /// Revisions on every trigger of docs/fleet.md §9.
    Replan,
    /// Revisions when groups are added, and only then.
    Static,
    /// docs/fleet.md §4's dispatcher on what is left, when groups are added.
    Dispatcher,
    /// docs/fleet.md §4's threshold manager on what is left, when groups are added.
    Threshold,
    /// One fleet plan at 0 that knows every group and every energy factor: a reference,
    /// not a bound (the engine is a heuristic).
    Hindsight,
}

impl Policy {
    /// Every policy the simulator runs.
    pub const ALL: [Policy; 5] = [
        Policy::Replan,
        Policy::Static,
        Policy::Dispatcher,
        Policy::Threshold,
        Policy::Hindsight,
    ];

    /// Its name in the report.
    pub fn name(self) -> &'static str {
        match self {
            Policy::Replan => "replan",
            Policy::Static => "static",
            Policy::Dispatcher => "dispatcher",
            Policy::Threshold => "threshold",
            Policy::Hindsight => "hindsight",
        }
    }
}

/// What one policy did with the shift, on the true paths. Every field is a function of
/// the scenario and the seed (the solves are work-limited), but `planner_ms`, which is
/// not serialised.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PolicyReport {
    /// docs/fleet.md §3's objective of the true paths (with the unserved groups' delay).
    pub objective: FleetObjectiveBreakdown,
    /// Σ_k estimated fade over the shift, in Ah.
    pub fade_ah: f64,
    /// Σ delays from each group's release, in s (unserved groups to the end).
    pub delay_s: f64,
    /// The shortest projected life of any robot, in days.
    pub shortest_life_days: f64,
    /// Times a robot's true SOC went below its reserve.
    pub reserve_breaches: u32,
    /// Seconds spent below the reserve, all robots.
    pub reserve_breach_s: f64,
    /// The deepest fall below a reserve, in SOC.
    pub deepest_breach_soc: f64,
    /// Emergency charges.
    pub emergency_charges: u32,
    /// Revisions made, revision 0 included.
    pub revisions: u32,
    /// Revisions whose request did not validate (the plan before them was kept).
    pub failed_revisions: u32,
    /// Groups known but never driven.
    pub unserved_groups: u32,
    /// Moves the fleet engine tried over all revisions (its work, docs/fleet.md §9).
    pub planner_moves: u64,
    /// Fleet solves that the work limit cut.
    pub work_limited_solves: u32,
    /// Wall time spent planning, in ms: the machine's, so not in the JSON (the CLI
    /// prints it apart).
    #[serde(skip)]
    pub planner_ms: f64,
}

impl PolicyReport {
    /// A report of nothing yet.
    pub(super) fn empty() -> PolicyReport {
        PolicyReport {
            objective: FleetObjectiveBreakdown {
                charge_ah: 0.0,
                calendar_ah: 0.0,
                delay_ah: 0.0,
                balance_ah: 0.0,
                total_ah: 0.0,
            },
            fade_ah: 0.0,
            delay_s: 0.0,
            shortest_life_days: 0.0,
            reserve_breaches: 0,
            reserve_breach_s: 0.0,
            deepest_breach_soc: 0.0,
            emergency_charges: 0,
            revisions: 0,
            failed_revisions: 0,
            unserved_groups: 0,
            planner_moves: 0,
            work_limited_solves: 0,
            planner_ms: 0.0,
        }
    }
}

/// The simulator's output: every policy on the same world.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimulationReport {
    /// The seed of the world.
    pub seed: u64,
    /// Each policy's report, by name.
    pub policies: BTreeMap<String, PolicyReport>,
}

/// One robot's true path as the world left it: its segments, its SOC and the end of
/// its last action.
pub(super) struct TruePath {
    /// Its segments.
    pub line: Vec<Seg>,
    /// Its SOC at the end.
    pub soc: f64,
    /// When its last action (or wait) ends.
    pub free_s: f64,
}

/// The report of `paths` (one per robot of `req`) at the simulation's `end`, with the
/// groups `driven`: the paths costed, the breaches counted, onto `report`'s counts.
pub(super) fn finish(
    req: &FleetRequest,
    paths: Vec<TruePath>,
    driven: &HashSet<usize>,
    end: f64,
    mut report: PolicyReport,
) -> PolicyReport {
    let h = req.horizon_s;
    let mut lines: Vec<Vec<Seg>> = Vec::with_capacity(paths.len());
    for (k, mut r) in paths.into_iter().enumerate() {
        // Its waits past the horizon after its last action are no overrun: the line
        // ends at H or at the end of its last drive or charge, whichever is later.
        let busy_to = (r.line.iter())
            .filter(|s| s.kind != SegmentKind::Idle)
            .map(|s| s.end)
            .fold(h, f64::max);
        r.line.retain(|s| s.start < busy_to);
        if let Some(last) = r.line.last_mut() {
            last.end = last.end.min(busy_to);
        }
        r.free_s = r.free_s.min(busy_to);
        if r.free_s < h {
            let soc = r.soc;
            r.line
                .push(seg(SegmentKind::Idle, r.free_s, h, soc, soc, 0, 0.0));
        }
        breaches(&r.line, req.robots[k].vehicle.reserve_soc, &mut report);
        lines.push(r.line.iter().filter(|s| s.end > s.start).copied().collect());
    }
    let mut ctxs = RobotCtx::all(req);
    RobotCtx::attach_judges(req, &mut ctxs, &lines);
    let schedule = Costed::new(req, &ctxs, lines).schedule(req, &ctxs);
    let lambda = req.objective.delay_weight_ah_per_h;
    let unserved: Vec<f64> = (0..req.task_groups.len())
        .filter(|g| !driven.contains(g))
        .map(|g| (end - req.task_groups[g].release_s).max(0.0))
        .collect();
    let late_s: f64 = unserved.iter().sum();
    let mut objective = schedule.objective;
    objective.delay_ah += lambda * late_s / 3600.0;
    objective.total_ah += lambda * late_s / 3600.0;
    PolicyReport {
        objective,
        fade_ah: schedule.estimate.total_fade_ah,
        delay_s: schedule.estimate.total_delay_s + late_s,
        shortest_life_days: schedule.estimate.shortest_life_days,
        unserved_groups: unserved.len() as u32,
        ..report
    }
}

/// A segment of a true path.
pub(super) fn seg(
    kind: SegmentKind,
    start: f64,
    end: f64,
    soc0: f64,
    soc1: f64,
    what: usize,
    rate: f64,
) -> Seg {
    Seg {
        kind,
        start,
        end,
        soc0,
        soc1,
        what,
        rate,
    }
}

/// Counts the falls of `line`'s SOC below `reserve`: how many, how long, how deep. A
/// fall of rounding ([`SOC_EPS`], the engine's one "below") is none: a charge to
/// S_min + ΔS followed by that drive ends at S_min up to a few ulps.
fn breaches(line: &[Seg], reserve: f64, report: &mut PolicyReport) {
    let mut below = false;
    let reserve_eps = reserve - SOC_EPS;
    for s in line {
        let (lo, hi) = (s.soc0.min(s.soc1), s.soc0.max(s.soc1));
        if lo < reserve_eps {
            report.deepest_breach_soc = report.deepest_breach_soc.max(reserve - lo);
            let length = s.end - s.start;
            report.reserve_breach_s += if hi <= reserve || hi == lo {
                length
            } else {
                length * (reserve - lo) / (hi - lo)
            };
            if !below {
                report.reserve_breaches += 1;
            }
        }
        below = s.soc1 < reserve_eps;
    }
}
