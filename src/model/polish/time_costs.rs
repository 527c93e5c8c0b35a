//! What a second of a plan's drive, charge, idle and lateness costs in the exact
//! objective with its targets fixed: the times LP (`times.rs`) prices its columns with it,
//! and the charge-time step (`charge_times.rs`) its one-dimensional searches.

use crate::model::degradation::Physics;
use crate::model::simulate::Simulation;
use crate::model::types::{CalendarForm, PlanRequest};

/// What a second of each of group i's times costs in the exact objective with the targets
/// of `sim` fixed (docs/model.md §5.3), in Ah/s: ∫SOC over the drive (from S̄_{i−1} to
/// L_i), the charge (L_i to S̄_i) and the idle (at S̄_i, or just in time at L_i, §2.1)
/// under `whole_horizon`, the idle's rate a_s + b_s·SOC under `idle_only`, and the
/// lateness handed to the next group (the last group's overrun lengthens the horizon too).
#[derive(Debug, Clone, Copy)]
pub(super) struct TimeCosts {
    pub(super) drive: f64,
    pub(super) charge: f64,
    pub(super) idle: f64,
    pub(super) late: f64,
}

impl TimeCosts {
    pub(super) fn of(req: &PlanRequest, phys: &Physics, sim: &Simulation, i: usize) -> Self {
        let e = &sim.schedule[i];
        let (prev, low, high) = (e.soc_start, e.soc_after_tasks, e.soc_after_charge);
        let whole = req.objective.calendar_aging == CalendarForm::WholeHorizon;
        let last = whole && i + 1 == sim.schedule.len();
        let late = phys.delay_ah_per_s + if last { phys.a_s } else { 0.0 };
        let idle_soc = req.objective.charge_timing.idle_soc(low, high);
        if whole {
            Self {
                drive: phys.b_s * (prev + low) / 2.0,
                charge: phys.b_s * (low + high) / 2.0,
                idle: phys.b_s * idle_soc,
                late,
            }
        } else {
            Self {
                drive: 0.0,
                charge: 0.0,
                idle: phys.a_s + phys.b_s * idle_soc,
                late,
            }
        }
    }
}
