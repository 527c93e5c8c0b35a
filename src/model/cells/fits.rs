//! The published cell fits (docs/model.md §3.4) as data: each model is a list of
//! power-law terms, each with the clock it runs on, its exponent and the stressor
//! function of its rate. One machinery ([`super::sim`]) runs them all.
//!
//! The equations and parameters are those of NREL's BLAST-Lite 1.1.1 (BSD-3-Clause,
//! Paul Gasper et al.), re-implemented here; each fit cites its aging study.

/// What a term's power law advances with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clock {
    /// Days of time (calendar aging).
    Days,
    /// Equivalent full cycles, Σ|ΔSOC|/2 · q (cycling).
    Efc,
}

/// The SOC-dependent factor of a rate, e^{coeff · X(SOC) / T_x}, averaged over the
/// window's samples in time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stress {
    /// No SOC dependence.
    None,
    /// X = SOC.
    Soc(f64),
    /// X = U_a(SOC), the graphite anode's potential vs Li in V (Safari & Delacourt 2011).
    AnodePotential(f64),
}

/// A rate k = (c0 + c_dod·DOD^dod_power + c_crate·C-rate) · (Σ_j e^{a_j / T_x}) · ⟨stress⟩,
/// T_x = T / t_norm in K.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rate {
    /// Constant part of the stressor polynomial.
    pub c0: f64,
    /// Coefficient of the window's depth of discharge.
    pub c_dod: f64,
    /// Power of the depth of discharge (1, or 3 for the LTO cell).
    pub dod_power: i32,
    /// Coefficient of the window's mean C-rate.
    pub c_crate: f64,
    /// The exponents a_j of the temperature factor Σ_j e^{a_j / T_x} (one or two).
    pub temperature: &'static [f64],
    /// The SOC factor.
    pub stress: Stress,
}

/// One power-law state q_j = k · x^p, counted as a loss (sign +1) or a gain (−1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Term {
    /// What x is.
    pub clock: Clock,
    /// The exponent p.
    pub p: f64,
    /// The rate k.
    pub rate: Rate,
    /// +1 when the state is capacity lost, −1 when it is capacity gained.
    pub sign: f64,
}

/// The conditions a fit was measured under (BLAST-Lite's `experimental_range`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TestedRange {
    /// Cycling temperature, °C.
    pub temperature_c: (f64, f64),
    /// Depth of discharge.
    pub dod: (f64, f64),
    /// State of charge.
    pub soc: (f64, f64),
    /// Highest charging C-rate.
    pub max_charge_c: f64,
    /// Highest discharging C-rate.
    pub max_discharge_c: f64,
}

/// A fitted cell model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    /// The model's name in `degradation.model`.
    pub name: &'static str,
    /// The cell it was fitted to, and the study.
    pub cell: &'static str,
    /// The cell's nominal capacity in Ah (the fit is per unit of capacity).
    pub nominal_ah: f64,
    /// T_x = T / t_norm: 1 for the graphite cells, 318.15 K for the LTO cell.
    pub t_norm: f64,
    /// Its power-law terms.
    pub terms: &'static [Term],
    /// Where it was measured.
    pub tested: TestedRange,
}

/// Large prismatic LFP/graphite, 250 Ah (Gasper et al. 2023, doi 10.1016/j.est.2023.109042).
pub const LFP_GR_250AH: Fit = Fit {
    name: "lfp_gr_250ah",
    cell: "LFP/graphite 250 Ah prismatic (Gasper et al. 2023, doi 10.1016/j.est.2023.109042)",
    nominal_ah: 250.0,
    t_norm: 1.0,
    terms: &[
        Term {
            clock: Clock::Days,
            p: 0.526,
            rate: Rate {
                c0: 8.37e4,
                c_dod: 0.0,
                dod_power: 1,
                c_crate: 0.0,
                temperature: &[-5.21e3],
                stress: Stress::AnodePotential(-3.56e3),
            },
            sign: 1.0,
        },
        Term {
            clock: Clock::Efc,
            p: 0.828,
            rate: Rate {
                c0: 4.38e-8,
                c_dod: 1.55e-8,
                dod_power: 1,
                c_crate: 1.68e-7,
                temperature: &[2.19e3, -1.55e5],
                stress: Stress::None,
            },
            sign: 1.0,
        },
    ],
    tested: TestedRange {
        temperature_c: (10.0, 45.0),
        dod: (0.8, 1.0),
        soc: (0.0, 1.0),
        max_charge_c: 0.65,
        max_discharge_c: 1.0,
    },
};

/// NMC811/graphite-Si, LG MJ1 18650 (EU EVERLASTING project, report D2.3, 2020).
pub const NMC811_GRSI_LGMJ1: Fit = Fit {
    name: "nmc811_grsi_lgmj1",
    cell: "NMC811/graphite-SiOx LG MJ1 18650, 3.5 Ah (EVERLASTING D2.3, 2020)",
    nominal_ah: 3.5,
    t_norm: 1.0,
    terms: &[
        Term {
            clock: Clock::Days,
            p: 0.743,
            rate: Rate {
                c0: 0.0353,
                c_dod: 0.0,
                dod_power: 1,
                c_crate: 0.0,
                temperature: &[-1.03e3],
                stress: Stress::Soc(57.7),
            },
            sign: 1.0,
        },
        Term {
            clock: Clock::Efc,
            p: 0.695,
            rate: Rate {
                c0: 1.77e-7,
                c_dod: 2.21e-7,
                dod_power: 1,
                c_crate: 8.08e-13,
                temperature: &[2.25e3, -1.14e4],
                stress: Stress::None,
            },
            sign: 1.0,
        },
    ],
    tested: TestedRange {
        temperature_c: (0.0, 50.0),
        dod: (0.2, 0.8),
        soc: (0.1, 0.9),
        max_charge_c: 1.0,
        max_discharge_c: 3.0,
    },
};

/// NMC/LTO, 10 Ah (Bank et al. 2020, doi 10.1016/j.jpowsour.2020.228566).
pub const NMC_LTO_10AH: Fit = Fit {
    name: "nmc_lto_10ah",
    cell: "NMC/LTO 10.2 Ah (Bank et al. 2020, doi 10.1016/j.jpowsour.2020.228566)",
    nominal_ah: 10.2,
    t_norm: 318.15,
    terms: &[
        // Calendar gain (α) and calendar loss (β), then cycling (γ).
        Term {
            clock: Clock::Days,
            p: 0.473,
            rate: Rate {
                c0: 3.11e11,
                c_dod: 0.0,
                dod_power: 1,
                c_crate: 0.0,
                temperature: &[-34.8],
                stress: Stress::Soc(1.07),
            },
            sign: -1.0,
        },
        Term {
            clock: Clock::Days,
            p: -0.553,
            rate: Rate {
                c0: 7.86e10,
                c_dod: 0.0,
                dod_power: 1,
                c_crate: 0.0,
                temperature: &[-35.8],
                stress: Stress::Soc(3.94),
            },
            sign: 1.0,
        },
        Term {
            clock: Clock::Efc,
            p: 0.526,
            rate: Rate {
                c0: 1.29,
                c_dod: 4.02,
                dod_power: 3,
                c_crate: 7.83e-5,
                temperature: &[-8.33],
                stress: Stress::None,
            },
            sign: 1.0,
        },
    ],
    tested: TestedRange {
        temperature_c: (30.0, 60.0),
        dod: (0.0, 1.0),
        soc: (0.0, 1.0),
        max_charge_c: 10.0,
        max_discharge_c: 10.0,
    },
};

/// U_a(SOC) of a graphite anode in V (Safari & Delacourt 2011, with the lithiation
/// fraction X_a = 0.0085 + SOC·(0.78 − 0.0085) of Schimpe et al. 2017), as BLAST-Lite has it.
pub fn anode_potential(soc: f64) -> f64 {
    let x = 8.5e-3 + soc * (0.78 - 8.5e-3);
    0.6379 + 0.5416 * (-305.5309 * x).exp() + 0.044 * (-(x - 0.1958) / 0.1088).tanh()
        - 0.1978 * ((x - 1.0571) / 0.0854).tanh()
        - 0.6875 * ((x + 0.0117) / 0.0529).tanh()
        - 0.0175 * ((x - 0.5692) / 0.0875).tanh()
}

/// [`anode_potential`] and its slope dU_a/dSOC (V per unit of SOC), sharing their tanh.
pub fn anode_potential_and_slope(soc: f64) -> (f64, f64) {
    let x = 8.5e-3 + soc * (0.78 - 8.5e-3);
    let e = (-305.5309 * x).exp();
    let t1 = (-(x - 0.1958) / 0.1088).tanh();
    let t2 = ((x - 1.0571) / 0.0854).tanh();
    let t3 = ((x + 0.0117) / 0.0529).tanh();
    let t4 = ((x - 0.5692) / 0.0875).tanh();
    let u = 0.6379 + 0.5416 * e + 0.044 * t1 - 0.1978 * t2 - 0.6875 * t3 - 0.0175 * t4;
    let du_dx = -305.5309 * 0.5416 * e
        - 0.044 / 0.1088 * (1.0 - t1 * t1)
        - 0.1978 / 0.0854 * (1.0 - t2 * t2)
        - 0.6875 / 0.0529 * (1.0 - t3 * t3)
        - 0.0175 / 0.0875 * (1.0 - t4 * t4);
    (u, du_dx * (0.78 - 8.5e-3))
}

impl Rate {
    /// The factor that does not change within a window: the stressor polynomial times
    /// the temperature factor, at temperature `t_x` (already divided by t_norm).
    pub fn window_factor(&self, dod: f64, c_rate: f64, t_x: f64) -> f64 {
        let poly = self.c0 + self.c_dod * dod.powi(self.dod_power) + self.c_crate * c_rate;
        let temp: f64 = self.temperature.iter().map(|a| (a / t_x).exp()).sum();
        poly * temp
    }

    /// The SOC factor at one sample.
    pub fn stress_at(&self, soc: f64, t_x: f64) -> f64 {
        match self.stress {
            Stress::None => 1.0,
            Stress::Soc(c) => (c * soc / t_x).exp(),
            Stress::AnodePotential(c) => (c * anode_potential(soc) / t_x).exp(),
        }
    }
}
