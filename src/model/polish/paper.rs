//! Paper mode's C-rate refinement on the exact objective: the MILP holds the charge term's
//! e^{β(1/r − 1)} by tangent cuts, so its one C-rate sits where two cuts meet.

use super::{golden_section, MIN_GAIN};
use crate::model::simulate::GroupDecision;
use crate::model::types::PlanRequest;

/// Paper mode: the MILP's charge term holds e^{β(1/r − 1)} by tangent cuts, so its C-rate
/// sits where two cuts meet, up to half a cut spacing from the exact optimum (paper-5 just
/// in time: 0.75 against 0.729, docs/model.md §16). This step searches the C-rate between
/// the neighbouring tangent points with the target SOC and the speed fixed, by golden
/// section on the exact objective `exact` of the plan's one decision in the charge pace
/// r = 1/c, and returns the best C-rate found, or `None` when none beats `decision`'s (or
/// `decision`'s is at a tangent point, where it is the optimum already).
pub fn refine_paper_c_rate(
    req: &PlanRequest,
    exact: impl Fn(GroupDecision) -> f64,
    decision: GroupDecision,
    tangent_points: &[f64],
) -> Option<f64> {
    let cost = |c: f64| {
        exact(GroupDecision {
            c_rate: c,
            ..decision
        })
    };
    let (c_lo, c_hi) = (req.vehicle.c_rate.min, req.vehicle.c_rate.max);
    let c = decision.c_rate;
    // At a tangent point the cuts are exact, and they bound the convex term from below
    // everywhere: the C-rate is already the optimum (after the tasks it is at c^L, as a
    // rule).
    if tangent_points
        .iter()
        .any(|&k| (k - c).abs() <= 1e-9 * k.abs().max(1.0))
    {
        return None;
    }
    let below = tangent_points
        .iter()
        .copied()
        .filter(|&k| k < c)
        .fold(c_lo, f64::max);
    let above = tangent_points
        .iter()
        .copied()
        .filter(|&k| k > c)
        .fold(c_hi, f64::min);
    if above - below <= 0.0 {
        return None;
    }
    // Golden section in r over [1/above, 1/below].
    let (r, f) = golden_section(|r| cost(1.0 / r), (1.0 / above, 1.0 / below), Some(1e-9));
    (f < cost(c) - MIN_GAIN * f.abs()).then_some((1.0 / r).clamp(c_lo, c_hi))
}
