//! What the plan aims at (docs/model.md §3.5): the life-equivalent objective
//! J = (F_EOL − Q_0)/n + λ·delay_h under the paper's physics, n the horizons to end of
//! life of the plan repeated from the robot's state, and the linear surrogate of J that
//! the MILP and polishing's LP and DP steps work with.

use super::degradation::Physics;
use super::types::ObjectiveBreakdown;

/// Most Newton steps of [`LifeAim::horizons`]; from n = 0 on a concave increasing fade
/// they climb monotonically to the root, quadratically near it (6 suffice at 1e-15).
const NEWTON_STEPS: usize = 60;

/// The life aim under the paper's physics (docs/model.md §3.2–3.3, §3.5). Made by
/// [`LifeAim::new`], and read, not changed: the powers of u_0 are taken from its fields
/// there, once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LifeAim {
    /// D = F_EOL − Q_0: the fade left to end of life, in Ah.
    pub remaining_ah: f64,
    /// C_nom in Ah.
    pub c_nom: f64,
    /// u_0 = 1 + Q_0/C_nom.
    pub u0: f64,
    /// α of eq. 2a.
    pub alpha: f64,
    /// u_0^{α+1} and u_0^−α, taken once (every Newton step of [`Self::horizons`] reads
    /// the first).
    powers: (f64, f64),
}

/// One horizon as the life aim sees it: its cycle fade Y and its calendar fade linear at
/// the robot's state, C_nom·u_0^−α·K with K = ∫κ dt (the whole horizon's calendar term of
/// docs/model.md §4, `a_s·H_tot + b_s·∫SOC dt`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HorizonFade {
    /// Y: the horizon's cycle fade, in Ah.
    pub cycle_ah: f64,
    /// C_nom·u_0^−α·K: the horizon's calendar fade at the robot's state, linear, in Ah.
    pub calendar_ah: f64,
}

impl LifeAim {
    /// The life aim of the physics `phys` (whose a_s, b_s are the paper's at Q_0).
    pub fn new(phys: &Physics) -> Self {
        Self {
            remaining_ah: phys.end_of_life_ah - phys.q0_ah,
            c_nom: phys.c_nom,
            u0: phys.u0,
            alpha: phys.alpha,
            powers: (phys.u0.powf(phys.alpha + 1.0), phys.u0.powf(-phys.alpha)),
        }
    }

    /// (α+1)·K of a horizon, from its linear calendar fade C_nom·u_0^−α·K.
    fn increment(&self, h: HorizonFade) -> f64 {
        (self.alpha + 1.0) * h.calendar_ah / (self.c_nom * self.powers.1)
    }

    /// u after `n` horizons of calendar increment `inc` = (α+1)K: (u_0^{α+1} + n·inc)^{1/(α+1)}.
    fn u_after(&self, n: f64, inc: f64) -> f64 {
        let p = self.alpha + 1.0;
        (self.powers.0 + n * inc).powf(1.0 / p)
    }

    /// n: the horizons repeated back to back from the robot's state until the fade
    /// reaches F_EOL, the real root of Q_0 + C_nom·[(u_0^{α+1} + n(α+1)K)^{1/(α+1)} − u_0]
    /// + n·Y = F_EOL; not capped; infinite when the horizon fades nothing.
    ///
    /// The fade after n horizons is concave and increasing in n, so Newton's method from
    /// n = 0 never overshoots the root: every step lands at or below it.
    pub fn horizons(&self, h: HorizonFade) -> f64 {
        let inc = self.increment(h);
        let y = h.cycle_ah;
        if self.remaining_ah <= 0.0 {
            return 0.0;
        }
        if !(inc > 0.0 || y > 0.0) {
            return f64::INFINITY;
        }
        let a = self.alpha;
        let mut n = 0.0;
        for _ in 0..NEWTON_STEPS {
            let u = self.u_after(n, inc);
            let short = self.remaining_ah - self.c_nom * (u - self.u0) - n * y;
            // d/dn of the fade: C_nom·u^−α·K + Y, with K = inc/(α+1).
            let slope = self.c_nom * u.powf(-a) * inc / (a + 1.0) + y;
            let step = short / slope;
            n += step;
            if step.abs() <= 1e-15 * n {
                break;
            }
        }
        n
    }

    /// J's parts (docs/model.md §3.5): `charge_ah` = Y, `calendar_ah` = C_nom(u_E − u_0)/n
    /// (u_E the calendar state at end of life), `delay_ah` as given; their sum is
    /// (F_EOL − Q_0)/n + delay. Also n.
    pub fn breakdown(&self, h: HorizonFade, delay_ah: f64) -> (ObjectiveBreakdown, f64) {
        let n = self.horizons(h);
        let (charge_ah, calendar_ah) = if n.is_finite() && n > 0.0 {
            let u_end = self.u_after(n, self.increment(h));
            (h.cycle_ah, self.c_nom * (u_end - self.u0) / n)
        } else if n == 0.0 {
            (f64::INFINITY, 0.0)
        } else {
            (0.0, 0.0)
        };
        let breakdown = ObjectiveBreakdown {
            charge_ah,
            calendar_ah,
            delay_ah,
            total_ah: charge_ah + calendar_ah + delay_ah,
        };
        (breakdown, n)
    }

    /// w = (u_E/u_0)^−α: how much less a unit of calendar integral fades at the end of
    /// life of `h` repeated than at the robot's state.
    pub fn calendar_weight(&self, h: HorizonFade) -> f64 {
        let n = self.horizons(h);
        if !n.is_finite() {
            return 1.0;
        }
        (self.u_after(n, self.increment(h)) / self.u0).powf(-self.alpha)
    }

    /// The linear surrogate of J at the reference horizon `h` (docs/model.md §3.5):
    /// `phys` with its cycling terms × ρ and its calendar terms × ρ·w, w =
    /// [`Self::calendar_weight`] and ρ = (D/n)/(Y + w·calendar), so that the surrogate's
    /// fade of the reference is its J (less the delay) and its gradient is J's there.
    pub fn surrogate(&self, phys: &Physics, h: HorizonFade) -> Physics {
        let (w, n) = (self.calendar_weight(h), self.horizons(h));
        let linear = h.cycle_ah + w * h.calendar_ah;
        let rho = if n.is_finite() && linear > 0.0 {
            self.remaining_ah / n / linear
        } else {
            1.0
        };
        let mut out = phys.clone();
        out.cycle_arrhenius *= rho;
        out.a_s *= rho * w;
        out.b_s *= rho * w;
        out
    }
}
