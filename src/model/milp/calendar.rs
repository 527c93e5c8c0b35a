//! The calendar term of the MILP (docs/model.md §4): `whole_horizon` (a_s·H_tot + b_s·∫SOC dt,
//! one product S̄_i·Z_i per group) or `idle_only` (the paper's Σ (a_s + b_s·S̄_i)·t_wi).
//! Just in time (docs/model.md §2.1) each idle is at L_i = S̄_{i−1} − ΔS_i instead of S̄_i:
//! the same rectangle method, on the products S̄_{i−1}·t_wi (`idle_only`) or on the
//! regrouped Z_i (`whole_horizon`); in paper mode S̄·t_wi − ΔS_i·t_wi.

use good_lp::Expression;

use super::builder::Builder;
use super::variables::{Bounds, Core};
use crate::model::degradation::Physics;
use crate::model::simulate::Simulation;
use crate::model::types::{CalendarForm, ChargeTiming, DecisionMode, PlanRequest};

/// The calendar term in Ah, and its constant part a_s·H (whole_horizon; 0 otherwise).
/// `start_soc` and `st` are the warm start; `paper_soc_hi` bounds the paper-mode S̄.
// The loops walk several per-group arrays in step: an index reads clearer than zips.
#[allow(clippy::needless_range_loop)]
pub(super) fn calendar_term(
    m: &mut Builder,
    req: &PlanRequest,
    phys: &Physics,
    b: &Bounds,
    c: &Core,
    (start_soc, st): (f64, &Simulation),
    paper_soc_hi: f64,
) -> (Expression, f64) {
    let v = &req.vehicle;
    let n = req.task_groups.len();
    let ds = &phys.delta_soc;
    let sched = &st.schedule;
    let paper = req.decisions == DecisionMode::Paper;
    let jit = req.objective.charge_timing == ChargeTiming::JustInTime;
    let horizon: f64 = req.task_groups.iter().map(|g| g.window_s).sum();
    let overrun = c.delay[n].clone();
    let soc_start = |i: usize| {
        if paper {
            start_soc
        } else {
            sched[i].soc_after_charge
        }
    };
    let mut calendar = Expression::from(0.0);
    if req.objective.calendar_aging == CalendarForm::IdleOnly {
        // E_cal = Σ (a_s + b_s S̄_i)·t_wi (paper eqs. 4, 14); just in time
        // Σ (a_s + b_s L_i)·t_wi with L_i = S̄_{i−1} − ΔS_i (S̄_0 = S_0 per group, S̄ in
        // paper mode).
        let soc_hi = if paper { paper_soc_hi } else { v.max_soc };
        for i in 0..n {
            calendar += phys.a_s * c.idle[i].clone();
            // The target SOC the idle's level follows.
            let level = if jit && !paper {
                i.checked_sub(1)
            } else {
                Some(i)
            };
            let w = match level {
                Some(j) => m.product(
                    c.soc[j].clone(),
                    (b.soc_lo[j], soc_hi, soc_start(j)),
                    c.idle[i].clone(),
                    (0.0, b.idle_hi[i], sched[i].idle_s),
                ),
                None => v.initial_soc * c.idle[i].clone(),
            };
            calendar += phys.b_s * w;
            if jit {
                calendar -= (phys.b_s * ds[i]) * c.idle[i].clone();
            }
        }
        return (calendar, 0.0);
    }
    // E_cal = a_s·H_tot + b_s·∫SOC dt
    calendar += phys.a_s * overrun.clone();
    let mut integral = Expression::from(0.0);
    for i in 0..n {
        integral -= (ds[i] / 2.0) * (c.drive[i].clone() + c.charge[i].clone());
        if jit {
            // The idle at L_i = S̄_{i−1} − ΔS_i: its −ΔS_i·t_wi part.
            integral -= ds[i] * c.idle[i].clone();
        }
    }
    if paper {
        // ∫SOC dt = S̄·H + S̄·Δt_{N+1} − Σ ΔS_i (t_i + t_ci)/2 (just in time also
        // − Σ ΔS_i t_wi, above)
        integral += horizon * c.soc[0].clone();
        integral += m.product(
            c.soc[0].clone(),
            (b.soc_lo[0], paper_soc_hi, start_soc),
            overrun,
            (0.0, b.delay_hi[n], st.overrun_s),
        );
    } else {
        // ∫SOC dt = S_0 (t_1 + t_c1/2) + Σ S̄_i Z_i − Σ ΔS_i (t_i + t_ci)/2; just in
        // time the idle t_wi moves from Z_i to Z_{i−1} (to S_0's term for i = 1) and
        // − Σ ΔS_i t_wi joins the last sum (docs/model.md §2.1).
        integral += v.initial_soc * (c.drive[0].clone() + 0.5 * c.charge[0].clone());
        if jit {
            integral += v.initial_soc * c.idle[0].clone();
        }
        for i in 0..n {
            if jit {
                let (z, z_lo, z_hi, z0) = jit_z(req, b, c, sched, i);
                integral += m.product(
                    c.soc[i].clone(),
                    (b.soc_lo[i], v.max_soc, soc_start(i)),
                    z,
                    (z_lo, z_hi, z0),
                );
                continue;
            }
            let mut z = 0.5 * c.charge[i].clone() + c.idle[i].clone();
            // Under complementarity, t_ci/2 + t_wi ≤ max(ξ_i − t_i^L − t_ci^L/2, t_ci^U/2).
            let mut z_lo = 0.5 * b.charge_lo[i];
            let mut z_hi = (req.task_groups[i].window_s - b.drive_lo[i] - 0.5 * b.charge_lo[i])
                .max(0.5 * b.charge_hi[i]);
            let mut z0 = 0.5 * sched[i].charge_s + sched[i].idle_s;
            if i + 1 < n {
                z += c.drive[i + 1].clone() + 0.5 * c.charge[i + 1].clone();
                z_lo += b.drive_lo[i + 1] + 0.5 * b.charge_lo[i + 1];
                z_hi += b.drive_hi[i + 1] + 0.5 * b.charge_hi[i + 1];
                z0 += sched[i + 1].drive_s + 0.5 * sched[i + 1].charge_s;
            }
            integral += m.product(
                c.soc[i].clone(),
                (b.soc_lo[i], v.max_soc, soc_start(i)),
                z,
                (z_lo, z_hi, z0),
            );
        }
    }
    calendar += phys.b_s * integral;
    (calendar, phys.a_s * horizon)
}

/// Just in time, per group: Z_i = t_ci/2 + t_{i+1} + t_c(i+1)/2 + t_w(i+1) (Z_N = t_cN/2),
/// the time S̄_i weighs in ∫SOC dt, with its bounds and warm-start value. Under
/// complementarity group i+1 either idles (t + t_c + t_w = ξ − Δt ≤ ξ) or does not, so
/// t_{i+1} + t_c(i+1)/2 + t_w(i+1) ≤ max(ξ_{i+1} − t_c^L/2, t^U + t_c^U/2).
fn jit_z(
    req: &PlanRequest,
    b: &Bounds,
    c: &Core,
    sched: &[crate::model::types::ScheduleEntry],
    i: usize,
) -> (Expression, f64, f64, f64) {
    let mut z = 0.5 * c.charge[i].clone();
    let mut z_lo = 0.5 * b.charge_lo[i];
    let mut z_hi = 0.5 * b.charge_hi[i];
    let mut z0 = 0.5 * sched[i].charge_s;
    let j = i + 1;
    if j < req.task_groups.len() {
        z += c.drive[j].clone() + 0.5 * c.charge[j].clone() + c.idle[j].clone();
        z_lo += b.drive_lo[j] + 0.5 * b.charge_lo[j];
        z_hi += (req.task_groups[j].window_s - 0.5 * b.charge_lo[j])
            .max(b.drive_hi[j] + 0.5 * b.charge_hi[j]);
        z0 += sched[j].drive_s + 0.5 * sched[j].charge_s + sched[j].idle_s;
    }
    (z, z_lo, z_hi, z0)
}
