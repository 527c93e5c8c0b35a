//! The times step: with the target SOCs fixed, the exact LP in the drive, charge, idle and
//! delay times (docs/model.md §5.3).
//!
//! The SOC path is fixed, so its rainflow cycles are, and every charge costs the cycles'
//! cost per unit charged, C_rf/Q, at 1 C: the charge term is (C_rf/Q)·Σ_i q_i·e^{β(c_i−1)},
//! exact up to the tangent planes of the C-rate perspective; the charge-time step
//! (charge_times.rs) then makes each charge time exact on its own.
//!
//! Polishing solves this LP for many plans of one request (every refit of a rejected
//! candidate), and the plans differ only in their numbers: the LP's shape (five columns
//! and 1 + [`CUTS`] rows a group) is the request's. So the model is built once per
//! request and each solve changes only costs and bounds, which HiGHS re-solves from the
//! last optimal basis (N = 5: 0.6 ms a solve with a model built each time, about 0.05 ms
//! warm; docs/performance.md).

use highs::{HighsModelStatus, HighsSolutionStatus, RowProblem, Sense};

use super::charge_times::exact_charge_times;
use super::time_costs::TimeCosts;
use super::Stop;
use crate::model::degradation::Physics;
use crate::model::lp::{configure, psi, seconds_until, tangent_points};
use crate::model::simulate::{
    cycles_fade_at_1c_ah, simulate, CycleScratch, GroupDecision, Simulation, NO_CHARGE_SOC,
};
use crate::model::types::PlanRequest;

/// Tangent planes of the C-rate perspective in the times LP.
const CUTS: usize = 32;
/// HiGHS objective units per Ah (the LP's costs are ~10⁻⁸ Ah/s).
const SCALE: f64 = 1e3;
/// Columns of a group: drive t, charge t_c, idle t_w, lateness L and the charge term η'
/// (η = (C_rf/Q)·η', so that the cut rows do not change with C_rf/Q).
const COLS: usize = 5;
const DRIVE: usize = 0;
const CHARGE: usize = 1;
const IDLE: usize = 2;
const LATE: usize = 3;
const ETA: usize = 4;

/// The times LP of one request, re-solved for each plan.
pub(super) struct TimesLp {
    /// The HiGHS model with the last plan's numbers, or `None` before the first solve and
    /// after a solve that HiGHS refused (the next one builds it again).
    model: Option<highs::Model>,
    /// Per tangent point c_k: ψ'(c_k), the cut's q coefficient, and (ψ(c_k) − c_k ψ'(c_k))/3600,
    /// its t_c coefficient.
    cuts: Vec<(f64, f64)>,
    /// The numbers of the next solve, laid out as HiGHS's columns and rows.
    cost: Vec<f64>,
    col_lower: Vec<f64>,
    col_upper: Vec<f64>,
    row_lower: Vec<f64>,
    row_upper: Vec<f64>,
    /// Whether each group of the last plan charges, and its q.
    charges: Vec<Option<f64>>,
    /// The chain rows' duals of the last optimal solve, in Ah per second of a group's
    /// busy time (empty before the first), for [`TimesLp::refit_bound`].
    duals: Vec<f64>,
    scratch: CycleScratch,
}

impl TimesLp {
    /// The LP of `req`, built at the first solve.
    pub(super) fn new(req: &PlanRequest, phys: &Physics) -> Self {
        let v = &req.vehicle;
        let cuts = tangent_points(v.c_rate.min, v.c_rate.max, CUTS)
            .into_iter()
            .map(|c| (psi(phys.beta, c).1, cut_dt(phys.beta, c)))
            .collect::<Vec<_>>();
        let n = req.task_groups.len();
        let rows_per_group = 1 + cuts.len();
        // Group i's rows: the chain L_i − t_w,i − L_{i−1} − t_i − t_c,i = −w_i, then the cuts
        // (their right-hand sides change with q_i).
        let mut row_lower = vec![f64::NEG_INFINITY; n * rows_per_group];
        let mut row_upper = vec![f64::INFINITY; n * rows_per_group];
        for (i, g) in req.task_groups.iter().enumerate() {
            row_lower[i * rows_per_group] = -g.window_s;
            row_upper[i * rows_per_group] = -g.window_s;
        }
        Self {
            model: None,
            cuts,
            cost: vec![0.0; n * COLS],
            col_lower: vec![0.0; n * COLS],
            col_upper: vec![f64::INFINITY; n * COLS],
            row_lower,
            row_upper,
            charges: vec![None; n],
            duals: Vec::new(),
            scratch: CycleScratch::default(),
        }
    }

    /// `current`'s target SOCs at their best drive, charge, idle and delay times, or
    /// `None` when HiGHS does not end optimal (or `stop` passes first). The LP's charge
    /// times are then made exact one by one ([`exact_charge_times`]).
    pub(super) fn solve(
        &mut self,
        req: &PlanRequest,
        phys: &Physics,
        current: &[GroupDecision],
        stop: Stop,
    ) -> Option<Vec<GroupDecision>> {
        if current.is_empty() {
            return None;
        }
        let per_unit = self.set_numbers(req, phys, current);
        let mut model = match self.model.take() {
            Some(model) => model,
            None => self.build()?,
        };
        self.load(&mut model)?;
        model
            .try_set_option("time_limit", seconds_until(stop.at))
            .ok()?;
        let solved = model.try_solve().ok()?;
        let optimal = solved.status() == HighsModelStatus::Optimal
            && solved.primal_solution_status() == HighsSolutionStatus::Feasible;
        let plan = optimal.then(|| {
            let solution = solved.get_solution();
            let rows_per_group = self.rows_per_group();
            self.duals.clear();
            self.duals.extend(
                (0..current.len()).map(|i| solution.dual_rows()[i * rows_per_group] / SCALE),
            );
            let mut plan = self.read(req, current, solution.columns());
            exact_charge_times(req, phys, per_unit, &mut plan);
            plan
        });
        self.model = Some(solved.into());
        plan
    }

    /// The costs and bounds of `current` (docs/model.md §5.3); returns C_rf/Q of its SOC
    /// path ([`cycles_per_unit`]).
    fn set_numbers(&mut self, req: &PlanRequest, phys: &Physics, current: &[GroupDecision]) -> f64 {
        let v = &req.vehicle;
        let (c_lo, c_hi) = (v.c_rate.min, v.c_rate.max);
        let fixed = simulate(req, phys, v.initial_soc, current);
        let per_unit = cycles_per_unit(phys, &fixed, &mut self.scratch);
        let rows_per_group = self.rows_per_group();
        for (i, (g, e)) in req.task_groups.iter().zip(&fixed.schedule).enumerate() {
            // As the simulation has it: a target below the SOC after the tasks is no
            // charge, and the robot goes on from that SOC.
            let q = e.soc_after_charge - e.soc_after_tasks;
            let col = |k: usize| i * COLS + k;
            self.col_lower[col(DRIVE)] = g.distance_m / v.speed_mps.max;
            self.col_upper[col(DRIVE)] = g.distance_m / v.speed_mps.min;
            let charges = q > NO_CHARGE_SOC;
            self.charges[i] = charges.then_some(q);
            let (tc_lo, tc_hi) = if charges {
                (3600.0 * q / c_hi, 3600.0 * q / c_lo)
            } else {
                (0.0, 0.0)
            };
            self.col_lower[col(CHARGE)] = tc_lo;
            self.col_upper[col(CHARGE)] = tc_hi;
            // η'_i ≥ ψ'(c_k)·q_i + (ψ(c_k) − c_k ψ'(c_k))·t_c/3600 for every c_k.
            let q_cut = if charges { q } else { 0.0 };
            for (k, &(dq, _)) in self.cuts.iter().enumerate() {
                self.row_upper[i * rows_per_group + 1 + k] = -dq * q_cut;
            }
            let k = TimeCosts::of(req, phys, &fixed, i);
            self.cost[col(DRIVE)] = SCALE * k.drive;
            self.cost[col(CHARGE)] = SCALE * k.charge;
            self.cost[col(IDLE)] = SCALE * k.idle;
            self.cost[col(LATE)] = SCALE * k.late;
            self.cost[col(ETA)] = SCALE * if charges { per_unit } else { 0.0 };
        }
        per_unit
    }

    /// The LP's shape, with the current numbers and the settings of every solve.
    fn build(&self) -> Option<highs::Model> {
        let mut lp = RowProblem::default();
        let cols: Vec<highs::Col> = (0..self.cost.len())
            .map(|j| lp.add_column(self.cost[j], self.col_lower[j]..=self.col_upper[j]))
            .collect();
        for i in 0..self.charges.len() {
            let col = |k: usize| cols[i * COLS + k];
            // L_i − t_w,i = L_{i−1} + t_i + t_c,i − w_i.
            let mut chain = vec![
                (col(LATE), 1.0),
                (col(IDLE), -1.0),
                (col(DRIVE), -1.0),
                (col(CHARGE), -1.0),
            ];
            if i > 0 {
                chain.push((cols[(i - 1) * COLS + LATE], -1.0));
            }
            let chain_row = i * self.rows_per_group();
            lp.add_row(self.row_lower[chain_row]..=self.row_upper[chain_row], chain);
            for (k, &(_, dt)) in self.cuts.iter().enumerate() {
                let upper = self.row_upper[chain_row + 1 + k];
                lp.add_row(..=upper, [(col(CHARGE), dt), (col(ETA), -1.0)]);
            }
        }
        let mut model = lp.try_optimise(Sense::Minimise).ok()?;
        configure(&mut model, 1e-3, 0.0).ok()?;
        // The LP is banded and small per group: presolve costs more than it saves (N = 200:
        // 44 ms an LP with it, 17 ms without, the same optimum; docs/performance.md).
        model.try_set_option("presolve", "off").ok()?;
        Some(model)
    }

    /// Hands the current numbers to `model`, which keeps its basis.
    fn load(&self, model: &mut highs::Model) -> Option<()> {
        let (cols, rows) = (self.cost.len(), self.row_upper.len());
        let ptr = model.as_mut_ptr();
        let last_col = highs_sys::HighsInt::try_from(cols).ok()? - 1;
        let last_row = highs_sys::HighsInt::try_from(rows).ok()? - 1;
        // SAFETY: `ptr` is `model`'s live Highs instance; every slice holds `cols` (or
        // `rows`) values, the length of the range [0, last] passed with it.
        let ok = unsafe {
            highs_sys::Highs_changeColsCostByRange(ptr, 0, last_col, self.cost.as_ptr())
                != highs_sys::kHighsStatusError
                && highs_sys::Highs_changeColsBoundsByRange(
                    ptr,
                    0,
                    last_col,
                    self.col_lower.as_ptr(),
                    self.col_upper.as_ptr(),
                ) != highs_sys::kHighsStatusError
                && highs_sys::Highs_changeRowsBoundsByRange(
                    ptr,
                    0,
                    last_row,
                    self.row_lower.as_ptr(),
                    self.row_upper.as_ptr(),
                ) != highs_sys::kHighsStatusError
        };
        ok.then_some(())
    }

    /// Rows of a group: the chain row and the cuts.
    fn rows_per_group(&self) -> usize {
        1 + self.cuts.len()
    }

    /// The plan of a solution: `current`'s targets, the speeds of the drive times and the
    /// C-rates of the charge times.
    fn read(&self, req: &PlanRequest, current: &[GroupDecision], x: &[f64]) -> Vec<GroupDecision> {
        let v = &req.vehicle;
        (0..current.len())
            .map(|i| {
                let t = x[i * COLS + DRIVE];
                let c_rate = match self.charges[i] {
                    Some(q) => {
                        (3600.0 * q / x[i * COLS + CHARGE]).clamp(v.c_rate.min, v.c_rate.max)
                    }
                    None => current[i].c_rate,
                };
                GroupDecision {
                    target_soc: current[i].target_soc,
                    speed_mps: (req.task_groups[i].distance_m / t)
                        .clamp(v.speed_mps.min, v.speed_mps.max),
                    c_rate,
                }
            })
            .collect()
    }

    /// A lower bound on the exact objective of the targets of `sim` (a plan simulated at
    /// its own times, whose exact objective is `objective`) at any drive, charge, idle and
    /// delay times: what [`TimesLp::solve`] could make of them at best. `None` before
    /// the first solve, or where the bound is not finite.
    ///
    /// The targets fixed, the exact objective is a constant plus the time cost
    /// Σ_i α_i t_i + γ_i t_c,i + τ_i t_w,i + d_i L_i + (C_rf/Q)·q_i·F(3600 q_i/t_c,i) of the
    /// LP, with F exact. So objective − time cost(sim's times) is the constant, and the
    /// Lagrangian of the chain rows at any multipliers y bounds the least time cost from
    /// below (weak duality): Σ_i min over the boxes of the terms with coefficients shifted by
    /// y_i, − Σ_i y_i w_i, the idle in [0, w_i] and the lateness in [0, the busy time
    /// before it]. The bound holds whatever y is; y is the last solve's duals, moved
    /// into the set where the idle's and the lateness's coefficients stay ≥ 0
    /// (τ_i + y_i ≥ 0, d_i − y_i + y_{i+1} ≥ 0), which only makes it tight.
    pub(super) fn refit_bound(
        &mut self,
        req: &PlanRequest,
        phys: &Physics,
        sim: &Simulation,
        objective: f64,
    ) -> Option<f64> {
        let n = sim.schedule.len();
        if self.duals.len() != n || n == 0 {
            return None;
        }
        let v = &req.vehicle;
        let per_unit = cycles_per_unit(phys, sim, &mut self.scratch);
        // The coefficients (α, γ, τ, d) of each group, and the time cost at sim's times.
        let costs: Vec<TimeCosts> = (0..n).map(|i| TimeCosts::of(req, phys, sim, i)).collect();
        let mut time_cost = 0.0;
        for (i, (e, k)) in sim.schedule.iter().zip(&costs).enumerate() {
            let late = sim
                .schedule
                .get(i + 1)
                .map_or(sim.overrun_s, |next| next.delay_s);
            time_cost +=
                k.drive * e.drive_s + k.charge * e.charge_s + k.idle * e.idle_s + k.late * late;
            if let Some(c) = e.c_rate {
                let q = e.soc_after_charge - e.soc_after_tasks;
                time_cost += per_unit * q * phys.c_rate_factor(c);
            }
        }
        // y, moved towards the set where the idle's and the lateness's coefficients stay
        // ≥ 0, from the last group back (where rounding leaves that set empty, at its
        // lower end: the boxes below price what is left).
        let mut y = vec![0.0; n + 1];
        for i in (0..n).rev() {
            let (lo, hi) = (-costs[i].idle, costs[i].late + y[i + 1]);
            y[i] = self.duals[i].clamp(lo, hi.max(lo));
        }
        let mut least = 0.0;
        // L_i ≤ Σ_{j ≤ i} of the slowest drive and charge: no group is later than all the
        // busy time before it.
        let mut late_max = 0.0;
        for (i, (e, g)) in sim.schedule.iter().zip(&req.task_groups).enumerate() {
            let k = &costs[i];
            let (t_lo, t_hi) = (
                g.distance_m / v.speed_mps.max,
                g.distance_m / v.speed_mps.min,
            );
            least += ((k.drive + y[i]) * t_lo).min((k.drive + y[i]) * t_hi) - y[i] * g.window_s;
            late_max += t_hi;
            if e.c_rate.is_some() {
                let q = e.soc_after_charge - e.soc_after_tasks;
                let box_ = (3600.0 * q / v.c_rate.max, 3600.0 * q / v.c_rate.min);
                least += convex_min_below(phys, k.charge + y[i], per_unit * q, q, box_);
                late_max += box_.1;
            }
            // The idle's box [0, w_i] and the lateness's [0, L_i's most].
            least += (k.idle + y[i]).min(0.0) * g.window_s;
            least += (k.late - y[i] + y[i + 1]).min(0.0) * late_max;
        }
        let bound = objective - time_cost + least;
        bound.is_finite().then_some(bound)
    }
}

/// The t_c coefficient of the perspective's tangent cut at C-rate `c`, (ψ(c) − c ψ'(c))/3600.
fn cut_dt(beta: f64, c: f64) -> f64 {
    let (f, df) = psi(beta, c);
    (f - c * df) / 3600.0
}

/// C_rf/Q of `sim`'s SOC path: its rainflow cycles' cost at 1 C per unit of SOC charged
/// (docs/model.md §3.1: F̄ weighs each charge's C-rate factor by its q), 0 without a
/// charge.
fn cycles_per_unit(phys: &Physics, sim: &Simulation, scratch: &mut CycleScratch) -> f64 {
    let charged: f64 = sim
        .schedule
        .iter()
        .filter(|e| e.c_rate.is_some())
        .map(|e| e.soc_after_charge - e.soc_after_tasks)
        .sum();
    if charged > 0.0 {
        cycles_fade_at_1c_ah(phys, &sim.schedule, scratch) / charged
    } else {
        0.0
    }
}

/// Steps of the bisection in [`convex_min_below`].
const BISECTIONS: usize = 24;

/// A lower bound on the least of h(t) = a·t + k·F(3600 q/t) over t in `[lo, hi]` (convex:
/// F(c) = e^{β(c−1)} rises and is convex in c, which is convex and falling in t): h at an
/// end where h' says the least is there, else the tangents at the ends of a bisected
/// bracket of h' = 0, where they cross.
fn convex_min_below(phys: &Physics, a: f64, k: f64, q: f64, (lo, hi): (f64, f64)) -> f64 {
    let h = |t: f64| {
        let c = 3600.0 * q / t;
        let f = k * phys.c_rate_factor(c);
        (a * t + f, a - f * phys.beta * c / t)
    };
    let (mut l, mut r) = (lo, hi);
    let (mut hl, mut hr) = (h(l), h(r));
    if hl.1 >= 0.0 || hi <= lo {
        return hl.0;
    }
    if hr.1 <= 0.0 {
        return hr.0;
    }
    for _ in 0..BISECTIONS {
        let m = 0.5 * (l + r);
        let hm = h(m);
        if hm.1 < 0.0 {
            (l, hl) = (m, hm);
        } else {
            (r, hr) = (m, hm);
        }
    }
    // Tangents y = h(l) + h'(l)(t − l) and y = h(r) + h'(r)(t − r), h'(l) < 0 < h'(r).
    let t = (hr.0 - hl.0 + hl.1 * l - hr.1 * r) / (hl.1 - hr.1);
    hl.0 + hl.1 * (t - l)
}

#[cfg(test)]
#[path = "times_tests.rs"]
mod tests;
