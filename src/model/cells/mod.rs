//! Published cell models (docs/model.md §3.4, `degradation.model`): NREL BLAST-Lite's
//! fits to measured cells, as data ([`fits`]) and one power-law machinery ([`sim`]),
//! fed the SOC profile of a schedule ([`profile`]) in windows ([`windows`]).
//!
//! [`Judge`] answers what a result needs of a fitted model: the state of the robot's
//! battery, one horizon's fade from it, the life left, and whether a schedule stays in
//! the range the fit was measured in.

pub mod anode;
mod end_of_life;
pub mod fits;
pub mod profile;
pub mod project;
pub mod sim;
pub mod stress;
pub mod windows;

pub use super::degradation::KELVIN_OFFSET;
use super::degradation::MAX_LIFE_DAYS;
use super::types::{CellModel, ScheduleEntry};
use fits::Fit;
use profile::{Block, Path};
pub use project::NEVER_DAYS;
use sim::{Cell, State, Stop};

impl CellModel {
    /// Every built-in model, `paper` first.
    pub const ALL: [CellModel; 4] = [
        CellModel::Paper,
        CellModel::LfpGr250ah,
        CellModel::Nmc811GrsiLgmj1,
        CellModel::NmcLto10ah,
    ];

    /// The fit of a fitted model; None for `paper`.
    pub fn fit(self) -> Option<&'static Fit> {
        match self {
            CellModel::Paper => None,
            CellModel::LfpGr250ah => Some(&fits::LFP_GR_250AH),
            CellModel::Nmc811GrsiLgmj1 => Some(&fits::NMC811_GRSI_LGMJ1),
            CellModel::NmcLto10ah => Some(&fits::NMC_LTO_10AH),
        }
    }
}

/// One horizon's fade under a fitted model, as fractions of the nominal capacity.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HorizonFade {
    /// Lost on the cycling clock.
    pub cycling: f64,
    /// Lost on the calendar clock, net of any gain.
    pub calendar: f64,
}

/// A fitted model judging schedules of one robot at one temperature, from the state of
/// its battery.
#[derive(Debug, Clone)]
pub struct Judge {
    /// The fit.
    pub fit: &'static Fit,
    /// Battery temperature in °C.
    pub temperature_c: f64,
    /// The battery's state now.
    pub state: State,
    /// Whether the state is short of the robot's `capacity_fade_ah`: the model does not
    /// fade the battery that far in 30 years of the baseline's duty.
    pub state_short: bool,
    /// End of life: the capacity below which the cell is spent.
    pub end_capacity: f64,
}

impl Judge {
    /// The judge of `fit` for a robot whose battery has lost `fade` of its capacity
    /// (a fraction): a new cell aged on the baseline's repeated profile until it has.
    pub fn new(
        fit: &'static Fit,
        temperature_c: f64,
        fade: f64,
        end_of_life_fade: f64,
        baseline: &[ScheduleEntry],
    ) -> Self {
        let mut judge = Judge {
            fit,
            temperature_c,
            state: State::default(),
            state_short: false,
            end_capacity: 1.0 - end_of_life_fade,
        };
        if fade > 0.0 {
            let stop = Stop {
                days: MAX_LIFE_DAYS,
                capacity: 1.0 - fade,
            };
            if let Some(out) = with_cell(fit, temperature_c, baseline, |cell| {
                cell.project(State::default(), stop)
            }) {
                judge.state_short = out.crossed.is_none();
                let mut state = out.crossed.unwrap_or(out.state);
                // The clocks restart: the life left is counted from now.
                state.days = 0.0;
                state.efc = 0.0;
                judge.state = state;
            }
        }
        judge
    }

    /// One horizon's fade of `schedule` from the battery's state: a block's, exactly,
    /// divided by the horizons in it.
    pub fn horizon_fade(&self, schedule: &[ScheduleEntry]) -> HorizonFade {
        self.on(schedule, |cell| self.horizon_fade_of(cell))
            .unwrap_or_default()
    }

    /// [`Self::horizon_fade`] on a cell already fed the schedule's block.
    pub(crate) fn horizon_fade_of(&self, cell: &Cell) -> HorizonFade {
        let (c0, k0) = self.state.split(self.fit);
        let (c1, k1) = cell.one_block(self.state).split(self.fit);
        let n = cell.block().repeats;
        HorizonFade {
            cycling: (c1 - c0) / n,
            calendar: (k1 - k0) / n,
        }
    }

    /// Days until the capacity falls below end of life when `schedule`'s horizon repeats
    /// from the battery's state, on the model's clock, capped at 30 years: the
    /// [`Self::life_days_uncapped`] that is reported.
    pub fn life_days(&self, schedule: &[ScheduleEntry]) -> f64 {
        self.life_days_uncapped(schedule).min(MAX_LIFE_DAYS)
    }

    /// The capacity after the first window that ends past `days` of `schedule`'s repeated
    /// horizon from the battery's state (BLAST-Lite's `threshold_time`; it runs on past end
    /// of life): how much the cell has faded within, say, a year, past the power laws'
    /// first steps.
    pub fn capacity_after(&self, schedule: &[ScheduleEntry], days: f64) -> f64 {
        let stop = Stop {
            days,
            capacity: f64::NEG_INFINITY,
        };
        self.on(schedule, |cell| cell.project(self.state, stop).state)
            .unwrap_or(self.state)
            .capacity(self.fit)
    }

    /// `f` of this judge's cell fed `schedule`'s block ([`with_cell`]).
    fn on<R>(&self, schedule: &[ScheduleEntry], f: impl FnOnce(&mut Cell) -> R) -> Option<R> {
        with_cell(self.fit, self.temperature_c, schedule, f)
    }

    /// Where `schedule` leaves the range the fit was measured in, one phrase each:
    /// temperature, the horizon's depth of discharge, its SOC, the charging and the
    /// driving C-rates.
    pub fn outside_tested_range(&self, schedule: &[ScheduleEntry]) -> Vec<String> {
        outside_tested_range(self.fit, self.temperature_c, schedule)
    }
}

/// `f` of the cell `fit` at `temperature_c` fed `schedule`'s block; None when the
/// schedule has no duration (or non-finite times) to make a block of.
pub fn with_cell<R>(
    fit: &Fit,
    temperature_c: f64,
    schedule: &[ScheduleEntry],
    f: impl FnOnce(&mut Cell) -> R,
) -> Option<R> {
    let block = Block::of(&Path::of(schedule))?;
    let mut cell = Cell::new(fit, &block, temperature_c);
    Some(f(&mut cell))
}

/// See [`Judge::outside_tested_range`].
pub fn outside_tested_range(
    fit: &Fit,
    temperature_c: f64,
    schedule: &[ScheduleEntry],
) -> Vec<String> {
    let r = &fit.tested;
    let mut out = Vec::new();
    let (lo_t, hi_t) = r.temperature_c;
    if temperature_c < lo_t || temperature_c > hi_t {
        out.push(format!(
            "temperature {temperature_c} °C outside the tested {lo_t}–{hi_t} °C"
        ));
    }
    let path = Path::of(schedule);
    let lo = path.soc.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = path.soc.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    if lo.is_finite() {
        let dod = hi - lo;
        let (a, b) = r.dod;
        if dod < a - 1e-9 || dod > b + 1e-9 {
            out.push(format!("DOD {dod:.2} outside the tested {a}–{b}"));
        }
        let (a, b) = r.soc;
        if lo < a - 1e-9 || hi > b + 1e-9 {
            out.push(format!("SOC {lo:.2}–{hi:.2} outside the tested {a}–{b}"));
        }
    }
    let charge = schedule.iter().filter_map(|e| e.c_rate).fold(0.0, f64::max);
    if charge > r.max_charge_c + 1e-9 {
        out.push(format!(
            "charging at {charge:.2} C above the tested {} C",
            r.max_charge_c
        ));
    }
    let drive = schedule
        .iter()
        .filter(|e| e.drive_s > 0.0)
        .map(|e| 3600.0 * (e.soc_start - e.soc_after_tasks) / e.drive_s)
        .fold(0.0, f64::max);
    if drive > r.max_discharge_c + 1e-9 {
        out.push(format!(
            "driving at {drive:.2} C above the tested {} C",
            r.max_discharge_c
        ));
    }
    out
}
