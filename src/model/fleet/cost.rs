//! The exact cost of a fleet plan (docs/fleet.md §3): each robot costed by the
//! one-robot model on its own segments, and the fleet's objective over them.

use super::request::FleetRequest;
use super::result::{
    ChargerSession, ChargerUse, FleetEstimate, FleetObjectiveBreakdown, FleetSavings,
    FleetSchedule, GroupAssignment, RobotCoefficients, RobotPlan, Segment, SegmentKind,
};
use super::robots::{schedule_of, RobotCtx};
use super::timeline::Seg;
use crate::model::aim::{HorizonFade, LifeAim};
use crate::model::cells::Judge;
use crate::model::degradation::MAX_LIFE_DAYS;
use crate::model::rainflow;
use crate::model::scoring::{cell_life_objective, lives_by_model, short_note};
use crate::model::types::{Aim, CalendarForm, Estimate, ModelLife, ObjectiveBreakdown};

/// One robot's exact cost.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotCost {
    /// Its objective terms under the aim (docs/fleet.md §3: J_k's parts under `life`);
    /// `delay_ah` counts its groups' delays and its overrun.
    pub objective: ObjectiveBreakdown,
    /// Its estimate over [0, H_k].
    pub estimate: Estimate,
    /// ΔQ_k = the horizon's charge + calendar terms, in Ah (the balance term's, under
    /// either aim).
    pub horizon_fade_ah: f64,
}

impl RobotCost {
    /// ΔQ_k = the horizon's charge + calendar terms, in Ah.
    pub fn fade_ah(&self) -> f64 {
        self.horizon_fade_ah
    }
}

/// The exact cost of one robot's segments (docs/fleet.md §3), under the robot's model:
/// the paper's physics, or its fitted cell (docs/model.md §3.4–3.5).
pub fn robot_cost(req: &FleetRequest, ctx: &RobotCtx, segs: &[Seg]) -> RobotCost {
    cost_of(req, ctx, segs, true)
}

/// [`robot_cost`] without the life projection of the paper's physics
/// (`estimate.projected_life_days` is NaN there): the searches' score of a move. The
/// projection (a bisection of 200 steps) enters no term of the objective, and was most
/// of a lean plan's cost. A robot under a fitted cell is scored in full: its life is J_k's.
pub fn robot_score(req: &FleetRequest, ctx: &RobotCtx, segs: &[Seg]) -> RobotCost {
    cost_of(req, ctx, segs, false)
}

/// [`robot_score`] under the paper's physics whatever the robot's model: a cheap
/// stand-in where a search ranks many candidates of one robot (its serving orders) and
/// costs the best exactly.
pub fn paper_score(req: &FleetRequest, ctx: &RobotCtx, segs: &[Seg]) -> RobotCost {
    paper_cost(req, ctx, segs, false)
}

fn cost_of(req: &FleetRequest, ctx: &RobotCtx, segs: &[Seg], life: bool) -> RobotCost {
    let paper = paper_cost(req, ctx, segs, life);
    match &ctx.judge {
        None => paper,
        Some(j) => cell_cost(req, ctx, j, segs, paper.estimate.total_delay_s),
    }
}

/// The cost of a robot's segments under its fitted cell `judge`: one horizon's fade
/// [0, H_k] from the battery's state, exactly (the block of docs/model.md §3.4), and
/// under `aim: life` J_k from the cell's uncapped life; `delay_s` its delay and overrun.
fn cell_cost(
    req: &FleetRequest,
    ctx: &RobotCtx,
    judge: &Judge,
    segs: &[Seg],
    delay_s: f64,
) -> RobotCost {
    let phys = &ctx.phys;
    let schedule = schedule_of(ctx.initial_soc(), segs);
    let h_k = segs.last().map_or(req.horizon_s, |s| s.end);
    let (days, split) = judge.life_and_horizon_fade(&schedule);
    let (cycle_ah, calendar_ah) = (split.cycling * phys.c_nom, split.calendar * phys.c_nom);
    let delay_ah = phys.delay_ah_per_s * delay_s;
    let objective = match req.objective.aim {
        Aim::Horizon => ObjectiveBreakdown {
            charge_ah: cycle_ah,
            calendar_ah,
            delay_ah,
            total_ah: cycle_ah + calendar_ah + delay_ah,
        },
        Aim::Life => cell_life_objective(&LifeAim::new(phys), days, h_k, &split, delay_ah).0,
    };
    let total_fade_ah = cycle_ah + calendar_ah;
    RobotCost {
        objective,
        horizon_fade_ah: total_fade_ah,
        estimate: Estimate {
            cycle_fade_ah: cycle_ah,
            calendar_fade_ah: calendar_ah,
            total_fade_ah,
            total_fade_pct: 100.0 * total_fade_ah / phys.c_nom,
            total_delay_s: delay_s,
            projected_life_days: days.min(MAX_LIFE_DAYS),
        },
    }
}

/// The cost of a robot's segments under the paper's physics (docs/fleet.md §3).
fn paper_cost(req: &FleetRequest, ctx: &RobotCtx, segs: &[Seg], life: bool) -> RobotCost {
    // The searches cost tens of thousands of lines: the path and the rainflow count's
    // buffers are kept from one call to the next, one set a thread.
    thread_local! {
        static BUFFERS: std::cell::RefCell<(Vec<f64>, rainflow::Scratch)> = Default::default();
    }
    BUFFERS.with_borrow_mut(|(path, scratch)| paper_cost_in(req, ctx, segs, life, path, scratch))
}

/// [`paper_cost`] with its buffers.
fn paper_cost_in(
    req: &FleetRequest,
    ctx: &RobotCtx,
    segs: &[Seg],
    life: bool,
    path: &mut Vec<f64>,
    scratch: &mut rainflow::Scratch,
) -> RobotCost {
    let phys = &ctx.phys;
    path.clear();
    path.push(ctx.initial_soc());
    let (mut integral, mut idle_cal, mut delay) = (0.0, 0.0, 0.0);
    let (mut weighted, mut charged) = (0.0, 0.0);
    for s in segs {
        let dur = s.end - s.start;
        integral += dur * 0.5 * (s.soc0 + s.soc1);
        match s.kind {
            SegmentKind::Idle => idle_cal += (phys.a_s + phys.b_s * s.soc0) * dur,
            SegmentKind::Drive => {
                path.push(s.soc1);
                delay += s.start - req.task_groups[s.what].release_s;
            }
            SegmentKind::Charge => {
                path.push(s.soc1);
                let q = s.soc1 - s.soc0;
                weighted += q * phys.c_rate_factor(s.rate);
                charged += q;
            }
        }
    }
    let h_k = segs.last().map_or(req.horizon_s, |s| s.end);
    let overrun = (h_k - req.horizon_s).max(0.0);
    let mut at_1c = 0.0;
    rainflow::closed_cycles_with(path, scratch, |c| at_1c += phys.cycle_fade_ah(&c));
    let f_bar = if charged > 0.0 {
        weighted / charged
    } else {
        1.0
    };
    let charge_ah = at_1c * f_bar;
    let calendar_ah = match req.objective.calendar_aging {
        CalendarForm::WholeHorizon => phys.a_s * h_k + phys.b_s * integral,
        CalendarForm::IdleOnly => idle_cal,
    };
    let delay_ah = phys.delay_ah_per_s * (delay + overrun);
    let calendar_fade_ah = phys.calendar_fade_ah(phys.u0, integral, h_k);
    let total_fade_ah = charge_ah + calendar_fade_ah;
    let objective = match req.objective.aim {
        Aim::Horizon => ObjectiveBreakdown {
            charge_ah,
            calendar_ah,
            delay_ah,
            total_ah: charge_ah + calendar_ah + delay_ah,
        },
        // J_k: the repeats of [0, H_k] to the robot's end of life, its calendar aging
        // over the whole of it (docs/model.md §3.5).
        Aim::Life => {
            let h = HorizonFade {
                cycle_ah: charge_ah,
                calendar_ah: phys.a_s * h_k + phys.b_s * integral,
            };
            LifeAim::new(phys).breakdown(h, delay_ah).0
        }
    };
    RobotCost {
        objective,
        horizon_fade_ah: charge_ah + calendar_ah,
        estimate: Estimate {
            cycle_fade_ah: charge_ah,
            calendar_fade_ah,
            total_fade_ah,
            total_fade_pct: 100.0 * total_fade_ah / phys.c_nom,
            total_delay_s: delay + overrun,
            projected_life_days: if life {
                phys.projected_life_days(h_k, integral, charge_ah)
            } else {
                f64::NAN
            },
        },
    }
}

/// Whether `new` is below `old` by more than rounding (10⁻¹² relative): the one
/// "lower" by which every search of the fleet engine keeps a move.
pub fn improves(new: f64, old: f64) -> bool {
    new < old - 1e-12 * old.abs()
}

/// The fleet's objective of robots' costs (docs/fleet.md §3), with the balance term
/// μ·C̄·[max_k (Q_0,k + ΔQ_k)/C_k − max_k Q_0,k/C_k].
pub fn fleet_objective(ctxs: &[RobotCtx], mu: f64, costs: &[RobotCost]) -> FleetObjectiveBreakdown {
    let sum = |f: fn(&RobotCost) -> f64| costs.iter().map(f).sum::<f64>();
    let charge_ah = sum(|c| c.objective.charge_ah);
    let calendar_ah = sum(|c| c.objective.calendar_ah);
    let delay_ah = sum(|c| c.objective.delay_ah);
    let balance_ah = if mu > 0.0 {
        let mean_c = ctxs.iter().map(|c| c.phys.c_nom).sum::<f64>() / ctxs.len() as f64;
        let worst = |extra: &dyn Fn(usize) -> f64| {
            ctxs.iter()
                .enumerate()
                .map(|(k, c)| (c.phys.q0_ah + extra(k)) / c.phys.c_nom)
                .fold(f64::NEG_INFINITY, f64::max)
        };
        mu * mean_c * (worst(&|k| costs[k].fade_ah()) - worst(&|_| 0.0))
    } else {
        0.0
    };
    FleetObjectiveBreakdown {
        charge_ah,
        calendar_ah,
        delay_ah,
        balance_ah,
        total_ah: charge_ah + calendar_ah + delay_ah + balance_ah,
    }
}

/// A laid-out fleet plan, costed: each robot's segments and cost.
#[derive(Debug, Clone)]
pub struct Costed {
    /// Each robot's segments.
    pub lines: Vec<Vec<Seg>>,
    /// Each robot's cost.
    pub costs: Vec<RobotCost>,
    /// The fleet's objective.
    pub objective: FleetObjectiveBreakdown,
}

impl Costed {
    /// Costs laid-out lines.
    pub fn new(req: &FleetRequest, ctxs: &[RobotCtx], lines: Vec<Vec<Seg>>) -> Self {
        Self::costed_by(req, ctxs, lines, robot_cost)
    }

    /// Scores laid-out lines by [`robot_score`]: the objective of [`Self::new`], no life
    /// projection. The searches' trials; [`Self::new`] costs the plan they keep.
    pub fn scored(req: &FleetRequest, ctxs: &[RobotCtx], lines: Vec<Vec<Seg>>) -> Self {
        Self::costed_by(req, ctxs, lines, robot_score)
    }

    fn costed_by(
        req: &FleetRequest,
        ctxs: &[RobotCtx],
        lines: Vec<Vec<Seg>>,
        cost: fn(&FleetRequest, &RobotCtx, &[Seg]) -> RobotCost,
    ) -> Self {
        let costs: Vec<RobotCost> = lines
            .iter()
            .zip(ctxs)
            .map(|(l, c)| cost(req, c, l))
            .collect();
        let objective = fleet_objective(ctxs, req.objective.balance_weight, &costs);
        Self {
            lines,
            costs,
            objective,
        }
    }

    /// The fleet's total objective, in Ah.
    pub fn total_ah(&self) -> f64 {
        self.objective.total_ah
    }

    /// Σ delays + overruns of its robots, in s: what the lower bound's delay part is
    /// aimed at (docs/fleet.md §6, "Lower bound").
    pub fn delay_s(&self) -> f64 {
        self.costs.iter().map(|c| c.estimate.total_delay_s).sum()
    }

    /// The result's view of it; `charger_name` names the charger of each charge (the
    /// request's ids, or the private chargers of a charger-unaware plan).
    pub fn schedule(&self, req: &FleetRequest, ctxs: &[RobotCtx]) -> FleetSchedule {
        let robots = self.robot_plans(req, ctxs);
        let mut groups: Vec<Option<GroupAssignment>> = vec![None; req.task_groups.len()];
        let mut chargers: Vec<ChargerUse> = req
            .chargers
            .iter()
            .map(|c| ChargerUse {
                id: c.id.clone(),
                sessions: Vec::new(),
            })
            .collect();
        for (k, line) in self.lines.iter().enumerate() {
            for s in line {
                match s.kind {
                    SegmentKind::Drive => {
                        groups[s.what] = Some(GroupAssignment {
                            id: group_id(req, s.what),
                            robot: ctxs[k].id.clone(),
                            start_s: s.start,
                            delay_s: s.start - req.task_groups[s.what].release_s,
                        })
                    }
                    SegmentKind::Charge => chargers[s.what].sessions.push(ChargerSession {
                        robot: ctxs[k].id.clone(),
                        start_s: s.start,
                        end_s: s.end,
                    }),
                    SegmentKind::Idle => {}
                }
            }
        }
        for c in &mut chargers {
            c.sessions.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
        }
        let fades: Vec<f64> = self
            .costs
            .iter()
            .map(|c| c.estimate.total_fade_ah)
            .collect();
        FleetSchedule {
            objective: self.objective,
            estimate: FleetEstimate {
                total_fade_ah: fades.iter().sum(),
                max_fade_ah: fades.iter().cloned().fold(0.0, f64::max),
                total_delay_s: self.costs.iter().map(|c| c.estimate.total_delay_s).sum(),
                shortest_life_days: self
                    .costs
                    .iter()
                    .map(|c| c.estimate.projected_life_days)
                    .fold(f64::INFINITY, f64::min),
            },
            groups: groups.into_iter().flatten().collect(),
            robots,
            chargers,
        }
    }

    /// Each robot's plan, as the result shows it.
    pub fn robot_plans(&self, req: &FleetRequest, ctxs: &[RobotCtx]) -> Vec<RobotPlan> {
        self.lines
            .iter()
            .zip(&self.costs)
            .zip(ctxs)
            .map(|((line, cost), ctx)| RobotPlan {
                id: ctx.id.clone(),
                groups: line
                    .iter()
                    .filter(|s| s.kind == SegmentKind::Drive)
                    .map(|s| group_id(req, s.what))
                    .collect(),
                segments: line.iter().map(|s| segment(req, s)).collect(),
                objective: cost.objective.clone(),
                estimate: cost.estimate.clone(),
                coefficients: RobotCoefficients {
                    calendar_ah_per_h: ctx.phys.a_s * 3600.0,
                    calendar_ah_per_soc_h: ctx.phys.b_s * 3600.0,
                    c_rate_stress_per_c: ctx.phys.beta,
                },
                model: ctx.template.degradation.model,
                life_by_model: Vec::new(),
            })
            .collect()
    }

    /// Each robot's life under every built-in model, this plan's segments against its
    /// segments in `baseline` (the dispatcher comparison): [`RobotPlan::life_by_model`].
    pub fn lives_by_model(
        &self,
        req: &FleetRequest,
        ctxs: &[RobotCtx],
        baseline: &Costed,
    ) -> Vec<Vec<ModelLife>> {
        (0..ctxs.len())
            .map(|k| {
                let ctx = &ctxs[k];
                let (plan, base) = (&self.lines[k], &baseline.lines[k]);
                let chosen = (
                    self.costs[k].estimate.projected_life_days,
                    baseline.costs[k].estimate.projected_life_days,
                    ctx.judge.as_ref().and_then(short_note),
                );
                let paper = || {
                    let life = |segs: &[Seg]| {
                        paper_cost(req, ctx, segs, true)
                            .estimate
                            .projected_life_days
                    };
                    (life(plan), life(base))
                };
                lives_by_model(
                    &ctx.template.vehicle,
                    &ctx.template.degradation,
                    chosen,
                    paper,
                    (
                        &schedule_of(ctx.initial_soc(), plan),
                        &schedule_of(ctx.initial_soc(), base),
                    ),
                )
            })
            .collect()
    }
}

fn group_id(req: &FleetRequest, g: usize) -> String {
    req.task_groups[g].id.clone().unwrap_or_default()
}

fn segment(req: &FleetRequest, s: &Seg) -> Segment {
    let (group, speed_mps, charger, c_rate) = match s.kind {
        SegmentKind::Idle => (None, None, None, None),
        SegmentKind::Drive => (Some(group_id(req, s.what)), Some(s.rate), None, None),
        SegmentKind::Charge => (
            None,
            None,
            Some(req.chargers[s.what].id.clone()),
            Some(s.rate),
        ),
    };
    Segment {
        kind: s.kind,
        start_s: s.start,
        end_s: s.end,
        soc_start: s.soc0,
        soc_end: s.soc1,
        group,
        speed_mps,
        charger,
        c_rate,
    }
}

/// What `plan` saves against `other`.
pub fn savings(plan: &FleetSchedule, other: &FleetSchedule) -> FleetSavings {
    let pct = |b: f64, p: f64| if b != 0.0 { 100.0 * (b - p) / b } else { 0.0 };
    FleetSavings {
        objective_pct: pct(other.objective.total_ah, plan.objective.total_ah),
        fade_pct: pct(other.estimate.total_fade_ah, plan.estimate.total_fade_ah),
        shortest_life_days: plan.estimate.shortest_life_days - other.estimate.shortest_life_days,
    }
}
