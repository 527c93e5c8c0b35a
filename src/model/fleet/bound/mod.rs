//! A proven lower bound of the best fleet plan's objective (docs/fleet.md §6, "Lower
//! bound"), in two parts that bound the objective's terms apart: the fade terms and the
//! balance term (`fade.rs`, an assignment relaxation over per-robot lines, with each
//! robot's capacity where a plan's objective is known), and the delay term, the larger
//! of two Lagrangian bounds of time-indexed relaxations: of the drives alone
//! (`delay.rs`, subgradient steps), and of the drives, the charges and the fleet's
//! energy (`energy.rs`, multipliers from an LP). A sum of lower bounds of the terms is a
//! lower bound of their sum.

pub mod delay;
pub mod energy;
pub mod fade;

use std::time::{Duration, Instant};

use super::request::FleetRequest;
use super::robots::RobotCtx;
use crate::model::types::CellModel;

/// The bound is reduced by this relative margin, for the rounding of the f64 sums it
/// compares with (each of order 1e-15 relative).
pub const ROUNDING_MARGIN: f64 = 1e-9;
/// A plan is proven optimal when its objective is within this relative gap of the bound.
pub const OPTIMAL_GAP: f64 = 1e-6;
/// Longest time the delay part may take (both of its bounds).
pub const MAX_DELAY_TIME: Duration = Duration::from_millis(150);

/// The fleet's lower bound and its parts, in Ah.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FleetBound {
    /// Σ_k J_k and the balance term: the fade part.
    pub fade_ah: f64,
    /// λ·(least Σ delays + overruns)/3600.
    pub delay_ah: f64,
    /// The bound: (fade + delay)·(1 − [`ROUNDING_MARGIN`]).
    pub total_ah: f64,
}

/// Longest time the fade part's assignment with capacities may take.
pub const MAX_CAP_TIME: Duration = Duration::from_millis(50);

/// The bound of a normalised fleet request, or `None` where the method has none: a
/// robot under a fitted cell model (its fade has no closed form to bound).
/// `plan_delay_s` (a plan's Σ delays + overruns) aims the delay part's steps, which
/// stop at `until` or [`MAX_DELAY_TIME`] from now, whichever is first; the energy bound
/// runs only when the drives' bound is below the plan's figure, in the time left (at
/// most [`energy::MAX_TIME`]). `plan_ah`, that plan's objective, bounds the optimum
/// from above: an optimal plan overruns H by at most (plan − fade part)/λ, which caps
/// what each robot can serve in the fade part ([`fade::FadeParts::capped`], at most
/// [`MAX_CAP_TIME`]); `f64::INFINITY` leaves it uncapped.
pub fn lower_bound(
    req: &FleetRequest,
    ctxs: &[RobotCtx],
    (plan_delay_s, plan_ah): (f64, f64),
    until: Instant,
) -> Option<FleetBound> {
    if ctxs
        .iter()
        .any(|c| c.template.degradation.model != CellModel::Paper)
    {
        return None;
    }
    let parts = fade::FadeParts::new(req, ctxs);
    let free = parts.bound(req, ctxs);
    let lambda_per_s = req.objective.delay_weight_ah_per_h / 3600.0;
    let fade_ah = if lambda_per_s > 0.0 && plan_ah.is_finite() {
        let overrun_s = (plan_ah - free).max(0.0) / lambda_per_s;
        let target = plan_ah - lambda_per_s * plan_delay_s;
        let until = until.min(Instant::now() + MAX_CAP_TIME);
        parts.capped(req, ctxs, overrun_s, target, until).max(free)
    } else {
        free
    };
    let delay_ah = if lambda_per_s > 0.0 {
        let until = until.min(Instant::now() + MAX_DELAY_TIME);
        let drives = delay::least_delay_s(req, ctxs, plan_delay_s, until);
        let charges = if drives < plan_delay_s {
            let until = until.min(Instant::now() + energy::MAX_TIME);
            energy::least_delay_s(req, ctxs, plan_delay_s, until)
        } else {
            0.0
        };
        lambda_per_s * drives.max(charges)
    } else {
        0.0
    };
    Some(FleetBound {
        fade_ah,
        delay_ah,
        total_ah: (fade_ah + delay_ah) * (1.0 - ROUNDING_MARGIN),
    })
}

/// The bookkeeping of a subgradient ascent with Polyak's steps (the delay part's and
/// the fade part's capacities): the best value met, and the step's scale θ, halved after
/// `patience` steps in a row without a gain. A value is a gain where it is above the
/// best by more than `tolerance` of it.
struct Ascent {
    /// The best value met.
    best: f64,
    /// The scale of the next step (1 at the start).
    theta: f64,
    stale: u32,
    patience: u32,
    tolerance: f64,
}

impl Ascent {
    /// An ascent whose best so far is `best`.
    fn new(best: f64, patience: u32, tolerance: f64) -> Self {
        Self {
            best,
            theta: 1.0,
            stale: 0,
            patience,
            tolerance,
        }
    }

    /// Counts a step's `value`: the best kept, θ halved after `patience` steps without
    /// a gain.
    fn record(&mut self, value: f64) {
        if value > self.best * (1.0 + self.tolerance) {
            self.stale = 0;
        } else {
            self.stale += 1;
            if self.stale >= self.patience {
                self.theta *= 0.5;
                self.stale = 0;
            }
        }
        self.best = self.best.max(value);
    }
}

/// (objective − bound)/objective, 0 when the objective is 0 (the bound is then at most
/// 0: every term is ≥ 0). Not clipped: a negative gap would show a bound above a plan.
pub fn relative_gap(objective_ah: f64, bound_ah: f64) -> f64 {
    if objective_ah > 0.0 {
        (objective_ah - bound_ah) / objective_ah
    } else {
        0.0
    }
}
