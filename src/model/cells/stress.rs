//! A window's stressors at a capacity (docs/model.md §3.4), as BLAST-Lite 1.1.1 computes
//! them from the window's samples ([`sampled`], the reference), and the same sums taken
//! run by run ([`Runs`]): the block's SOC is linear between the path's knots and sampled
//! at even times, so a window's samples fall into a few arithmetic runs, and every sum a
//! window needs has a closed form over a run (the anode potential's from its table,
//! [`AnodeTable`]).

use std::sync::Arc;

use super::anode::AnodeTable;
use super::fits::{anode_potential, Fit, Stress, Term};

/// What one window does at a capacity: its duration in days, its equivalent full cycles
/// and the rate of each of the fit's terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowStress {
    /// Duration in days.
    pub days: f64,
    /// Equivalent full cycles, Σ|ΔSOC|/2 · q.
    pub efc: f64,
    /// The rate of each term (at most three).
    pub rates: [f64; 3],
}

/// A step's C-rate below this (1/h) counts as rest.
const REST_C: f64 = 1e-2;

/// The stress of a window of samples `t`, `soc` at capacity `q`, exactly as BLAST-Lite
/// computes it: the window's SOC rescaled by 1/q from its first sample (throughput
/// conserved, clipped to [0, 1]), its EFC and C-rate scaled back by q, its DOD, and the
/// time averages of the rates over its samples.
pub fn sampled(fit: &Fit, t_x: f64, t: &[f64], raw: &[f64], q: f64) -> WindowStress {
    let n = raw.len();
    let days = (t[n - 1] - t[0]) / 86_400.0;
    if n < 2 {
        return WindowStress {
            days,
            efc: 0.0,
            rates: [0.0; 3],
        };
    }
    let scale = 1.0 / q;
    let mut soc = Vec::with_capacity(n);
    let mut acc = raw[0];
    soc.push(acc);
    for j in 1..n {
        acc += (raw[j] - raw[j - 1]) * scale;
        soc.push(acc);
    }
    if soc.iter().any(|s| !(0.0..=1.0).contains(s)) {
        for s in &mut soc {
            *s = s.clamp(0.0, 1.0);
        }
    }
    let (mut lo, mut hi, mut moved) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
    for (j, s) in soc.iter().enumerate() {
        lo = lo.min(*s);
        hi = hi.max(*s);
        if j > 0 {
            moved += (s - soc[j - 1]).abs();
        }
    }
    // C-rate: |dSOC/dt| in 1/h per step, below 0.01 counted as rest, the trapezoid over
    // the steps' end times divided by the window's duration.
    let rate_of = |j: usize| {
        let r = (soc[j] - soc[j - 1]).abs() / ((t[j] - t[j - 1]) / 3600.0);
        if r < REST_C {
            0.0
        } else {
            r
        }
    };
    let mut area = 0.0;
    for j in 2..n {
        area += 0.5 * (rate_of(j - 1) + rate_of(j)) * (t[j] - t[j - 1]) / 86_400.0;
    }
    let c_rate = if days > 0.0 { area / days * q } else { 0.0 };
    let dod = hi - lo;
    let span = t[n - 1] - t[0];
    let mut rates = [0.0; 3];
    for (k, term) in fit.terms.iter().enumerate() {
        let rate = &term.rate;
        let factor = rate.window_factor(dod, c_rate, t_x);
        let mean = if matches!(rate.stress, Stress::None) || span <= 0.0 {
            1.0
        } else {
            let mut prev = rate.stress_at(soc[0], t_x);
            let mut integral = 0.0;
            for j in 1..n {
                let cur = rate.stress_at(soc[j], t_x);
                integral += 0.5 * (prev + cur) * (t[j] - t[j - 1]);
                prev = cur;
            }
            integral / span
        };
        rates[k] = factor * mean;
    }
    WindowStress {
        days,
        efc: moved / 2.0 * q,
        rates,
    }
}

/// Points `first + start + i·step` for i in 0..count (SOC before rescaling).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Run {
    start: f64,
    step: f64,
    count: usize,
}

/// A window's samples as arithmetic runs: its first sample, then each run of samples whose
/// steps from the one before are equal (within 1e-12 of SOC: a run holds the samples on
/// one piece of the path, a step across a knot or the seam is a run of its own).
#[derive(Debug, Clone, PartialEq)]
pub struct Runs {
    first: f64,
    runs: Vec<Run>,
    samples: usize,
    days: f64,
    step_s: f64,
}

impl Runs {
    /// The runs of a window's samples `t` (evenly spaced) and `soc`.
    pub fn of(t: &[f64], soc: &[f64]) -> Self {
        let n = soc.len();
        let mut runs = Vec::new();
        let first = soc.first().copied().unwrap_or(0.0);
        let mut j = 1;
        while j < n {
            let d = soc[j] - soc[j - 1];
            let mut k = j + 1;
            while k < n && ((soc[k] - soc[k - 1]) - d).abs() <= 1e-12 {
                k += 1;
            }
            let count = k - j;
            // The run's step pinned by its ends, so that no point drifts along it.
            let step = if count > 1 {
                (soc[k - 1] - soc[j]) / (count - 1) as f64
            } else {
                d
            };
            runs.push(Run {
                start: soc[j] - first,
                step,
                count,
            });
            j = k;
        }
        let span = if n > 1 { t[n - 1] - t[0] } else { 0.0 };
        Runs {
            first,
            runs,
            samples: n,
            days: span / 86_400.0,
            step_s: if n > 1 { span / (n - 1) as f64 } else { 0.0 },
        }
    }

    /// Duration in days.
    pub fn days(&self) -> f64 {
        self.days
    }

    /// The same as [`sampled`] on the window's samples (to rounding, and the anode
    /// potential's table: within 1e-9 of the rates), in a time linear in the runs.
    pub fn stress(&self, fit: &Fit, t_x: f64, tables: &Tables, q: f64) -> WindowStress {
        let days = self.days;
        if self.samples < 2 {
            return WindowStress {
                days,
                efc: 0.0,
                rates: [0.0; 3],
            };
        }
        let scale = 1.0 / q;
        let inside = |s: f64| (0.0..=1.0).contains(&s);
        let clip = !inside(self.first)
            || self.runs.iter().any(|r| {
                let a = self.first + r.start * scale;
                let b = self.first + (r.start + (r.count - 1) as f64 * r.step) * scale;
                !inside(a) || !inside(b)
            });
        let mut acc = Sums::new(fit.terms, t_x, tables, 3600.0 / self.step_s);
        let mut push = |v: f64, d: f64, count: usize| {
            if clip {
                clipped(v, d, count, |v, d, c| acc.push(v, d, c));
            } else {
                acc.push(v, d, count);
            }
        };
        push(self.first, 0.0, 1);
        for r in &self.runs {
            push(self.first + r.start * scale, r.step * scale, r.count);
        }
        acc.finish(fit.terms, t_x, days, self.step_s, q)
    }
}

/// Calls `push` with the pieces of points v + i·d (i in 0..count) clipped to [0, 1]: the
/// points below 0 (at 0), those inside, those above 1 (at 1), in their order.
fn clipped(v: f64, d: f64, count: usize, mut push: impl FnMut(f64, f64, usize)) {
    let at = |i: usize| v + i as f64 * d;
    // How many leading points satisfy `p` (true then false along the run).
    let leading = |p: &dyn Fn(f64) -> bool| {
        let (mut lo, mut hi) = (0usize, count);
        while lo < hi {
            let mid = (lo + hi) / 2;
            if p(at(mid)) {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        lo
    };
    if d == 0.0 {
        push(v.clamp(0.0, 1.0), 0.0, count);
    } else if d > 0.0 {
        let below = leading(&|s| s < 0.0);
        let upto = leading(&|s| s <= 1.0);
        push(0.0, 0.0, below);
        push(at(below), d, upto - below);
        push(1.0, 0.0, count - upto);
    } else {
        let above = leading(&|s| s > 1.0);
        let downto = leading(&|s| s >= 0.0);
        push(1.0, 0.0, above);
        push(at(above), d, downto - above);
        push(0.0, 0.0, count - downto);
    }
}

/// How a term's SOC factor is summed over points.
#[derive(Clone, Copy)]
enum Factor<'a> {
    None,
    /// e^{α·SOC}.
    Exp(f64),
    /// e^{β·U_a(SOC)}, from its table if there is one.
    Anode(Option<&'a AnodeTable>, f64),
}

impl Factor<'_> {
    fn at(&self, s: f64) -> f64 {
        match *self {
            Factor::None => 1.0,
            Factor::Exp(a) => (a * s).exp(),
            Factor::Anode(table, beta) => table
                .and_then(|t| t.at(s))
                .unwrap_or_else(|| (beta * anode_potential(s)).exp()),
        }
    }

    /// Σ_{i < count} factor(v + i·d).
    fn sum(&self, v: f64, d: f64, count: usize) -> f64 {
        match *self {
            Factor::None => count as f64,
            Factor::Exp(a) => {
                let x = a * d;
                let n = count as f64;
                if count == 1 || x == 0.0 {
                    n * (a * v).exp()
                } else {
                    (a * v).exp() * ((n * x).exp_m1() / x.exp_m1())
                }
            }
            Factor::Anode(table, _) => table
                .and_then(|t| t.sum(v, d, count))
                .unwrap_or_else(|| (0..count).map(|i| self.at(v + i as f64 * d)).sum()),
        }
    }
}

/// What a window's stress sums over its (rescaled, clipped) points.
struct Sums<'a> {
    factors: [Factor<'a>; 3],
    /// A step's C-rate per unit of |ΔSOC|.
    rate_per_soc: f64,
    first: f64,
    last: Option<f64>,
    points: usize,
    lo: f64,
    hi: f64,
    moved: f64,
    steps: usize,
    rate_sum: f64,
    rate_first: f64,
    rate_last: f64,
    factor_sums: [f64; 3],
}

impl<'a> Sums<'a> {
    fn new(terms: &[Term], t_x: f64, tables: &'a Tables, rate_per_soc: f64) -> Self {
        let mut factors = [Factor::None; 3];
        for (k, term) in terms.iter().enumerate() {
            factors[k] = match term.rate.stress {
                Stress::None => Factor::None,
                Stress::Soc(c) => Factor::Exp(c / t_x),
                Stress::AnodePotential(c) => Factor::Anode(tables.anode[k].as_deref(), c / t_x),
            };
        }
        Sums {
            factors,
            rate_per_soc,
            first: 0.0,
            last: None,
            points: 0,
            lo: f64::INFINITY,
            hi: f64::NEG_INFINITY,
            moved: 0.0,
            steps: 0,
            rate_sum: 0.0,
            rate_first: 0.0,
            rate_last: 0.0,
            factor_sums: [0.0; 3],
        }
    }

    /// `count` steps of |ΔSOC| `ds` each.
    fn steps(&mut self, ds: f64, count: usize) {
        let r = ds.abs() * self.rate_per_soc;
        let r = if r < REST_C { 0.0 } else { r };
        if self.steps == 0 {
            self.rate_first = r;
        }
        self.rate_last = r;
        self.rate_sum += r * count as f64;
        self.steps += count;
        self.moved += ds.abs() * count as f64;
    }

    /// Points v + i·d for i in 0..count, after those pushed before.
    fn push(&mut self, v: f64, d: f64, count: usize) {
        if count == 0 {
            return;
        }
        match self.last {
            Some(last) => self.steps(v - last, 1),
            None => self.first = v,
        }
        if count > 1 {
            self.steps(d, count - 1);
        }
        let end = v + (count - 1) as f64 * d;
        self.lo = self.lo.min(v.min(end));
        self.hi = self.hi.max(v.max(end));
        for (sum, f) in self.factor_sums.iter_mut().zip(&self.factors) {
            if !matches!(f, Factor::None) {
                *sum += f.sum(v, d, count);
            }
        }
        self.points += count;
        self.last = Some(end);
    }

    fn finish(&self, terms: &[Term], t_x: f64, days: f64, step_s: f64, q: f64) -> WindowStress {
        let last = self.last.unwrap_or(self.first);
        // The trapezoid over the steps' rates (each step weighs its own duration, halved
        // at the ends), divided by the window's duration.
        let area = if self.steps > 0 {
            step_s / 86_400.0 * (self.rate_sum - 0.5 * (self.rate_first + self.rate_last))
        } else {
            0.0
        };
        let c_rate = if days > 0.0 { area / days * q } else { 0.0 };
        let dod = self.hi - self.lo;
        let mut rates = [0.0; 3];
        for (k, term) in terms.iter().enumerate() {
            let f = &self.factors[k];
            let mean = if matches!(f, Factor::None) || days <= 0.0 || self.points < 2 {
                1.0
            } else {
                let ends = 0.5 * (f.at(self.first) + f.at(last));
                (self.factor_sums[k] - ends) / (self.points - 1) as f64
            };
            rates[k] = term.rate.window_factor(dod, c_rate, t_x) * mean;
        }
        WindowStress {
            days,
            efc: self.moved / 2.0 * q,
            rates,
        }
    }
}

/// The tables a cell's stresses are summed with: the anode potential's of each term that
/// has it.
#[derive(Debug, Clone, Default)]
pub struct Tables {
    anode: [Option<Arc<AnodeTable>>; 3],
}

impl Tables {
    /// The tables of `fit` at `t_x`.
    pub fn of(fit: &Fit, t_x: f64) -> Self {
        let mut tables = Tables::default();
        for (k, term) in fit.terms.iter().enumerate() {
            if let Stress::AnodePotential(c) = term.rate.stress {
                tables.anode[k] = Some(AnodeTable::shared(c / t_x));
            }
        }
        tables
    }
}
