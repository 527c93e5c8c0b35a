//! What judges a plan (docs/model.md §3.4): the paper's physics, or a fitted cell from
//! the robot's state. [`Scoring`] gives the exact objective and the estimate of a
//! simulated schedule under the chosen model, the MILP's linear costs taken from that
//! model's rates ([`linearised`]), and every model's life of plan and baseline
//! ([`life_by_model`]).

use super::aim::{HorizonFade, LifeAim};
use super::cells::profile::{Block, Path};
use super::cells::sim::Cell;
use super::cells::{fits::Clock, outside_tested_range, HorizonFade as CellHorizonFade, Judge};
use super::degradation::{soc_integral, Physics};
use super::simulate::{cycle_fade_ah, estimate, exact_objective, Simulation};
use super::types::{
    Aim, CellModel, DegradationParams, Estimate, ModelLife, ObjectiveBreakdown, PlanRequest,
    ScheduleEntry, Vehicle,
};

/// The chosen model of a request, with the MILP's physics and the aim.
#[derive(Debug, Clone)]
pub struct Scoring {
    /// The chosen model's physics at the robot's state: the paper's, or the linear costs
    /// of the fitted cell at the robot's state. The horizon aim's MILP works with it.
    pub phys: Physics,
    /// The fitted cell, when one is chosen.
    pub judge: Option<Judge>,
    /// What the plan minimises.
    pub aim: Aim,
    /// The life aim under the paper's physics (also n of a fitted cell's J: its D).
    pub life: LifeAim,
    /// Under a fitted cell and `aim: life`, the cell's linear costs at the end of life of
    /// the baseline's duty (docs/model.md §3.4, step 2): the surrogate's shape.
    end_of_life_phys: Option<Physics>,
}

/// A schedule scored once: the objective under the aim, the horizon's (§4–5) objective
/// and estimate, and n, the horizons to end of life of the schedule repeated (uncapped).
#[derive(Debug, Clone, PartialEq)]
pub struct Scored {
    /// The objective under the aim: J of docs/model.md §3.5 under `life`.
    pub objective: ObjectiveBreakdown,
    /// One horizon's objective at the robot's state (the aim `horizon`'s).
    pub horizon: ObjectiveBreakdown,
    /// One horizon's fade and the projected life (capped at 30 years).
    pub estimate: Estimate,
    /// n: horizons to end of life, not capped (infinite when nothing fades).
    pub horizons: f64,
}

impl Scoring {
    /// The scoring of `req`; `baseline` is the baseline's simulated schedule (the robot's
    /// past duty for a used battery, and the reference of the linear costs).
    pub fn new(req: &PlanRequest, baseline: &[ScheduleEntry]) -> Self {
        let mut phys = Physics::new(req);
        let life = LifeAim::new(&phys);
        let judge = req.degradation.model.fit().map(|fit| {
            let v = &req.vehicle;
            Judge::new(
                fit,
                v.temperature_c,
                v.capacity_fade_ah / v.capacity_ah,
                req.degradation.end_of_life_fade,
                baseline,
            )
        });
        let aim = req.objective.aim;
        let mut end_of_life_phys = None;
        if let Some(j) = &judge {
            if aim == Aim::Life {
                let mut at_end = phys.clone();
                linearised(req, &j.at_end_of_life(baseline), baseline, &mut at_end);
                end_of_life_phys = Some(at_end);
            }
            linearised(req, j, baseline, &mut phys);
        }
        Scoring {
            phys,
            judge,
            aim,
            life,
            end_of_life_phys,
        }
    }

    /// The exact objective of `sim` under the aim: J (docs/model.md §3.5) under `life`,
    /// one horizon's (§5) under `horizon`.
    pub fn objective(&self, req: &PlanRequest, sim: &Simulation) -> ObjectiveBreakdown {
        match self.aim {
            Aim::Horizon => self.horizon_objective(req, sim),
            Aim::Life => self.life_objective(sim).0,
        }
    }

    /// One horizon's exact objective under the chosen model: the paper's (docs/model.md
    /// §5), or the fitted cell's fade over one horizon plus the delay term.
    pub fn horizon_objective(&self, req: &PlanRequest, sim: &Simulation) -> ObjectiveBreakdown {
        match &self.judge {
            None => exact_objective(req, &self.phys, sim),
            Some(j) => {
                let fade = j.horizon_fade(&sim.schedule);
                let c_nom = self.phys.c_nom;
                let delay_ah = self.phys.delay_ah_per_s * sim.total_delay_s();
                ObjectiveBreakdown {
                    charge_ah: fade.cycling * c_nom,
                    calendar_ah: fade.calendar * c_nom,
                    delay_ah,
                    total_ah: (fade.cycling + fade.calendar) * c_nom + delay_ah,
                }
            }
        }
    }

    /// J of `sim` and n (docs/model.md §3.5). Under a fitted cell n is its life divided
    /// by the horizon, and D/n is split into its parts as the cell's fade over one
    /// horizon from the robot's state splits.
    fn life_objective(&self, sim: &Simulation) -> (ObjectiveBreakdown, f64) {
        let delay_ah = self.phys.delay_ah_per_s * sim.total_delay_s();
        match &self.judge {
            None => self.life.breakdown(linear_fade(&self.phys, sim), delay_ah),
            Some(j) => {
                let (days, split) = j.life_and_horizon_fade(&sim.schedule);
                cell_life_objective(&self.life, days, sim.duration_s, &split, delay_ah)
            }
        }
    }

    /// n of `sim`: the horizons to end of life of its schedule repeated, not capped.
    pub fn horizons(&self, sim: &Simulation) -> f64 {
        match &self.judge {
            None => self.life.horizons(linear_fade(&self.phys, sim)),
            Some(j) => j.life_days_uncapped(&sim.schedule) * 86_400.0 / sim.duration_s,
        }
    }

    /// Everything of `sim` a result reports ([`Scored`]).
    pub fn score(&self, req: &PlanRequest, sim: &Simulation) -> Scored {
        let horizon = self.horizon_objective(req, sim);
        let (objective, horizons) = match self.aim {
            Aim::Horizon => (horizon.clone(), self.horizons(sim)),
            Aim::Life => self.life_objective(sim),
        };
        let estimate = self.estimate(sim, &horizon);
        Scored {
            objective,
            horizon,
            estimate,
            horizons,
        }
    }

    /// The estimate of `sim` under the chosen model, given its horizon objective (whose
    /// fade terms it shares under a fitted cell).
    pub fn estimate(&self, sim: &Simulation, horizon: &ObjectiveBreakdown) -> Estimate {
        match &self.judge {
            None => estimate(&self.phys, sim),
            Some(j) => {
                let total = horizon.charge_ah + horizon.calendar_ah;
                Estimate {
                    cycle_fade_ah: horizon.charge_ah,
                    calendar_fade_ah: horizon.calendar_ah,
                    total_fade_ah: total,
                    total_fade_pct: 100.0 * total / self.phys.c_nom,
                    total_delay_s: sim.total_delay_s(),
                    projected_life_days: j.life_days(&sim.schedule),
                }
            }
        }
    }

    /// The physics the MILP and polishing's LP and DP steps work with, linear at the
    /// reference plan `sim` (docs/model.md §3.5): the chosen model's at the robot's state
    /// under `horizon`; under `life`, J's linear surrogate at `sim` repeated (the paper's
    /// calendar costs × ρ·w and cycling × ρ; a fitted cell's linear costs at the end of
    /// life of the baseline's duty, × ρ so that they price `sim` at its J).
    pub fn surrogate(&self, sim: &Simulation) -> Physics {
        if self.aim == Aim::Horizon {
            return self.phys.clone();
        }
        let Some(at_end) = &self.end_of_life_phys else {
            return self
                .life
                .surrogate(&self.phys, linear_fade(&self.phys, sim));
        };
        let h = linear_fade(at_end, sim);
        let n = self.horizons(sim);
        let linear = h.cycle_ah + h.calendar_ah;
        let rho = if n.is_finite() && n > 0.0 && linear > 0.0 {
            self.life.remaining_ah / n / linear
        } else {
            1.0
        };
        let mut out = at_end.clone();
        out.cycle_arrhenius *= rho;
        out.a_s *= rho;
        out.b_s *= rho;
        out
    }
}

/// J and n under a fitted cell (docs/model.md §3.5): n = the cell's uncapped life
/// `days` over the horizon `duration_s`, D/n split into its parts as the cell's fade over
/// one horizon (`split`) splits between its cycling and calendar clocks.
pub fn cell_life_objective(
    life: &LifeAim,
    days: f64,
    duration_s: f64,
    split: &CellHorizonFade,
    delay_ah: f64,
) -> (ObjectiveBreakdown, f64) {
    let n = days * 86_400.0 / duration_s;
    let fade = if n > 0.0 {
        life.remaining_ah / n
    } else {
        f64::INFINITY
    };
    let total = split.cycling + split.calendar;
    let cycling = if total > 0.0 && fade.is_finite() {
        fade * split.cycling / total
    } else {
        fade
    };
    let breakdown = ObjectiveBreakdown {
        charge_ah: cycling,
        calendar_ah: fade - cycling,
        delay_ah,
        total_ah: fade + delay_ah,
    };
    (breakdown, n)
}

/// One horizon of `sim` under `phys`'s linear calendar costs and its cycle count: Y (the
/// rainflow count, docs/model.md §3.1) and a_s·H_tot + b_s·∫SOC dt (the whole horizon).
pub fn linear_fade(phys: &Physics, sim: &Simulation) -> HorizonFade {
    HorizonFade {
        cycle_ah: cycle_fade_ah(phys, &sim.schedule),
        calendar_ah: phys.a_s * sim.duration_s + phys.b_s * soc_integral(&sim.schedule),
    }
}

/// Fills the MILP's linear costs in `phys` from the fitted cell of `judge` at the robot's
/// state (docs/model.md §3.4, step 2), on the baseline's block as the reference duty,
/// run exactly as the estimate runs it:
///
/// - calendar: scaling calendar term j's rate by λ moves the block's fade by F_j'(λ) at
///   λ = 1 (a central difference); a second at SOC s adds k_j(s) to the term's integral
///   K_j = ∫k_j dt over the block, so it costs Σ_j ±F_j'·k_j(s)/K_j; a_s + b_s·s is that
///   cost's least-squares line over [S_min, S_max], times C_nom;
/// - cycling: scaling every window's equivalent full cycles by μ moves the block's cycling
///   fade by G'(μ); over a closed horizon each unit of SOC charged is one EFC, so the
///   charge coefficient is C_nom·G'(1)/E (E the block's EFC), the same for every swing
///   (k1 = k4 = 0), and the C-rate stress β is 0 (a fitted cell's C-rate is the window's
///   mean |dSOC/dt|, which the charging rate hardly moves).
pub fn linearised(
    req: &PlanRequest,
    judge: &Judge,
    baseline: &[ScheduleEntry],
    phys: &mut Physics,
) {
    let Some(block) = Block::of(&Path::of(baseline)) else {
        return;
    };
    let fit = judge.fit;
    let cell = Cell::new(fit, &block, judge.temperature_c);
    let q = judge.state.capacity(fit);
    let mut efc = 0.0;
    let mut integral = [0.0; 3];
    for w in 0..cell.window_count() {
        let s = cell.exact_stress(w, q);
        efc += s.efc;
        for (k, r) in s.rates.iter().enumerate() {
            integral[k] += r * s.days * 86_400.0;
        }
    }
    const H: f64 = 1e-4;
    let split = |rate_scale: [f64; 3], efc_scale: f64| {
        cell.one_block_scaled(judge.state, rate_scale, efc_scale)
            .split(fit)
    };
    let t_x = cell.t_x();
    // (∂F/∂λ_j / K_j, the term's rate) of each calendar term.
    let mut calendar: Vec<(f64, &super::cells::fits::Rate)> = Vec::new();
    for (k, term) in fit.terms.iter().enumerate() {
        if term.clock != Clock::Days || integral[k].is_nan() || integral[k] <= 0.0 {
            continue;
        }
        let mut up = [1.0; 3];
        let mut down = [1.0; 3];
        up[k] += H;
        down[k] -= H;
        let slope = (split(up, 1.0).1 - split(down, 1.0).1) / (2.0 * H);
        calendar.push((slope / integral[k], &term.rate));
    }
    let cycling = if efc > 0.0 {
        (split([1.0; 3], 1.0 + H).0 - split([1.0; 3], 1.0 - H).0) / (2.0 * H) / efc
    } else {
        0.0
    };
    let window = |rate: &super::cells::fits::Rate| rate.window_factor(0.0, 0.0, t_x);
    let cost = |s: f64| -> f64 {
        calendar
            .iter()
            .map(|(c, rate)| c * window(rate) * rate.stress_at(s, t_x))
            .sum()
    };
    const POINTS: usize = 41;
    let v = &req.vehicle;
    let (lo, hi) = (v.reserve_soc, v.max_soc);
    let xs: Vec<f64> = (0..POINTS)
        .map(|i| lo + (hi - lo) * i as f64 / (POINTS - 1) as f64)
        .collect();
    let ys: Vec<f64> = xs.iter().map(|&s| cost(s)).collect();
    let mx = xs.iter().sum::<f64>() / POINTS as f64;
    let my = ys.iter().sum::<f64>() / POINTS as f64;
    let sxx: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
    let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    let a = my - b * mx;
    phys.a_s = phys.c_nom * a;
    phys.b_s = phys.c_nom * b;
    phys.k = [0.0, 0.0, cycling, 0.0];
    phys.cycle_arrhenius = 1.0;
    phys.beta = 0.0;
}

/// The life of plan and baseline under every built-in model (docs/model.md §3.4, step
/// 3); the chosen model's are the estimates' own.
pub fn life_by_model(
    req: &PlanRequest,
    scoring: &Scoring,
    chosen: (&Estimate, &Estimate),
    plan: &Simulation,
    baseline: &Simulation,
) -> Vec<ModelLife> {
    let note = scoring.judge.as_ref().and_then(short_note);
    let paper = || {
        let phys = Physics::new(req);
        (
            estimate(&phys, plan).projected_life_days,
            estimate(&phys, baseline).projected_life_days,
        )
    };
    lives_by_model(
        &req.vehicle,
        &req.degradation,
        (
            chosen.0.projected_life_days,
            chosen.1.projected_life_days,
            note,
        ),
        paper,
        (&plan.schedule, &baseline.schedule),
    )
}

/// [`life_by_model`] of any two schedules of one robot (`vehicle`, `degradation`): the
/// chosen model's lives (plan, baseline, note) as given, the paper's from `paper`, each
/// fitted cell's from its state after the baseline's duty.
pub fn lives_by_model(
    v: &Vehicle,
    degradation: &DegradationParams,
    chosen: (f64, f64, Option<String>),
    paper: impl Fn() -> (f64, f64),
    (plan, baseline): (&[ScheduleEntry], &[ScheduleEntry]),
) -> Vec<ModelLife> {
    CellModel::ALL
        .iter()
        .map(|&model| {
            let (plan_days, base_days, note) = if model == degradation.model {
                chosen.clone()
            } else {
                match model.fit() {
                    None => {
                        let (p, b) = paper();
                        (p, b, None)
                    }
                    Some(fit) => {
                        let j = Judge::new(
                            fit,
                            v.temperature_c,
                            v.capacity_fade_ah / v.capacity_ah,
                            degradation.end_of_life_fade,
                            baseline,
                        );
                        (j.life_days(plan), j.life_days(baseline), short_note(&j))
                    }
                }
            };
            let tested = |schedule: &[ScheduleEntry]| match model.fit() {
                Some(fit) => outside_tested_range(fit, v.temperature_c, schedule),
                None => Vec::new(),
            };
            ModelLife {
                model,
                plan_life_days: plan_days,
                baseline_life_days: base_days,
                life_days: plan_days - base_days,
                life_pct: if base_days > 0.0 {
                    100.0 * (plan_days - base_days) / base_days
                } else {
                    0.0
                },
                plan_outside_tested_range: tested(plan),
                baseline_outside_tested_range: tested(baseline),
                note,
            }
        })
        .collect()
}

/// The note of a judge whose state falls short of the robot's fade.
pub fn short_note(j: &Judge) -> Option<String> {
    j.state_short.then(|| {
        format!(
            "{} does not fade the battery to its capacity_fade_ah in 30 years of the baseline's duty; both lives count from the state at 30 years",
            j.fit.name
        )
    })
}
