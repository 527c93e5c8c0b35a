//! The fast projection of a fitted cell (docs/model.md §3.4): [`Cell::project`] gives
//! what [`Cell::run`] gives window by window, many blocks at a time.
//!
//! BLAST-Lite's forward step of a state y = k·x^p, y' = y + k·p·(y/k)^((p−1)/p)·Δx, is in
//! z = y^{1/p} the step z' = z·(1 + p·a/z)^{1/p} with a = k^{1/p}·Δx, whatever k was
//! before: z moves by a, plus (1 − p)/2·a²/z and smaller terms. Over a block z moves by
//! Σ a of its windows, which changes only as slowly as the capacity the rates are taken at
//! (and the 1/z of the small terms). So the blocks are the steps of a smooth flow in z,
//! and a chunk of many blocks is one step of the classical Runge–Kutta method in the
//! number of blocks, each of its four stages one block run window by window (tabulated
//! rates, as [`Cell::run`]) from the stage's state. The block's increment is taken half a
//! block back, so that the flow over one block is the block itself to second order in
//! its change from block to block.
//!
//! The first blocks, and those just before a stop (within a few blocks of the capacity
//! or the time), are run window by window with [`Cell::run`]'s stopping rule, so the run
//! stops after the same window and interpolates within it as the stepper does.

use super::fits::Fit;
use super::sim::{Cell, Outcome, State, Stop};

/// Blocks run window by window before the first chunk: past them the small terms of the
/// forward step are at most a few ‰ of a block's increment.
const WARM_BLOCKS: f64 = 8.0;
/// The shortest chunk, in blocks; shorter, blocks run window by window.
const MIN_CHUNK: f64 = 4.0;
/// A chunk is at most this fraction of the blocks run so far, and twice that past
/// [`GROWN`] blocks: the small terms of the forward step fall as 1/z, which the four
/// stages follow within 1e-5 of themselves over such a chunk (and they are below 1e-3 of
/// the increment past GROWN blocks).
const GROWTH: f64 = 0.25;
/// See [`GROWTH`].
const GROWN: f64 = 256.0;
/// A chunk moves the capacity by at most this: half a step of the rates' grid, so that
/// the kinks of their linear interpolation cost at most ~1e-7 of a chunk's increment.
const MAX_DQ: f64 = 1.0 / 128.0;
/// The longest a projection runs on the model's clock: 10^6 years (past it, a cell that
/// has not reached its end of life is taken never to).
pub const NEVER_DAYS: f64 = 1e6 * super::sim::DAYS_PER_YEAR;

/// z = y^{1/p} of each term, then the equivalent full cycles.
type Z = [f64; 4];

/// The z of a state.
fn to_z(fit: &Fit, s: &State) -> Z {
    let mut z = [0.0; 4];
    for (k, term) in fit.terms.iter().enumerate() {
        z[k] = if s.y[k] > 0.0 {
            s.y[k].powf(1.0 / term.p)
        } else {
            0.0
        };
    }
    z[3] = s.efc;
    z
}

/// The state of a z, at `days`.
fn to_state(fit: &Fit, z: &Z, days: f64) -> State {
    let mut s = State {
        days,
        efc: z[3],
        ..State::default()
    };
    for (k, term) in fit.terms.iter().enumerate() {
        s.y[k] = if z[k] > 0.0 { z[k].powf(term.p) } else { 0.0 };
    }
    s
}

/// `a + h·b`.
fn ahead(a: &Z, h: f64, b: &Z) -> Z {
    std::array::from_fn(|i| a[i] + h * b[i])
}

impl Cell<'_> {
    /// Runs blocks from `from` until `stop`, as [`Self::run`] with tabulated rates does
    /// (the same stopping rule, the same crossing within its window), in chunks of many
    /// blocks where no stop is near (module docs). A run goes at most [`NEVER_DAYS`].
    /// Agrees with [`Self::run`] within 1e-6 of capacity and 2e-5 of the days to a
    /// crossing (`tests/engine/cells_fast.rs`; measured 3.4e-7 and 8e-6).
    pub fn project(&mut self, from: State, stop: Stop) -> Outcome {
        let mut out = Outcome {
            state: from,
            crossed: None,
            windows: 0,
        };
        let per_block = self.block_days();
        if self.window_count() == 0 || per_block.is_nan() || per_block <= 0.0 {
            return out;
        }
        let stop = Stop {
            days: stop.days.min(NEVER_DAYS),
            ..stop
        };
        let windows = self.window_count() as u64;
        let fit = self.fit();
        // Blocks run so far, the capacity's change per block lately, the chunk to try
        // next, and the increment of z per block at the state (once known).
        let (mut blocks, mut dq, mut chunk) = (0.0, 0.0_f64, MIN_CHUNK);
        let mut increment: Option<Z> = None;
        loop {
            let q = out.state.capacity(fit);
            let mut size = chunk
                .min(((stop.days - out.state.days) / per_block).floor() - 1.0)
                .min((blocks * if blocks < GROWN { GROWTH } else { 2.0 * GROWTH }).floor());
            if dq != 0.0 {
                size = size.min((MAX_DQ / dq.abs()).floor());
            }
            if dq < 0.0 {
                // Well short of the block that crosses the capacity.
                size = size.min((0.8 * (q - stop.capacity) / -dq - 2.0).floor());
            }
            if blocks < WARM_BLOCKS || size.is_nan() || size < MIN_CHUNK {
                if self.block_until(&mut out, from.days + blocks * per_block, stop, false) {
                    return out;
                }
                blocks += 1.0;
                dq = out.state.capacity(fit) - q;
                increment = None;
                chunk = chunk.max(MIN_CHUNK);
                continue;
            }
            let floor = stop.capacity + 2.0 * dq.abs();
            match self.chunk(&out.state, size, increment, floor) {
                Some((state, last)) => {
                    dq = (state.capacity(fit) - q) / size;
                    blocks += size;
                    out.state = State {
                        days: from.days + blocks * per_block,
                        ..state
                    };
                    out.windows += size as u64 * windows;
                    increment = Some(last);
                    chunk = 2.0 * size;
                }
                None => {
                    chunk = (0.5 * size).floor();
                    increment = None;
                }
            }
        }
    }

    /// Whether no state that loses capacity can grow on this block: each loss term whose
    /// power is positive runs on the cycling clock and the block's SOC never moves. Then
    /// the capacity only rises (the falling calendar loss falls, a gain grows), and a run
    /// never crosses a capacity it starts above.
    pub fn never_fades(&self) -> bool {
        let still = (0..self.window_count()).all(|w| self.exact_stress(w, 1.0).efc == 0.0);
        self.fit()
            .terms
            .iter()
            .all(|t| t.sign < 0.0 || t.p <= 0.0 || (t.clock == super::fits::Clock::Efc && still))
    }

    /// `size` blocks from `from` in one Runge–Kutta step (module docs), with `increment`
    /// the per-block increment at `from` if known: the state after them and the increment
    /// at the last stage (the state's days are `from`'s). None when a stage's capacity
    /// falls below `floor` or is not finite.
    fn chunk(
        &mut self,
        from: &State,
        size: f64,
        increment: Option<Z>,
        floor: f64,
    ) -> Option<(State, Z)> {
        let fit = self.fit();
        let z0 = to_z(fit, from);
        let shift = match increment {
            Some(g) => g,
            None => self.field(&z0, &[0.0; 4])?,
        };
        let above = |z: &Z| {
            let q = to_state(fit, z, 0.0).capacity(fit);
            q.is_finite() && q >= floor
        };
        let k1 = self.field(&z0, &shift)?;
        let za = ahead(&z0, 0.5 * size, &k1);
        let k2 = if above(&za) {
            self.field(&za, &k1)?
        } else {
            return None;
        };
        let zb = ahead(&z0, 0.5 * size, &k2);
        let k3 = if above(&zb) {
            self.field(&zb, &k2)?
        } else {
            return None;
        };
        let zc = ahead(&z0, size, &k3);
        let k4 = if above(&zc) {
            self.field(&zc, &k3)?
        } else {
            return None;
        };
        let z1: Z = std::array::from_fn(|i| {
            z0[i] + size / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        });
        if !above(&z1) {
            return None;
        }
        Some((to_state(fit, &z1, from.days), k4))
    }

    /// The increment of z over one block (window by window, tabulated rates) run from
    /// `z` less half of `shift`, an estimate of that increment; None when it is not
    /// finite.
    fn field(&mut self, z: &Z, shift: &Z) -> Option<Z> {
        let fit = self.fit();
        let start: Z = std::array::from_fn(|i| z[i] - 0.5 * shift[i]);
        if start.iter().any(|v| v.is_nan() || *v < 0.0) {
            return None;
        }
        let s0 = to_state(fit, &start, 0.0);
        let s1 = self.tabulated_block(s0);
        let z1 = to_z(fit, &s1);
        let g: Z = std::array::from_fn(|i| z1[i] - start[i]);
        g.iter().all(|v| v.is_finite()).then_some(g)
    }
}
