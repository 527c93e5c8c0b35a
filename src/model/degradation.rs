//! Degradation models (docs/model.md §3) and the coefficients the MILP takes from them
//! (docs/model.md §4).

use super::rainflow::Cycle;
use super::types::{PlanRequest, ScheduleEntry};

/// Gas constant R in J/(mol K).
pub const GAS_CONSTANT: f64 = 8.314;
/// Reference temperature T_ref in K.
pub const T_REF_K: f64 = 298.15;
/// Offset from °C to K.
pub const KELVIN_OFFSET: f64 = 273.15;
/// Longest projected life, in days (30 years of 365.25 days; docs/model.md §3.3).
pub const MAX_LIFE_DAYS: f64 = 30.0 * 365.25;

/// Arrhenius factor e^{−(Ea/R)(1/T − 1/T_ref)}.
pub fn arrhenius(activation_j_per_mol: f64, t_k: f64) -> f64 {
    (-(activation_j_per_mol / GAS_CONSTANT) * (1.0 / t_k - 1.0 / T_REF_K)).exp()
}

/// One end of a swing as the bracket sees it ([`Physics::swing_end`]): e^{k2·x/2},
/// e^{k4·x/2} and e^{−k4·x/2} at SOC x.
#[derive(Debug, Clone, Copy)]
pub struct SwingEnd {
    level: f64,
    up: f64,
    down: f64,
}

/// Everything the models need, derived once from a normalised request.
#[derive(Debug, Clone)]
pub struct Physics {
    /// C_nom in Ah.
    pub c_nom: f64,
    /// Battery temperature in K.
    pub t_k: f64,
    /// ΔS_i = k_v·d_i of each group (docs/model.md §1).
    pub delta_soc: Vec<f64>,
    /// Cycling parameters k1..k4.
    pub k: [f64; 4],
    /// Arrhenius factor of cycling fade.
    pub cycle_arrhenius: f64,
    /// β = B_c/(R T), the C-rate stress per C.
    pub beta: f64,
    /// k_A' = k_A times its Arrhenius factor, 1/s.
    pub k_a: f64,
    /// k_B' = k_B times its Arrhenius factor, 1/s.
    pub k_b: f64,
    /// α of eq. 2a.
    pub alpha: f64,
    /// u_0 = 1 + Q_0/C_nom.
    pub u0: f64,
    /// Q_0 in Ah.
    pub q0_ah: f64,
    /// End of life as total fade in Ah.
    pub end_of_life_ah: f64,
    /// a_s: calendar rate at SOC 0 at (T, Q_0), in Ah/s.
    pub a_s: f64,
    /// b_s: calendar rate per unit SOC at (T, Q_0), in Ah/s.
    pub b_s: f64,
    /// λ/3600: delay weight in Ah/s.
    pub delay_ah_per_s: f64,
}

impl Physics {
    /// Derives the physics of a normalised request.
    pub fn new(req: &PlanRequest) -> Self {
        let v = &req.vehicle;
        let d = &req.degradation;
        let t_k = v.temperature_c + KELVIN_OFFSET;
        let k_v = super::validate::soc_per_metre(req);
        let u0 = 1.0 + v.capacity_fade_ah / v.capacity_ah;
        let k_a = d.calendar.k_a_per_s * arrhenius(d.calendar.activation_a_j_per_mol, t_k);
        let k_b = d.calendar.k_b_per_s * arrhenius(d.calendar.activation_b_j_per_mol, t_k);
        let fade_factor = u0.powf(-d.calendar.alpha);
        Self {
            c_nom: v.capacity_ah,
            t_k,
            delta_soc: req.task_groups.iter().map(|g| k_v * g.distance_m).collect(),
            k: [d.cycle.k1, d.cycle.k2, d.cycle.k3, d.cycle.k4],
            cycle_arrhenius: arrhenius(d.cycle.activation_j_per_mol, t_k),
            beta: d.cycle.c_rate_j_per_mol / (GAS_CONSTANT * t_k),
            k_a,
            k_b,
            alpha: d.calendar.alpha,
            u0,
            q0_ah: v.capacity_fade_ah,
            end_of_life_ah: d.end_of_life_fade * v.capacity_ah,
            a_s: v.capacity_ah * k_b * fade_factor,
            b_s: v.capacity_ah * k_a * fade_factor,
            delay_ah_per_s: req.objective.delay_weight_ah_per_h / 3600.0,
        }
    }

    /// The Lam & Bauer bracket max(0, k1 σ e^{k2 μ} + k3 e^{k4 σ}), fade per Ah charged (eq. 1).
    pub fn cycle_bracket(&self, mean_soc: f64, half_swing: f64) -> f64 {
        let [k1, k2, k3, k4] = self.k;
        (k1 * half_swing * (k2 * mean_soc).exp() + k3 * (k4 * half_swing).exp()).max(0.0)
    }

    /// C-rate factor e^{β(c−1)} (Wang et al. 2011).
    pub fn c_rate_factor(&self, c_rate: f64) -> f64 {
        (self.beta * (c_rate - 1.0)).exp()
    }

    /// The charge coefficient of one cycle or charge event from `low` up to `high`: the
    /// bracket at its own level and swing, μ = (low + high)/2 and σ = (high − low)/2, times
    /// C_nom and the Arrhenius factor, in Ah of fade per unit SOC at 1 C (docs/model.md
    /// §3.1 and §4). The one place the bracket meets a range of SOC: the rainflow count
    /// (estimate, exact objective) and the MILP's per-event surrogate all go through it.
    pub fn swing_coefficient(&self, low: f64, high: f64) -> f64 {
        self.cycle_bracket(0.5 * (low + high), 0.5 * (high - low).max(0.0))
            * self.c_nom
            * self.cycle_arrhenius
    }

    /// The factors of one end `soc` of a swing in the bracket, so that a search over many
    /// (low, high) pairs takes each exponential once per level, not once per pair
    /// ([`Self::swing_coefficient_of`]).
    pub fn swing_end(&self, soc: f64) -> SwingEnd {
        let [_, k2, _, k4] = self.k;
        SwingEnd {
            level: (0.5 * k2 * soc).exp(),
            up: (0.5 * k4 * soc).exp(),
            down: (-0.5 * k4 * soc).exp(),
        }
    }

    /// [`Self::swing_coefficient`] of `low` and `high` from their ends' factors
    /// ([`Self::swing_end`]): e^{k2·μ} = e^{k2·low/2}·e^{k2·high/2} and e^{k4·σ} =
    /// e^{k4·high/2}·e^{−k4·low/2}. The same value but for rounding: a product of two
    /// exponentials rounds apart from the exponential of the sum (by a few ulps).
    pub fn swing_coefficient_of(
        &self,
        (low, lo): (f64, SwingEnd),
        (high, hi): (f64, SwingEnd),
    ) -> f64 {
        let [k1, _, k3, _] = self.k;
        let half_swing = 0.5 * (high - low);
        let bracket = if half_swing > 0.0 {
            k1 * half_swing * (lo.level * hi.level) + k3 * (hi.up * lo.down)
        } else {
            k3
        };
        bracket.max(0.0) * self.c_nom * self.cycle_arrhenius
    }

    /// Cycling fade in Ah of one charge event from `low` up to `high` at `c_rate`, priced on
    /// its own (the MILP's per-event surrogate, docs/model.md §4): C_nom·A_cyc·B(μ, σ)·q·e^{β(c−1)}.
    pub fn charge_event_fade_ah(&self, low: f64, high: f64, c_rate: f64) -> f64 {
        let q = high - low;
        if q <= 0.0 {
            return 0.0;
        }
        self.swing_coefficient(low, high) * q * self.c_rate_factor(c_rate)
    }

    /// Cycling fade in Ah of rainflow cycles at 1 C (docs/model.md §3.1): each cycle
    /// [lo, hi] costs C_nom·A_cyc·B(μ, σ)·(hi − lo), times its count. The C-rate factor F̄
    /// is the caller's.
    pub fn cycles_fade_ah(&self, cycles: &[Cycle]) -> f64 {
        cycles.iter().map(|c| self.cycle_fade_ah(c)).sum()
    }

    /// One cycle's fade at 1 C, in Ah: C_nom·A_cyc·B(μ, σ)·range·count
    /// ([`Self::swing_coefficient`] of its ends times its range and count).
    pub fn cycle_fade_ah(&self, c: &Cycle) -> f64 {
        self.swing_coefficient(c.low, c.high) * c.range() * c.count
    }

    /// An upper bound of [`Self::swing_coefficient`] over every charge event between
    /// `reserve_soc` and `max_soc`. The bracket grows with μ wherever it is not clipped
    /// (∂B/∂μ = k1·k2·σ·e^{k2 μ} > 0), so for a half swing σ it is largest at
    /// μ = max_soc − σ; the largest of that over σ is found on a fine grid and
    /// given 1 % headroom (the function is smooth and the grid step is 1/4000 of the range).
    pub fn max_swing_coefficient(&self, reserve_soc: f64, max_soc: f64) -> f64 {
        const STEPS: usize = 4000;
        let half = 0.5 * (max_soc - reserve_soc).max(0.0);
        let b = (0..=STEPS)
            .map(|j| {
                let sigma = half * j as f64 / STEPS as f64;
                self.cycle_bracket(max_soc - sigma, sigma)
            })
            .fold(0.0, f64::max);
        1.01 * b * self.c_nom * self.cycle_arrhenius
    }

    /// (α+1)·∫κ dt for a period with the given ∫SOC dt and duration (docs/model.md §3.2).
    pub fn calendar_increment(&self, soc_integral: f64, duration_s: f64) -> f64 {
        (self.alpha + 1.0) * (self.k_a * soc_integral + self.k_b * duration_s)
    }

    /// Calendar fade in Ah from state u over a period with the given
    /// ∫SOC dt and duration, in the exact closed form u_end^{α+1} = u^{α+1} + (α+1)∫κ dt.
    pub fn calendar_fade_ah(&self, u: f64, soc_integral: f64, duration_s: f64) -> f64 {
        let p = self.alpha + 1.0;
        let u_end = (u.powf(p) + self.calendar_increment(soc_integral, duration_s)).powf(1.0 / p);
        self.c_nom * (u_end - u)
    }

    /// Days until the total fade Q_0 + calendar + cycling reaches end of life when a
    /// horizon of `horizon_s` with the given per-repeat ∫SOC dt and cycling fade
    /// repeats back to back (docs/model.md §3.3). Capped at [`MAX_LIFE_DAYS`].
    pub fn projected_life_days(
        &self,
        horizon_s: f64,
        soc_integral: f64,
        cycle_fade_ah: f64,
    ) -> f64 {
        let p = self.alpha + 1.0;
        let inc = self.calendar_increment(soc_integral, horizon_s);
        let fade_after = |n: f64| {
            let u = (self.u0.powf(p) + n * inc).powf(1.0 / p);
            self.q0_ah + self.c_nom * (u - self.u0) + n * cycle_fade_ah
        };
        if fade_after(0.0) >= self.end_of_life_ah {
            return 0.0;
        }
        let max_repeats = MAX_LIFE_DAYS * 86_400.0 / horizon_s;
        if fade_after(max_repeats) < self.end_of_life_ah {
            return MAX_LIFE_DAYS;
        }
        // The fade grows monotonically with the number of repeats: bisection.
        let (mut lo, mut hi) = (0.0, max_repeats);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if fade_after(mid) >= self.end_of_life_ah {
                hi = mid;
            } else {
                lo = mid;
            }
            if hi - lo <= 1e-12 * hi {
                break;
            }
        }
        0.5 * (lo + hi) * horizon_s / 86_400.0
    }
}

/// ∫SOC dt over a simulated schedule: drive and charge are linear segments, idle is flat,
/// at S̄_i or, just in time, at L_i (docs/model.md §2.1).
pub fn soc_integral(schedule: &[ScheduleEntry]) -> f64 {
    schedule
        .iter()
        .map(|e| {
            e.drive_s * (e.soc_start + e.soc_after_tasks) / 2.0
                + e.charge_s * (e.soc_after_tasks + e.soc_after_charge) / 2.0
                + e.idle_s * e.idle_soc()
        })
        .sum()
}
