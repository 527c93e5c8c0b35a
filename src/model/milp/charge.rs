//! The charge term of the MILP: the cycling fade of every charge event (docs/model.md §3.1 and
//! §4, the revised charge term), η_ci = C_nom·A_cyc·B(μ_i, σ_i)·q_i·e^{β(c_i−1)}.
//!
//! - **Paper mode** is exact: S̄ sits at its lower bound (where it is optimal), so every
//!   bracket is a constant K_i, and Σ η_ci = (Σ K_i ΔS_i)·e^{β(1/r − 1)} with one charge
//!   pace r, a convex function of r written with tangent cuts.
//! - **Per-group mode** writes η_ci ≥ K_i·q_i·e^{β(c_i−1)} with the perspective cuts of
//!   ψ(c) = c·e^{β(c−1)} (exact in (q, t_c) for a constant K_i), where K_i is the bracket at
//!   the swing and level of a *reference plan* ([`ChargeForm`]), plus, in the default
//!   form, cuts of a valid lower bound of the true charge cost that grows with the swing,
//!   so that a deep merged charge cannot look cheap. The MILP's own error against the
//!   true charge term is reported as `approximation.charge_rel_error`, and polishing
//!   (`polish.rs`) then works on the true objective.

use good_lp::Expression;

use super::builder::Builder;
use super::variables::{Bounds, Core};
use crate::model::degradation::Physics;
use crate::model::lp::perspective_cuts;
use crate::model::simulate::Simulation;
use crate::model::types::{CalendarForm, DecisionMode, PlanRequest};

/// How the per-group MILP represents the swing and level of each charge event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ChargeForm {
    /// [`ChargeForm::Swing`] under `whole_horizon`, where the model is an LP and the swing
    /// cuts cost nothing; [`ChargeForm::Reference`] under `idle_only`, where they slow
    /// HiGHS's branch and bound 3–6× for a plan that polishing brings to the same place
    /// (docs/model.md, "The charge term").
    #[default]
    Auto,
    /// The constant K_i of the earlier specification: the bracket at group i's own swing
    /// from the reserve (μ = S_min + ΔS_i/2, σ = ΔS_i/2). Kept to measure what the
    /// revised term changed; it under-prices a charge that fills up for later groups.
    Reserve,
    /// K_i at the actual swing and level of each charge of a reference plan: the warm
    /// start polished on the true objective (or the warm start when polishing is off).
    Reference,
    /// [`ChargeForm::Reference`], plus the cuts of a convex lower bound of the true charge
    /// cost in q_i alone: η_ci ≥ conv(e^{β(c^L−1)}·K(S_min, S_min + q)·q), the cost of the
    /// same charge from the reserve at the slowest C-rate, which no charge of q undercuts
    /// (the bracket grows with the level, the C-rate factor with c). Its k3·e^{k4 σ} growth
    /// makes deep swings expensive in the MILP even where the reference charged little.
    Swing,
}

impl ChargeForm {
    /// The form used for a calendar form ([`ChargeForm::Auto`] resolved).
    pub fn resolve(self, calendar: CalendarForm) -> ChargeForm {
        match (self, calendar) {
            (ChargeForm::Auto, CalendarForm::WholeHorizon) => ChargeForm::Swing,
            (ChargeForm::Auto, CalendarForm::IdleOnly) => ChargeForm::Reference,
            (form, _) => form,
        }
    }
}

/// Tangent lines (intercept, slope), in Ah, of the lower convex hull of the least charge
/// cost ℓ(q) = e^{β(c^L−1)}·K(S_min, S_min + q)·q over q ∈ [0, S_max − S_min]: the hull of
/// 400 samples, cut at 12 evenly spaced swings (docs/model.md §4: the k3 part is convex, the
/// k1 part is not, so the hull is what a linear model can hold).
pub(super) fn swing_cuts(req: &PlanRequest, phys: &Physics) -> Vec<(f64, f64)> {
    const SAMPLES: usize = 400;
    const LINES: usize = 12;
    let v = &req.vehicle;
    let span = (v.max_soc - v.reserve_soc).max(0.0);
    let slow = phys.c_rate_factor(v.c_rate.min);
    let points: Vec<(f64, f64)> = (0..=SAMPLES)
        .map(|j| {
            let q = span * j as f64 / SAMPLES as f64;
            (
                q,
                slow * phys.swing_coefficient(v.reserve_soc, v.reserve_soc + q) * q,
            )
        })
        .collect();
    // Lower convex hull, monotone chain.
    let mut hull: Vec<(f64, f64)> = Vec::new();
    for p in points {
        while hull.len() >= 2 {
            let (a, b) = (hull[hull.len() - 2], hull[hull.len() - 1]);
            let cross = (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0);
            if cross <= 0.0 {
                hull.pop();
            } else {
                break;
            }
        }
        hull.push(p);
    }
    let mut lines: Vec<(f64, f64)> = Vec::new();
    for t in 0..LINES {
        let q = span * (t as f64 + 0.5) / LINES as f64;
        let j = hull
            .windows(2)
            .position(|w| q <= w[1].0)
            .unwrap_or(hull.len().saturating_sub(2));
        if j + 1 >= hull.len() {
            break;
        }
        let (a, b) = (hull[j], hull[j + 1]);
        let slope = (b.1 - a.1) / (b.0 - a.0);
        let line = (a.1 - slope * a.0, slope);
        if lines.last() != Some(&line) {
            lines.push(line);
        }
    }
    lines
}

/// The charge coefficients K_i (Ah per unit SOC at 1 C) the MILP prices each charge with.
/// Paper mode: the bracket at S̄'s lower bound, exact where S̄ is fixed there. Per-group
/// mode: per `form`, from `reference` (a simulated plan).
pub(super) fn charge_coefficients(
    req: &PlanRequest,
    phys: &Physics,
    b: &Bounds,
    form: ChargeForm,
    reference: &Simulation,
) -> Vec<f64> {
    let s_min = req.vehicle.reserve_soc;
    let ds = &phys.delta_soc;
    if req.decisions == DecisionMode::Paper {
        // q_i = ΔS_i from L_i = S̄ − ΔS_i. With S̄ free (`fix_paper_soc` off, tests only)
        // this is the bracket's lowest value over S̄'s range (∂B/∂μ > 0).
        let s = b.soc_lo[0];
        return ds
            .iter()
            .map(|&d| phys.swing_coefficient(s - d, s))
            .collect();
    }
    match form {
        ChargeForm::Reserve => ds
            .iter()
            .map(|&d| phys.swing_coefficient(s_min, s_min + d))
            .collect(),
        ChargeForm::Auto | ChargeForm::Reference | ChargeForm::Swing => reference
            .schedule
            .iter()
            .map(|e| phys.swing_coefficient(e.soc_after_tasks, e.soc_after_charge))
            .collect(),
    }
}

/// Adds the charge term's columns and rows; returns Σ η_ci in Ah. `k` are the charge
/// coefficients, `swing` the lower-bound lines (empty: none), `cuts` the tangent points of
/// the C-rate perspective, `st` the warm start.
pub(super) fn charge_term(
    m: &mut Builder,
    req: &PlanRequest,
    phys: &Physics,
    c: &Core,
    (k, swing): (&[f64], &[(f64, f64)]),
    cuts: &[f64],
    st: &Simulation,
) -> Expression {
    let mut term = Expression::from(0.0);
    if req.decisions == DecisionMode::Paper {
        // Σ η_ci = A·g(r), g(r) = e^{β(1/r − 1)} convex in r: tangent cuts on r.
        let a: f64 = k.iter().zip(&phys.delta_soc).map(|(k, d)| k * d).sum();
        let r = c.hours_per_c.expect("paper mode has a charge pace");
        if a > 0.0 {
            let g = |r: f64| (phys.beta * (1.0 / r - 1.0)).exp();
            let eta = m.var(0.0, f64::INFINITY, a * g(1.0 / req.vehicle.c_rate.max));
            for &ck in cuts {
                let rk = 1.0 / ck;
                let slope = -phys.beta / (rk * rk) * g(rk);
                m.row((a * g(rk) + (a * slope) * (r - rk)).leq(eta));
            }
            term += eta;
        }
        return term;
    }
    for (i, e) in st.schedule.iter().enumerate() {
        if k[i] <= 0.0 && swing.is_empty() {
            continue;
        }
        let q0 = e.soc_after_charge - e.soc_after_tasks;
        let priced = e
            .c_rate
            .map_or(0.0, |cr| k[i] * q0 * phys.c_rate_factor(cr));
        let floor = swing.iter().map(|(a, s)| a + s * q0).fold(0.0, f64::max);
        let eta: Expression = m.var(0.0, f64::INFINITY, priced.max(floor)).into();
        if k[i] > 0.0 {
            for row in perspective_cuts(phys.beta, k[i], cuts, &c.q[i], &c.charge[i], &eta) {
                m.row(row);
            }
        }
        for &(a, s) in swing {
            m.row((a + s * c.q[i].clone()).leq(eta.clone()));
        }
        term += eta;
    }
    term
}
