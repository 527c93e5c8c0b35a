//! The power-law states and BLAST-Lite 1.1.1's `simulate_battery_life`, step for step
//! (docs/model.md §3.4): the windows of a repeating SOC block, each window's stressors
//! on the SOC rescaled to conserve throughput, its time-averaged rates, and one update
//! of every state.

use super::data::Cell;

/// Seconds between two samples of an SOC block.
pub const SAMPLE_S: f64 = 60.0;
/// A window closes at the first sample more than this after its start.
const WINDOW_MAX_S: f64 = 86_400.0;
/// A window closes at the first turning point more than this many EFC after its start.
const WINDOW_MAX_EFC: f64 = 1.0;
/// Instantaneous C-rates below this, in 1/h, count as rest.
const REST_C_RATE: f64 = 1e-2;
/// Most calendar terms a cell has.
pub const MAX_CALENDAR_TERMS: usize = 2;

/// One step of a power-law state y = k · x^p by Δx (BLAST-Lite `_update_power_state`):
/// from a new state (y = 0) the step is k · Δx^p, otherwise the slope at the x that
/// gives y under the current k, dy = k · p · (y/k)^((p−1)/p) · Δx.
pub fn power_step(y: f64, dx: f64, k: f64, p: f64) -> f64 {
    if dx == 0.0 {
        0.0
    } else if y == 0.0 {
        k * dx.powf(p)
    } else {
        k * p * (y / k).powf((p - 1.0) / p) * dx
    }
}

/// The degradation state of one cell: its power-law states, relative capacity and age.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellState {
    /// q of each calendar term (a loss, or a gain where its sign is −1).
    pub calendar: [f64; MAX_CALENDAR_TERMS],
    /// q_cyc, the cycling loss.
    pub cycle: f64,
    /// q = 1 − Σ sign·calendar − cycle, relative capacity.
    pub q: f64,
    /// Days simulated from this state's start (BLAST-Lite's t_days).
    pub days: f64,
    /// EFC simulated (BLAST-Lite's efc).
    pub efc: f64,
}

impl CellState {
    /// A new cell.
    pub const NEW: Self = Self {
        calendar: [0.0; MAX_CALENDAR_TERMS],
        cycle: 0.0,
        q: 1.0,
        days: 0.0,
        efc: 0.0,
    };

    /// The calendar part of the lost capacity, Σ sign·q_cal (relative).
    pub fn calendar_loss(&self, cell: &Cell) -> f64 {
        cell.calendar
            .iter()
            .zip(&self.calendar)
            .map(|(term, y)| term.sign * y)
            .sum()
    }
}

/// An SOC block sampled every [`SAMPLE_S`] and the windows BLAST-Lite splits it into.
#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    /// Sample times from the block's start, s.
    pub time_s: Vec<f64>,
    /// SOC at each sample.
    pub soc: Vec<f64>,
    /// Index of the last sample of each window, ascending; the last is the block's end.
    pub window_ends: Vec<usize>,
    /// Sample times in days and in hours, divided as BLAST-Lite divides them.
    days: Vec<f64>,
    hours: Vec<f64>,
}

impl Block {
    /// A block from its samples, with BLAST-Lite's windows.
    pub fn new(time_s: Vec<f64>, soc: Vec<f64>) -> Self {
        let window_ends = window_ends(&time_s, &soc);
        Self {
            days: time_s.iter().map(|t| t / 86_400.0).collect(),
            hours: time_s.iter().map(|t| t / 3600.0).collect(),
            time_s,
            soc,
            window_ends,
        }
    }
}

/// Indices of the points in a sample series where its SOC reverses, with the first and
/// the last (BLAST-Lite `reversals`): a plateau's reversal is its last sample.
fn reversals(soc: &[f64]) -> Vec<(usize, f64)> {
    let mut out = Vec::new();
    if soc.len() < 2 {
        return out;
    }
    out.push((0, soc[0]));
    if soc.len() == 2 {
        return out;
    }
    let mut x = soc[1];
    let mut d_last = soc[1] - soc[0];
    for (j, &next) in soc.iter().enumerate().skip(2) {
        if next == x {
            continue;
        }
        let d_next = next - x;
        if d_last * d_next < 0.0 {
            out.push((j - 1, x));
        }
        x = next;
        d_last = d_next;
    }
    out.push((soc.len() - 1, soc[soc.len() - 1]));
    out
}

/// The index where each rainflow cycle of an open history ends (ASTM E1049-85 §5.4.4,
/// residue as half cycles; BLAST-Lite `extract_cycles`), sorted and without repeats:
/// the turning points at which windows may close.
fn cycle_ends(soc: &[f64]) -> Vec<usize> {
    let mut ends = Vec::new();
    let mut points: std::collections::VecDeque<(usize, f64)> = Default::default();
    for point in reversals(soc) {
        points.push_back(point);
        while points.len() >= 3 {
            let n = points.len();
            let x = (points[n - 1].1 - points[n - 2].1).abs();
            let y = (points[n - 2].1 - points[n - 3].1).abs();
            if x < y {
                break;
            } else if n == 3 {
                // Y holds the start: half a cycle, drop the first point.
                ends.push(points[1].0);
                points.pop_front();
            } else {
                // One whole cycle: drop Y's two points.
                ends.push(points[n - 2].0);
                let last = points.pop_back();
                points.pop_back();
                points.pop_back();
                points.extend(last);
            }
        }
    }
    ends.extend(points.iter().skip(1).map(|p| p.0));
    ends.sort_unstable();
    ends.dedup();
    ends
}

/// Where the windows of a block end (BLAST-Lite `_find_breakpoints` and the block's end):
/// at the first turning point more than 1 EFC after the window's start, or, where a
/// turning point lies more than a day after it, at every sample more than a day after
/// the previous window's end.
fn window_ends(time_s: &[f64], soc: &[f64]) -> Vec<usize> {
    let mut efc = Vec::with_capacity(soc.len());
    let mut sum = 0.0;
    for j in 0..soc.len() {
        if j > 0 {
            sum += (soc[j] - soc[j - 1]).abs();
        }
        efc.push(sum / 2.0);
    }
    let mut ends = Vec::new();
    let mut last = 0;
    for i in cycle_ends(soc) {
        if time_s[i] - time_s[last] > WINDOW_MAX_S {
            for j in last..i {
                if time_s[j] - time_s[last] > WINDOW_MAX_S {
                    ends.push(j);
                    last = j;
                }
            }
            continue;
        }
        if efc[i] - efc[last] > WINDOW_MAX_EFC {
            ends.push(i);
            last = i;
        }
    }
    let end = soc.len().saturating_sub(1);
    if ends.last() != Some(&end) {
        ends.push(end);
    }
    ends
}

/// Trapezoid rule Σ (x_{j+1} − x_j)(y_j + y_{j+1})/2 (numpy `trapz`).
fn trapezoid(y: impl Iterator<Item = f64>, x: &[f64]) -> f64 {
    let mut total = 0.0;
    let mut prev: Option<f64> = None;
    for (j, v) in y.enumerate() {
        if let Some(p) = prev {
            total += (x[j] - x[j - 1]) * (p + v) / 2.0;
        }
        prev = Some(v);
    }
    total
}

/// The stressors of one window (BLAST-Lite `_extract_stressors`).
struct Stressors {
    days: f64,
    efc: f64,
    dod: f64,
    c_rate: f64,
}

/// A cell at one temperature, advancing one window at a time.
pub struct Aging<'a> {
    cell: &'a Cell,
    t_k: f64,
    cycle_temperature: f64,
    /// Rescaled SOC of the current window (reused buffer).
    soc: Vec<f64>,
}

impl<'a> Aging<'a> {
    /// The cell at `temperature_c`.
    pub fn new(cell: &'a Cell, temperature_c: f64) -> Self {
        let t_k = temperature_c + 273.15;
        let scale = cell.temperature_scale_k;
        let c = &cell.cycle;
        let t = t_k / scale;
        Self {
            cell,
            t_k,
            cycle_temperature: (c.d / t).exp() + c.w * (-c.f / t).exp(),
            soc: Vec::new(),
        }
    }

    /// Runs `block` from `state` window by window, calling `stop` after each window with
    /// the new state; ends when `stop` says so (true) or at the block's end. Returns
    /// whether `stop` ended it.
    pub fn run_block(
        &mut self,
        block: &Block,
        state: &mut CellState,
        mut stop: impl FnMut(&CellState) -> bool,
    ) -> bool {
        let mut start = 0;
        for &end in &block.window_ends {
            self.window(block, start, end, state);
            start = end + 1;
            if stop(state) {
                return true;
            }
        }
        false
    }

    /// One window, samples `a..=b` of `block` (BLAST-Lite `update_battery_state` after
    /// `rescale_soc`).
    fn window(&mut self, block: &Block, a: usize, b: usize, state: &mut CellState) {
        if b < a {
            return;
        }
        let q = state.q;
        // Conserve throughput: swings grow by 1/q about the window's first sample, and the
        // whole window is clipped to [0, 1] when that leaves it.
        let first = block.soc[a];
        self.soc.clear();
        self.soc
            .extend(block.soc[a..=b].iter().map(|s| first + (s - first) / q));
        let (lo, hi) = self
            .soc
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &s| {
                (lo.min(s), hi.max(s))
            });
        let (lo, hi) = if hi > 1.0 || lo < 0.0 {
            for s in &mut self.soc {
                *s = s.clamp(0.0, 1.0);
            }
            (lo.clamp(0.0, 1.0), hi.clamp(0.0, 1.0))
        } else {
            (lo, hi)
        };
        let stress = self.stressors(block, a, b, q, hi - lo);
        let time = &block.time_s[a..=b];
        let span_s = time[time.len() - 1] - time[0];
        let cell = self.cell;
        for (j, term) in cell.calendar.iter().enumerate() {
            // The time average of the rate over the window's samples; a plateau repeats
            // its value, so it is evaluated once per distinct SOC.
            let mut last = (f64::NAN, 0.0);
            let rates = self.soc.iter().map(|&s| {
                if s != last.0 {
                    last = (s, term.rate(cell.temperature_scale_k, self.t_k, s));
                }
                last.1
            });
            let k = trapezoid(rates, time) / span_s;
            state.calendar[j] += power_step(state.calendar[j], stress.days, k, term.p);
        }
        let c = &cell.cycle;
        let k_cyc = (c.a + c.b_c_rate * stress.c_rate + c.c_dod * stress.dod.powi(c.dod_power))
            * self.cycle_temperature;
        state.cycle += power_step(state.cycle, stress.efc, k_cyc, c.p);
        state.q = 1.0 - state.calendar_loss(cell) - state.cycle;
        state.days += stress.days;
        state.efc += stress.efc;
    }

    fn stressors(&self, block: &Block, a: usize, b: usize, q: f64, dod: f64) -> Stressors {
        let soc = &self.soc;
        let (day, hour) = (&block.days, &block.hours);
        let days = day[b] - day[a];
        let swing: f64 = soc.windows(2).map(|w| (w[1] - w[0]).abs()).sum();
        // The trapezoid of the instantaneous C-rates placed at each interval's end, over
        // the window's duration (as BLAST-Lite integrates them).
        let rate = |j: usize| {
            let c = (soc[j + 1] - soc[j]).abs() / (hour[a + j + 1] - hour[a + j]);
            if c < REST_C_RATE {
                0.0
            } else {
                c
            }
        };
        let n = soc.len();
        let mut integral = 0.0;
        for j in 0..n.saturating_sub(2) {
            integral += (rate(j) + rate(j + 1)) / 2.0 * (day[a + j + 2] - day[a + j + 1]);
        }
        let c_rate = if days > 0.0 { integral / days } else { 0.0 };
        Stressors {
            days,
            efc: swing / 2.0 * q,
            dod,
            c_rate: c_rate * q,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn power_steps_follow_the_trajectory_they_linearise() {
        // From new, one step of Δx lands on k·Δx^p exactly; later steps follow the
        // tangent, so many small steps approach k·x^p (explicit Euler, first order).
        let (k, p) = (2e-3, 0.5);
        assert_eq!(power_step(0.0, 4.0, k, p), k * 2.0);
        let mut y = power_step(0.0, 1e-3, k, p);
        for _ in 1..100_000 {
            y += power_step(y, 1e-3, k, p);
        }
        let exact = k * 100.0f64.sqrt();
        assert!((y - exact).abs() < 1e-3 * exact, "{y} vs {exact}");
        // The tangent at y = k·x^p is k·p·x^(p−1).
        let x: f64 = 9.0;
        let slope = power_step(k * x.powf(p), 1.0, k, p);
        assert!((slope - k * p * x.powf(p - 1.0)).abs() < 1e-15);
    }

    #[test]
    fn reversals_keep_ends_and_take_a_plateau_at_its_last_sample() {
        let soc = [0.5, 0.6, 0.7, 0.7, 0.7, 0.4, 0.3, 0.3, 0.6];
        let idx: Vec<usize> = reversals(&soc).into_iter().map(|p| p.0).collect();
        assert_eq!(idx, vec![0, 4, 7, 8]);
    }

    #[test]
    fn cycle_ends_follow_astm_counting() {
        // ASTM E1049-85 fig. 6's history −2, 1, −3, 5, −1, 3, −4, 4, −2: the counting
        // (half 3 from index 0, half 4, whole 4 of (−1, 3), half 8, half 9, half 8, half 6)
        // ends its cycles at indices 1, 2, 3, 5, 6, 7, 8.
        let soc = [-2.0, 1.0, -3.0, 5.0, -1.0, 3.0, -4.0, 4.0, -2.0];
        assert_eq!(cycle_ends(&soc), vec![1, 2, 3, 5, 6, 7, 8]);
    }

    #[test]
    fn windows_close_after_one_efc_at_a_turning_point_or_after_a_day() {
        // A 0.9 → 0.1 → 0.9 cycle every 2 h: each reversal is 0.4 EFC, so a window closes
        // at every third turning point (1.2 EFC past its start).
        let mut time = Vec::new();
        let mut soc = Vec::new();
        for j in 0..=(3 * 120) {
            let phase = (j % 120) as f64 / 60.0;
            time.push(60.0 * j as f64);
            soc.push(if phase <= 1.0 {
                0.9 - 0.8 * phase
            } else {
                0.1 + 0.8 * (phase - 1.0)
            });
        }
        assert_eq!(window_ends(&time, &soc), vec![180, 360]);
        // Storage for three days: a window per day and a sample (86 460 s, the first more
        // than a day after the start), then the block's end.
        let time: Vec<f64> = (0..=4320).map(|j| 60.0 * j as f64).collect();
        let mut soc = vec![0.5; time.len()];
        soc[4320] = 0.4;
        assert_eq!(window_ends(&time, &soc), vec![1441, 2882, 4320]);
    }
}
