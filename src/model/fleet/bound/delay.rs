//! The delay part of the fleet's lower bound (docs/fleet.md §6, "Lower bound"): a
//! Lagrangian relaxation of a time-indexed relaxation of the drives, solved by
//! subgradient steps. Any multipliers give a bound, so the steps only tighten it.
//!
//! The relaxation: every group g is a job of p_g = min over its allowed robots of
//! d_g/v^U_k seconds (the first p_g seconds of its drive), released at r'_g = the later
//! of r_g and the earliest `available_from_s` of an allowed robot. The horizon is cut
//! into slots (H/[`SLOTS_PER_HORIZON`] wide, up to `t_end`, then one slot to infinity).
//! In each bounded slot the jobs' time in it is at most ∫ m(t) dt over it, m(t) the
//! robots available at t; in the last slot there is no limit. The objective is
//! Σ_g (s_g − r_g) plus every job's time after H (at most Σ_k overrun_k: a robot's
//! drives after H lie within [H, H_k]).

use std::time::Instant;

use super::Ascent;
use crate::model::fleet::request::FleetRequest;
use crate::model::fleet::robots::RobotCtx;

/// Slots of the horizon [0, H].
pub const SLOTS_PER_HORIZON: usize = 96;
/// Most subgradient steps.
pub const MAX_STEPS: usize = 200;

/// One job of the relaxations (this one and `energy.rs`): group g's first p_g seconds
/// of drive, from r'_g, drawing between ΔS⁻_g and ΔS⁺_g of SOC (the least and largest
/// ΔS_g,k of an allowed robot).
#[derive(Debug, Clone, Copy)]
pub(super) struct Job {
    /// r'_g.
    pub(super) release: f64,
    /// p_g.
    pub(super) duration: f64,
    /// ΔS⁻_g.
    pub(super) least_ds: f64,
    /// ΔS⁺_g.
    pub(super) most_ds: f64,
}

/// Every group's job (none for a group no robot may serve), and Σ_g (r'_g − r_g).
pub(super) fn jobs(req: &FleetRequest, ctxs: &[RobotCtx]) -> (Vec<Job>, f64) {
    let mut shift = 0.0;
    let jobs = req
        .task_groups
        .iter()
        .enumerate()
        .filter_map(|(g, grp)| {
            let allowed: Vec<&RobotCtx> = ctxs.iter().filter(|c| c.allowed[g]).collect();
            let least = |f: &dyn Fn(&RobotCtx) -> f64| {
                allowed.iter().map(|c| f(c)).fold(f64::INFINITY, f64::min)
            };
            let duration = least(&|c| grp.distance_m / c.template.vehicle.speed_mps.max);
            if !duration.is_finite() {
                return None;
            }
            let release = grp.release_s.max(least(&|c| c.available_from_s));
            shift += release - grp.release_s;
            Some(Job {
                release,
                duration,
                least_ds: least(&|c| c.ds[g]),
                most_ds: allowed.iter().map(|c| c.ds[g]).fold(0.0, f64::max),
            })
        })
        .collect();
    (jobs, shift)
}

/// The time-indexed relaxation.
struct Relaxation {
    jobs: Vec<Job>,
    /// Slot width.
    width: f64,
    /// Bounded slots; slot i is [i·width, (i+1)·width), slot `slots` is [t_end, ∞).
    slots: usize,
    /// Slots before H.
    before_h: usize,
    /// ∫ m(t) dt over each bounded slot.
    capacity: Vec<f64>,
    /// Σ_g (r'_g − r_g).
    shift: f64,
}

impl Relaxation {
    fn new(req: &FleetRequest, ctxs: &[RobotCtx]) -> Self {
        let (jobs, shift) = jobs(req, ctxs);
        let width = req.horizon_s / SLOTS_PER_HORIZON as f64;
        let work: f64 = jobs.iter().map(|j| j.duration).sum();
        let longest = jobs.iter().map(|j| j.duration).fold(0.0, f64::max);
        let after = ((work / ctxs.len() as f64 + longest) / width).ceil() as usize + 1;
        let slots = SLOTS_PER_HORIZON + after.min(4 * SLOTS_PER_HORIZON);
        let capacity = (0..slots)
            .map(|i| {
                let (a, b) = (i as f64 * width, (i + 1) as f64 * width);
                ctxs.iter()
                    .map(|c| (b - a.max(c.available_from_s)).max(0.0))
                    .sum()
            })
            .collect();
        Self {
            jobs,
            width,
            slots,
            before_h: SLOTS_PER_HORIZON,
            capacity,
            shift,
        }
    }
}

/// The Lagrangian's job step: the price per second of each slot, its running sum at
/// slot boundaries, and each job's cheapest start.
struct Prices<'a> {
    rel: &'a Relaxation,
    /// π_i plus 1 after H, per second, for the bounded slots.
    rate: Vec<f64>,
    /// ∫_0^{i·width} of the rate, i = 0..=slots.
    cumulative: Vec<f64>,
}

impl<'a> Prices<'a> {
    fn new(rel: &'a Relaxation, pi: &[f64]) -> Self {
        let rate: Vec<f64> = (0..rel.slots)
            .map(|i| pi[i] + if i >= rel.before_h { 1.0 } else { 0.0 })
            .collect();
        let mut cumulative = Vec::with_capacity(rel.slots + 1);
        cumulative.push(0.0);
        for r in &rate {
            cumulative.push(cumulative.last().unwrap() + r * rel.width);
        }
        Self {
            rel,
            rate,
            cumulative,
        }
    }

    /// ∫_0^t of the rate (1 per second past the bounded slots).
    fn integral(&self, t: f64) -> f64 {
        let w = self.rel.width;
        let i = ((t / w).floor().max(0.0) as usize).min(self.rel.slots);
        let r = self.rate.get(i).copied().unwrap_or(1.0);
        self.cumulative[i] + r * (t - i as f64 * w)
    }

    /// f(S) = S − r' + ∫_S^{S+p} rate.
    fn cost(&self, j: &Job, s: f64) -> f64 {
        s - j.release + self.integral(s + j.duration) - self.integral(s)
    }

    /// The least f(S) over S ≥ r'. f is piecewise linear with kinks where S or S + p
    /// meets a slot boundary, so its least value is at r' or at one of those kinks; and
    /// f(S) ≥ S − r', so no start later than r' + f(r') can be cheaper.
    fn cheapest(&self, j: &Job) -> (f64, f64) {
        let w = self.rel.width;
        let last = self.rel.slots as f64 * w;
        let mut best = (self.cost(j, j.release), j.release);
        let limit = (j.release + best.0).min(last);
        let mut consider = |s: f64| {
            if s >= j.release && s <= limit {
                let c = self.cost(j, s);
                if c < best.0 {
                    best = (c, s);
                }
            }
        };
        let first = (j.release / w).ceil() as usize;
        let mut i = first;
        while (i as f64) * w <= limit {
            consider(i as f64 * w);
            i += 1;
        }
        let mut i = ((j.release + j.duration) / w).ceil() as usize;
        while (i as f64) * w - j.duration <= limit {
            consider(i as f64 * w - j.duration);
            i += 1;
        }
        best
    }
}

/// A proven lower bound of Σ_g delay_g + Σ_k overrun_k, in s, over every feasible
/// fleet plan. `target_s` (the plan's own figure) sets the subgradient's step; the
/// steps stop at `until`, after [`MAX_STEPS`], or when the bound reaches the target.
pub fn least_delay_s(req: &FleetRequest, ctxs: &[RobotCtx], target_s: f64, until: Instant) -> f64 {
    let rel = Relaxation::new(req, ctxs);
    let mut pi = vec![0.0; rel.slots];
    let mut ascent = Ascent::new(0.0, 10, 0.0);
    for _ in 0..MAX_STEPS {
        let prices = Prices::new(&rel, &pi);
        let mut used = vec![0.0; rel.slots];
        let mut value = rel.shift;
        for j in &rel.jobs {
            let (c, s) = prices.cheapest(j);
            value += c;
            occupy(&rel, s, s + j.duration, &mut used);
        }
        value -= pi
            .iter()
            .zip(&rel.capacity)
            .map(|(p, c)| p * c)
            .sum::<f64>();
        ascent.record(value);
        if ascent.best >= target_s || Instant::now() >= until {
            break;
        }
        // The subgradient, projected onto π ≥ 0.
        let g: Vec<f64> = (0..rel.slots)
            .map(|i| used[i] - rel.capacity[i])
            .zip(&pi)
            .map(|(g, &p)| if p <= 0.0 && g < 0.0 { 0.0 } else { g })
            .collect();
        let norm: f64 = g.iter().map(|x| x * x).sum();
        if norm <= 0.0 {
            break;
        }
        let aim = target_s.max(1.05 * ascent.best + 1.0);
        let step = ascent.theta * (aim - value) / norm;
        for (p, gi) in pi.iter_mut().zip(&g) {
            *p = (*p + step * gi).max(0.0);
        }
    }
    ascent.best
}

/// Adds the time of [a, b) in each bounded slot to `used`.
fn occupy(rel: &Relaxation, a: f64, b: f64, used: &mut [f64]) {
    let w = rel.width;
    let mut i = ((a / w).floor().max(0.0) as usize).min(rel.slots);
    while i < rel.slots && (i as f64) * w < b {
        let (lo, hi) = (i as f64 * w, (i + 1) as f64 * w);
        used[i] += (b.min(hi) - a.max(lo)).max(0.0);
        i += 1;
    }
}
