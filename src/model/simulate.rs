//! The exact simulation of docs/model.md §2, and the exact objective and the
//! nonlinear estimate evaluated on a simulated schedule (docs/model.md §3, §5).

use super::degradation::{soc_integral, Physics};
use super::rainflow;
use super::types::{
    CalendarForm, ChargeTiming, Estimate, ObjectiveBreakdown, PlanRequest, ScheduleEntry,
};

/// Below this SOC a charge is treated as no charge at all (numerical noise of the MILP).
pub const NO_CHARGE_SOC: f64 = 1e-9;

/// The decisions for one group: where to charge to, how fast to drive and to charge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroupDecision {
    /// S̄_i, SOC after charging.
    pub target_soc: f64,
    /// v_i in m/s.
    pub speed_mps: f64,
    /// c_i in 1/h.
    pub c_rate: f64,
}

/// A simulated schedule and the quantities derived from it.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation {
    /// One row per group.
    pub schedule: Vec<ScheduleEntry>,
    /// Δt_{N+1}: overrun past the horizon, in s.
    pub overrun_s: f64,
    /// H_tot = H + Δt_{N+1}: the simulated duration, in s.
    pub duration_s: f64,
}

impl Simulation {
    /// Σ Δt_i for i = 2..N+1, in s.
    pub fn total_delay_s(&self) -> f64 {
        self.schedule.iter().map(|e| e.delay_s).sum::<f64>() + self.overrun_s
    }
}

/// Simulates docs/model.md §2 exactly from the decisions, with the true max{} recursions
/// (paper eqs. 9–10), charging when the request's `objective.charge_timing` says
/// (docs/model.md §2.1). `initial_soc` is S̄_0.
pub fn simulate(
    req: &PlanRequest,
    phys: &Physics,
    initial_soc: f64,
    decisions: &[GroupDecision],
) -> Simulation {
    let timing = req.objective.charge_timing;
    simulate_timed(req, phys, initial_soc, decisions, timing)
}

/// [`simulate`] with the charges placed by `timing` (the baseline keeps the paper's
/// `after_tasks`). The timing moves only the charge within its group's window: every
/// duration, delay and SOC level is the same (docs/model.md §2.1).
pub fn simulate_timed(
    req: &PlanRequest,
    phys: &Physics,
    initial_soc: f64,
    decisions: &[GroupDecision],
    timing: ChargeTiming,
) -> Simulation {
    let mut sim = Simulation {
        schedule: Vec::with_capacity(decisions.len()),
        overrun_s: 0.0,
        duration_s: 0.0,
    };
    fill(req, phys, initial_soc, decisions, timing, true, &mut sim);
    sim
}

/// [`simulate`] into an existing simulation, reusing its rows' memory: the inner loops of
/// polishing evaluate thousands of candidates. With `named` false the rows' ids are left
/// empty (no allocation); everything else is the same.
pub fn simulate_into(
    req: &PlanRequest,
    phys: &Physics,
    initial_soc: f64,
    decisions: &[GroupDecision],
    named: bool,
    sim: &mut Simulation,
) {
    let timing = req.objective.charge_timing;
    fill(req, phys, initial_soc, decisions, timing, named, sim);
}

/// The simulation itself, each charge placed by `timing`.
fn fill(
    req: &PlanRequest,
    phys: &Physics,
    initial_soc: f64,
    decisions: &[GroupDecision],
    timing: ChargeTiming,
    named: bool,
    sim: &mut Simulation,
) {
    sim.schedule.clear();
    let mut release = 0.0;
    let mut delay = 0.0;
    let mut soc = initial_soc;
    for (i, (g, dec)) in req.task_groups.iter().zip(decisions).enumerate() {
        let drive = g.distance_m / dec.speed_mps;
        let low = soc - phys.delta_soc[i];
        let q = dec.target_soc - low;
        // A target at most NO_CHARGE_SOC above the low is no charge: the row reports
        // soc_after_charge == soc_after_tasks exactly, and the next group starts there.
        let (high, charge, c_rate) = if q > NO_CHARGE_SOC {
            (dec.target_soc, 3600.0 * q / dec.c_rate, Some(dec.c_rate))
        } else {
            (low, 0.0, None)
        };
        let busy = delay + drive + charge;
        let idle = (g.window_s - busy).max(0.0);
        // Just in time, the idle comes first and the charge ends at the next release; a
        // charge that does not fit (no idle) starts right after the drive either way.
        let charge_start = release
            + delay
            + drive
            + match timing {
                ChargeTiming::AfterTasks => 0.0,
                ChargeTiming::JustInTime => idle,
            };
        let id = match (&g.id, named) {
            (Some(id), true) => id.clone(),
            (None, true) => format!("g{}", i + 1),
            (_, false) => String::new(),
        };
        sim.schedule.push(ScheduleEntry {
            id,
            release_s: release,
            start_s: release + delay,
            delay_s: delay,
            drive_s: drive,
            charge_s: charge,
            charge_start_s: c_rate.map(|_| charge_start),
            idle_s: idle,
            speed_mps: dec.speed_mps,
            c_rate,
            soc_start: soc,
            soc_after_tasks: low,
            soc_after_charge: high,
        });
        delay = (busy - g.window_s).max(0.0);
        release += g.window_s;
        soc = high;
    }
    sim.overrun_s = delay;
    sim.duration_s = release + delay;
}

/// The SOC path a cell lives over a schedule: S_0, L_1, S̄_1, …, L_N, S̄_N (docs/model.md
/// §3.1), where S̄_i = L_i for a group that charges nothing.
pub fn soc_path(schedule: &[ScheduleEntry]) -> Vec<f64> {
    let mut path = Vec::with_capacity(2 * schedule.len() + 1);
    push_soc_path(schedule, &mut path);
    path
}

/// [`soc_path`] appended to `path` (which the caller clears).
fn push_soc_path(schedule: &[ScheduleEntry], path: &mut Vec<f64>) {
    if let Some(first) = schedule.first() {
        path.push(first.soc_start);
    }
    for e in schedule {
        path.push(e.soc_after_tasks);
        path.push(e.soc_after_charge);
    }
}

/// Reusable memory for counting a schedule's cycles ([`exact_objective_with`]): the SOC
/// path and the rainflow count's, so that polishing's search loops allocate nothing per
/// candidate.
#[derive(Debug, Default, Clone)]
pub struct CycleScratch {
    path: Vec<f64>,
    rainflow: rainflow::Scratch,
}

/// The rainflow count of a schedule's SOC path priced at 1 C: Σ over its cycles of
/// C_nom·A_cyc·B(μ, σ)·range (docs/model.md §3.1, before the C-rate factor F̄).
pub fn cycles_fade_at_1c_ah(
    phys: &Physics,
    schedule: &[ScheduleEntry],
    scratch: &mut CycleScratch,
) -> f64 {
    scratch.path.clear();
    push_soc_path(schedule, &mut scratch.path);
    let mut fade = 0.0;
    rainflow::closed_cycles_with(&scratch.path, &mut scratch.rainflow, |c| {
        fade += phys.cycle_fade_ah(&c);
    });
    fade
}

/// F̄ = Σ_i q_i·F(c_i) / Σ_i q_i, the horizon's charge-weighted C-rate factor
/// (docs/model.md §3.1); 1 when nothing is charged.
pub fn charge_weighted_c_rate_factor(phys: &Physics, schedule: &[ScheduleEntry]) -> f64 {
    let (weighted, charged) = schedule
        .iter()
        .filter_map(|e| {
            let q = e.soc_after_charge - e.soc_after_tasks;
            e.c_rate.map(|c| (q * phys.c_rate_factor(c), q))
        })
        .fold((0.0, 0.0), |(w, q), (dw, dq)| (w + dw, q + dq));
    if charged > 0.0 {
        weighted / charged
    } else {
        1.0
    }
}

/// Cycling fade in Ah of a schedule as the cell sees it (docs/model.md §3.1): the cycles
/// of its SOC path counted by rainflow for a repeating horizon, each priced at its own
/// swing and mean, times the charge-weighted C-rate factor F̄. It is both the exact
/// objective's charge term and the estimate's cycling fade: one function, so the two are
/// equal by construction.
pub fn cycle_fade_ah(phys: &Physics, schedule: &[ScheduleEntry]) -> f64 {
    cycle_fade_ah_with(phys, schedule, &mut CycleScratch::default())
}

/// [`cycle_fade_ah`] in `scratch`'s memory.
pub fn cycle_fade_ah_with(
    phys: &Physics,
    schedule: &[ScheduleEntry],
    scratch: &mut CycleScratch,
) -> f64 {
    cycles_fade_at_1c_ah(phys, schedule, scratch) * charge_weighted_c_rate_factor(phys, schedule)
}

/// The per-event count of the earlier specification: every charge event priced on its own
/// swing, level and C-rate, Σ_i C_nom·A_cyc·B(μ_i, σ_i)·q_i·e^{β(c_i−1)}. It is the MILP's
/// surrogate of [`cycle_fade_ah`] (docs/model.md §4, the charge term), equal to it where
/// each charge refills what its group used at one C-rate for all (paper mode).
pub fn event_cycle_fade_ah(phys: &Physics, schedule: &[ScheduleEntry]) -> f64 {
    schedule
        .iter()
        .filter_map(|e| {
            e.c_rate
                .map(|c| phys.charge_event_fade_ah(e.soc_after_tasks, e.soc_after_charge, c))
        })
        .sum()
}

/// The objective of docs/model.md §4 evaluated exactly on a schedule (§5.3: exact products,
/// the charge term as the rainflow count of §3.1), in Ah.
pub fn exact_objective(req: &PlanRequest, phys: &Physics, sim: &Simulation) -> ObjectiveBreakdown {
    exact_objective_with(req, phys, sim, &mut CycleScratch::default())
}

/// [`exact_objective`] in `scratch`'s memory.
pub fn exact_objective_with(
    req: &PlanRequest,
    phys: &Physics,
    sim: &Simulation,
    scratch: &mut CycleScratch,
) -> ObjectiveBreakdown {
    let charge_ah = cycle_fade_ah_with(phys, &sim.schedule, scratch);
    let calendar_ah = match req.objective.calendar_aging {
        CalendarForm::WholeHorizon => {
            phys.a_s * sim.duration_s + phys.b_s * soc_integral(&sim.schedule)
        }
        CalendarForm::IdleOnly => sim
            .schedule
            .iter()
            .map(|e| (phys.a_s + phys.b_s * e.idle_soc()) * e.idle_s)
            .sum(),
    };
    let delay_ah = phys.delay_ah_per_s * sim.total_delay_s();
    ObjectiveBreakdown {
        charge_ah,
        calendar_ah,
        delay_ah,
        total_ah: charge_ah + calendar_ah + delay_ah,
    }
}

/// The nonlinear degradation estimate of docs/model.md §3 on a schedule, with the projected life.
pub fn estimate(phys: &Physics, sim: &Simulation) -> Estimate {
    let cycle_fade_ah = cycle_fade_ah(phys, &sim.schedule);
    let integral = soc_integral(&sim.schedule);
    let calendar_fade_ah = phys.calendar_fade_ah(phys.u0, integral, sim.duration_s);
    let total_fade_ah = cycle_fade_ah + calendar_fade_ah;
    Estimate {
        cycle_fade_ah,
        calendar_fade_ah,
        total_fade_ah,
        total_fade_pct: 100.0 * total_fade_ah / phys.c_nom,
        total_delay_s: sim.total_delay_s(),
        projected_life_days: phys.projected_life_days(sim.duration_s, integral, cycle_fade_ah),
    }
}
