//! The rule-built comparisons of docs/fleet.md §4.1 and §4.3: the nearest-available
//! dispatcher and the recharge-threshold manager. Both drive at v^U, and book each
//! charge, when the rule creates it, on the usable charger that lets it start soonest
//! (ties: the charger listed first) at c̄_kj.

use super::request::FleetRequest;
use super::result::SegmentKind;
use super::robots::{short_of, RobotCtx};
use super::timeline::{Cursor, Seg};

/// The rules' shared state: every robot's line and every charger's last booked end (at
/// first its `available_from_s`).
struct Fleet<'a> {
    req: &'a FleetRequest,
    ctxs: &'a [RobotCtx],
    lines: Vec<Cursor>,
    charger_end: Vec<f64>,
}

impl<'a> Fleet<'a> {
    fn new(req: &'a FleetRequest, ctxs: &'a [RobotCtx]) -> Self {
        Self {
            req,
            ctxs,
            lines: ctxs
                .iter()
                .map(|c| Cursor::start(c.initial_soc()))
                .collect(),
            charger_end: req.chargers.iter().map(|c| c.available_from_s).collect(),
        }
    }

    /// When robot k is ready: its line's end, not before it is available.
    fn ready(&self, k: usize) -> f64 {
        self.lines[k].t.max(self.ctxs[k].available_from_s)
    }

    /// The charger, start and end of a charge of robot k from `soc` to `to` that
    /// starts no sooner than `ready`.
    fn charge_slot(&self, k: usize, ready: f64, soc: f64, to: f64) -> (usize, f64, f64) {
        let ctx = &self.ctxs[k];
        let mut best = (usize::MAX, f64::INFINITY, 0.0);
        for (j, rate) in ctx.charger_rate.iter().enumerate() {
            let Some(c) = *rate else { continue };
            let start = ready.max(self.charger_end[j]);
            // The first usable charger stands even at an infinite start (times beyond
            // f64, which the result then reports as a failure).
            if start < best.1 || best.0 == usize::MAX {
                best = (j, start, start + 3600.0 * (to - soc) / c);
            }
        }
        best
    }

    /// Books a charge of robot k up to `to`, starting when it is ready.
    fn charge(&mut self, k: usize, to: f64) {
        let ready = self.ready(k);
        let (j, start, end) = self.charge_slot(k, ready, self.lines[k].soc, to);
        self.book(k, j, start, end, to);
    }

    fn book(&mut self, k: usize, j: usize, start: f64, end: f64, to: f64) {
        let Some(c) = self.ctxs[k].charger_rate[j] else {
            unreachable!("charge_slot picks a usable charger")
        };
        let line = &mut self.lines[k];
        line.push(SegmentKind::Idle, start, line.soc, 0, 0.0);
        line.push(SegmentKind::Charge, end, to, j, c);
        self.charger_end[j] = end;
    }

    /// Drives group g with robot k, at v^U, as soon as it may.
    fn drive(&mut self, k: usize, g: usize) {
        let start = self.ready(k).max(self.req.task_groups[g].release_s);
        let v = self.ctxs[k].template.vehicle.speed_mps.max;
        let end = start + self.req.task_groups[g].distance_m / v;
        let line = &mut self.lines[k];
        line.push(SegmentKind::Idle, start, line.soc, 0, 0.0);
        let soc = line.soc - self.ctxs[k].ds[g];
        line.push(SegmentKind::Drive, end, soc, g, v);
    }

    /// The allowed robot with the earliest of `start_of`'s starts (ties: the higher
    /// SOC, then the robot listed first).
    fn pick(&self, g: usize, start_of: impl Fn(usize) -> f64) -> usize {
        let mut best: Option<(usize, f64)> = None;
        for k in (0..self.ctxs.len()).filter(|&k| self.ctxs[k].allowed[g]) {
            let s = start_of(k);
            let better = match best {
                None => true,
                Some((b, bs)) => s < bs || (s == bs && self.lines[k].soc > self.lines[b].soc),
            };
            if better {
                best = Some((k, s));
            }
        }
        // Validation refuses a group no robot may serve by the rule `allowed` is made
        // of (FleetRobot::may_serve), so a valid request leaves none without one.
        best.map(|b| b.0)
            .unwrap_or_else(|| unreachable!("validation leaves every group an allowed robot"))
    }

    /// Every robot's line, each ending no sooner than the horizon.
    fn finish(self) -> Vec<Vec<Seg>> {
        let h = self.req.horizon_s;
        self.lines
            .into_iter()
            .map(|mut l| {
                l.push(SegmentKind::Idle, h, l.soc, 0, 0.0);
                l.segs
            })
            .collect()
    }
}

/// The groups in release order (ties: by id).
fn release_order(req: &FleetRequest) -> Vec<usize> {
    let mut order: Vec<usize> = (0..req.task_groups.len()).collect();
    order.sort_by(|&a, &b| {
        let (ga, gb) = (&req.task_groups[a], &req.task_groups[b]);
        ga.release_s
            .total_cmp(&gb.release_s)
            .then_with(|| ga.id.cmp(&gb.id))
    });
    order
}

/// §4.1, the nearest-available dispatcher: each robot charges to S_b,k before any
/// group where it starts below it, every group goes to the allowed robot that can
/// start it earliest, and every drive is followed by a charge back to S_b,k (none
/// where the robot is still at or above it: it started above it).
pub fn dispatcher(req: &FleetRequest, ctxs: &[RobotCtx]) -> Vec<Vec<Seg>> {
    let targets: Vec<f64> = ctxs
        .iter()
        .map(|c| {
            let v = &c.template.vehicle;
            let longest = (0..req.task_groups.len())
                .filter(|&g| c.allowed[g])
                .map(|g| c.ds[g])
                .fold(0.0, f64::max);
            let wanted = req
                .baseline
                .target_soc
                .max(v.reserve_soc + longest)
                .max(c.final_soc());
            wanted.min(v.max_soc)
        })
        .collect();
    let mut fleet = Fleet::new(req, ctxs);
    for (k, &target) in targets.iter().enumerate() {
        if short_of(fleet.lines[k].soc, target) {
            fleet.charge(k, target);
        }
    }
    for g in release_order(req) {
        let release = req.task_groups[g].release_s;
        let k = fleet.pick(g, |k| fleet.ready(k).max(release));
        fleet.drive(k, g);
        // A robot that started above S_b,k may still be above it.
        if short_of(fleet.lines[k].soc, targets[k]) {
            fleet.charge(k, targets[k]);
        }
    }
    fleet.finish()
}

/// §4.3, the recharge-threshold manager: the dispatcher's assignment rule, but a robot
/// charges only when a group would take it below its reserve, then to
/// min(S_max, max(recharge_soc, S_min + ΔS)) before that group; after the last group
/// a robot below S_end,k charges to it.
pub fn threshold(req: &FleetRequest, ctxs: &[RobotCtx]) -> Vec<Vec<Seg>> {
    let mut fleet = Fleet::new(req, ctxs);
    let recharge_to = |k: usize, g: usize| {
        let v = &ctxs[k].template.vehicle;
        let wanted = req.baseline.recharge_soc.unwrap_or(v.max_soc);
        wanted.max(v.reserve_soc + ctxs[k].ds[g]).min(v.max_soc)
    };
    let needs_charge = |f: &Fleet, k: usize, g: usize| !ctxs[k].can_drive_from(f.lines[k].soc, g);
    for g in release_order(req) {
        let release = req.task_groups[g].release_s;
        let start_of = |k: usize| {
            let ready = fleet.ready(k);
            if needs_charge(&fleet, k, g) {
                let (_, _, end) =
                    fleet.charge_slot(k, ready, fleet.lines[k].soc, recharge_to(k, g));
                end.max(release)
            } else {
                ready.max(release)
            }
        };
        let k = fleet.pick(g, start_of);
        if needs_charge(&fleet, k, g) {
            fleet.charge(k, recharge_to(k, g));
        }
        fleet.drive(k, g);
    }
    for (k, ctx) in ctxs.iter().enumerate() {
        if short_of(fleet.lines[k].soc, ctx.final_soc()) {
            fleet.charge(k, ctx.final_soc());
        }
    }
    fleet.finish()
}
