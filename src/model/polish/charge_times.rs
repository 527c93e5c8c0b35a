//! The exact charge-time step that ends every times solve (docs/model.md §5.3).
//!
//! The times LP prices the cycling of a charge by tangent planes of the C-rate
//! perspective, so where the best charge time is interior, its optimum sits where two
//! planes meet, off the true one. Just in time under `whole_horizon` that is the rule:
//! a charge that an idle absorbs costs b_s·q_i/2 per second more than idling at L_i, to
//! set against the cycling it saves (docs/model.md §2.1).
//!
//! With the targets fixed, so the SOC path and its rainflow cycles, what the charge times
//! cost, the drive times fixed, is exactly
//! Σ_i (C_rf/Q)·q_i·F(3600 q_i/t_c,i) + γ_i t_c,i + τ_i t_w,i + d_i L_{i+1} over the
//! simulated timeline (the max{} recursions; [`TimeCosts`]). That is convex in the charge
//! times: F of the C-rate 3600 q/t is convex in t, and each idle max(w − busy, 0) and
//! lateness max(busy − w, 0) is a convex function of the lateness before it, priced at
//! τ, d ≥ 0. Along a line it is a convex function of one variable, whose least a
//! golden-section search finds. The step searches two kinds of line, in sweeps until one
//! changes nothing:
//! - one charge time, the others fixed;
//! - an exchange: charge time moved from a group to the next one that charges, with the
//!   lateness between them carrying it, so that what comes after is unchanged. The LP
//!   leaves its charges at timeline kinks (a group that ends exactly at its window's end),
//!   where no single charge time can move for less, but an exchange can.
//!
//! A move is kept only when it costs less, so the step never returns a worse plan.

use super::golden_section;
use super::time_costs::TimeCosts;
use crate::model::degradation::Physics;
use crate::model::simulate::{simulate, GroupDecision};
use crate::model::types::PlanRequest;

/// Most sweeps of the single and exchange moves.
const SWEEPS: usize = 4;

/// The timeline of a plan with fixed targets and drive times.
struct Timeline {
    /// Drive time t_i and window w_i, in s.
    drive: Vec<f64>,
    window: Vec<f64>,
    /// Charge time t_c,i, in s (0 without a charge).
    charge: Vec<f64>,
    /// The lateness each group starts with, L_i (`late[n]` is the overrun), in s.
    late: Vec<f64>,
    costs: Vec<TimeCosts>,
    /// Σ_{j ≥ i} of group j's timeline cost γ_j t_c,j + τ_j t_w,j + d_j L_{j+1}.
    suffix: Vec<f64>,
}

impl Timeline {
    /// Group j's timeline cost with charge time `charge`, after lateness `late`, and the
    /// lateness it hands on.
    fn group(&self, j: usize, late: f64, charge: f64) -> (f64, f64) {
        let busy = late + self.drive[j] + charge;
        let (idle, next) = (
            (self.window[j] - busy).max(0.0),
            (busy - self.window[j]).max(0.0),
        );
        let k = &self.costs[j];
        (k.charge * charge + k.idle * idle + k.late * next, next)
    }

    /// The lateness and the suffix sums, from the charge times.
    fn settle(&mut self) {
        let n = self.drive.len();
        let mut cost = vec![0.0; n];
        for (j, c) in cost.iter_mut().enumerate() {
            let (group, next) = self.group(j, self.late[j], self.charge[j]);
            *c = group;
            self.late[j + 1] = next;
        }
        for j in (0..n).rev() {
            self.suffix[j] = cost[j] + self.suffix[j + 1];
        }
    }

    /// The timeline cost of groups i.. with the charge times of `changed` (groups ≥ i):
    /// group by group until past them and the lateness is what it was, then the old
    /// suffix.
    fn tail(&self, i: usize, changed: &[(usize, f64)]) -> f64 {
        let last = changed.iter().map(|&(j, _)| j).max().unwrap_or(i);
        let mut late = self.late[i];
        let mut cost = 0.0;
        for j in i..self.drive.len() {
            let charge = changed
                .iter()
                .find(|&&(k, _)| k == j)
                .map_or(self.charge[j], |&(_, t)| t);
            let (c, next) = self.group(j, late, charge);
            cost += c;
            if j >= last && next == self.late[j + 1] {
                return cost + self.suffix[j + 1];
            }
            late = next;
        }
        cost
    }
}

/// The least of a convex `f` over `[lo, hi]`, ends included: (argument, value).
fn golden(f: impl Fn(f64) -> f64, (lo, hi): (f64, f64)) -> (f64, f64) {
    let inner = golden_section(&f, (lo, hi), None);
    // The ends, where the optimum is as a rule (the slowest charge that fits).
    [inner, (lo, f(lo)), (hi, f(hi))]
        .into_iter()
        .fold((lo, f64::INFINITY), |m, p| if p.1 < m.1 { p } else { m })
}

/// Makes the charge times of `plan` the best along the module's lines, on the exact
/// objective, with `per_unit` = C_rf/Q of the plan's SOC path.
pub(super) fn exact_charge_times(
    req: &PlanRequest,
    phys: &Physics,
    per_unit: f64,
    plan: &mut [GroupDecision],
) {
    let v = &req.vehicle;
    let sim = simulate(req, phys, v.initial_soc, plan);
    let n = plan.len();
    let mut line = Timeline {
        drive: sim.schedule.iter().map(|e| e.drive_s).collect(),
        window: req.task_groups.iter().map(|g| g.window_s).collect(),
        charge: sim.schedule.iter().map(|e| e.charge_s).collect(),
        late: sim
            .schedule
            .iter()
            .map(|e| e.delay_s)
            .chain([sim.overrun_s])
            .collect(),
        costs: (0..n).map(|i| TimeCosts::of(req, phys, &sim, i)).collect(),
        suffix: vec![0.0; n + 1],
    };
    line.settle();
    // Each charging group's q and its charge time's box.
    let charges: Vec<Option<(f64, (f64, f64))>> = sim
        .schedule
        .iter()
        .map(|e| {
            e.c_rate.map(|_| {
                let q = e.soc_after_charge - e.soc_after_tasks;
                (q, (3600.0 * q / v.c_rate.max, 3600.0 * q / v.c_rate.min))
            })
        })
        .collect();
    let cycling = |q: f64, t: f64| per_unit * q * phys.c_rate_factor(3600.0 * q / t);
    for _ in 0..SWEEPS {
        let mut moved = false;
        for i in 0..n {
            let Some((q, (lo, hi))) = charges[i] else {
                continue;
            };
            // One charge time.
            let cost = |t: f64| cycling(q, t) + line.tail(i, &[(i, t)]);
            let (t, best) = golden(cost, (lo, hi));
            if best < cost(line.charge[i]) {
                line.charge[i] = t;
                line.settle();
                moved = true;
            }
            // An exchange with the next group that charges, through lateness only.
            let Some(j) = (i + 1..n).find(|&j| line.late[j] <= 0.0 || charges[j].is_some()) else {
                continue;
            };
            let (Some((qj, (lo_j, hi_j))), true) = (charges[j], line.late[j] > 0.0) else {
                continue;
            };
            let (ti, tj) = (line.charge[i], line.charge[j]);
            // δ moves from i to j: t_c,i − δ ≥ lo, t_c,j + δ ≤ hi_j, and so on.
            let cost = |d: f64| {
                cycling(q, ti - d) + cycling(qj, tj + d) + line.tail(i, &[(i, ti - d), (j, tj + d)])
            };
            let (d, best) = golden(cost, ((ti - hi).max(lo_j - tj), (ti - lo).min(hi_j - tj)));
            if best < cost(0.0) {
                line.charge[i] = ti - d;
                line.charge[j] = tj + d;
                line.settle();
                moved = true;
            }
        }
        if !moved {
            break;
        }
    }
    for (((d, c), &t), e) in plan
        .iter_mut()
        .zip(&charges)
        .zip(&line.charge)
        .zip(&sim.schedule)
    {
        if let (Some((q, _)), true) = (c, t != e.charge_s) {
            d.c_rate = (3600.0 * q / t).clamp(v.c_rate.min, v.c_rate.max);
        }
    }
}
