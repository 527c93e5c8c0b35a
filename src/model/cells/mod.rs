//! Published cell models (docs/model.md §3.4): the three fitted cells of NREL's
//! BLAST-Lite 1.1.1 (BSD-3-Clause) as data ([`data`]), one power-law machinery with
//! BLAST-Lite's windows, stressors and throughput rescaling ([`aging`]), and what a plan
//! result takes from them: the estimate and life projection under the chosen model, and
//! the life of plan and baseline under every model (`life_by_model`).
//!
//! The duty a cell sees is the horizon's SOC path (the schedule's segments in their
//! order), repeated ⌈86 400 s / horizon⌉ times into a block sampled every 60 s, and
//! that block repeated until end of life: as BLAST-Lite is fed for a repeating duty.

pub mod aging;
pub mod data;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::degradation::MAX_LIFE_DAYS;
use super::types::{Estimate, PlanRequest, ScheduleEntry};
use aging::{Aging, Block, CellState, SAMPLE_S};
use data::{Cell, CELLS};

/// The degradation model a plan is estimated and optimised with (docs/model.md §3.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize, ToSchema)]
pub enum CellModel {
    /// The paper's physics (Lam & Bauer cycling, Grolleau calendar; docs/model.md §3.1–3.3)
    /// with the parameters of `degradation.cycle` and `degradation.calendar`.
    #[default]
    #[serde(rename = "paper")]
    Paper,
    /// Large prismatic LFP/graphite, 250 Ah (Gasper et al. 2023), the usual AMR chemistry.
    #[serde(rename = "lfp_gr_250ah")]
    LfpGr250ah,
    /// NMC811/graphite-Si, LG MJ1 (EVERLASTING 2020).
    #[serde(rename = "nmc811_grsi_lgmj1")]
    Nmc811GrsiLgmj1,
    /// NMC/LTO, 10 Ah (Bank et al. 2020), a fast-charging chemistry.
    #[serde(rename = "nmc_lto_10ah")]
    NmcLto10ah,
}

impl CellModel {
    /// Every model, in the order `life_by_model` lists them.
    pub const ALL: [CellModel; 4] = [
        CellModel::Paper,
        CellModel::LfpGr250ah,
        CellModel::Nmc811GrsiLgmj1,
        CellModel::NmcLto10ah,
    ];

    /// The fitted cell, or `None` for `paper`.
    pub fn cell(self) -> Option<&'static Cell> {
        CELLS.iter().copied().find(|c| c.model == self)
    }

    /// The name in the API.
    pub fn as_str(self) -> &'static str {
        match self {
            CellModel::Paper => "paper",
            CellModel::LfpGr250ah => "lfp_gr_250ah",
            CellModel::Nmc811GrsiLgmj1 => "nmc811_grsi_lgmj1",
            CellModel::NmcLto10ah => "nmc_lto_10ah",
        }
    }
}

/// A quantity a fitted model was tested over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum TestedQuantity {
    /// The battery temperature, °C.
    TemperatureC,
    /// The horizon's depth of discharge, max − min SOC.
    Dod,
    /// The SOC (the value outside is the lowest or the highest the horizon reaches).
    Soc,
    /// The highest charge C-rate, 1/h.
    ChargeCRate,
    /// The highest discharge (driving) C-rate, 1/h.
    DischargeCRate,
}

/// A condition of a schedule outside the range a fitted model was tested over: its
/// figure there is an extrapolation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct OutOfRange {
    /// What is outside.
    pub quantity: TestedQuantity,
    /// The schedule's value.
    pub value: f64,
    /// The lowest value tested (0 where only a maximum is published).
    pub tested_min: f64,
    /// The highest value tested.
    pub tested_max: f64,
}

/// The projected life of plan and baseline under one model (docs/model.md §3.4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ModelLife {
    /// The model.
    pub model: CellModel,
    /// The plan's projected life in days (capped at 30 years).
    pub plan_life_days: f64,
    /// The baseline's projected life in days (capped at 30 years).
    pub baseline_life_days: f64,
    /// How much longer the plan lives than the baseline, in % of the baseline's life.
    pub life_gain_pct: f64,
    /// Conditions of the plan outside the model's tested range (empty for `paper`,
    /// whose parameters are the request's).
    pub plan_out_of_range: Vec<OutOfRange>,
    /// Conditions of the baseline outside the model's tested range.
    pub baseline_out_of_range: Vec<OutOfRange>,
}

/// The corners (t in s from the horizon's start, SOC) of a schedule's SOC path: each
/// group drives, charges and idles in turn (docs/model.md §2).
pub fn horizon_path(schedule: &[ScheduleEntry]) -> Vec<(f64, f64)> {
    let mut path = Vec::with_capacity(3 * schedule.len() + 1);
    let Some(first) = schedule.first() else {
        return path;
    };
    path.push((first.start_s, first.soc_start));
    for e in schedule {
        let mut t = e.start_s;
        for (duration, soc) in [
            (e.drive_s, e.soc_after_tasks),
            (e.charge_s, e.soc_after_charge),
            (e.idle_s, e.soc_after_charge),
        ] {
            t += duration;
            path.push((t, soc));
        }
    }
    path
}

/// The SOC at time `t` of a path of corners, linear between them.
fn soc_at(path: &[(f64, f64)], t: f64) -> f64 {
    let j = path.partition_point(|&(tj, _)| tj <= t);
    if j == 0 {
        return path[0].1;
    }
    if j == path.len() {
        return path[j - 1].1;
    }
    let (t0, s0) = path[j - 1];
    let (t1, s1) = path[j];
    s0 + (s1 - s0) * (t - t0) / (t1 - t0)
}

/// A schedule's duty as a fitted cell sees it: its SOC path repeated
/// ⌈86 400 s / horizon⌉ times, sampled every 60 s and at the block's end. Returns the
/// block and how many horizons it holds.
pub fn duty_block(schedule: &[ScheduleEntry]) -> (Block, usize) {
    let path = horizon_path(schedule);
    let (t0, t1) = match (path.first(), path.last()) {
        (Some(a), Some(b)) if b.0 > a.0 => (a.0, b.0),
        _ => {
            return (
                Block::new(vec![0.0], vec![path.first().map_or(0.0, |p| p.1)]),
                1,
            )
        }
    };
    let horizon = t1 - t0;
    let repeats = (86_400.0 / horizon).ceil().max(1.0) as usize;
    let duration = repeats as f64 * horizon;
    let samples = (duration / SAMPLE_S + 1e-9).floor() as usize;
    let mut time: Vec<f64> = (0..=samples).map(|j| j as f64 * SAMPLE_S).collect();
    if duration - time[samples] > 1e-6 {
        time.push(duration);
    }
    let soc = time
        .iter()
        .map(|&t| {
            if t >= duration {
                path[path.len() - 1].1
            } else {
                let n = (t / horizon).floor();
                soc_at(&path, t0 + (t - n * horizon).max(0.0))
            }
        })
        .collect();
    (Block::new(time, soc), repeats)
}

/// Longest pre-aging of a used battery (docs/model.md §3.4 item 1), in days: a state of
/// health the baseline's duty does not reach in this time is taken as reached then.
const MAX_PRE_AGING_DAYS: f64 = 50.0 * 365.0;

/// A new cell aged on `block` until q ≤ `q_target` (a used battery, docs/model.md §3.4
/// item 1); its clock is reset, so that life is counted from now.
pub fn aged_state(cell: &Cell, temperature_c: f64, block: &Block, q_target: f64) -> CellState {
    let mut state = CellState::NEW;
    if q_target >= 1.0 {
        return state;
    }
    let mut aging = Aging::new(cell, temperature_c);
    loop {
        let done = aging.run_block(block, &mut state, |s| {
            s.q <= q_target || s.days > MAX_PRE_AGING_DAYS
        });
        if done || block.window_ends.is_empty() {
            break;
        }
    }
    state.days = 0.0;
    state.efc = 0.0;
    state
}

/// How long a cell lives on a repeating block, and what one horizon costs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Days until q < `q_end` (BLAST-Lite's capacity threshold), capped at `max_days`.
    pub life_days: f64,
    /// Cycling loss of one horizon from the start state, relative capacity (the first
    /// block's loss over its horizons).
    pub horizon_cycle: f64,
    /// Calendar loss (net of any gain) of one horizon from the start state.
    pub horizon_calendar: f64,
}

/// Runs `block` (of `repeats` horizons) from `from` until q < `q_end` or more than
/// `max_days` have passed (docs/model.md §3.4; BLAST-Lite's stop rules).
pub fn project(
    cell: &Cell,
    temperature_c: f64,
    block: &Block,
    repeats: usize,
    from: CellState,
    q_end: f64,
    max_days: f64,
) -> Projection {
    let mut aging = Aging::new(cell, temperature_c);
    let mut first = from;
    aging.run_block(block, &mut first, |_| false);
    let per = repeats.max(1) as f64;
    let horizon_cycle = (first.cycle - from.cycle) / per;
    let horizon_calendar = (first.calendar_loss(cell) - from.calendar_loss(cell)) / per;
    let life_days = if from.q < q_end {
        0.0
    } else {
        let mut state = from;
        loop {
            let done = aging.run_block(block, &mut state, |s| s.q < q_end || s.days > max_days);
            if done || block.window_ends.is_empty() {
                break;
            }
        }
        state.days.min(max_days)
    };
    Projection {
        life_days,
        horizon_cycle,
        horizon_calendar,
    }
}

/// The two figures docs/model.md §3.4 item 1 compares with BLAST-Lite for a new cell:
/// q at min(`years_at` years, end of life) and the years to end of life capped at
/// `years_cap` (a year being 365 days, as BLAST-Lite counts).
pub fn reference_figures(
    cell: &Cell,
    temperature_c: f64,
    block: &Block,
    q_end: f64,
    years_at: f64,
    years_cap: f64,
) -> (f64, f64) {
    let mut aging = Aging::new(cell, temperature_c);
    let mut state = CellState::NEW;
    let mut q_at = None;
    loop {
        let done = aging.run_block(block, &mut state, |s| {
            if q_at.is_none() && (s.days / 365.0 > years_at || s.q < q_end) {
                q_at = Some(s.q);
            }
            s.q < q_end || s.days / 365.0 > years_cap
        });
        if done || block.window_ends.is_empty() {
            break;
        }
    }
    (q_at.unwrap_or(state.q), (state.days / 365.0).min(years_cap))
}

/// Where a schedule leaves a cell's tested range.
pub fn out_of_range(
    cell: &Cell,
    temperature_c: f64,
    schedule: &[ScheduleEntry],
) -> Vec<OutOfRange> {
    let r = &cell.tested;
    let path = horizon_path(schedule);
    let (lo, hi) = path
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.1), hi.max(p.1))
        });
    let charge = schedule.iter().filter_map(|e| e.c_rate).fold(0.0, f64::max);
    let discharge = schedule
        .iter()
        .filter(|e| e.drive_s > 0.0)
        .map(|e| 3600.0 * (e.soc_start - e.soc_after_tasks) / e.drive_s)
        .fold(0.0, f64::max);
    let mut out = Vec::new();
    let mut check = |quantity, value: f64, (min, max): (f64, f64)| {
        // A margin of 1e-9 keeps a value on the boundary inside.
        if value < min - 1e-9 || value > max + 1e-9 {
            out.push(OutOfRange {
                quantity,
                value,
                tested_min: min,
                tested_max: max,
            });
        }
    };
    check(TestedQuantity::TemperatureC, temperature_c, r.temperature_c);
    if lo.is_finite() {
        check(TestedQuantity::Dod, hi - lo, r.dod);
        check(
            TestedQuantity::Soc,
            if lo < r.soc.0 { lo } else { hi },
            r.soc,
        );
    }
    check(
        TestedQuantity::ChargeCRate,
        charge,
        (0.0, r.max_charge_c_rate),
    );
    check(
        TestedQuantity::DischargeCRate,
        discharge,
        (0.0, r.max_discharge_c_rate),
    );
    out
}

/// What the battery facts of a request say to the fitted models.
#[derive(Debug, Clone, Copy)]
pub struct Battery {
    /// C_nom of the robot's pack, Ah.
    pub capacity_ah: f64,
    /// Q_0, fade so far, Ah.
    pub capacity_fade_ah: f64,
    /// Temperature, °C.
    pub temperature_c: f64,
    /// End of life as a fraction of C_nom.
    pub end_of_life_fade: f64,
    /// Longest projected life, days.
    pub max_life_days: f64,
}

/// Plan and baseline under one fitted cell, from the robot's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanAndBaseline {
    /// The plan's projection.
    pub plan: Projection,
    /// The baseline's projection.
    pub baseline: Projection,
}

/// Projects plan and baseline under `cell` from the robot's state: a new cell, or one
/// aged on the baseline's duty to q = 1 − Q_0/C_nom (docs/model.md §3.4 item 1).
pub fn project_plan_and_baseline(
    cell: &Cell,
    battery: &Battery,
    plan: &[ScheduleEntry],
    baseline: &[ScheduleEntry],
) -> PlanAndBaseline {
    let (plan_block, plan_repeats) = duty_block(plan);
    let (base_block, base_repeats) = duty_block(baseline);
    let q0 = 1.0 - battery.capacity_fade_ah / battery.capacity_ah;
    let from = aged_state(cell, battery.temperature_c, &base_block, q0);
    let q_end = 1.0 - battery.end_of_life_fade;
    let t = battery.temperature_c;
    let max = battery.max_life_days;
    PlanAndBaseline {
        plan: project(cell, t, &plan_block, plan_repeats, from, q_end, max),
        baseline: project(cell, t, &base_block, base_repeats, from, q_end, max),
    }
}

/// The estimate of a schedule under a fitted cell (docs/model.md §3.4 item 1): the
/// fade of one horizon from the robot's state, in Ah of the robot's pack, and the
/// projected life. `paper` carries the delay, which no cell model changes.
pub fn fitted_estimate(projection: &Projection, battery: &Battery, paper: &Estimate) -> Estimate {
    let cycle_fade_ah = projection.horizon_cycle * battery.capacity_ah;
    let calendar_fade_ah = projection.horizon_calendar * battery.capacity_ah;
    let total_fade_ah = cycle_fade_ah + calendar_fade_ah;
    Estimate {
        cycle_fade_ah,
        calendar_fade_ah,
        total_fade_ah,
        total_fade_pct: 100.0 * total_fade_ah / battery.capacity_ah,
        total_delay_s: paper.total_delay_s,
        projected_life_days: projection.life_days,
    }
}

/// `life_gain_pct`: (plan − baseline)/baseline in %.
pub fn life_gain_pct(plan_days: f64, baseline_days: f64) -> f64 {
    if baseline_days > 0.0 {
        100.0 * (plan_days - baseline_days) / baseline_days
    } else {
        0.0
    }
}

impl Battery {
    /// The battery facts of a normalised request.
    pub fn of(req: &PlanRequest) -> Self {
        Self {
            capacity_ah: req.vehicle.capacity_ah,
            capacity_fade_ah: req.vehicle.capacity_fade_ah,
            temperature_c: req.vehicle.temperature_c,
            end_of_life_fade: req.degradation.end_of_life_fade,
            max_life_days: MAX_LIFE_DAYS,
        }
    }
}

/// `life_by_model` of a result (docs/model.md §3.4 item 3) from the plan's and the
/// baseline's schedules and their `paper` estimates; with a fitted model chosen, the two
/// estimates become that model's (item 1).
pub fn life_by_model(
    req: &PlanRequest,
    plan: &[ScheduleEntry],
    plan_estimate: &mut Estimate,
    baseline: &[ScheduleEntry],
    baseline_estimate: &mut Estimate,
) -> Vec<ModelLife> {
    let battery = Battery::of(req);
    let paper = ModelLife {
        model: CellModel::Paper,
        plan_life_days: plan_estimate.projected_life_days,
        baseline_life_days: baseline_estimate.projected_life_days,
        life_gain_pct: life_gain_pct(
            plan_estimate.projected_life_days,
            baseline_estimate.projected_life_days,
        ),
        plan_out_of_range: Vec::new(),
        baseline_out_of_range: Vec::new(),
    };
    let mut lives = vec![paper];
    for cell in CELLS {
        let p = project_plan_and_baseline(cell, &battery, plan, baseline);
        if req.degradation.model == cell.model {
            *plan_estimate = fitted_estimate(&p.plan, &battery, plan_estimate);
            *baseline_estimate = fitted_estimate(&p.baseline, &battery, baseline_estimate);
        }
        lives.push(ModelLife {
            model: cell.model,
            plan_life_days: p.plan.life_days,
            baseline_life_days: p.baseline.life_days,
            life_gain_pct: life_gain_pct(p.plan.life_days, p.baseline.life_days),
            plan_out_of_range: out_of_range(cell, battery.temperature_c, plan),
            baseline_out_of_range: out_of_range(cell, battery.temperature_c, baseline),
        });
    }
    lives
}

#[cfg(test)]
mod tests;
