//! The one power-law machinery of the fitted cells (docs/model.md §3.4): a block's
//! windows, their stressors at the capacity of the moment, and the states advanced one
//! window at a time, as BLAST-Lite 1.1.1's `simulate_battery_life` does.

use super::fits::{Clock, Fit};
use super::profile::Block;
pub use super::stress::WindowStress;
use super::stress::{sampled, Runs, Tables};
use super::windows::breakpoints;

/// Days per year of a fitted model's clock (BLAST-Lite's).
pub const DAYS_PER_YEAR: f64 = 365.0;
/// Grid of the capacities at which a window's rates are tabulated: 1/64.
const GRID: f64 = 64.0;
/// Capacities on the grid run from 1 − OFFSET/GRID (a gain) down to 0.
const OFFSET: i64 = 64;

/// The power-law states of a cell, one per term of its fit.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct State {
    /// q_j of each term.
    pub y: [f64; 3],
    /// Days simulated (the sum of the windows' durations).
    pub days: f64,
    /// Equivalent full cycles simulated.
    pub efc: f64,
}

impl State {
    /// The relative capacity q = 1 − Σ sign_j · q_j.
    pub fn capacity(&self, fit: &Fit) -> f64 {
        1.0 - fit
            .terms
            .iter()
            .zip(&self.y)
            .map(|(t, y)| t.sign * y)
            .sum::<f64>()
    }

    /// The capacity lost on the cycling clock (q_EFC) and on the calendar clock (net of a
    /// gain), as fractions of the nominal capacity.
    pub fn split(&self, fit: &Fit) -> (f64, f64) {
        let mut cycling = 0.0;
        let mut calendar = 0.0;
        for (t, y) in fit.terms.iter().zip(&self.y) {
            match t.clock {
                Clock::Efc => cycling += t.sign * y,
                Clock::Days => calendar += t.sign * y,
            }
        }
        (cycling, calendar)
    }
}

/// BLAST-Lite's `_update_power_state`: the change of y = k·x^p over a step dx,
/// forward from the state's equivalent x; from a new state, y = k·dx^p.
///
/// One departure: for a falling law (p < 0, the LTO cell's calendar loss) a forward step
/// longer than |x/p| would carry y below 0, where BLAST-Lite's next step is NaN; such a
/// step follows the curve instead, y = k·(x + dx)^p (docs/model.md §3.4).
pub fn power_step(y0: f64, dx: f64, k: f64, p: f64) -> f64 {
    if dx == 0.0 {
        return 0.0;
    }
    if y0 == 0.0 {
        return k * dx.powf(p);
    }
    let forward = k * p * (y0 / k).powf((p - 1.0) / p) * dx;
    let next = y0 + forward;
    if p < 0.0 && (next.is_nan() || next <= 0.0) {
        let x = (y0 / k).powf(1.0 / p);
        return k * (x + dx).powf(p) - y0;
    }
    forward
}

/// A fitted cell fed one block, with its windows found and their rates tabulated on a
/// grid of capacities as they are needed.
#[derive(Debug, Clone)]
pub struct Cell<'a> {
    fit: &'a Fit,
    block: &'a Block,
    t_x: f64,
    /// [first, last] sample of each window.
    windows: Vec<(usize, usize)>,
    /// Each window's samples as runs.
    runs: Vec<Runs>,
    /// The simulated days from a block's start to the end of each of its windows (the
    /// running sum of their durations; the last is the block's).
    ends: Vec<f64>,
    tables: Tables,
    /// Per window, the stress at each grid capacity computed so far.
    table: Vec<Vec<Option<WindowStress>>>,
}

/// When a run stops: after the first window that ends past `days` or below `capacity`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stop {
    /// Days of the model's clock.
    pub days: f64,
    /// Relative capacity.
    pub capacity: f64,
}

/// Where a run stopped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// The state after the last window.
    pub state: State,
    /// The state where the capacity crossed `Stop::capacity`, linear within that window,
    /// if it did.
    pub crossed: Option<State>,
    /// Windows simulated.
    pub windows: u64,
}

impl<'a> Cell<'a> {
    /// The cell `fit` at `temperature_c`, fed `block`.
    pub fn new(fit: &'a Fit, block: &'a Block, temperature_c: f64) -> Self {
        let ends = breakpoints(&block.t, &block.soc);
        let mut windows = Vec::with_capacity(ends.len());
        let mut first = 0usize;
        for end in ends {
            windows.push((first, end));
            first = end + 1;
        }
        let table = vec![Vec::new(); windows.len()];
        let runs: Vec<Runs> = windows
            .iter()
            .map(|&(a, b)| Runs::of(&block.t[a..=b], &block.soc[a..=b]))
            .collect();
        let t_x = (temperature_c + super::KELVIN_OFFSET) / fit.t_norm;
        Cell {
            fit,
            block,
            t_x,
            windows,
            ends: runs
                .iter()
                .scan(0.0, |sum, r| {
                    *sum += r.days();
                    Some(*sum)
                })
                .collect(),
            runs,
            tables: Tables::of(fit, t_x),
            table,
        }
    }

    /// The fit.
    pub fn fit(&self) -> &'a Fit {
        self.fit
    }

    /// The temperature its rates see, T_x = T / t_norm in K.
    pub fn t_x(&self) -> f64 {
        self.t_x
    }

    /// The block.
    pub fn block(&self) -> &Block {
        self.block
    }

    /// Number of windows in a block.
    pub fn window_count(&self) -> usize {
        self.windows.len()
    }

    /// The simulated days of one block: the sum of its windows' durations.
    pub fn block_days(&self) -> f64 {
        self.ends.last().copied().unwrap_or(0.0)
    }

    /// The stress of window `w` at capacity `q`, exactly as BLAST-Lite computes it: the
    /// window's SOC rescaled by 1/q from its first sample (throughput conserved, clipped
    /// to [0, 1]), its EFC and C-rate scaled back by q, its DOD, and the time averages of
    /// the rates over its samples; summed run by run ([`Runs::stress`]), the same as
    /// [`Self::sampled_stress`] to rounding.
    pub fn exact_stress(&self, w: usize, q: f64) -> WindowStress {
        self.runs[w].stress(self.fit, self.t_x, &self.tables, q)
    }

    /// [`Self::exact_stress`] summed sample by sample, as BLAST-Lite does (the reference).
    pub fn sampled_stress(&self, w: usize, q: f64) -> WindowStress {
        let (a, b) = self.windows[w];
        sampled(
            self.fit,
            self.t_x,
            &self.block.t[a..=b],
            &self.block.soc[a..=b],
            q,
        )
    }

    /// The stress of window `w` at capacity `q`, linear between the capacities of a
    /// 1/64 grid at which it is computed exactly (once each).
    pub fn stress(&mut self, w: usize, q: f64) -> WindowStress {
        let x = (1.0 - q) * GRID;
        let g = x.floor();
        let index = g as i64 + OFFSET;
        if !(0..(2 * OFFSET)).contains(&index) || !x.is_finite() {
            return self.exact_stress(w, q);
        }
        let at = |cell: &mut Self, i: i64| -> WindowStress {
            let slot = i as usize;
            if cell.table[w].len() <= slot {
                cell.table[w].resize(slot + 1, None);
            }
            if let Some(s) = cell.table[w][slot] {
                return s;
            }
            let s = cell.exact_stress(w, 1.0 - (i - OFFSET) as f64 / GRID);
            cell.table[w][slot] = Some(s);
            s
        };
        let upper = at(self, index);
        let lower = at(self, index + 1);
        let f = x - g;
        let mix = |a: f64, b: f64| a + (b - a) * f;
        WindowStress {
            days: upper.days,
            efc: mix(upper.efc, lower.efc),
            rates: [
                mix(upper.rates[0], lower.rates[0]),
                mix(upper.rates[1], lower.rates[1]),
                mix(upper.rates[2], lower.rates[2]),
            ],
        }
    }

    /// Advances `state` by one window with stress `s`.
    pub fn advance(&self, state: &mut State, s: &WindowStress) {
        for (k, term) in self.fit.terms.iter().enumerate() {
            let dx = match term.clock {
                Clock::Days => s.days,
                Clock::Efc => s.efc,
            };
            state.y[k] += power_step(state.y[k], dx, s.rates[k], term.p);
        }
        state.days += s.days;
        state.efc += s.efc;
    }

    /// Runs blocks from `state` until `stop` (BLAST-Lite's stopping rule, checked after
    /// every window), with tabulated (`exact` false) or exact rates, window by window: the
    /// reference of [`Self::project`]. The clock after a window is the block's start
    /// (`from`'s days and whole blocks) and the window's end in its block, as the
    /// projection counts it, so that both stop after the same window.
    pub fn run(&mut self, from: State, stop: Stop, exact: bool) -> Outcome {
        let mut out = Outcome {
            state: from,
            crossed: None,
            windows: 0,
        };
        let per_block = self.block_days();
        if self.windows.is_empty() || per_block.is_nan() || per_block <= 0.0 {
            return out;
        }
        let mut blocks = 0.0;
        while !self.block_until(&mut out, from.days + blocks * per_block, stop, exact) {
            blocks += 1.0;
        }
        out
    }

    /// One block from `out`'s state, which it started at `start` days, with the stopping
    /// rule of [`Self::run`]: true when it stopped (`out.crossed` set when the capacity
    /// crossed).
    pub(super) fn block_until(
        &mut self,
        out: &mut Outcome,
        start: f64,
        stop: Stop,
        exact: bool,
    ) -> bool {
        for w in 0..self.windows.len() {
            let q = out.state.capacity(self.fit);
            let s = if exact {
                self.exact_stress(w, q)
            } else {
                self.stress(w, q)
            };
            let before = out.state;
            self.advance(&mut out.state, &s);
            out.state.days = start + self.ends[w];
            out.windows += 1;
            let q_after = out.state.capacity(self.fit);
            if q_after < stop.capacity || !q_after.is_finite() {
                out.crossed = Some(interpolate(self.fit, &before, &out.state, stop.capacity));
                return true;
            }
            if out.state.days > stop.days {
                return true;
            }
        }
        false
    }

    /// One block from `from` with tabulated rates and no stop: the state after it.
    pub(super) fn tabulated_block(&mut self, from: State) -> State {
        let mut state = from;
        for w in 0..self.windows.len() {
            let s = self.stress(w, state.capacity(self.fit));
            self.advance(&mut state, &s);
        }
        state
    }

    /// One block from `from` with exact rates: the state after it.
    pub fn one_block(&self, from: State) -> State {
        self.one_block_scaled(from, [1.0; 3], 1.0)
    }

    /// [`Self::one_block`] with each term's rate times `rate_scale[j]` and every window's
    /// equivalent full cycles times `efc_scale`: how the block's fade moves with them
    /// (the MILP's linear costs, `scoring::linearised`).
    pub fn one_block_scaled(&self, from: State, rate_scale: [f64; 3], efc_scale: f64) -> State {
        let mut state = from;
        for w in 0..self.windows.len() {
            let mut s = self.exact_stress(w, state.capacity(self.fit));
            for (r, k) in s.rates.iter_mut().zip(rate_scale) {
                *r *= k;
            }
            s.efc *= efc_scale;
            self.advance(&mut state, &s);
        }
        state
    }
}

/// The state between `a` and `b` (one window apart) where the capacity is `target`.
fn interpolate(fit: &Fit, a: &State, b: &State, target: f64) -> State {
    let (qa, qb) = (a.capacity(fit), b.capacity(fit));
    let f = if qa > qb && qb.is_finite() {
        ((qa - target) / (qa - qb)).clamp(0.0, 1.0)
    } else {
        1.0
    };
    let mut s = *a;
    for k in 0..3 {
        s.y[k] = a.y[k] + (b.y[k] - a.y[k]) * f;
    }
    s.days = a.days + (b.days - a.days) * f;
    s.efc = a.efc + (b.efc - a.efc) * f;
    s
}
