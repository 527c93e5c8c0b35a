//! The fade part of the fleet's lower bound (docs/fleet.md §6, "Lower bound"): for
//! every robot a line `intercept + slope·E_k` below its fade term J_k (and, for the
//! most-worn robot, its share of the balance term) whatever it serves, E_k the SOC its
//! groups use, from a bound of its rainflow count ([`CycleBound`]); then the assignment
//! relaxed to each group paying the least slope of an allowed robot, or, over the plans
//! no dearer than a given one, with each robot's capacity in the time it has
//! ([`FadeParts::capped`]).

use std::time::Instant;

use super::Ascent;
use crate::model::aim::{HorizonFade, LifeAim};
use crate::model::degradation::Physics;
use crate::model::fleet::request::FleetRequest;
use crate::model::fleet::robots::RobotCtx;
use crate::model::types::{Aim, CalendarForm};
use crate::model::validate::soc_per_metre_of;

/// Pieces of the half swing over which the bracket's least value is bounded, and the
/// sub-pieces each piece is cut into where its bound is below the least value found.
const SWING_PIECES: usize = 256;
const SUB_PIECES: usize = 64;

/// A lower bound of B(μ, σ) over the box μ ∈ [μ_lo, μ_hi], σ ∈ [σ_lo, σ_hi], by
/// interval arithmetic: σ·e^{k2 μ} lies between σ_lo·min and σ_hi·max of e^{k2 μ} at
/// the ends of μ (the exponential is monotone), and k3·e^{k4 σ} is monotone in σ.
fn bracket_box(k: [f64; 4], (mu_lo, mu_hi): (f64, f64), (s_lo, s_hi): (f64, f64)) -> f64 {
    let [k1, k2, k3, k4] = k;
    let (e1, e2) = ((k2 * mu_lo).exp(), (k2 * mu_hi).exp());
    let first = if k1 < 0.0 {
        k1 * s_hi * e1.max(e2)
    } else {
        k1 * s_lo * e1.min(e2)
    };
    let second = (k3 * (k4 * s_lo).exp()).min(k3 * (k4 * s_hi).exp());
    (first + second).max(0.0)
}

/// A lower bound of B(μ, σ) over σ ∈ [a, b] and μ ∈ [s_min + a, s_max − a]
/// ([`bracket_box`]).
fn bracket_below(k: [f64; 4], s_min: f64, s_max: f64, a: f64, b: f64) -> f64 {
    bracket_box(k, (s_min + a, s_max - a), (a, b))
}

/// A proven lower bound of the Lam & Bauer bracket B(μ, σ) = max(0, k1 σ e^{k2 μ} +
/// k3 e^{k4 σ}) over every cycle [lo, hi] with s_min ≤ lo ≤ hi ≤ s_max (σ ∈ [0,
/// (s_max − s_min)/2], μ ∈ [s_min + σ, s_max − σ]): [`bracket_below`] on
/// [`SWING_PIECES`] pieces of σ, each piece whose bound is below the least value of B
/// met at the pieces' midpoints cut into [`SUB_PIECES`] and bounded again.
pub fn least_bracket(phys: &Physics, s_min: f64, s_max: f64) -> f64 {
    least_bracket_in(phys, s_min, s_max, (SWING_PIECES, SUB_PIECES))
}

/// [`least_bracket`] on `pieces` pieces of the half swing, each cut into `sub` where it
/// is below the least value met: a proven lower bound for any numbers of pieces.
fn least_bracket_in(phys: &Physics, s_min: f64, s_max: f64, (pieces, sub): (usize, usize)) -> f64 {
    let half = 0.5 * (s_max - s_min).max(0.0);
    let width = half / pieces as f64;
    let below = |a: f64, b: f64| bracket_below(phys.k, s_min, s_max, a, b);
    // A value B takes: at each midpoint σ, the smaller of μ = s_min + σ and s_max − σ.
    let met = (0..pieces)
        .map(|i| {
            let sigma = (i as f64 + 0.5) * width;
            phys.cycle_bracket(s_min + sigma, sigma)
                .min(phys.cycle_bracket(s_max - sigma, sigma))
        })
        .fold(f64::INFINITY, f64::min);
    (0..pieces)
        .map(|i| {
            let a = i as f64 * width;
            let coarse = below(a, a + width);
            if coarse >= met || sub <= 1 {
                return coarse;
            }
            let w = width / sub as f64;
            (0..sub)
                .map(|j| below(a + j as f64 * w, a + (j + 1) as f64 * w))
                .fold(f64::INFINITY, f64::min)
        })
        .fold(f64::INFINITY, f64::min)
}

/// When robot k may first drive, t_0 (the later of `available_from_s` and the first
/// release of a group it is allowed on, at most H), and the most SOC per second it can
/// draw: k_v·v^U times the largest energy factor of its allowed groups (1 for an API
/// solve). Every drive of its lies after t_0 and draws at most that rate.
fn first_drive(req: &FleetRequest, ctx: &RobotCtx) -> (f64, f64) {
    let v = &ctx.template.vehicle;
    let first = (0..req.task_groups.len())
        .filter(|&g| ctx.allowed[g])
        .map(|g| req.task_groups[g].release_s)
        .fold(f64::INFINITY, f64::min);
    let t0 = ctx.available_from_s.max(first).min(req.horizon_s);
    let f_max = (ctx.energy_factor.iter().zip(&ctx.allowed))
        .filter(|(_, &a)| a)
        .map(|(&f, _)| f)
        .fold(f64::NEG_INFINITY, f64::max);
    let f_max = if f_max.is_finite() { f_max } else { 1.0 };
    (t0, soc_per_metre_of(v) * v.speed_mps.max * f_max)
}

/// A proven lower bound of ∫_0^H SOC dt of the robot, whatever it serves: it idles at
/// S_0 until it may first drive (the later of `available_from_s` and the first release
/// of a group it is allowed on), its SOC falls only while it drives, at most at
/// k_v·v^U per second (times the largest energy factor of its groups), and never below
/// S_min.
pub fn least_soc_integral(req: &FleetRequest, ctx: &RobotCtx) -> f64 {
    let v = &ctx.template.vehicle;
    let h = req.horizon_s;
    let (t0, rate) = first_drive(req, ctx);
    let (s0, s_min) = (ctx.initial_soc(), v.reserve_soc);
    let tail = h - t0;
    let falling = if rate > 0.0 {
        ((s0 - s_min).max(0.0) / rate).min(tail)
    } else {
        tail
    };
    s0 * t0 + s0 * falling - 0.5 * rate * falling * falling + s_min * (tail - falling)
}

/// A robot's line: whatever it serves, its part of the objective is at least
/// `intercept + slope·E_k`, E_k = Σ ΔS_g,k over its groups (0 ≤ E_k ≤ `reach`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotLine {
    /// The bound with no group, in Ah.
    pub intercept: f64,
    /// Ah per unit of SOC its groups use.
    pub slope: f64,
}

/// Levels of the SOC grid on [0, 1] between which the least bracket of the cycles within
/// a range is tabled ([`Tables`]).
const TABLE_LEVELS: usize = 40;
/// Pieces of the half swing of each table entry, not cut again ([`least_bracket_in`]).
const TABLE_PIECES: usize = 64;
/// Widest box of a path's global minimum, and of its maximum ([`CycleBound`]).
const EXTREME_STEP: f64 = 0.01;
/// Most subgradient steps of the assignment with the robots' capacities.
pub const MAX_CAP_STEPS: usize = 200;

/// The least bracket of the cycles within [i/L, j/L] of SOC (L = [`TABLE_LEVELS`]), for
/// each bracket's constants met, each entry made when first asked for.
#[derive(Default)]
struct Tables(Vec<([f64; 4], Vec<Option<f64>>)>);

impl Tables {
    /// The entry of levels i ≤ j for `phys`'s bracket.
    fn least(&mut self, phys: &Physics, i: usize, j: usize) -> f64 {
        let n = TABLE_LEVELS + 1;
        let at = match self.0.iter().position(|(k, _)| *k == phys.k) {
            Some(at) => at,
            None => {
                self.0.push((phys.k, vec![None; n * n]));
                self.0.len() - 1
            }
        };
        let level = |i: usize| i as f64 / TABLE_LEVELS as f64;
        *self.0[at].1[i * n + j]
            .get_or_insert_with(|| least_bracket_in(phys, level(i), level(j), (TABLE_PIECES, 1)))
    }
}

/// A lower bound of a robot's cycle fade at 1 C, in Ah, over every closed path of total
/// rise R that starts at S_0, ends at or above S_end and stays within [S_min, S_max]:
/// the least of lines `slope·R + intercept`, one per box of the path's global minimum m
/// and maximum M (docs/fleet.md §6, "Lower bound").
///
/// The rainflow count of a closed path (the repeating history) pairs m with M in one
/// cycle of range D = M − m, and the ranges of all its cycles sum to R; every other
/// cycle lies within [m, M]. So the fade is at least c(m, M)·D + b(m, M)·(R − D) =
/// b·R + (c − b)·D, c the swing coefficient of [m, M] and b the least of a cycle within
/// it (c ≥ b). For m in [m_a, m_b] and M in [M_a, M_b]: b ≥ the least within the wider
/// [m_a, M_b] (a table entry), c at least its bracket's bound over that box, D ≥ M_a −
/// m_b; m ≤ S_0 ≤ M, M ≥ S_end.
#[derive(Debug, Clone)]
pub struct CycleBound {
    lines: Vec<(f64, f64)>,
}

impl CycleBound {
    /// The bound at total rise `rise`: concave and nondecreasing in it (a least of lines
    /// with slopes ≥ 0).
    pub fn at(&self, rise: f64) -> f64 {
        self.lines
            .iter()
            .map(|&(slope, intercept)| intercept + slope * rise)
            .fold(f64::INFINITY, f64::min)
    }

    /// The robot's bound.
    pub fn of(ctx: &RobotCtx) -> Self {
        Self::with(ctx, &mut Tables::default())
    }

    fn with(ctx: &RobotCtx, tables: &mut Tables) -> Self {
        let (phys, v) = (&ctx.phys, &ctx.template.vehicle);
        let (s0, s_end) = (ctx.initial_soc(), ctx.final_soc());
        let lo = v.reserve_soc.min(s0);
        let hi = v.max_soc.max(s0).max(s_end);
        let top = s0.max(s_end);
        let scale = phys.c_nom * phys.cycle_arrhenius;
        // Every cycle lies within [lo, hi]: no box's least is below that range's.
        let floor = least_bracket(phys, lo, hi);
        let cuts = |a: f64, b: f64| ((b - a) / EXTREME_STEP).ceil().max(1.0) as usize;
        let (n_low, n_high) = (cuts(lo, s0), cuts(top, hi));
        let at = |a: f64, b: f64, i: usize, n: usize| a + (b - a) * i as f64 / n as f64;
        let levels = TABLE_LEVELS as f64;
        let mut lines = Vec::with_capacity(n_low * n_high);
        for i in 0..n_low {
            let (m_a, m_b) = (at(lo, s0, i, n_low), at(lo, s0, i + 1, n_low));
            for j in 0..n_high {
                let (big_a, big_b) = (at(top, hi, j, n_high), at(top, hi, j + 1, n_high));
                let d_lo = (big_a - m_b).max(0.0);
                let mu = (0.5 * (m_a + big_a), 0.5 * (m_b + big_b));
                let sigma = (0.5 * d_lo, 0.5 * (big_b - m_a));
                let c = bracket_box(phys.k, mu, sigma) * scale;
                // The table's levels around [m_a, M_b] (a wider range: a smaller least).
                let li = ((m_a * levels - 1e-9).floor().max(0.0) as usize).min(TABLE_LEVELS);
                let hj = ((big_b * levels + 1e-9).ceil().max(0.0) as usize).min(TABLE_LEVELS);
                let b = tables.least(phys, li, hj.max(li)).max(floor) * scale;
                lines.push((b, (c - b).max(0.0) * d_lo));
            }
        }
        Self { lines }
    }
}

/// The bound's pieces of one robot: its [`CycleBound`] and F_min,k, the least C-rate
/// factor it can charge at; e_k = max(0, S_end − S_0), the rise it must make with no
/// group; the least horizon calendar term under the request's form; the least linear
/// calendar fade of [0, H] (whole horizon); Ē_k, the SOC of all its allowed groups; and
/// t_0,k and the most SOC per second it draws ([`first_drive`]).
struct Pieces {
    cycle: CycleBound,
    least_f: f64,
    rise0: f64,
    calendar_form_ah: f64,
    calendar_whole_ah: f64,
    reach: f64,
    first: f64,
    rate: f64,
}

impl Pieces {
    /// A lower bound of the robot's horizon cycle fade Y_k when its groups use E of SOC:
    /// F_min,k times its [`CycleBound`] at R = E + e_k. Concave and nondecreasing in E.
    fn cycle_ah(&self, e: f64) -> f64 {
        self.least_f * self.cycle.at(e + self.rise0)
    }
}

fn pieces(req: &FleetRequest, ctx: &RobotCtx, tables: &mut Tables) -> Pieces {
    let (phys, v) = (&ctx.phys, &ctx.template.vehicle);
    let least_f = [v.c_rate.min, ctx.c_max]
        .iter()
        .map(|&c| phys.c_rate_factor(c))
        .fold(1.0, f64::min);
    let integral = least_soc_integral(req, ctx);
    let calendar_whole_ah = phys.a_s * req.horizon_s + phys.b_s * integral;
    let calendar_form_ah = match req.objective.calendar_aging {
        CalendarForm::WholeHorizon => calendar_whole_ah,
        // Before it is available the robot idles at S_0.
        CalendarForm::IdleOnly => {
            (phys.a_s + phys.b_s * ctx.initial_soc()) * ctx.available_from_s.min(req.horizon_s)
        }
    };
    let reach = (0..req.task_groups.len())
        .filter(|&g| ctx.allowed[g])
        .map(|g| ctx.ds[g])
        .sum();
    let (first, rate) = first_drive(req, ctx);
    Pieces {
        cycle: CycleBound::with(ctx, tables),
        least_f,
        rise0: (ctx.final_soc() - ctx.initial_soc()).max(0.0),
        calendar_form_ah,
        calendar_whole_ah,
        reach,
        first,
        rate,
    }
}

/// The chord over [0, span] of a function of E concave there: below it on [0, span].
fn chord(f: impl Fn(f64) -> f64, span: f64) -> RobotLine {
    let at0 = f(0.0);
    let slope = if span > 0.0 {
        ((f(span) - at0) / span).max(0.0)
    } else {
        0.0
    };
    RobotLine {
        intercept: at0,
        slope,
    }
}

/// The robot's line below J_k for E_k ∈ [0, span]. Under `horizon`, J_k = Y_k +
/// calendar_k ≥ [`Pieces::cycle_ah`] + the least calendar term, concave in E_k. Under
/// `life`, J_k = φ(Y_k, K_k) grows with both and is concave in Y_k, so φ(Y(E), least K)
/// is concave in E too. Either way the chord over [0, span] lies below it.
fn fade_line(req: &FleetRequest, ctx: &RobotCtx, p: &Pieces, span: f64) -> RobotLine {
    match req.objective.aim {
        Aim::Horizon => chord(|e| p.cycle_ah(e) + p.calendar_form_ah, span),
        Aim::Life => {
            let life = LifeAim::new(&ctx.phys);
            let j = |e: f64| {
                let h = HorizonFade {
                    cycle_ah: p.cycle_ah(e),
                    calendar_ah: p.calendar_whole_ah,
                };
                life.breakdown(h, 0.0).0.total_ah
            };
            chord(j, span)
        }
    }
}

/// Every robot's line for E_k ∈ [0, spans_k], the most-worn robot's with its share of
/// the balance term: with k* the first robot of the largest Q_0,k/C_k, the term is at
/// least μ·C̄·ΔQ_k*/C_k*, and ΔQ_k* ≥ Y_k*(E) + the least calendar term (concave in E:
/// its chord).
fn lines_within(
    req: &FleetRequest,
    ctxs: &[RobotCtx],
    all: &[Pieces],
    spans: &[f64],
) -> Vec<RobotLine> {
    let mut lines: Vec<RobotLine> = (0..ctxs.len())
        .map(|k| fade_line(req, &ctxs[k], &all[k], spans[k]))
        .collect();
    let mu = req.objective.balance_weight;
    if mu > 0.0 && !ctxs.is_empty() {
        let worn = |k: usize| ctxs[k].phys.q0_ah / ctxs[k].phys.c_nom;
        let star = (0..ctxs.len()).fold(0, |b, k| if worn(k) > worn(b) { k } else { b });
        let mean_c = ctxs.iter().map(|c| c.phys.c_nom).sum::<f64>() / ctxs.len() as f64;
        let w = mu * mean_c / ctxs[star].phys.c_nom;
        let p = &all[star];
        let share = chord(|e| w * (p.cycle_ah(e) + p.calendar_form_ah), spans[star]);
        lines[star].intercept += share.intercept;
        lines[star].slope += share.slope;
    }
    lines
}

/// Every robot's line over all it may serve (E_k ∈ [0, Ē_k]).
pub fn robot_lines(req: &FleetRequest, ctxs: &[RobotCtx]) -> Vec<RobotLine> {
    FadeParts::new(req, ctxs).lines(req, ctxs, None)
}

/// Each robot's pieces of the fade part, made once for both of its bounds.
pub struct FadeParts {
    all: Vec<Pieces>,
}

impl FadeParts {
    /// The pieces of every robot of `req`.
    pub fn new(req: &FleetRequest, ctxs: &[RobotCtx]) -> Self {
        let mut tables = Tables::default();
        Self {
            all: ctxs.iter().map(|c| pieces(req, c, &mut tables)).collect(),
        }
    }

    /// The lines for E_k ∈ [0, spans_k] (`None`: Ē_k).
    fn lines(
        &self,
        req: &FleetRequest,
        ctxs: &[RobotCtx],
        spans: Option<&[f64]>,
    ) -> Vec<RobotLine> {
        let reach: Vec<f64> = self.all.iter().map(|p| p.reach).collect();
        lines_within(req, ctxs, &self.all, spans.unwrap_or(&reach))
    }

    /// The fade part of the bound: Σ_k intercept_k + Σ_g min over the robots allowed on
    /// g of slope_k·ΔS_g,k (a relaxation of the assignment: every plan assigns each
    /// group to one allowed robot, and Σ_k slope_k·E_k is the sum over groups of its
    /// robot's slope_k·ΔS_g,k).
    pub fn bound(&self, req: &FleetRequest, ctxs: &[RobotCtx]) -> f64 {
        let lines = self.lines(req, ctxs, None);
        let zero = vec![0.0; ctxs.len()];
        lagrangian(req, ctxs, &lines, &zero, &zero, &mut vec![0.0; ctxs.len()])
    }

    /// The fade part over the plans whose every robot overruns H by at most
    /// `overrun_s` (every plan at or below an objective U does, with `overrun_s` =
    /// (U − the fade part)/λ: the delay term prices each second of overrun at λ). Robot
    /// k then uses at most span_k = min(Ē_k, r_k·(H + overrun − t_0,k)) of SOC (its drives
    /// lie in [t_0,k, H_k] and draw at most r_k per second), its line is the chord over
    /// [0, span_k], and the assignment keeps E_k ≤ span_k: a Lagrangian relaxation of
    /// those capacities, each multiplier z_k ≥ 0 giving a bound, by subgradient steps
    /// aimed at `target` (an upper bound of the relaxation: the plan's fade part), up to
    /// [`MAX_CAP_STEPS`] or `until`. The best bound met (the caller takes the larger of it
    /// and [`Self::bound`]'s).
    pub fn capped(
        &self,
        req: &FleetRequest,
        ctxs: &[RobotCtx],
        overrun_s: f64,
        target: f64,
        until: Instant,
    ) -> f64 {
        let spans: Vec<f64> = self
            .all
            .iter()
            .map(|p| {
                let cap = p.rate * (req.horizon_s + overrun_s - p.first).max(0.0);
                p.reach.min(cap * (1.0 + 1e-9))
            })
            .collect();
        let lines = self.lines(req, ctxs, Some(&spans));
        let k = ctxs.len();
        let (mut z, mut used) = (vec![0.0; k], vec![0.0; k]);
        let mut ascent = Ascent::new(f64::NEG_INFINITY, 5, 1e-12);
        for _ in 0..MAX_CAP_STEPS {
            let value = lagrangian(req, ctxs, &lines, &spans, &z, &mut used);
            ascent.record(value);
            // The projected subgradient: E_k − span_k, held at 0 where z_k = 0 and E_k
            // is within its span.
            let step: Vec<f64> = (0..k)
                .map(|i| {
                    let d = used[i] - spans[i];
                    if z[i] <= 0.0 && d < 0.0 {
                        0.0
                    } else {
                        d
                    }
                })
                .collect();
            let norm: f64 = step.iter().map(|d| d * d).sum();
            if norm <= 0.0 || value >= target || Instant::now() >= until {
                break;
            }
            let t = ascent.theta * (target - value) / norm;
            for i in 0..k {
                z[i] = (z[i] + t * step[i]).max(0.0);
            }
        }
        ascent.best
    }
}

/// The Lagrangian of the assignment with capacities at multipliers z ≥ 0: Σ_k
/// (intercept_k − z_k·span_k) + Σ_g min over the robots allowed on g of (slope_k +
/// z_k)·ΔS_g,k, a lower bound of Σ_k line_k(E_k) over every assignment with E_k ≤ span_k.
/// `used` receives each robot's E_k of the minimising assignment.
fn lagrangian(
    req: &FleetRequest,
    ctxs: &[RobotCtx],
    lines: &[RobotLine],
    spans: &[f64],
    z: &[f64],
    used: &mut [f64],
) -> f64 {
    used.fill(0.0);
    let mut total: f64 = (0..ctxs.len())
        .map(|k| lines[k].intercept - z[k] * spans[k])
        .sum();
    for g in 0..req.task_groups.len() {
        let best = (0..ctxs.len())
            .filter(|&k| ctxs[k].allowed[g])
            .map(|k| (k, (lines[k].slope + z[k]) * ctxs[k].ds[g]))
            .fold(None, |b: Option<(usize, f64)>, (k, c)| match b {
                Some((_, bc)) if bc <= c => b,
                _ => Some((k, c)),
            });
        if let Some((k, c)) = best {
            total += c;
            used[k] += ctxs[k].ds[g];
        }
    }
    total
}
