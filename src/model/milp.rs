//! The MILP of MODEL.md §4 (the paper's eq. 22, corrected), built with good_lp
//! and solved with HiGHS.
//!
//! The model is assembled by [`Builder`], which records every column's bounds
//! and a warm-start value (the fastest feasible plan, MODEL.md §6 rules at the
//! lowest feasible target SOC) so that HiGHS always holds an incumbent, even
//! when a tiny time limit stops it early. The HiGHS model is taken out of
//! good_lp (`into_inner`) to read a truthful status, gap and dual bound.

use std::collections::HashMap;
use std::time::Instant;

use good_lp::solvers::highs::highs;
use good_lp::{variable, Constraint, Expression, ProblemVariables, Solution, SolutionStatus};
use good_lp::{SolverModel, Variable};
use highs::HighsModelStatus;

use super::degradation::Physics;
use super::simulate::{simulate, GroupDecision, Simulation, NO_CHARGE_SOC};
use super::types::{
    CalendarForm, DecisionMode, PlanRequest, SolveError, SolveErrorCode, SolverStats, SolverStatus,
};

/// The objective is passed to HiGHS in mAh, so that its absolute tolerances
/// (1e-6) do not end the search early on objectives of a few Ah (MODEL.md §4).
const OBJECTIVE_SCALE: f64 = 1000.0;
/// Default number of tangent planes of the C-rate perspective cuts (MODEL.md §4).
pub const DEFAULT_TANGENT_POINTS: usize = 16;
/// HiGHS primal heuristics switched off on every solve (the warm start stands in for them).
const PRIMAL_HEURISTICS: &[&str] = &[
    "mip_heuristic_run_root_reduced_cost",
    "mip_heuristic_run_zi_round",
    "mip_heuristic_run_shifting",
    "mip_heuristic_run_rins",
    "mip_heuristic_run_rens",
    "mip_heuristic_run_feasibility_jump",
];
/// A range narrower than this (relative) is treated as a single value: the product is then linear.
const DEGENERATE: f64 = 1e-12;

/// How the choice of rectangle (cell) is written (MODEL.md §4, correction 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RectangleForm {
    /// Disaggregated (convex-hull) form: one copy of S̄ and X per cell, bounded by the
    /// cell's binary times the cell's bounds. Membership is built in.
    #[default]
    ConvexHull,
    /// Big-M per cell with the smallest valid M. `membership: false` drops the
    /// cell-membership constraints, as the paper does; only tests use that, to show
    /// why they are needed.
    BigM {
        /// Whether S̄ and X are forced into the chosen cell.
        membership: bool,
    },
}

/// Knobs of the formulation that are not part of the API: benchmarks and tests use them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MilpOptions {
    /// Form of the rectangle disjunction.
    pub rectangles: RectangleForm,
    /// Number K of tangent planes of the C-rate perspective cuts.
    pub tangent_points: usize,
    /// Whether HiGHS gets the warm start.
    pub warm_start: bool,
    /// Paper mode: fix S̄ at its lower bound S_min + max ΔS_i, where it is provably
    /// optimal (S̄ changes no time and no charge amount, and every calendar term grows
    /// with it). The products with S̄ then become linear and exact, and the MILP an LP.
    pub fix_paper_soc: bool,
    /// Tighten the time bounds by dominance when lateness is costly enough (see
    /// [`lateness_is_dominated`]): a group that ends late drives and charges at full speed.
    pub dominance_bounds: bool,
    /// Per-group mode: improve the MILP's plan on the exact objective by alternating
    /// the two exact LPs (target SOCs fixed, times fixed); see `polish.rs`.
    pub polish: bool,
    /// Let HiGHS print its log on stdout (diagnosis only).
    pub highs_log: bool,
    /// Convex-hull form: on a time axis that starts at 0 (idle, overrun), the cells of the
    /// first time interval use the plane w = S_c·X, exact on the X = 0 edge, instead of
    /// the centre plane, which is (ΔS/2)(Δτ/2) below the product there. Idle and overrun
    /// are 0 in most groups of most plans, and the MILP would otherwise "save" on a
    /// product that is really 0 by moving S̄ to a cell's lower edge.
    pub zero_edge: bool,
}

impl Default for MilpOptions {
    fn default() -> Self {
        Self {
            rectangles: RectangleForm::ConvexHull,
            tangent_points: DEFAULT_TANGENT_POINTS,
            warm_start: true,
            fix_paper_soc: true,
            dominance_bounds: true,
            polish: true,
            highs_log: false,
            zero_edge: true,
        }
    }
}

/// What the MILP decided, with its statistics.
#[derive(Debug, Clone)]
pub struct MilpOutcome {
    /// One decision per group (paper mode: all the same).
    pub decisions: Vec<GroupDecision>,
    /// S̄_0 the plan starts from (paper mode: the target SOC).
    pub initial_soc: f64,
    /// Solver statistics.
    pub stats: SolverStats,
    /// Σ|w − S̄·X| / Σ|S̄·X| over the bilinear products, at the MILP solution.
    pub product_rel_error: f64,
    /// t_i of the MILP solution, in s.
    pub drive_s: Vec<f64>,
    /// t_ci of the MILP solution, in s.
    pub charge_s: Vec<f64>,
}

/// One bilinear product w ≈ s·x, kept to measure its error after the solve.
struct Product {
    w: Expression,
    s: Expression,
    x: Expression,
    /// Largest |w − s·x| over the box: (ΔS/2)(Δτ/2) of a cell, 0 when exact.
    max_error: f64,
}

/// Column values of a HiGHS solution, readable through good_lp expressions.
pub(crate) struct Columns<'a> {
    pub(crate) index: &'a HashMap<Variable, usize>,
    pub(crate) values: &'a [f64],
}

impl Solution for Columns<'_> {
    fn status(&self) -> SolutionStatus {
        SolutionStatus::Optimal
    }
    fn value(&self, variable: Variable) -> f64 {
        self.index.get(&variable).map_or(0.0, |&i| self.values[i])
    }
}

/// Collects columns (with bounds and warm-start values), rows and products.
struct Builder {
    vars: ProblemVariables,
    start: Vec<f64>,
    binaries: u64,
    rows: Vec<Constraint>,
    products: Vec<Product>,
    form: RectangleForm,
    zero_edge: bool,
    soc_intervals: usize,
    time_intervals: usize,
}

fn degenerate(lo: f64, hi: f64) -> bool {
    hi - lo <= DEGENERATE * hi.abs().max(lo.abs()).max(1.0)
}

/// Grid points lo = g_1 < … < g_{n+1} = hi (MODEL.md §4, correction 1).
fn grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..=n)
        .map(|j| {
            if j == n {
                hi
            } else {
                lo + (hi - lo) * j as f64 / n as f64
            }
        })
        .collect()
}

/// The plane w = S_c·X of a cell [s_lo, s_hi] × [0, τ]: exact on the X = 0 edge, the
/// least-squares plane over the four corners among those exact there. Its error,
/// (S_c − S)·X, is at most (ΔS/2)·τ, at X = τ. Returns (A, B, C) of w = A + B·S + C·X.
pub fn zero_edge_plane(s_lo: f64, s_hi: f64) -> (f64, f64, f64) {
    (0.0, 0.0, 0.5 * (s_lo + s_hi))
}

/// Index of the interval of `g` that holds `v` (clamped to the grid).
fn cell_of(g: &[f64], v: f64) -> usize {
    let n = g.len() - 1;
    (0..n).find(|&j| v <= g[j + 1]).unwrap_or(n - 1)
}

/// The least-squares plane over a cell's four corners in closed form: the tangent plane
/// at the cell centre, w = S_c·X + X_c·S − S_c·X_c (MODEL.md §4, correction 3).
/// Returns (A, B, C) of w = A + B·S + C·X (paper eq. 16).
pub fn cell_plane(s_lo: f64, s_hi: f64, x_lo: f64, x_hi: f64) -> (f64, f64, f64) {
    let sc = 0.5 * (s_lo + s_hi);
    let xc = 0.5 * (x_lo + x_hi);
    (-sc * xc, xc, sc)
}

impl Builder {
    fn var(&mut self, lo: f64, hi: f64, start: f64) -> Variable {
        let hi = hi.max(lo);
        self.start.push(start.clamp(lo, hi));
        self.vars.add(variable().min(lo).max(hi))
    }

    fn binary(&mut self, on: bool) -> Variable {
        self.binaries += 1;
        self.start.push(if on { 1.0 } else { 0.0 });
        self.vars.add(variable().binary())
    }

    fn row(&mut self, c: Constraint) {
        self.rows.push(c);
    }

    /// w ≈ s·x by the rectangle method over [s_lo, s_hi] × [x_lo, x_hi] (MODEL.md §4).
    /// `s0`, `x0` are the warm-start values. Returns the expression of w.
    #[allow(clippy::too_many_arguments)]
    fn product(
        &mut self,
        s: Expression,
        (s_lo, s_hi, s0): (f64, f64, f64),
        x: Expression,
        (x_lo, x_hi, x0): (f64, f64, f64),
    ) -> Expression {
        let mut max_error = 0.0;
        let w = if degenerate(s_lo, s_hi) {
            // s is fixed: the product is linear and exact.
            x.clone() * s_hi
        } else if degenerate(x_lo, x_hi) {
            s.clone() * x_hi
        } else {
            let gs = grid(s_lo, s_hi, self.soc_intervals);
            let gx = grid(x_lo, x_hi, self.time_intervals);
            let hull = self.form == RectangleForm::ConvexHull;
            let zero_edge = hull && self.zero_edge && x_lo == 0.0;
            // Centre planes are off by (ΔS/2)(Δτ/2) at the corners; edge planes by (ΔS/2)Δτ.
            let edge_factor = if zero_edge { 0.5 } else { 0.25 };
            max_error = edge_factor * (gs[1] - gs[0]) * (gx[1] - gx[0]);
            if gs.len() == 2 && gx.len() == 2 {
                // One cell: no choice to make, the plane is the whole approximation.
                let (a, b, c) = if zero_edge {
                    zero_edge_plane(s_lo, s_hi)
                } else {
                    cell_plane(s_lo, s_hi, x_lo, x_hi)
                };
                s.clone() * b + x.clone() * c + a
            } else {
                match self.form {
                    RectangleForm::ConvexHull => {
                        self.hull_product(&s, &gs, s0, &x, &gx, x0, zero_edge)
                    }
                    RectangleForm::BigM { membership } => {
                        self.big_m_product(&s, &gs, s0, &x, &gx, x0, membership)
                    }
                }
            }
        };
        self.products.push(Product {
            w: w.clone(),
            s,
            x,
            max_error,
        });
        w
    }

    /// Convex-hull (disaggregated) form of the cell disjunction.
    #[allow(clippy::too_many_arguments)]
    fn hull_product(
        &mut self,
        s: &Expression,
        gs: &[f64],
        s0: f64,
        x: &Expression,
        gx: &[f64],
        x0: f64,
        zero_edge: bool,
    ) -> Expression {
        let (j0, k0) = (cell_of(gs, s0), cell_of(gx, x0));
        let mut pick = Expression::from(0.0);
        let mut s_sum = Expression::from(0.0);
        let mut x_sum = Expression::from(0.0);
        let mut w = Expression::from(0.0);
        for j in 0..gs.len() - 1 {
            for k in 0..gx.len() - 1 {
                let here = j == j0 && k == k0;
                let z = self.binary(here);
                let sj = self.var(0.0, gs[j + 1], if here { s0 } else { 0.0 });
                let xk = self.var(0.0, gx[k + 1], if here { x0 } else { 0.0 });
                self.row((gs[j] * z).leq(sj));
                self.row((gs[j + 1] * z).geq(sj));
                self.row((gx[k] * z).leq(xk));
                self.row((gx[k + 1] * z).geq(xk));
                let (a, b, c) = if zero_edge && k == 0 {
                    zero_edge_plane(gs[j], gs[j + 1])
                } else {
                    cell_plane(gs[j], gs[j + 1], gx[k], gx[k + 1])
                };
                w += a * z + b * sj + c * xk;
                pick += z;
                s_sum += sj;
                x_sum += xk;
            }
        }
        self.row(pick.eq(1.0));
        self.row(s_sum.eq(s.clone()));
        self.row(x_sum.eq(x.clone()));
        w
    }

    /// Big-M form (paper eqs. 20–21) with the smallest valid M per cell.
    #[allow(clippy::too_many_arguments)]
    fn big_m_product(
        &mut self,
        s: &Expression,
        gs: &[f64],
        s0: f64,
        x: &Expression,
        gx: &[f64],
        x0: f64,
        membership: bool,
    ) -> Expression {
        let (j0, k0) = (cell_of(gs, s0), cell_of(gx, x0));
        let corners = |a: f64, b: f64, c: f64| {
            let (s_lo, s_hi) = (gs[0], gs[gs.len() - 1]);
            let (x_lo, x_hi) = (gx[0], gx[gx.len() - 1]);
            [(s_lo, x_lo), (s_lo, x_hi), (s_hi, x_lo), (s_hi, x_hi)].map(|(u, v)| a + b * u + c * v)
        };
        // Bounds of w: with membership, each plane evaluated on its own cell's corners;
        // without it (the paper's form), any plane anywhere in the box.
        let mut w_lo = f64::INFINITY;
        let mut w_hi = f64::NEG_INFINITY;
        for j in 0..gs.len() - 1 {
            for k in 0..gx.len() - 1 {
                let (a, b, c) = cell_plane(gs[j], gs[j + 1], gx[k], gx[k + 1]);
                let values = if membership {
                    [
                        (gs[j], gx[k]),
                        (gs[j], gx[k + 1]),
                        (gs[j + 1], gx[k]),
                        (gs[j + 1], gx[k + 1]),
                    ]
                    .map(|(u, v)| a + b * u + c * v)
                } else {
                    corners(a, b, c)
                };
                for value in values {
                    w_lo = w_lo.min(value);
                    w_hi = w_hi.max(value);
                }
            }
        }
        let (a0, b0, c0) = cell_plane(gs[j0], gs[j0 + 1], gx[k0], gx[k0 + 1]);
        let wv = self.var(w_lo, w_hi, a0 + b0 * s0 + c0 * x0);
        let mut pick = Expression::from(0.0);
        let mut s_lo_sel = Expression::from(0.0);
        let mut s_hi_sel = Expression::from(0.0);
        let mut x_lo_sel = Expression::from(0.0);
        let mut x_hi_sel = Expression::from(0.0);
        for j in 0..gs.len() - 1 {
            for k in 0..gx.len() - 1 {
                let z = self.binary(j == j0 && k == k0);
                let (a, b, c) = cell_plane(gs[j], gs[j + 1], gx[k], gx[k + 1]);
                let vals = corners(a, b, c);
                let p_max = vals.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let p_min = vals.iter().cloned().fold(f64::INFINITY, f64::min);
                let m_ge = (p_max - w_lo).max(0.0);
                let m_le = (w_hi - p_min).max(0.0);
                let plane = s.clone() * b + x.clone() * c + a;
                self.row((wv + m_ge * (1.0 - z)).geq(plane.clone()));
                self.row((wv - m_le * (1.0 - z)).leq(plane));
                pick += z;
                s_lo_sel += gs[j] * z;
                s_hi_sel += gs[j + 1] * z;
                x_lo_sel += gx[k] * z;
                x_hi_sel += gx[k + 1] * z;
            }
        }
        self.row(pick.eq(1.0));
        if membership {
            self.row(s_lo_sel.leq(s.clone()));
            self.row(s_hi_sel.geq(s.clone()));
            self.row(x_lo_sel.leq(x.clone()));
            self.row(x_hi_sel.geq(x.clone()));
        }
        wv.into()
    }
}

/// ψ(c) = c·e^{β(c−1)} and ψ'(c) = e^{β(c−1)}(1 + βc).
pub(crate) fn psi(beta: f64, c: f64) -> (f64, f64) {
    let e = (beta * (c - 1.0)).exp();
    (c * e, e * (1.0 + beta * c))
}

/// Tangent points c_k evenly spaced over [c^L, c^U], both ends included.
pub(crate) fn tangent_points(c_lo: f64, c_hi: f64, k: usize) -> Vec<f64> {
    if degenerate(c_lo, c_hi) || k < 2 {
        return vec![c_lo];
    }
    (0..k)
        .map(|i| c_lo + (c_hi - c_lo) * i as f64 / (k - 1) as f64)
        .collect()
}

/// Static bounds of the model, derived from the variable bounds (MODEL.md §4).
struct Bounds {
    /// lo_i of S̄_i.
    soc_lo: Vec<f64>,
    /// Bounds of t_ci.
    charge_lo: Vec<f64>,
    charge_hi: Vec<f64>,
    /// Bounds of t_i.
    drive_lo: Vec<f64>,
    drive_hi: Vec<f64>,
    /// TW_i, the largest idle after group i.
    idle_hi: Vec<f64>,
    /// D_i, the largest delay of group i (index N: the overrun), from the max{} recursion
    /// at the slowest times a late group can have (v^U and c^U under the dominance bounds).
    delay_hi: Vec<f64>,
}

/// True when being late is so costly that a group that ends late always drives at v^U
/// and charges at c^U: the delay weight beats the largest calendar gain of a slower
/// second, b_s·(S_max − S_min), plus the largest charge-term gain of a slower second of
/// charging, max_i K_i·β·(c^U)²·e^{β(c^U−1)}/3600 (the derivative of K·q·e^{β(c−1)} in t_c).
pub fn lateness_is_dominated(req: &PlanRequest, phys: &Physics) -> bool {
    let v = &req.vehicle;
    let c_hi = v.c_rate.max;
    let k_max = phys
        .delta_soc
        .iter()
        .map(|&d| phys.charge_coefficient(v.reserve_soc, d))
        .fold(0.0, f64::max);
    let charge_gain = k_max * phys.beta * c_hi * c_hi * phys.c_rate_factor(c_hi) / 3600.0;
    phys.delay_ah_per_s > phys.b_s * (v.max_soc - v.reserve_soc) + charge_gain
}

/// lo_i of S̄_i (MODEL.md §4): S_min + ΔS_{i+1}, and max(S_min, S_end) for the last group;
/// in paper mode S_min + max ΔS_i for all.
pub fn soc_lower_bounds(req: &PlanRequest, phys: &Physics) -> Vec<f64> {
    let v = &req.vehicle;
    let n = req.task_groups.len();
    let ds = &phys.delta_soc;
    let s_min = v.reserve_soc;
    let paper_lo = s_min + ds.iter().cloned().fold(0.0, f64::max);
    (0..n)
        .map(|i| {
            if req.decisions == DecisionMode::Paper {
                paper_lo
            } else if i + 1 < n {
                s_min + ds[i + 1]
            } else {
                s_min.max(v.final_soc.unwrap_or(v.initial_soc))
            }
        })
        .collect()
}

fn bounds(req: &PlanRequest, phys: &Physics, opts: &MilpOptions) -> Bounds {
    let v = &req.vehicle;
    let n = req.task_groups.len();
    let ds = &phys.delta_soc;
    let s_max = v.max_soc;
    let paper = req.decisions == DecisionMode::Paper;
    let soc_lo = soc_lower_bounds(req, phys);
    let drive_lo: Vec<f64> = req
        .task_groups
        .iter()
        .map(|g| g.distance_m / v.speed_mps.max)
        .collect();
    let mut drive_hi: Vec<f64> = req
        .task_groups
        .iter()
        .map(|g| g.distance_m / v.speed_mps.min)
        .collect();
    let mut charge_lo = Vec::with_capacity(n);
    let mut charge_hi = Vec::with_capacity(n);
    let mut charge_fast_hi = Vec::with_capacity(n);
    for i in 0..n {
        let (q_lo, q_hi) = if paper {
            (ds[i], ds[i])
        } else {
            let (prev_lo, prev_hi) = if i == 0 {
                (v.initial_soc, v.initial_soc)
            } else {
                (soc_lo[i - 1], s_max)
            };
            (
                (soc_lo[i] - prev_hi + ds[i]).max(0.0),
                (s_max - prev_lo + ds[i]).max(0.0),
            )
        };
        charge_lo.push(3600.0 * q_lo / v.c_rate.max);
        charge_hi.push(3600.0 * q_hi / v.c_rate.min);
        charge_fast_hi.push(3600.0 * q_hi / v.c_rate.max);
    }
    let dominated = opts.dominance_bounds && lateness_is_dominated(req, phys);
    if dominated {
        // A group that ends on time fits its drive and its charge in its window; one that
        // ends late drives at v^U and charges at c^U. Either way these bounds hold for
        // every schedule that can be optimal.
        for i in 0..n {
            let xi = req.task_groups[i].window_s;
            drive_hi[i] = drive_hi[i].min((xi - charge_lo[i]).max(drive_lo[i]));
            charge_hi[i] = charge_hi[i].min((xi - drive_lo[i]).max(charge_fast_hi[i]));
        }
    }
    let idle_hi: Vec<f64> = (0..n)
        .map(|i| (req.task_groups[i].window_s - drive_lo[i] - charge_lo[i]).max(0.0))
        .collect();
    // The max{} recursion at the slowest times a late group can have.
    let mut delay_hi = vec![0.0; n + 1];
    for i in 0..n {
        let busy = if dominated {
            drive_lo[i] + charge_fast_hi[i]
        } else {
            drive_hi[i] + charge_hi[i]
        };
        delay_hi[i + 1] = (delay_hi[i] + busy - req.task_groups[i].window_s).max(0.0);
    }
    Bounds {
        soc_lo,
        charge_lo,
        charge_hi,
        drive_lo,
        drive_hi,
        idle_hi,
        delay_hi,
    }
}

/// The warm start: fastest speed and C-rate, charging only what the next group needs.
fn warm_start(req: &PlanRequest, phys: &Physics, b: &Bounds) -> (f64, Vec<GroupDecision>) {
    let v = &req.vehicle;
    let n = req.task_groups.len();
    let initial = match req.decisions {
        DecisionMode::Paper => b.soc_lo[0],
        DecisionMode::PerGroup => v.initial_soc,
    };
    let mut soc = initial;
    let decisions = (0..n)
        .map(|i| {
            let target = b.soc_lo[i].max(soc - phys.delta_soc[i]).min(v.max_soc);
            soc = target;
            GroupDecision {
                target_soc: target,
                speed_mps: v.speed_mps.max,
                c_rate: v.c_rate.max,
            }
        })
        .collect();
    (initial, decisions)
}

/// A reason why no plan can exist, found before the solve; `None` when the bounds allow one.
pub fn infeasibility(req: &PlanRequest, phys: &Physics) -> Option<String> {
    let v = &req.vehicle;
    if req.decisions == DecisionMode::PerGroup {
        let left = v.initial_soc - phys.delta_soc[0];
        if left > v.max_soc {
            let id = req.task_groups[0].id.clone().unwrap_or_else(|| "g1".into());
            return Some(format!(
                "vehicle.initial_soc {} minus group {id}'s ΔS {:.4} leaves {left:.4}, above max_soc {}: the robot can only lose charge by driving, so the SOC after group {id} cannot be kept at or below max_soc",
                v.initial_soc, phys.delta_soc[0], v.max_soc
            ));
        }
    }
    None
}

/// Builds and solves the MILP of MODEL.md §4 for a normalised request.
pub fn solve_milp(
    req: &PlanRequest,
    phys: &Physics,
    opts: &MilpOptions,
) -> Result<MilpOutcome, SolveError> {
    if let Some(detail) = infeasibility(req, phys) {
        return Err(SolveError {
            code: SolveErrorCode::Infeasible,
            detail,
        });
    }
    let built = Instant::now();
    let v = &req.vehicle;
    let n = req.task_groups.len();
    let ds = &phys.delta_soc;
    let b = bounds(req, phys, opts);
    let (start_soc, mut start_decisions) = warm_start(req, phys, &b);
    let (s_min, s_max) = (v.reserve_soc, v.max_soc);
    let cells = req.linearization.grid(req.objective.calendar_aging);
    // Complementarity of delay and idle is automatic unless delay is cheap (MODEL.md §4).
    let need_binaries = phys.delay_ah_per_s <= phys.b_s * (s_max - s_min);
    let has_binaries = cells != (1, 1) || need_binaries;
    let whole = req.objective.calendar_aging == CalendarForm::WholeHorizon;
    if opts.polish && req.decisions == DecisionMode::PerGroup && has_binaries && whole {
        // A polished start is a far better incumbent for the whole-horizon MILP: HiGHS
        // then spends its time on the bound instead of on finding plans (2 × 4, N = 10:
        // 1.2 s → 0.2 s). An LP has no use for an incumbent, and under idle_only HiGHS
        // is as fast without it (docs/performance.md); either way the solution is
        // polished after the solve.
        start_decisions = super::polish::polish(req, phys, &b.soc_lo, start_decisions).0;
    }
    let st: Simulation = simulate(req, phys, start_soc, &start_decisions);
    let sched = &st.schedule;
    let horizon: f64 = req.task_groups.iter().map(|g| g.window_s).sum();
    let (c_lo, c_hi) = (v.c_rate.min, v.c_rate.max);
    let paper = req.decisions == DecisionMode::Paper;
    let paper_soc_hi = if opts.fix_paper_soc {
        b.soc_lo[0]
    } else {
        s_max
    };
    let k_charge: Vec<f64> = ds
        .iter()
        .map(|&d| phys.charge_coefficient(s_min, d))
        .collect();
    let cuts = tangent_points(c_lo, c_hi, opts.tangent_points);

    let mut m = Builder {
        vars: ProblemVariables::new(),
        start: Vec::new(),
        binaries: 0,
        rows: Vec::new(),
        products: Vec::new(),
        form: opts.rectangles,
        zero_edge: opts.zero_edge,
        soc_intervals: cells.0 as usize,
        time_intervals: cells.1 as usize,
    };
    // The objective's constant part rides on a column fixed at 1, so that HiGHS's
    // objective, bound and gap are those of the whole objective.
    let one = m.var(1.0, 1.0, 1.0);
    let mut constant = 0.0;

    // Target SOCs, drive and charge times (exact reformulations, MODEL.md §4).
    let mut soc: Vec<Expression> = Vec::with_capacity(n);
    let mut drive: Vec<Expression> = Vec::with_capacity(n);
    let mut charge: Vec<Expression> = Vec::with_capacity(n);
    let mut charge_term = Expression::from(0.0);
    let mut pace = None;
    let mut hours_per_c = None;
    if paper {
        let sv = m.var(b.soc_lo[0], paper_soc_hi, start_soc);
        let p = m.var(
            1.0 / v.speed_mps.max,
            1.0 / v.speed_mps.min,
            1.0 / v.speed_mps.max,
        );
        let r = m.var(1.0 / c_hi, 1.0 / c_lo, 1.0 / c_hi);
        for (i, g) in req.task_groups.iter().enumerate() {
            soc.push(sv.into());
            drive.push(g.distance_m * p);
            charge.push((3600.0 * ds[i]) * r);
        }
        // Σ η_ci = A·g(r), g(r) = e^{β(1/r − 1)} convex in r: tangent cuts on r.
        let a: f64 = k_charge.iter().zip(ds).map(|(k, d)| k * d).sum();
        if a > 0.0 {
            let g = |r: f64| (phys.beta * (1.0 / r - 1.0)).exp();
            let eta = m.var(0.0, f64::INFINITY, a * g(1.0 / c_hi));
            for &c in &cuts {
                let rk = 1.0 / c;
                let slope = -phys.beta / (rk * rk) * g(rk);
                m.row((a * g(rk) + (a * slope) * (r - rk)).leq(eta));
            }
            charge_term += eta;
        }
        pace = Some(p);
        hours_per_c = Some(r);
    } else {
        for (i, e) in sched.iter().enumerate() {
            let sv = m.var(b.soc_lo[i], s_max, e.soc_after_charge);
            let t = m.var(b.drive_lo[i], b.drive_hi[i], e.drive_s);
            let tc = m.var(b.charge_lo[i], b.charge_hi[i], e.charge_s);
            let prev: Expression = if i == 0 {
                v.initial_soc.into()
            } else {
                soc[i - 1].clone()
            };
            let q: Expression = Expression::from(sv) - prev + ds[i];
            m.row(q.clone().geq(0.0));
            // c^L·t_c ≤ 3600·q ≤ c^U·t_c
            m.row((c_lo * tc).leq(3600.0 * q.clone()));
            m.row((3600.0 * q.clone()).leq(c_hi * tc));
            if k_charge[i] > 0.0 {
                let q0 = e.soc_after_charge - e.soc_after_tasks;
                let eta0 = e
                    .c_rate
                    .map_or(0.0, |c| k_charge[i] * q0 * phys.c_rate_factor(c));
                let eta = m.var(0.0, f64::INFINITY, eta0);
                // Perspective of ψ: η ≥ K·[ψ'(c_k)·q + (ψ(c_k) − c_k ψ'(c_k))·t_c/3600].
                for &c in &cuts {
                    let (f, df) = psi(phys.beta, c);
                    let cut =
                        (k_charge[i] * df) * q.clone() + (k_charge[i] * (f - c * df) / 3600.0) * tc;
                    m.row(cut.leq(eta));
                }
                charge_term += eta;
            }
            soc.push(sv.into());
            drive.push(t.into());
            charge.push(tc.into());
        }
    }

    // Delay and idle with the exact balance Δt_{i+1} − t_wi = Δt_i + t_i + t_ci − ξ_i.
    let mut delay: Vec<Expression> = vec![Expression::from(0.0)];
    let mut idle: Vec<Expression> = Vec::with_capacity(n);
    for i in 0..n {
        let d_next = b.delay_hi[i + 1];
        let late0 = if i + 1 < n {
            sched[i + 1].delay_s
        } else {
            st.overrun_s
        };
        let dt: Expression = if d_next > 0.0 {
            m.var(0.0, d_next, late0).into()
        } else {
            0.0.into()
        };
        let tw: Expression = if b.idle_hi[i] > 0.0 {
            m.var(0.0, b.idle_hi[i], sched[i].idle_s).into()
        } else {
            0.0.into()
        };
        m.row(
            (dt.clone() - tw.clone()).eq(delay[i].clone() + drive[i].clone() + charge[i].clone()
                - req.task_groups[i].window_s),
        );
        // Complementarity: only needed when delay is cheap against idling (MODEL.md §4).
        if need_binaries && d_next > 0.0 && b.idle_hi[i] > 0.0 {
            let y = m.binary(late0 > 0.0);
            m.row(dt.clone().leq(d_next * y));
            m.row(tw.clone().leq(b.idle_hi[i] * (1.0 - y)));
        }
        delay.push(dt);
        idle.push(tw);
    }
    let overrun = delay[n].clone();

    // Calendar term with its bilinear products (rectangle method).
    let mut calendar = Expression::from(0.0);
    let soc_start = |i: usize| {
        if paper {
            start_soc
        } else {
            sched[i].soc_after_charge
        }
    };
    if whole {
        // E_cal = a_s·H_tot + b_s·∫SOC dt
        constant += phys.a_s * horizon;
        calendar += phys.a_s * overrun.clone();
        let mut linear_part = Expression::from(0.0);
        for i in 0..n {
            linear_part -= (ds[i] / 2.0) * (drive[i].clone() + charge[i].clone());
        }
        if paper {
            // ∫SOC dt = S̄·H + S̄·Δt_{N+1} − Σ ΔS_i (t_i + t_ci)/2
            linear_part += horizon * soc[0].clone();
            let w = m.product(
                soc[0].clone(),
                (b.soc_lo[0], paper_soc_hi, start_soc),
                overrun.clone(),
                (0.0, b.delay_hi[n], st.overrun_s),
            );
            linear_part += w;
        } else {
            // ∫SOC dt = S_0 (t_1 + t_c1/2) + Σ S̄_i Z_i − Σ ΔS_i (t_i + t_ci)/2
            linear_part += v.initial_soc * (drive[0].clone() + 0.5 * charge[0].clone());
            for i in 0..n {
                let mut z = 0.5 * charge[i].clone() + idle[i].clone();
                // Under complementarity, t_ci/2 + t_wi ≤ max(ξ_i − t_i^L − t_ci^L/2, t_ci^U/2).
                let mut z_lo = 0.5 * b.charge_lo[i];
                let mut z_hi = (req.task_groups[i].window_s - b.drive_lo[i] - 0.5 * b.charge_lo[i])
                    .max(0.5 * b.charge_hi[i]);
                let mut z0 = 0.5 * sched[i].charge_s + sched[i].idle_s;
                if i + 1 < n {
                    z += drive[i + 1].clone() + 0.5 * charge[i + 1].clone();
                    z_lo += b.drive_lo[i + 1] + 0.5 * b.charge_lo[i + 1];
                    z_hi += b.drive_hi[i + 1] + 0.5 * b.charge_hi[i + 1];
                    z0 += sched[i + 1].drive_s + 0.5 * sched[i + 1].charge_s;
                }
                let w = m.product(
                    soc[i].clone(),
                    (b.soc_lo[i], s_max, soc_start(i)),
                    z,
                    (z_lo, z_hi, z0),
                );
                linear_part += w;
            }
        }
        calendar += phys.b_s * linear_part;
    } else {
        // E_cal = Σ (a_s + b_s S̄_i)·t_wi (paper eqs. 4, 14)
        let soc_hi = if paper { paper_soc_hi } else { s_max };
        for i in 0..n {
            calendar += phys.a_s * idle[i].clone();
            let w = m.product(
                soc[i].clone(),
                (b.soc_lo[i], soc_hi, soc_start(i)),
                idle[i].clone(),
                (0.0, b.idle_hi[i], sched[i].idle_s),
            );
            calendar += phys.b_s * w;
        }
    }
    let mut delay_sum = Expression::from(0.0);
    for dt in &delay[1..] {
        delay_sum += dt.clone();
    }
    let objective = OBJECTIVE_SCALE
        * (charge_term + calendar + phys.delay_ah_per_s * delay_sum + constant * one);

    // Hand the model to HiGHS.
    let variables = m.start.len() as u64;
    let constraints = m.rows.len() as u64;
    let binaries = m.binaries;
    let start = std::mem::take(&mut m.start);
    let rows = std::mem::take(&mut m.rows);
    let vars = std::mem::replace(&mut m.vars, ProblemVariables::new());
    let (mut model, index) = highs_model(
        vars,
        &objective,
        rows,
        req.solver.time_limit_s,
        req.solver.mip_rel_gap,
    )?;
    if opts.highs_log {
        for flag in ["output_flag", "log_to_console"] {
            model
                .try_set_option(flag, true)
                .map_err(|e| solver_error(&format!("{e:?}")))?;
        }
    }
    if opts.warm_start {
        model
            .try_set_solution(Some(&start), None, None, None)
            .map_err(|e| solver_error(&format!("{e:?}")))?;
    }
    let build_ms = built.elapsed().as_secs_f64() * 1e3;
    let solving = Instant::now();
    let solved = model
        .try_solve()
        .map_err(|e| solver_error(&format!("{e:?}")))?;
    let solve_ms = solving.elapsed().as_secs_f64() * 1e3;

    let status = solved.status();
    let has_solution = solved.primal_solution_status() == highs::HighsSolutionStatus::Feasible;
    let status = match status {
        HighsModelStatus::Optimal => SolverStatus::Optimal,
        HighsModelStatus::ReachedTimeLimit
        | HighsModelStatus::ReachedIterationLimit
        | HighsModelStatus::ReachedSolutionLimit
        | HighsModelStatus::ReachedInterrupt
        | HighsModelStatus::ReachedMemoryLimit => {
            if has_solution || opts.warm_start {
                // Without a HiGHS solution (a limit before its first one, or an LP stopped
                // mid-simplex) the warm start is the best plan known: a feasible point.
                SolverStatus::TimeLimit
            } else {
                return Err(SolveError {
                    code: SolveErrorCode::NoSolutionInTimeLimit,
                    detail: format!(
                        "no feasible plan was found within the time limit of {} s",
                        req.solver.time_limit_s
                    ),
                });
            }
        }
        HighsModelStatus::Infeasible | HighsModelStatus::UnboundedOrInfeasible => {
            return Err(SolveError {
                code: SolveErrorCode::Infeasible,
                detail: "HiGHS proved that no plan satisfies the SOC bounds and the charge constraints together".into(),
            })
        }
        other => return Err(solver_error(&format!("HiGHS ended with status {other:?}"))),
    };
    let values = if has_solution {
        solved.get_solution().columns().to_vec()
    } else if status == SolverStatus::TimeLimit {
        start
    } else {
        return Err(solver_error("HiGHS reported no primal solution"));
    };
    let cols = Columns {
        index: &index,
        values: &values,
    };
    let objective_ah = cols.eval(&objective) / OBJECTIVE_SCALE;
    // A bound that holds without HiGHS: every term is ≥ 0 but the calendar term, whose
    // ∫SOC dt is ≥ S_min·H exactly and loses at most the rectangle error of each product.
    let rectangle_slack: f64 = m.products.iter().map(|p| p.max_error).sum();
    let analytic_bound = if whole {
        phys.a_s * horizon + phys.b_s * (s_min * horizon - rectangle_slack)
    } else {
        -phys.b_s * rectangle_slack
    };
    let best_bound_ah = if binaries == 0 && status == SolverStatus::Optimal {
        objective_ah
    } else {
        let highs_bound = solved
            .double_info_value(c"mip_dual_bound")
            .map_or(f64::NEG_INFINITY, |b| b / OBJECTIVE_SCALE);
        // HiGHS has no finite bound when the limit stops it before the root LP.
        if highs_bound.is_finite() {
            highs_bound.max(analytic_bound).min(objective_ah)
        } else {
            analytic_bound.min(objective_ah)
        }
    };
    let mip_gap = if objective_ah.abs() > 0.0 {
        ((objective_ah - best_bound_ah) / objective_ah.abs()).max(0.0)
    } else {
        0.0
    };

    // Read the decisions (MODEL.md §5.1).
    let clamp_v = |x: f64| x.clamp(v.speed_mps.min, v.speed_mps.max);
    let clamp_c = |x: f64| x.clamp(c_lo, c_hi);
    let (initial_soc, decisions) = if paper {
        let s = cols.eval(&soc[0]).clamp(b.soc_lo[0], s_max);
        let speed = clamp_v(1.0 / cols.value(pace.expect("paper mode has a pace")));
        let c = clamp_c(1.0 / cols.value(hours_per_c.expect("paper mode has a charge pace")));
        let d = GroupDecision {
            target_soc: s,
            speed_mps: speed,
            c_rate: c,
        };
        (s, vec![d; n])
    } else {
        let mut prev = v.initial_soc;
        let decisions = (0..n)
            .map(|i| {
                let s = cols.eval(&soc[i]).clamp(b.soc_lo[i], s_max);
                let t = cols.eval(&drive[i]);
                let tc = cols.eval(&charge[i]);
                let q = s - (prev - ds[i]);
                prev = s;
                let c = if q > NO_CHARGE_SOC && tc > 0.0 {
                    clamp_c(3600.0 * q / tc)
                } else {
                    c_lo
                };
                GroupDecision {
                    target_soc: s,
                    speed_mps: clamp_v(req.task_groups[i].distance_m / t),
                    c_rate: c,
                }
            })
            .collect();
        (v.initial_soc, decisions)
    };
    let (mut err_sum, mut exact_sum, mut w_sum) = (0.0, 0.0, 0.0);
    for p in &m.products {
        let exact = cols.eval(&p.s) * cols.eval(&p.x);
        let w = cols.eval(&p.w);
        err_sum += (w - exact).abs();
        exact_sum += exact.abs();
        w_sum += w.abs();
    }
    // Relative to the larger of Σ|S̄·X| and Σ|w|: a plane that is off where the exact
    // product is 0 (a corner of the grid) counts as 100 % off, not as 0 or infinity.
    let scale = exact_sum.max(w_sum);
    let product_rel_error = if scale > 0.0 { err_sum / scale } else { 0.0 };
    Ok(MilpOutcome {
        decisions,
        initial_soc,
        stats: SolverStats {
            status,
            objective_ah,
            best_bound_ah,
            mip_gap,
            build_ms,
            solve_ms,
            variables,
            binaries,
            constraints,
        },
        product_rel_error,
        drive_s: drive.iter().map(|e| cols.eval(e)).collect(),
        charge_s: charge.iter().map(|e| cols.eval(e)).collect(),
    })
}

/// Hands a model to HiGHS with the settings every solve uses: silent, one thread
/// (set the same way every time: the service parallelises across solves, and HiGHS
/// refuses a thread change once its scheduler runs), the time limit and gap, and the
/// primal heuristics off (the warm start is the incumbent; without them the same optima
/// come about 2× faster, docs/performance.md). Returns the model and the column of
/// every variable.
pub(crate) fn highs_model(
    vars: ProblemVariables,
    objective: &Expression,
    rows: Vec<Constraint>,
    time_limit_s: f64,
    mip_rel_gap: f64,
) -> Result<(highs::Model, HashMap<Variable, usize>), SolveError> {
    let index: HashMap<Variable, usize> = vars
        .iter_variables_with_def()
        .enumerate()
        .map(|(i, (var, _))| (var, i))
        .collect();
    let mut problem = vars.minimise(objective.clone()).using(highs);
    for row in rows {
        problem.add_constraint(row);
    }
    let mut model = problem
        .try_into_inner()
        .map_err(|e| solver_error(&e.to_string()))?;
    let option_error = |e: highs::TrySetOptionError| solver_error(&format!("{e:?}"));
    model
        .try_set_option("output_flag", false)
        .map_err(option_error)?;
    model.try_set_option("threads", 1).map_err(option_error)?;
    model
        .try_set_option("parallel", "off")
        .map_err(option_error)?;
    model
        .try_set_option("time_limit", time_limit_s)
        .map_err(option_error)?;
    model
        .try_set_option("mip_rel_gap", mip_rel_gap)
        .map_err(option_error)?;
    for heuristic in PRIMAL_HEURISTICS {
        model
            .try_set_option(*heuristic, false)
            .map_err(option_error)?;
    }
    model
        .try_set_option("mip_heuristic_effort", 0.0)
        .map_err(option_error)?;
    Ok((model, index))
}

pub(crate) fn solver_error(detail: &str) -> SolveError {
    SolveError {
        code: SolveErrorCode::SolverError,
        detail: format!("the solver failed: {detail}"),
    }
}
