//! The three fitted cells as data (docs/model.md §3.4): each rate is one of two
//! published shapes, with the parameters of NREL's BLAST-Lite 1.1.1 (BSD-3-Clause) and
//! the aging studies its models cite.

use super::CellModel;

/// What a calendar rate depends on besides temperature.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CalendarStress {
    /// The SOC itself.
    Soc,
    /// The graphite anode's potential against lithium, U_a(SOC) (Safari & Delacourt
    /// 2011, as BLAST-Lite uses it for every graphite cell).
    AnodePotential,
}

/// A calendar term, k = a · e^{b/T'} · e^{c·x/T'} per day^p, with x the SOC or U_a and
/// T' = T / `Cell::temperature_scale_k`. Its state is q_term = k · t_days^p.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalendarTerm {
    /// +1 for a loss of capacity, −1 for a gain (LTO's calendar gain).
    pub sign: f64,
    /// Pre-factor a.
    pub a: f64,
    /// Temperature coefficient b, in units of T'.
    pub b: f64,
    /// Stress coefficient c, in units of T' per unit of x.
    pub c: f64,
    /// What x is.
    pub stress: CalendarStress,
    /// Exponent p of t_days.
    pub p: f64,
}

/// The cycling term, k = (a + b·C + c·DOD^n) · (e^{d/T'} + w·e^{−f/T'}) per EFC^p, with
/// C the window's mean C-rate and DOD its max − min SOC. Its state is q_cyc = k · EFC^p.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleTerm {
    /// Constant a.
    pub a: f64,
    /// C-rate coefficient b, per C.
    pub b_c_rate: f64,
    /// DOD coefficient c.
    pub c_dod: f64,
    /// Power n of the DOD.
    pub dod_power: i32,
    /// Temperature coefficient d of the first exponential, in units of T'.
    pub d: f64,
    /// Weight w of the second exponential (0 when the fit has only one).
    pub w: f64,
    /// Temperature coefficient f of the second exponential, in units of T'.
    pub f: f64,
    /// Exponent p of the EFC.
    pub p: f64,
}

/// The conditions the cell's aging tests covered (BLAST-Lite's `experimental_range`);
/// a result outside them says so (docs/model.md §3.4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TestedRange {
    /// Cycling temperatures, °C.
    pub temperature_c: (f64, f64),
    /// Depths of discharge.
    pub dod: (f64, f64),
    /// SOC range.
    pub soc: (f64, f64),
    /// Highest charge C-rate, 1/h.
    pub max_charge_c_rate: f64,
    /// Highest discharge C-rate, 1/h.
    pub max_discharge_c_rate: f64,
}

/// One fitted cell: q = 1 − Σ sign·q_cal − q_cyc.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// Which model this is.
    pub model: CellModel,
    /// The name a person reads.
    pub label: &'static str,
    /// Where its data come from.
    pub source: &'static str,
    /// The fitted cell's own nominal capacity, Ah (the fit is per unit of capacity, so it
    /// only names the cell; fade in Ah uses the robot's C_nom).
    pub nominal_ah: f64,
    /// T' = T / this, in K (1 for the fits in kelvin, 318.15 for the LTO fit).
    pub temperature_scale_k: f64,
    /// Calendar terms (one or two).
    pub calendar: &'static [CalendarTerm],
    /// The cycling term.
    pub cycle: CycleTerm,
    /// Where the fit was tested.
    pub tested: TestedRange,
}

/// Large prismatic LFP/graphite, 250 Ah (BLAST-Lite `Lfp_Gr_250AhPrismatic`).
pub const LFP_GR_250AH: Cell = Cell {
    model: CellModel::LfpGr250ah,
    label: "LFP/Gr 250 Ah",
    source: "Gasper et al. 2023, doi:10.1016/j.est.2023.109042",
    nominal_ah: 250.0,
    temperature_scale_k: 1.0,
    calendar: &[CalendarTerm {
        sign: 1.0,
        a: 8.37e4,
        b: -5.21e3,
        c: -3.56e3,
        stress: CalendarStress::AnodePotential,
        p: 0.526,
    }],
    cycle: CycleTerm {
        a: 4.38e-8,
        b_c_rate: 1.68e-7,
        c_dod: 1.55e-8,
        dod_power: 1,
        d: 2.19e3,
        w: 1.0,
        f: 1.55e5,
        p: 0.828,
    },
    tested: TestedRange {
        temperature_c: (10.0, 45.0),
        dod: (0.8, 1.0),
        soc: (0.0, 1.0),
        max_charge_c_rate: 0.65,
        max_discharge_c_rate: 1.0,
    },
};

/// NMC811/graphite-Si, LG MJ1 (BLAST-Lite `Nmc811_GrSi_LGMJ1_4Ah_Battery`).
pub const NMC811_GRSI_LGMJ1: Cell = Cell {
    model: CellModel::Nmc811GrsiLgmj1,
    label: "NMC811/GrSi LG MJ1",
    source: "EU EVERLASTING project, report D2.3 (2020)",
    nominal_ah: 3.5,
    temperature_scale_k: 1.0,
    calendar: &[CalendarTerm {
        sign: 1.0,
        a: 0.0353,
        b: -1.03e3,
        c: 57.7,
        stress: CalendarStress::Soc,
        p: 0.743,
    }],
    cycle: CycleTerm {
        a: 1.77e-7,
        b_c_rate: 8.08e-13,
        c_dod: 2.21e-7,
        dod_power: 1,
        d: 2.25e3,
        w: 1.0,
        f: 1.14e4,
        p: 0.695,
    },
    tested: TestedRange {
        temperature_c: (0.0, 50.0),
        dod: (0.2, 0.8),
        soc: (0.1, 0.9),
        max_charge_c_rate: 1.0,
        max_discharge_c_rate: 3.0,
    },
};

/// NMC/LTO, 10 Ah (BLAST-Lite `Nmc_Lto_10Ah_Battery`): a calendar gain and a calendar
/// loss (whose exponent is negative, as published), and a cubic DOD term.
pub const NMC_LTO_10AH: Cell = Cell {
    model: CellModel::NmcLto10ah,
    label: "NMC/LTO 10 Ah",
    source: "Bank et al. 2020, doi:10.1016/j.jpowsour.2020.228566",
    nominal_ah: 10.2,
    temperature_scale_k: 273.15 + 45.0,
    calendar: &[
        CalendarTerm {
            sign: -1.0,
            a: 3.11e11,
            b: -34.8,
            c: 1.07,
            stress: CalendarStress::Soc,
            p: 0.473,
        },
        CalendarTerm {
            sign: 1.0,
            a: 7.86e10,
            b: -35.8,
            c: 3.94,
            stress: CalendarStress::Soc,
            p: -0.553,
        },
    ],
    cycle: CycleTerm {
        a: 1.29,
        b_c_rate: 7.83e-5,
        c_dod: 4.02,
        dod_power: 3,
        d: -8.33,
        w: 0.0,
        f: 0.0,
        p: 0.526,
    },
    tested: TestedRange {
        temperature_c: (30.0, 60.0),
        dod: (0.0, 1.0),
        soc: (0.0, 1.0),
        max_charge_c_rate: 10.0,
        max_discharge_c_rate: 10.0,
    },
};

/// Every fitted cell, in the order results list them.
pub const CELLS: [&Cell; 3] = [&LFP_GR_250AH, &NMC811_GRSI_LGMJ1, &NMC_LTO_10AH];

/// U_a(SOC) in V: the graphite anode's open-circuit potential (Safari & Delacourt 2011)
/// at the lithiation fraction x_a = 0.0085 + SOC·(0.78 − 0.0085) (Schimpe et al. 2018),
/// as BLAST-Lite computes it.
pub fn anode_potential_v(soc: f64) -> f64 {
    let x = 8.5e-3 + soc * (0.78 - 8.5e-3);
    0.6379 + 0.5416 * (-305.5309 * x).exp() + 0.044 * (-(x - 0.1958) / 0.1088).tanh()
        - 0.1978 * ((x - 1.0571) / 0.0854).tanh()
        - 0.6875 * ((x + 0.0117) / 0.0529).tanh()
        - 0.0175 * ((x - 0.5692) / 0.0875).tanh()
}

impl CalendarTerm {
    /// The rate k at temperature `t_k` (K) and SOC `soc`, per day^p.
    pub fn rate(&self, scale_k: f64, t_k: f64, soc: f64) -> f64 {
        let t = t_k / scale_k;
        let x = match self.stress {
            CalendarStress::Soc => soc,
            CalendarStress::AnodePotential => anode_potential_v(soc),
        };
        self.a.abs() * (self.b / t).exp() * (self.c * x / t).exp()
    }
}

impl CycleTerm {
    /// The rate k at temperature `t_k` (K), mean C-rate `c_rate` and depth `dod`, per EFC^p.
    pub fn rate(&self, scale_k: f64, t_k: f64, c_rate: f64, dod: f64) -> f64 {
        let t = t_k / scale_k;
        (self.a + self.b_c_rate * c_rate + self.c_dod * dod.powi(self.dod_power))
            * ((self.d / t).exp() + self.w * (-self.f / t).exp())
    }
}
