//! Each robot's view of a fleet request: its one-robot physics, which groups it may
//! serve and what they cost it in SOC, the chargers it may use and how fast; and the
//! one-robot just-in-time plan of a set of groups (docs/fleet.md, "Method").

use super::items::{Item, Seg};
use super::request::FleetRequest;
use super::result::SegmentKind;
use crate::model::budget::Budget;
use crate::model::cells::Judge;
use crate::model::degradation::Physics;
use crate::model::types::{
    BaselineSettings, ChargeTiming, DecisionMode, Linearization, ObjectiveSettings, PlanRequest,
    ScheduleEntry, TaskGroup,
};
use crate::model::validate::{final_soc_of, soc_per_metre_of};
use crate::model::MilpOptions;

/// Shortest window a one-robot sub-plan gets between two of its groups, in s: groups
/// released at the same moment are given releases this far apart (the plan built from
/// the sub-plan keeps the true releases, and is costed on them).
const MIN_WINDOW_S: f64 = 1e-3;
/// Distance of the stand-in group that lets a one-robot sub-plan charge before its
/// first drive, in m (ΔS of order 1e-11; it is not part of the plan built from it).
const LEAD_IN_DISTANCE_M: f64 = 1e-6;
/// SOC differences this small are rounding (f64 sums of SOC levels): see [`short_of`].
pub const SOC_EPS: f64 = 1e-12;

/// Whether `soc` is short of `level` by more than rounding ([`SOC_EPS`]): the one
/// "below" of the engine's rules. A robot charges up to a level (S_b,k, S_end,k, what
/// the next group needs) only when it is short of it, so that no charge of nothing
/// (0.45 − 0.25 is 0.19999999999999996 in f64) enters a time line.
pub fn short_of(soc: f64, level: f64) -> bool {
    soc < level - SOC_EPS
}

/// One robot as the fleet engine sees it.
#[derive(Debug, Clone)]
pub struct RobotCtx {
    /// Its id.
    pub id: String,
    /// A one-robot, per-group, just-in-time request with its vehicle, the fleet's
    /// objective and degradation, and no groups: the template of its sub-plans.
    pub template: PlanRequest,
    /// Its physics (the group-independent fields).
    pub phys: Physics,
    /// ΔS_g,k of every group of the fleet: the model's, times the group's
    /// [`RobotCtx::energy_factor`].
    pub ds: Vec<f64>,
    /// The factor on the model's ΔS of each group ([`super::engine::EngineOptions`]; 1
    /// for every group of an API solve).
    pub energy_factor: Vec<f64>,
    /// Whether it may serve each group.
    pub allowed: Vec<bool>,
    /// c̄_kj of each charger it may use, `None` for one it may not.
    pub charger_rate: Vec<Option<f64>>,
    /// The fastest C-rate of any charger it may use.
    pub c_max: f64,
    /// Before this it neither drives nor charges.
    pub available_from_s: f64,
    /// Its fitted cell from its battery's state, when its model is one (set by
    /// [`RobotCtx::attach_judges`]): what costs it then (docs/fleet.md §3).
    pub judge: Option<Judge>,
}

impl RobotCtx {
    /// Every robot of a normalised fleet request.
    pub fn all(req: &FleetRequest) -> Vec<RobotCtx> {
        RobotCtx::all_with(req, None)
    }

    /// [`RobotCtx::all`], each drive's ΔS times its factor (`factors[g][k]`; `None`: 1).
    /// A pair whose factored ΔS does not fit between S_min,k and S_max,k is not allowed.
    pub fn all_with(req: &FleetRequest, factors: Option<&[Vec<f64>]>) -> Vec<RobotCtx> {
        req.robots
            .iter()
            .enumerate()
            .map(|(k, r)| {
                let v = &r.vehicle;
                let k_v = soc_per_metre_of(v);
                let charger_rate: Vec<Option<f64>> =
                    req.chargers.iter().map(|ch| ch.rate_for(v)).collect();
                let c_max = charger_rate.iter().flatten().cloned().fold(0.0, f64::max);
                let mut vehicle = v.clone();
                vehicle.c_rate.max = c_max;
                let (ns, nt) = Linearization::default_grid(
                    req.objective.calendar_aging,
                    ChargeTiming::JustInTime,
                );
                let template = PlanRequest {
                    label: None,
                    decisions: DecisionMode::PerGroup,
                    vehicle,
                    task_groups: Vec::new(),
                    objective: ObjectiveSettings {
                        calendar_aging: req.objective.calendar_aging,
                        delay_weight_ah_per_h: req.objective.delay_weight_ah_per_h,
                        charge_timing: ChargeTiming::JustInTime,
                        // A robot's part of a fleet plan is costed by the fleet's terms
                        // under the fleet's aim (docs/fleet.md §3), with no guard: the
                        // comparisons are the fleet's.
                        aim: req.objective.aim,
                        baseline_guard: false,
                    },
                    baseline: BaselineSettings {
                        target_soc: req.baseline.target_soc,
                    },
                    linearization: Linearization {
                        soc_intervals: Some(ns),
                        time_intervals: Some(nt),
                    },
                    solver: req.solver.clone(),
                    degradation: req.degradation_of(k).clone(),
                    notify: None,
                    robot: None,
                    live_source: None,
                };
                let phys = Physics::new(&template);
                let energy_factor: Vec<f64> = (0..req.task_groups.len())
                    .map(|g| factors.map_or(1.0, |f| f[g][k]))
                    .collect();
                // (k_v·d)·f: exactly k_v·d at f = 1.
                let ds: Vec<f64> = (req.task_groups.iter().zip(&energy_factor))
                    .map(|(g, f)| k_v * g.distance_m * f)
                    .collect();
                let allowed = (req.task_groups.iter().zip(&ds))
                    .map(|(g, &d)| {
                        r.may_serve(g) && (factors.is_none() || v.reserve_soc + d <= v.max_soc)
                    })
                    .collect();
                RobotCtx {
                    id: r.id.clone(),
                    template,
                    phys,
                    ds,
                    energy_factor,
                    allowed,
                    charger_rate,
                    c_max,
                    available_from_s: r.available_from_s,
                    judge: None,
                }
            })
            .collect()
    }

    /// Gives each robot whose model is a fitted cell its [`Judge`]: the cell at the
    /// robot's state, a used battery's found by running `duty[k]` (its segments in the
    /// dispatcher comparison, the fleet's baseline) until the cell has faded as much
    /// (docs/model.md §3.4, as a plan's baseline does).
    pub fn attach_judges(req: &FleetRequest, ctxs: &mut [RobotCtx], duty: &[Vec<Seg>]) {
        for (k, ctx) in ctxs.iter_mut().enumerate() {
            let d = req.degradation_of(k);
            ctx.judge = d.model.fit().map(|fit| {
                let v = &ctx.template.vehicle;
                Judge::new(
                    fit,
                    v.temperature_c,
                    v.capacity_fade_ah / v.capacity_ah,
                    d.end_of_life_fade,
                    &schedule_of(ctx.initial_soc(), &duty[k]),
                )
            });
        }
    }

    /// S_0,k.
    pub fn initial_soc(&self) -> f64 {
        self.template.vehicle.initial_soc
    }

    /// S_end,k.
    pub fn final_soc(&self) -> f64 {
        final_soc_of(&self.template.vehicle)
    }

    /// Whether the robot, at `soc`, can drive group g without charging first: it ends
    /// not [`short_of`] S_min,k. The one test of the lean plans, the threshold rule and
    /// the lead-in of the one-robot sub-plans.
    pub fn can_drive_from(&self, soc: f64, g: usize) -> bool {
        !short_of(soc - self.ds[g], self.template.vehicle.reserve_soc)
    }

    /// The robot's groups in the order it serves them: by release, then by index.
    pub fn order(req: &FleetRequest, groups: &mut [usize]) {
        groups.sort_by(|&a, &b| {
            let (ra, rb) = (req.task_groups[a].release_s, req.task_groups[b].release_s);
            ra.total_cmp(&rb).then(a.cmp(&b))
        });
    }
}

/// The one-robot sub-request of a robot's groups (in serving order), and the time its
/// first window starts at; with `lead_in`, a stand-in first group of no distance lets
/// the sub-plan charge before the first drive.
fn sub_request(
    req: &FleetRequest,
    ctx: &RobotCtx,
    groups: &[usize],
    lead_in: bool,
) -> (PlanRequest, f64) {
    let first = groups
        .first()
        .map_or(req.horizon_s, |&g| req.task_groups[g].release_s);
    let origin = if lead_in {
        ctx.available_from_s
    } else {
        first.max(ctx.available_from_s)
    };
    let mut releases = Vec::with_capacity(groups.len() + 1);
    if lead_in {
        releases.push(origin);
    }
    for &g in groups {
        let r = req.task_groups[g].release_s.max(origin);
        let r = releases
            .last()
            .map_or(r, |&prev: &f64| r.max(prev + MIN_WINDOW_S));
        releases.push(r);
    }
    let mut sub = ctx.template.clone();
    // The one-robot engine reckons a drive's ΔS as k_v·d: it is given f·d, so that its
    // charges are sized for the factored energy. It then times the drive as f·d/v; the
    // fleet's time line lays it out at d/v, the robot's true drive time.
    let distances = lead_in.then_some(LEAD_IN_DISTANCE_M).into_iter().chain(
        groups
            .iter()
            .map(|&g| req.task_groups[g].distance_m * ctx.energy_factor[g]),
    );
    for (i, d) in distances.enumerate() {
        let end = releases.get(i + 1).copied().unwrap_or(req.horizon_s);
        sub.task_groups.push(TaskGroup {
            id: None,
            distance_m: d,
            window_s: (end - releases[i]).max(MIN_WINDOW_S),
        });
    }
    (sub, origin)
}

/// Whether the robot must charge before its first group to drive it.
pub fn needs_lead_in(ctx: &RobotCtx, groups: &[usize]) -> bool {
    groups
        .first()
        .is_some_and(|&g| !ctx.can_drive_from(ctx.initial_soc(), g))
}

/// The robot's one-robot just-in-time plan of `groups` (in serving order) as items
/// for the time line: the existing engine's per-group plan (docs/model.md §2.1), with
/// its release times mapped back to the fleet's clock. `None` when the engine finds no
/// plan in time.
pub fn solve_robot(
    req: &FleetRequest,
    ctx: &RobotCtx,
    groups: &[usize],
    budget: &Budget,
) -> Option<Vec<Item>> {
    solve_robot_polished(req, ctx, groups, budget, true)
}

/// [`solve_robot`], with the engine's polishing of its plan on the true objective on
/// or off (off: the MILP's plan as it is, several times faster; the moves scored by the
/// engine use it, and re-solve polished what they keep).
pub fn solve_robot_polished(
    req: &FleetRequest,
    ctx: &RobotCtx,
    groups: &[usize],
    budget: &Budget,
    polish: bool,
) -> Option<Vec<Item>> {
    if groups.is_empty() {
        return Some(idle_robot_items(req, ctx));
    }
    let lead_in = needs_lead_in(ctx, groups);
    let (sub, origin) = sub_request(req, ctx, groups, lead_in);
    let opts = MilpOptions {
        life_by_model: false,
        polish,
        ..MilpOptions::default()
    };
    let plan = crate::model::solve_within(&sub, &opts, budget).ok()?;
    let mut items = Vec::with_capacity(2 * groups.len() + 1);
    let offset = usize::from(lead_in);
    // The engine timed a drive of factor f > 1 as f·d/v (see `sub_request`): what it
    // plans after it moves earlier by the (f − 1)·d/v it believed, so that no item
    // waits for a drive longer than the true one (the time line starts an item at the
    // later of its planned start and when it can).
    let mut excess_s = 0.0;
    for (i, e) in plan.schedule.iter().enumerate() {
        if i >= offset {
            let g = groups[i - offset];
            items.push(Item::Drive {
                group: g,
                speed_mps: e.speed_mps,
                planned_start_s: origin + e.start_s - excess_s,
            });
            let f = ctx.energy_factor[g];
            if f > 1.0 {
                excess_s += (f - 1.0) * req.task_groups[g].distance_m / e.speed_mps;
            }
        }
        if let (Some(c), Some(start)) = (e.c_rate, e.charge_start_s) {
            // The engine's C-rates are within [c^L, c_max] up to its rounding; the
            // chargers are booked on the rate itself.
            let c = c.clamp(ctx.template.vehicle.c_rate.min, ctx.c_max);
            items.push(Item::Charge {
                to_soc: e.soc_after_charge,
                c_rate: c,
                planned_start_s: origin + start - excess_s,
            });
        }
    }
    Some(items)
}

/// The items of a robot with no groups: it idles, and charges to S_end,k first where
/// it starts below it (as slowly as the horizon allows, ending at H).
pub fn idle_robot_items(req: &FleetRequest, ctx: &RobotCtx) -> Vec<Item> {
    if !short_of(ctx.initial_soc(), ctx.final_soc()) {
        return Vec::new();
    }
    let q = ctx.final_soc() - ctx.initial_soc();
    let span = req.horizon_s - ctx.available_from_s;
    let c = (3600.0 * q / span).clamp(ctx.template.vehicle.c_rate.min, ctx.c_max);
    let duration = 3600.0 * q / c;
    vec![Item::Charge {
        to_soc: ctx.final_soc(),
        c_rate: c,
        planned_start_s: (req.horizon_s - duration).max(ctx.available_from_s),
    }]
}

/// A robot's segments as schedule rows, one segment a row (a drive, a charge or an idle
/// stretch, the other parts empty), so that a fitted cell reads its SOC path as it reads
/// a plan's (`cells::profile::Path::of`). `initial_soc` is the SOC at 0.
pub fn schedule_of(initial_soc: f64, segs: &[Seg]) -> Vec<ScheduleEntry> {
    let mut soc = initial_soc;
    segs.iter()
        .map(|s| {
            let dur = s.end - s.start;
            let (drive_s, charge_s, idle_s) = match s.kind {
                SegmentKind::Drive => (dur, 0.0, 0.0),
                SegmentKind::Charge => (0.0, dur, 0.0),
                SegmentKind::Idle => (0.0, 0.0, dur),
            };
            let after_tasks = if s.kind == SegmentKind::Drive {
                s.soc1
            } else {
                s.soc0
            };
            let row = ScheduleEntry {
                id: String::new(),
                release_s: s.start,
                start_s: s.start,
                delay_s: 0.0,
                drive_s,
                charge_s,
                charge_start_s: (s.kind == SegmentKind::Charge).then_some(s.start),
                idle_s,
                speed_mps: if s.kind == SegmentKind::Drive {
                    s.rate
                } else {
                    0.0
                },
                c_rate: (s.kind == SegmentKind::Charge).then_some(s.rate),
                soc_start: soc,
                soc_after_tasks: after_tasks,
                soc_after_charge: s.soc1,
            };
            soc = s.soc1;
            row
        })
        .collect()
}
