//! The LFP cell's SOC factor e^{β·U_a(SOC)} (docs/model.md §3.4; U_a the graphite anode's
//! potential, β = c/T) as a table, so that a window's sum of it over its samples costs a
//! few look-ups a run instead of five tanh and two exp a sample.
//!
//! The table holds the factor G and its slope at 8 192 even nodes on [0, 1], interpolated
//! by cubic Hermite pieces (within 4e-10 of G; worst at SOC 0, where U_a is steepest), and
//! the interpolant's integral F from 0 to each node. A run of points v + i·d (i < n) then
//! sums by Euler–Maclaurin, Σ G = (F(e) − F(v))/d + (G(v) + G(e))/2 + d/12·(G'(e) − G'(v))
//! − d³/720·(G'''(e) − G'''(v)), e its last point. The next term is d⁵/30 240·ΔG⁽⁵⁾, at most
//! 2·d⁵·|G⁽⁵⁾/G|/(30 240·n) of the sum; the table bounds |G⁽⁵⁾/G| on 64 bins of SOC, and
//! the sum is used where that term is below 7e-12 of it (d⁵·|G⁽⁵⁾/G| ≤ 1e-7·n), n ≥ 8 and
//! the run spans at least 1/512 of SOC (so that F's difference keeps its digits): within
//! 1e-10 of the sum point by point. U_a's tanh features are 0.07–0.14 of SOC wide, so that
//! holds for most drives (steps of 0.5 % of SOC). A run too short to see those features (a
//! rest) is n times G at its middle; the rest (near SOC 0, long steps, short runs) are
//! summed point by point from the table.

use std::sync::{Arc, Mutex};

use super::fits::anode_potential_and_slope;

/// Intervals of the table on [0, 1].
const INTERVALS: usize = 8192;
/// Bins of the table's bound on G⁽⁵⁾/G.
const BINS: usize = 64;
/// A run of n points is summed by Euler–Maclaurin when d⁵·|G⁽⁵⁾/G| ≤ SMOOTH·n (module
/// docs).
const SMOOTH: f64 = 1e-7;
/// ... and when it spans at least this much SOC.
const EM_SPAN: f64 = 1.0 / 512.0;

/// e^{β·U_a(SOC)} as a table (module docs).
pub struct AnodeTable {
    beta: f64,
    /// (G, G'·h) at each node k·h, h = 1/8192.
    nodes: Vec<(f64, f64)>,
    /// ∫_0^{k·h} of the interpolant, over h.
    integral: Vec<f64>,
    /// Bounds of |G⁽⁵⁾/G| on each of 64 bins.
    fifth: Vec<f64>,
    /// 1 / the length of G's features on each bin.
    scale: Vec<f64>,
}

impl std::fmt::Debug for AnodeTable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "AnodeTable(beta {})", self.beta)
    }
}

/// One point of the interpolant: G, G', G''' and ∫_0^s G.
struct Point {
    g: f64,
    slope: f64,
    third: f64,
    integral: f64,
}

impl AnodeTable {
    fn new(beta: f64) -> Self {
        let h = 1.0 / INTERVALS as f64;
        let nodes: Vec<(f64, f64)> = (0..=INTERVALS)
            .map(|k| {
                let (u, slope) = anode_potential_and_slope(k as f64 * h);
                let g = (beta * u).exp();
                (g, beta * slope * g * h)
            })
            .collect();
        let mut integral = Vec::with_capacity(nodes.len());
        let mut sum = 0.0;
        integral.push(sum);
        for w in nodes.windows(2) {
            // ∫ of a cubic Hermite piece over its interval, over h.
            sum += 0.5 * (w[0].0 + w[1].0) + (w[0].1 - w[1].1) / 12.0;
            integral.push(sum);
        }
        // |G⁽⁵⁾/G| on each bin, from fifth differences of the nodes 16 apart (1/512 of SOC:
        // coarse enough that rounding is a few % of it, fine enough to see U_a's features).
        const GAP: usize = 16;
        let per_bin = INTERVALS / BINS;
        let mut fifth = vec![0.0f64; BINS];
        for j in (0..=INTERVALS - 5 * GAP).step_by(GAP / 2) {
            let g = |m: usize| nodes[j + m * GAP].0;
            let diff = g(5) - 5.0 * g(4) + 10.0 * g(3) - 10.0 * g(2) + 5.0 * g(1) - g(0);
            let least = (0..=5).map(g).fold(f64::INFINITY, f64::min);
            let per = (diff / least).abs() / (GAP as f64 * h).powi(5);
            for bin in fifth
                .iter_mut()
                .take((j + 5 * GAP) / per_bin + 1)
                .skip(j / per_bin)
            {
                *bin = bin.max(per);
            }
        }
        // 1 / the length of G's features on each bin: the larger of |G'/G| and |G⁽⁵⁾/G|^⅕.
        let scale = (0..BINS)
            .map(|b| {
                nodes[b * per_bin..=(b + 1) * per_bin]
                    .iter()
                    .map(|(g, d)| (d / (g * h)).abs())
                    .fold(fifth[b].powf(0.2), f64::max)
            })
            .collect();
        AnodeTable {
            beta,
            nodes,
            integral,
            fifth,
            scale,
        }
    }

    /// The interpolant at `s` in [0, 1].
    fn point(&self, s: f64) -> Point {
        let h = 1.0 / INTERVALS as f64;
        let x = s * INTERVALS as f64;
        let k = (x as usize).min(INTERVALS - 1);
        let u = x - k as f64;
        let (g0, d0) = self.nodes[k];
        let (g1, d1) = self.nodes[k + 1];
        let (u2, u3, u4) = (u * u, u * u * u, u * u * u * u);
        Point {
            g: (2.0 * u3 - 3.0 * u2 + 1.0) * g0
                + (u3 - 2.0 * u2 + u) * d0
                + (-2.0 * u3 + 3.0 * u2) * g1
                + (u3 - u2) * d1,
            slope: ((6.0 * u2 - 6.0 * u) * (g0 - g1)
                + (3.0 * u2 - 4.0 * u + 1.0) * d0
                + (3.0 * u2 - 2.0 * u) * d1)
                / h,
            third: (12.0 * (g0 - g1) + 6.0 * (d0 + d1)) / (h * h * h),
            integral: h
                * (self.integral[k]
                    + (u - u3 + 0.5 * u4) * g0
                    + (0.25 * u4 - 2.0 / 3.0 * u3 + 0.5 * u2) * d0
                    + (u3 - 0.5 * u4) * g1
                    + (0.25 * u4 - u3 / 3.0) * d1),
        }
    }

    /// The interpolant's value at `s` in [0, 1] (what [`Self::point`] gives as `g`).
    fn value(&self, s: f64) -> f64 {
        let x = s * INTERVALS as f64;
        let k = (x as usize).min(INTERVALS - 1);
        let u = x - k as f64;
        let (g0, d0) = self.nodes[k];
        let (g1, d1) = self.nodes[k + 1];
        // g0 + u·(d0 + u·(a + u·b)), the Hermite piece in powers of u.
        let a = 3.0 * (g1 - g0) - 2.0 * d0 - d1;
        let b = 2.0 * (g0 - g1) + d0 + d1;
        g0 + u * (d0 + u * (a + u * b))
    }

    /// The factor at `s` (None outside [0, 1]).
    pub fn at(&self, s: f64) -> Option<f64> {
        (0.0..=1.0).contains(&s).then(|| self.value(s))
    }

    /// Σ_{i < count} of the factor at v + i·d (None when a point is outside [0, 1]).
    pub fn sum(&self, v: f64, d: f64, count: usize) -> Option<f64> {
        let e = v + (count.max(1) - 1) as f64 * d;
        let (lo, hi) = (v.min(e), v.max(e));
        if !(0.0..=1.0).contains(&lo) || !(0.0..=1.0).contains(&hi) {
            return None;
        }
        let bins = (lo * BINS as f64) as usize..=((hi * BINS as f64) as usize).min(BINS - 1);
        let scale = self.scale[bins.clone()].iter().cloned().fold(0.0, f64::max);
        let span = hi - lo;
        let n = count as f64;
        if span * scale <= 1e-5 {
            // A run too short to see G's features (a rest, or a step of 1e-18 where two
            // fields of a schedule differ by their last bit): n·G at its middle, within
            // (span·scale)²/8 ≤ 1.3e-11.
            return Some(n * self.value(0.5 * (lo + hi)));
        }
        let step = d.abs();
        let fifth = self.fifth[bins].iter().cloned().fold(0.0, f64::max);
        // Euler–Maclaurin where its next term is small and the run long enough that the
        // difference of F keeps its digits (F's rounding over G·span is below 1e-12).
        if count < 8 || span < EM_SPAN || step.powi(5) * fifth > SMOOTH * n {
            return Some((0..count).map(|i| self.value(v + i as f64 * d)).sum());
        }
        let (a, b) = (self.point(lo), self.point(hi));
        Some(
            (b.integral - a.integral) / step
                + 0.5 * (a.g + b.g)
                + step / 12.0 * (b.slope - a.slope)
                - step.powi(3) / 720.0 * (b.third - a.third),
        )
    }

    /// The table of e^{β·U_a}, shared: the last few built are kept (one per temperature).
    pub fn shared(beta: f64) -> Arc<AnodeTable> {
        static KEPT: Mutex<Vec<Arc<AnodeTable>>> = Mutex::new(Vec::new());
        const KEEP: usize = 4;
        if let Ok(kept) = KEPT.lock() {
            if let Some(t) = kept.iter().find(|t| t.beta.to_bits() == beta.to_bits()) {
                return t.clone();
            }
        }
        let table = Arc::new(AnodeTable::new(beta));
        if let Ok(mut kept) = KEPT.lock() {
            if kept.len() >= KEEP {
                kept.remove(0);
            }
            kept.push(table.clone());
        }
        table
    }
}
