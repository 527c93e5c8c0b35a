//! The SOC profile a fitted cell is fed (docs/model.md §3.4): the schedule's segments
//! end to end, repeated ⌈86 400 s / horizon⌉ times into a block, sampled every 60 s.

use crate::model::types::ScheduleEntry;

/// Sample spacing in s.
pub const SAMPLE_S: f64 = 60.0;
/// Most samples in a block (69 days at 60 s): a longer horizon is sampled at
/// span / MAX_SAMPLES instead (docs/model.md §3.4), so that a plan of months stays cheap.
pub const MAX_SAMPLES: usize = 100_000;
/// The block is at least a day.
pub const BLOCK_MIN_S: f64 = 86_400.0;

/// A horizon's SOC path as knots (time in s from its start, SOC), linear between them.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    /// Knot times, increasing.
    pub t: Vec<f64>,
    /// SOC at each knot.
    pub soc: Vec<f64>,
}

impl Path {
    /// The path of a schedule: each row's drive, charge and idle in the order they
    /// happen (idle before the charge just in time); segments of no duration are skipped.
    pub fn of(schedule: &[ScheduleEntry]) -> Self {
        let mut path = Path {
            t: Vec::with_capacity(3 * schedule.len() + 1),
            soc: Vec::with_capacity(3 * schedule.len() + 1),
        };
        let mut now = 0.0;
        for e in schedule {
            if path.t.is_empty() {
                path.t.push(0.0);
                path.soc.push(e.soc_start);
            }
            for seg in e.segments() {
                if seg.duration_s > 0.0 {
                    now += seg.duration_s;
                    path.t.push(now);
                    path.soc.push(seg.soc_to);
                }
            }
        }
        path
    }

    /// The horizon's length in s.
    pub fn horizon_s(&self) -> f64 {
        self.t.last().copied().unwrap_or(0.0)
    }

    /// SOC at `x` in [0, horizon], linear between knots (as numpy's `interp`).
    pub fn at(&self, x: f64) -> f64 {
        self.at_after(x, self.t.partition_point(|&t| t <= x))
    }

    /// [`Self::at`] given `known`, the number of knots at or before `x`.
    fn at_after(&self, x: f64, known: usize) -> f64 {
        let n = self.t.len();
        if n == 0 {
            return 0.0;
        }
        if x <= self.t[0] {
            return self.soc[0];
        }
        if x >= self.t[n - 1] {
            return self.soc[n - 1];
        }
        // The last knot at or before x (knots are finite and increasing: `Block::of`).
        let j = known.clamp(1, n - 1) - 1;
        let dt = self.t[j + 1] - self.t[j];
        if dt <= 0.0 {
            // A segment too short to move the clock.
            return self.soc[j + 1];
        }
        let slope = (self.soc[j + 1] - self.soc[j]) / dt;
        slope * (x - self.t[j]) + self.soc[j]
    }
}

/// One block: samples every 60 s over ⌈86 400 / H⌉ horizons, SOC at t mod H.
#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    /// Sample times in s from the block's start.
    pub t: Vec<f64>,
    /// SOC at each sample.
    pub soc: Vec<f64>,
    /// How many horizons the block holds.
    pub repeats: f64,
    /// The horizon's length in s.
    pub horizon_s: f64,
}

impl Block {
    /// The block of a path (None when the path has no duration).
    pub fn of(path: &Path) -> Option<Self> {
        let h = path.horizon_s();
        if !h.is_finite() || h <= 0.0 || path.t.iter().chain(&path.soc).any(|x| !x.is_finite()) {
            return None;
        }
        let repeats = (BLOCK_MIN_S / h).ceil().max(1.0);
        let span = h * repeats;
        // As numpy's `arange(0, span + 1e-9, 60)`, or coarser past MAX_SAMPLES.
        let exact = ((span + 1e-9) / SAMPLE_S).ceil();
        let (count, step) = if exact <= MAX_SAMPLES as f64 {
            (exact as usize, SAMPLE_S)
        } else {
            (MAX_SAMPLES + 1, span / MAX_SAMPLES as f64)
        };
        let t: Vec<f64> = (0..count).map(|k| k as f64 * step).collect();
        // Path::at at each sample, its knot found by walking on from the last sample's (the
        // samples' times within the horizon increase, but at each seam).
        let (mut known, mut last) = (0usize, f64::NEG_INFINITY);
        let soc = t
            .iter()
            .map(|&time| {
                let x = time % h;
                if x < last {
                    known = 0;
                }
                while known < path.t.len() && path.t[known] <= x {
                    known += 1;
                }
                last = x;
                path.at_after(x, known)
            })
            .collect();
        Some(Block {
            t,
            soc,
            repeats,
            horizon_s: h,
        })
    }
}
