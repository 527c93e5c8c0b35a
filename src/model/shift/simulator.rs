//! The shift simulator (docs/fleet.md §9): a shift run in simulated time against noisy energy,
//! with no broker and no waiting, under each policy on the same world.
//!
//! Every 30 s of simulated time the robots send their true state. The world moves in
//! those steps: robots act in the order of the moment they are free, each taking the next
//! drive or charge of the shift's time line it has not done (not before its planned
//! start; a charger taken by another robot is waited for), so no action starts after the
//! step in which a revision reads the state. A drive takes its planned time and its ΔS
//! times the pair's energy factor ([`energy_factors`]); a charge runs at its C-rate until
//! the robot reaches its `soc_end` or the charge's planned length has passed, whichever
//! comes first (the `stopCharging` of docs/fleet.md §10). Before a drive, a robot whose true SOC less
//! the model's ΔS is below its reserve first charges at the charger that can start it
//! soonest, at c̄_kj, to S_min + ΔS (an emergency charge).
//!
//! Policies: `replan` (the machinery of docs/fleet.md §9, every trigger, fed the true
//! states), `static` (the same with `groups_added` as its only trigger, and blind to the
//! batteries: its revisions read the SOC its time line expects), both solved as the
//! service solves a shift's fleet plan (the engine on the revision's warm-started
//! request), `dispatcher` and `threshold` (docs/fleet.md §4's rules, applied at each
//! `groups_added` revision to what is left), and `hindsight` (one fleet plan at 0 of
//! every group, the engine given every energy factor). A robot's
//! guard before a drive reckons with the ΔS its plans are made with: the model's, or
//! under `hindsight` the true one.
//!
//! The fleet solves are work-limited ([`SIM_MAX_MOVES`] moves, no wall-time deadline),
//! so that a run is the same on every machine. The paths are costed in `report.rs`.

use std::collections::{HashMap, HashSet};
use std::time::Instant;

use super::report::{finish, seg, Policy, PolicyReport, SimulationReport, TruePath};
use super::revise::{revise, LiveRobot};
use super::timeline::ShiftTimeline;
use super::triggers::{Event, Triggers};
use super::world::{energy_factors, Scenario};
use super::ReplanSettings;
use crate::model::fleet::cost::Costed;
use crate::model::fleet::engine::EngineOptions;
use crate::model::fleet::items::Seg;
use crate::model::fleet::robots::RobotCtx;
use crate::model::fleet::{
    rules, solve_fleet_with, FleetRequest, FleetSchedule, Segment, SegmentKind,
};
use crate::model::types::StoppedBy;

/// How often the robots send their state, in simulated s (VDA 5050: at least every 30 s).
pub const STATE_EVERY_S: f64 = 30.0;

/// The work limit of every fleet solve of the simulator, in moves
/// ([`EngineOptions::max_moves`]).
pub const SIM_MAX_MOVES: u64 = 200_000;

/// The time limit the one-robot MILPs of a simulated solve are left, in s: a safety net
/// far above what they take (they end by their gap, HiGHS on one thread).
const SIM_MILP_TIME_LIMIT_S: f64 = 3600.0;

/// Runs `scenario` under every policy on the world of `seed`.
pub fn simulate_shift(scenario: &Scenario, seed: u64) -> SimulationReport {
    simulate_policies(scenario, seed, &Policy::ALL)
}

/// Runs `scenario` under `policies` (none: every one) on the world of `seed`.
pub fn simulate_policies(scenario: &Scenario, seed: u64, policies: &[Policy]) -> SimulationReport {
    let factors = world_of(scenario, seed);
    let chosen = if policies.is_empty() {
        &Policy::ALL[..]
    } else {
        policies
    };
    let policies = chosen
        .iter()
        .map(|&p| {
            let report = Run::new(scenario, &factors, scenario.replan, p).run();
            (p.name().to_string(), report)
        })
        .collect();
    SimulationReport { seed, policies }
}

/// Runs `scenario` under `policy` alone on the world of `seed`: its part of
/// [`simulate_shift`].
pub fn simulate_policy(scenario: &Scenario, seed: u64, policy: Policy) -> PolicyReport {
    let factors = world_of(scenario, seed);
    Run::new(scenario, &factors, scenario.replan, policy).run()
}

/// The energy factors of `scenario`'s world of `seed`.
fn world_of(scenario: &Scenario, seed: u64) -> Vec<Vec<f64>> {
    let req = &scenario.request;
    energy_factors(
        seed,
        req.task_groups.len(),
        req.robots.len(),
        scenario.energy_sigma,
    )
}

/// A robot of the world.
struct Robot {
    soc: f64,
    /// When its current action ends.
    free_s: f64,
    /// The planned start of the last item it did.
    cursor_s: f64,
    /// Its true path.
    line: Vec<Seg>,
}

/// One policy's run.
struct Run<'a> {
    scenario: &'a Scenario,
    req: &'a FleetRequest,
    factors: &'a [Vec<f64>],
    settings: ReplanSettings,
    policy: Policy,
    ctxs: Vec<RobotCtx>,
    group_index: HashMap<String, usize>,
    known: Vec<bool>,
    driven: HashSet<usize>,
    robots: Vec<Robot>,
    charger_free: Vec<f64>,
    timeline: ShiftTimeline,
    triggers: Triggers,
    report: PolicyReport,
}

impl<'a> Run<'a> {
    fn new(
        scenario: &'a Scenario,
        factors: &'a [Vec<f64>],
        settings: ReplanSettings,
        policy: Policy,
    ) -> Run<'a> {
        let req = &scenario.request;
        let h = req.horizon_s;
        Run {
            scenario,
            req,
            factors,
            settings,
            policy,
            ctxs: RobotCtx::all(req),
            group_index: req
                .task_groups
                .iter()
                .enumerate()
                .map(|(g, x)| (x.id.clone().unwrap_or_default(), g))
                .collect(),
            // Hindsight knows every group at 0.
            known: (scenario.known_at_s.iter())
                .map(|&k| k <= 0.0 || policy == Policy::Hindsight)
                .collect(),
            driven: HashSet::new(),
            robots: req
                .robots
                .iter()
                .map(|r| Robot {
                    soc: r.vehicle.initial_soc,
                    free_s: 0.0,
                    cursor_s: f64::NEG_INFINITY,
                    line: Vec::new(),
                })
                .collect(),
            charger_free: req.chargers.iter().map(|c| c.available_from_s).collect(),
            timeline: ShiftTimeline::idle(req),
            triggers: Triggers::new(settings, h, 0.0),
            report: PolicyReport::empty(),
        }
    }

    fn run(mut self) -> PolicyReport {
        let h = self.req.horizon_s;
        self.revision(0.0, 0.0);
        let mut now = 0.0;
        // A shift runs to its horizon, then until its robots are done (at most 2H).
        while now < 2.0 * h {
            let next = now + STATE_EVERY_S;
            self.advance(next);
            now = next;
            self.hear(now);
            if self.triggers.due(now).is_some() {
                self.revision(now, self.settings.lead_s);
            }
            if now >= h && self.done() {
                break;
            }
        }
        let paths = (self.robots.into_iter())
            .map(|r| TruePath {
                line: r.line,
                soc: r.soc,
                free_s: r.free_s,
            })
            .collect();
        finish(self.req, paths, &self.driven, now, self.report)
    }

    /// What the shift hears at `now`: groups that became known, and (under `replan`)
    /// the robots' states.
    fn hear(&mut self, now: f64) {
        let newly: Vec<usize> = (0..self.known.len())
            .filter(|&g| !self.known[g] && self.scenario.known_at_s[g] <= now)
            .collect();
        let mut added = Vec::with_capacity(newly.len());
        for g in newly {
            self.known[g] = true;
            added.push(self.req.task_groups[g].id.clone().unwrap_or_default());
        }
        if !added.is_empty() {
            self.triggers
                .hear(&self.timeline, Event::GroupsAdded { groups: added });
        }
        if self.policy == Policy::Replan {
            for k in 0..self.robots.len() {
                let event = Event::State {
                    robot: self.req.robots[k].id.clone(),
                    observed_s: now,
                    soc: self.soc_at(k, now),
                };
                self.triggers.hear(&self.timeline, event);
            }
        }
    }

    /// The SOC a revision at `at_s` reads of robot `k`: its true SOC, except under
    /// `static`, which hears of new groups and not of the batteries: it reads the SOC its
    /// own time line expects (docs/fleet.md §9).
    fn read_soc(&self, k: usize, at_s: f64) -> f64 {
        let expected = match self.policy {
            Policy::Static => self.timeline.soc_at(&self.req.robots[k].id, at_s),
            _ => None,
        };
        expected.unwrap_or_else(|| self.soc_at(k, at_s))
    }

    /// The true SOC of robot `k` at `at_s`.
    fn soc_at(&self, k: usize, at_s: f64) -> f64 {
        let r = &self.robots[k];
        match r.line.iter().find(|s| at_s < s.end) {
            Some(s) if s.end > s.start && at_s > s.start => {
                s.soc0 + (at_s - s.start) / (s.end - s.start) * (s.soc1 - s.soc0)
            }
            Some(s) => s.soc0,
            None => r.soc,
        }
    }

    /// A revision at `t` with `lead_s`: the shift as known, the true states, the
    /// policy's planner; the time line merged.
    fn revision(&mut self, t: f64, lead_s: f64) {
        let mut shift = self.req.clone();
        shift.task_groups = (self.req.task_groups.iter().zip(&self.known))
            .filter(|(_, &k)| k)
            .map(|(g, _)| g.clone())
            .collect();
        let live: Vec<LiveRobot> = (0..self.robots.len())
            .map(|k| LiveRobot {
                id: self.req.robots[k].id.clone(),
                usable: true,
                soc: self.read_soc(k, t),
                observed_s: t,
            })
            .collect();
        let rev = revise(&shift, &self.timeline, &live, t, lead_s);
        let started = Instant::now();
        let plan = match &rev.request {
            None => Ok(None),
            Some(r) => r.clone().normalized().map(|r| Some(self.plan(r))),
        };
        self.report.planner_ms += started.elapsed().as_secs_f64() * 1e3;
        self.report.revisions += 1;
        match plan {
            Ok(plan) => self.timeline = rev.merged(plan.as_ref()).0,
            Err(_) => self.report.failed_revisions += 1,
        }
        self.triggers.finished();
    }

    /// The policy's plan of a revision's request: the fleet engine's, work-limited
    /// (under `hindsight` with every pair's energy factor), or a rule's.
    fn plan(&mut self, mut req: FleetRequest) -> FleetSchedule {
        let rule = match self.policy {
            Policy::Replan | Policy::Static | Policy::Hindsight => {
                req.solver.time_limit_s = SIM_MILP_TIME_LIMIT_S;
                let opts = EngineOptions {
                    energy_factors: (self.policy == Policy::Hindsight)
                        .then(|| self.factors_of(&req)),
                    max_moves: Some(SIM_MAX_MOVES),
                };
                let (result, moves) = solve_fleet_with(&req, &opts);
                self.report.planner_moves += moves;
                if result.solver.stopped_by == StoppedBy::TimeLimit {
                    self.report.work_limited_solves += 1;
                }
                return result.plan;
            }
            Policy::Dispatcher => rules::dispatcher,
            Policy::Threshold => rules::threshold,
        };
        let mut ctxs = RobotCtx::all(&req);
        let lines = rule(&req, &ctxs);
        RobotCtx::attach_judges(&req, &mut ctxs, &lines);
        Costed::new(&req, &ctxs, lines).schedule(&req, &ctxs)
    }

    /// The world's energy factors of a revision's request, `[g][k]` in its order (its
    /// groups and robots found by id in the shift's).
    fn factors_of(&self, req: &FleetRequest) -> Vec<Vec<f64>> {
        let robot: HashMap<&str, usize> = (self.req.robots.iter().enumerate())
            .map(|(k, r)| (r.id.as_str(), k))
            .collect();
        (req.task_groups.iter())
            .map(|g| {
                let g = self.group_index[g.id.as_deref().unwrap_or_default()];
                (req.robots.iter())
                    .map(|r| self.factors[g][robot[r.id.as_str()]])
                    .collect()
            })
            .collect()
    }

    /// The ΔS robot `k`'s guard reckons group `g` with before driving it: the model's,
    /// or under `hindsight`, whose plan knows them, the true one.
    fn guard_ds(&self, k: usize, g: usize) -> f64 {
        let ds = self.ctxs[k].ds[g];
        match self.policy {
            Policy::Hindsight => ds * self.factors[g][k],
            _ => ds,
        }
    }

    /// Whether every robot is past every item of its line.
    fn done(&self) -> bool {
        (0..self.robots.len()).all(|k| self.next_item(k).is_none())
    }

    /// Robot `k`'s next drive or charge of the time line that it has not done.
    fn next_item(&self, k: usize) -> Option<&Segment> {
        let cursor = self.robots[k].cursor_s;
        self.timeline.robots[k].segments.iter().find(|s| {
            s.start_s > cursor
                && match s.kind {
                    SegmentKind::Idle => false,
                    SegmentKind::Charge => true,
                    SegmentKind::Drive => s
                        .group
                        .as_ref()
                        .and_then(|g| self.group_index.get(g))
                        .is_some_and(|g| !self.driven.contains(g)),
                }
        })
    }

    /// Moves the world to `until`: robots act in the order their next actions start
    /// (ties: the robot listed first), so that chargers are booked in time order.
    fn advance(&mut self, until: f64) {
        while let Some(k) = (0..self.robots.len())
            .filter(|&k| self.robots[k].free_s < until)
            .map(|k| (k, self.next_begin(k)))
            .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
            .map(|(k, _)| k)
        {
            self.act(k, until);
        }
    }

    /// When robot `k`'s next action would start.
    fn next_begin(&self, k: usize) -> f64 {
        let tau = self.robots[k].free_s;
        match self.next_item(k) {
            None => tau,
            Some(item) if item.kind == SegmentKind::Charge => tau
                .max(item.start_s)
                .max(self.charger_free[self.charger_of(item.charger.as_deref())]),
            Some(item) => tau.max(item.start_s),
        }
    }

    /// Robot `k` does its next thing, or waits to `until`.
    fn act(&mut self, k: usize, until: f64) {
        let tau = self.robots[k].free_s;
        let Some(item) = self.next_item(k).cloned() else {
            return self.wait(k, until);
        };
        let begin = tau.max(item.start_s);
        match item.kind {
            SegmentKind::Drive => {
                let g = self.group_index[item.group.as_deref().unwrap_or_default()];
                let ds = self.guard_ds(k, g);
                let reserve = self.req.robots[k].vehicle.reserve_soc;
                if self.robots[k].soc - ds < reserve - 1e-12 {
                    return self.emergency(k, ds, until);
                }
                if begin >= until {
                    return self.wait(k, until);
                }
                let soc = self.robots[k].soc;
                let to = soc - self.ctxs[k].ds[g] * self.factors[g][k];
                let speed = item.speed_mps.unwrap_or(1.0);
                self.push(
                    k,
                    begin,
                    item.end_s - item.start_s,
                    to,
                    SegmentKind::Drive,
                    g,
                    speed,
                );
                self.driven.insert(g);
                self.robots[k].cursor_s = item.start_s;
            }
            SegmentKind::Charge => {
                let j = self.charger_of(item.charger.as_deref());
                let begin = begin.max(self.charger_free[j]);
                let (soc, rate) = (self.robots[k].soc, item.c_rate.unwrap_or(1.0));
                if soc >= item.soc_end - 1e-12 {
                    self.robots[k].cursor_s = item.start_s;
                    return;
                }
                if begin >= until {
                    return self.wait(k, until);
                }
                let length = (item.end_s - item.start_s).min(3600.0 * (item.soc_end - soc) / rate);
                let to = soc + rate * length / 3600.0;
                self.push(k, begin, length, to, SegmentKind::Charge, j, rate);
                self.charger_free[j] = begin + length;
                self.robots[k].cursor_s = item.start_s;
            }
            SegmentKind::Idle => self.wait(k, until),
        }
    }

    fn charger_of(&self, id: Option<&str>) -> usize {
        self.req
            .chargers
            .iter()
            .position(|c| Some(c.id.as_str()) == id)
            .unwrap_or(0)
    }

    /// Robot `k` idles to `until`.
    fn wait(&mut self, k: usize, until: f64) {
        let r = &mut self.robots[k];
        let soc = r.soc;
        r.line
            .push(seg(SegmentKind::Idle, r.free_s, until, soc, soc, 0, 0.0));
        r.free_s = until;
    }

    /// Robot `k` does `kind` from `begin` for `length` s, ending at `to`; it idles before.
    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        k: usize,
        begin: f64,
        length: f64,
        to: f64,
        kind: SegmentKind,
        what: usize,
        rate: f64,
    ) {
        let r = &mut self.robots[k];
        if begin > r.free_s {
            r.line.push(seg(
                SegmentKind::Idle,
                r.free_s,
                begin,
                r.soc,
                r.soc,
                0,
                0.0,
            ));
        }
        r.line
            .push(seg(kind, begin, begin + length, r.soc, to, what, rate));
        r.soc = to;
        r.free_s = begin + length;
    }

    /// Robot `k`'s emergency charge before a drive of model ΔS `ds`: at the charger that
    /// can start it soonest (ties: the first listed), at c̄_kj, to S_min + ΔS.
    fn emergency(&mut self, k: usize, ds: f64, until: f64) {
        let tau = self.robots[k].free_s;
        let v = &self.req.robots[k].vehicle;
        let to = (v.reserve_soc + ds).min(v.max_soc);
        let best = (self.ctxs[k].charger_rate.iter().enumerate())
            .filter_map(|(j, r)| r.map(|r| (j, r, tau.max(self.charger_free[j]))))
            .min_by(|a, b| a.2.total_cmp(&b.2));
        let Some((j, rate, begin)) = best else {
            return self.wait(k, until);
        };
        if begin >= until {
            return self.wait(k, until);
        }
        let length = 3600.0 * (to - self.robots[k].soc).max(0.0) / rate;
        self.push(k, begin, length, to, SegmentKind::Charge, j, rate);
        self.charger_free[j] = begin + length;
        self.report.emergency_charges += 1;
    }
}
