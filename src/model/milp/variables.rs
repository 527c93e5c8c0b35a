//! The MILP's columns and their bounds (docs/model.md §4): target SOCs, exact drive and charge
//! times, delay and idle with the exact balance, the warm start that fills every column,
//! and the dominance bounds.

use good_lp::{Expression, Variable};

use super::builder::Builder;
use crate::model::degradation::Physics;
use crate::model::simulate::{GroupDecision, Simulation};
use crate::model::types::{DecisionMode, PlanRequest};

/// Static bounds of the model, derived from the variable bounds (docs/model.md §4).
pub(super) struct Bounds {
    /// lo_i of S̄_i.
    pub(super) soc_lo: Vec<f64>,
    /// Bounds of t_ci.
    pub(super) charge_lo: Vec<f64>,
    pub(super) charge_hi: Vec<f64>,
    /// Bounds of t_i.
    pub(super) drive_lo: Vec<f64>,
    pub(super) drive_hi: Vec<f64>,
    /// TW_i, the largest idle after group i.
    pub(super) idle_hi: Vec<f64>,
    /// D_i, the largest delay of group i (index N: the overrun), from the max{} recursion
    /// at the slowest times a late group can have (v^U and c^U under the dominance bounds).
    pub(super) delay_hi: Vec<f64>,
}

/// True when being late is so costly that a group that ends late always drives at v^U
/// and charges at c^U: the delay weight beats the largest calendar gain of a slower
/// second, b_s·(S_max − S_min), plus the largest charge-term gain of a slower second of
/// charging, K_max·β·(c^U)²·e^{β(c^U−1)}/3600 (the derivative of K·q·e^{β(c−1)} in t_c),
/// where K_max bounds the charge coefficient of every possible charge event
/// ([`Physics::max_swing_coefficient`]).
pub fn lateness_is_dominated(req: &PlanRequest, phys: &Physics) -> bool {
    let v = &req.vehicle;
    let c_hi = v.c_rate.max;
    let k_max = phys.max_swing_coefficient(v.reserve_soc, v.max_soc);
    let charge_gain = k_max * phys.beta * c_hi * c_hi * phys.c_rate_factor(c_hi) / 3600.0;
    phys.delay_ah_per_s > phys.b_s * (v.max_soc - v.reserve_soc) + charge_gain
}

/// lo_i of S̄_i (docs/model.md §4): S_min + ΔS_{i+1}, and max(S_min, S_end) for the last group;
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

pub(super) fn bounds(req: &PlanRequest, phys: &Physics, dominance: bool) -> Bounds {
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
    let mut q_lo = Vec::with_capacity(n);
    let mut q_hi = Vec::with_capacity(n);
    for i in 0..n {
        let (lo, hi) = if paper {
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
        q_lo.push(lo);
        q_hi.push(hi);
    }
    let charge_lo: Vec<f64> = q_lo.iter().map(|q| 3600.0 * q / v.c_rate.max).collect();
    let mut charge_hi: Vec<f64> = q_hi.iter().map(|q| 3600.0 * q / v.c_rate.min).collect();
    let charge_fast_hi: Vec<f64> = q_hi.iter().map(|q| 3600.0 * q / v.c_rate.max).collect();
    let dominated = dominance && lateness_is_dominated(req, phys);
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
pub(super) fn warm_start(
    req: &PlanRequest,
    phys: &Physics,
    b: &Bounds,
) -> (f64, Vec<GroupDecision>) {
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

/// The decision columns of the model and the expressions built on them.
pub(super) struct Core {
    /// S̄_i (paper mode: one column for all).
    pub(super) soc: Vec<Expression>,
    /// t_i.
    pub(super) drive: Vec<Expression>,
    /// t_ci.
    pub(super) charge: Vec<Expression>,
    /// q_i = S̄_i − S̄_{i−1} + ΔS_i (paper mode: ΔS_i).
    pub(super) q: Vec<Expression>,
    /// Paper mode: the pace p = 1/v and the charge pace r = 1/c.
    pub(super) pace: Option<Variable>,
    pub(super) hours_per_c: Option<Variable>,
    /// Δt_i for i = 1..N+1 (index 0 is Δt_1 = 0; index N the overrun).
    pub(super) delay: Vec<Expression>,
    /// t_wi.
    pub(super) idle: Vec<Expression>,
}

/// Adds the decision columns, the exact drive- and charge-time reformulations and the
/// exact delay/idle balance (docs/model.md §4). `start_soc` and `st` are the warm start;
/// `paper_soc_hi` is the upper bound of the paper-mode S̄.
pub(super) fn core(
    m: &mut Builder,
    req: &PlanRequest,
    phys: &Physics,
    b: &Bounds,
    (start_soc, st): (f64, &Simulation),
    paper_soc_hi: f64,
    need_binaries: bool,
) -> Core {
    let v = &req.vehicle;
    let n = req.task_groups.len();
    let ds = &phys.delta_soc;
    let sched = &st.schedule;
    let (c_lo, c_hi) = (v.c_rate.min, v.c_rate.max);
    let mut c = Core {
        soc: Vec::with_capacity(n),
        drive: Vec::with_capacity(n),
        charge: Vec::with_capacity(n),
        q: Vec::with_capacity(n),
        pace: None,
        hours_per_c: None,
        delay: vec![Expression::from(0.0)],
        idle: Vec::with_capacity(n),
    };
    if req.decisions == DecisionMode::Paper {
        let sv = m.var(b.soc_lo[0], paper_soc_hi, start_soc);
        let p = m.var(
            1.0 / v.speed_mps.max,
            1.0 / v.speed_mps.min,
            1.0 / v.speed_mps.max,
        );
        let r = m.var(1.0 / c_hi, 1.0 / c_lo, 1.0 / c_hi);
        for (i, g) in req.task_groups.iter().enumerate() {
            c.soc.push(sv.into());
            c.drive.push(g.distance_m * p);
            c.charge.push((3600.0 * ds[i]) * r);
            c.q.push(ds[i].into());
        }
        c.pace = Some(p);
        c.hours_per_c = Some(r);
    } else {
        for (i, e) in sched.iter().enumerate() {
            let sv = m.var(b.soc_lo[i], v.max_soc, e.soc_after_charge);
            let t = m.var(b.drive_lo[i], b.drive_hi[i], e.drive_s);
            let tc = m.var(b.charge_lo[i], b.charge_hi[i], e.charge_s);
            let prev: Expression = if i == 0 {
                v.initial_soc.into()
            } else {
                c.soc[i - 1].clone()
            };
            let q: Expression = Expression::from(sv) - prev + ds[i];
            m.row(q.clone().geq(0.0));
            // c^L·t_c ≤ 3600·q ≤ c^U·t_c
            m.row((c_lo * tc).leq(3600.0 * q.clone()));
            m.row((3600.0 * q.clone()).leq(c_hi * tc));
            c.soc.push(sv.into());
            c.drive.push(t.into());
            c.charge.push(tc.into());
            c.q.push(q);
        }
    }

    // Delay and idle with the exact balance Δt_{i+1} − t_wi = Δt_i + t_i + t_ci − ξ_i.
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
        m.row((dt.clone() - tw.clone()).eq(c.delay[i].clone()
            + c.drive[i].clone()
            + c.charge[i].clone()
            - req.task_groups[i].window_s));
        // Complementarity: only needed when delay is cheap against idling (docs/model.md §4).
        if need_binaries && d_next > 0.0 && b.idle_hi[i] > 0.0 {
            let y = m.binary(late0 > 0.0);
            m.row(dt.clone().leq(d_next * y));
            m.row(tw.clone().leq(b.idle_hi[i] * (1.0 - y)));
        }
        c.delay.push(dt);
        c.idle.push(tw);
    }
    c
}
