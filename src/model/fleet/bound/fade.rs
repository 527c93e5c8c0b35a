//! The fade part of the fleet's lower bound (docs/fleet.md §6, "Lower bound"): for
//! every robot a line `intercept + slope·E_k` below its fade term J_k (and, for the
//! most-worn robot, its share of the balance term) whatever it serves, E_k the SOC its
//! groups use; then the assignment relaxed to each group paying the least slope of an
//! allowed robot.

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

/// A lower bound of B(μ, σ) over σ ∈ [a, b] and μ ∈ [s_min + a, s_max − a], by interval
/// arithmetic: σ·e^{k2 μ} lies between a·min and b·max of e^{k2 μ} at those ends of μ
/// (the exponential is monotone), and k3·e^{k4 σ} is monotone in σ.
fn bracket_below(k: [f64; 4], s_min: f64, s_max: f64, a: f64, b: f64) -> f64 {
    let [k1, k2, k3, k4] = k;
    let (e1, e2) = ((k2 * (s_min + a)).exp(), (k2 * (s_max - a)).exp());
    let first = if k1 < 0.0 {
        k1 * b * e1.max(e2)
    } else {
        k1 * a * e1.min(e2)
    };
    let second = (k3 * (k4 * a).exp()).min(k3 * (k4 * b).exp());
    (first + second).max(0.0)
}

/// A proven lower bound of the Lam & Bauer bracket B(μ, σ) = max(0, k1 σ e^{k2 μ} +
/// k3 e^{k4 σ}) over every cycle [lo, hi] with s_min ≤ lo ≤ hi ≤ s_max (σ ∈ [0,
/// (s_max − s_min)/2], μ ∈ [s_min + σ, s_max − σ]): [`bracket_below`] on
/// [`SWING_PIECES`] pieces of σ, each piece whose bound is below the least value of B
/// met at the pieces' midpoints cut into [`SUB_PIECES`] and bounded again.
pub fn least_bracket(phys: &Physics, s_min: f64, s_max: f64) -> f64 {
    let half = 0.5 * (s_max - s_min).max(0.0);
    let width = half / SWING_PIECES as f64;
    let below = |a: f64, b: f64| bracket_below(phys.k, s_min, s_max, a, b);
    // A value B takes: at each midpoint σ, the smaller of μ = s_min + σ and s_max − σ.
    let met = (0..SWING_PIECES)
        .map(|i| {
            let sigma = (i as f64 + 0.5) * width;
            phys.cycle_bracket(s_min + sigma, sigma)
                .min(phys.cycle_bracket(s_max - sigma, sigma))
        })
        .fold(f64::INFINITY, f64::min);
    (0..SWING_PIECES)
        .map(|i| {
            let a = i as f64 * width;
            let coarse = below(a, a + width);
            if coarse >= met {
                return coarse;
            }
            let w = width / SUB_PIECES as f64;
            (0..SUB_PIECES)
                .map(|j| below(a + j as f64 * w, a + (j + 1) as f64 * w))
                .fold(f64::INFINITY, f64::min)
        })
        .fold(f64::INFINITY, f64::min)
}

/// A proven lower bound of ∫_0^H SOC dt of the robot, whatever it serves: it idles at
/// S_0 until it may first drive (the later of `available_from_s` and the first release
/// of a group it is allowed on), its SOC falls only while it drives, at most at
/// k_v·v^U per second (times the largest energy factor of its groups), and never below
/// S_min.
pub fn least_soc_integral(req: &FleetRequest, ctx: &RobotCtx) -> f64 {
    let v = &ctx.template.vehicle;
    let h = req.horizon_s;
    let first = (0..req.task_groups.len())
        .filter(|&g| ctx.allowed[g])
        .map(|g| req.task_groups[g].release_s)
        .fold(f64::INFINITY, f64::min);
    let t0 = ctx.available_from_s.max(first).min(h);
    let (s0, s_min) = (ctx.initial_soc(), v.reserve_soc);
    // The largest energy factor of its allowed groups (1 for an API solve, so k_v·v^U).
    let f_max = (ctx.energy_factor.iter().zip(&ctx.allowed))
        .filter(|(_, &a)| a)
        .map(|(&f, _)| f)
        .fold(f64::NEG_INFINITY, f64::max);
    let f_max = if f_max.is_finite() { f_max } else { 1.0 };
    let rate = soc_per_metre_of(v) * v.speed_mps.max * f_max;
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

/// The bound's pieces of one robot: β_k, the least cycle fade per unit of SOC of its
/// closed path's rise; e_k = max(0, S_end − S_0), the rise it must make with no group;
/// the least horizon calendar term under the request's form; the least linear
/// calendar fade of [0, H] (whole horizon); and Ē_k, the SOC of all its allowed groups.
struct Pieces {
    beta: f64,
    rise0: f64,
    calendar_form_ah: f64,
    calendar_whole_ah: f64,
    reach: f64,
}

fn pieces(req: &FleetRequest, ctx: &RobotCtx) -> Pieces {
    let (phys, v) = (&ctx.phys, &ctx.template.vehicle);
    let least_f = [v.c_rate.min, ctx.c_max]
        .iter()
        .map(|&c| phys.c_rate_factor(c))
        .fold(1.0, f64::min);
    let beta =
        phys.c_nom * phys.cycle_arrhenius * least_bracket(phys, v.reserve_soc, v.max_soc) * least_f;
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
    Pieces {
        beta,
        rise0: (ctx.final_soc() - ctx.initial_soc()).max(0.0),
        calendar_form_ah,
        calendar_whole_ah,
        reach,
    }
}

/// The robot's line below J_k. Under `horizon`, J_k = Y_k + calendar_k ≥
/// β_k·(E_k + e_k) + the least calendar term: a line already. Under `life`, J_k =
/// φ(Y_k, K_k) grows with both and is concave in Y_k, so the chord of
/// E ↦ φ(β_k·(E + e_k), least K) over [0, Ē_k] lies below it.
fn fade_line(req: &FleetRequest, ctx: &RobotCtx, p: &Pieces) -> RobotLine {
    match req.objective.aim {
        Aim::Horizon => RobotLine {
            intercept: p.beta * p.rise0 + p.calendar_form_ah,
            slope: p.beta,
        },
        Aim::Life => {
            let life = LifeAim::new(&ctx.phys);
            let j = |e: f64| {
                let h = HorizonFade {
                    cycle_ah: p.beta * (e + p.rise0),
                    calendar_ah: p.calendar_whole_ah,
                };
                life.breakdown(h, 0.0).0.total_ah
            };
            let j0 = j(0.0);
            let slope = if p.reach > 0.0 {
                ((j(p.reach) - j0) / p.reach).max(0.0)
            } else {
                0.0
            };
            RobotLine {
                intercept: j0,
                slope,
            }
        }
    }
}

/// Every robot's line, the most-worn robot's with its share of the balance term: with
/// k* the first robot of the largest Q_0,k/C_k, the term is at least
/// μ·C̄·ΔQ_k*/C_k*, and ΔQ_k* ≥ β·(E + e) + the least calendar term.
pub fn robot_lines(req: &FleetRequest, ctxs: &[RobotCtx]) -> Vec<RobotLine> {
    let all: Vec<Pieces> = ctxs.iter().map(|c| pieces(req, c)).collect();
    let mut lines: Vec<RobotLine> = ctxs
        .iter()
        .zip(&all)
        .map(|(c, p)| fade_line(req, c, p))
        .collect();
    let mu = req.objective.balance_weight;
    if mu > 0.0 && !ctxs.is_empty() {
        let worn = |k: usize| ctxs[k].phys.q0_ah / ctxs[k].phys.c_nom;
        let star = (0..ctxs.len()).fold(0, |b, k| if worn(k) > worn(b) { k } else { b });
        let mean_c = ctxs.iter().map(|c| c.phys.c_nom).sum::<f64>() / ctxs.len() as f64;
        let w = mu * mean_c / ctxs[star].phys.c_nom;
        let p = &all[star];
        lines[star].intercept += w * (p.beta * p.rise0 + p.calendar_form_ah);
        lines[star].slope += w * p.beta;
    }
    lines
}

/// The fade part of the bound: Σ_k intercept_k + Σ_g min over the robots allowed on g
/// of slope_k·ΔS_g,k (a relaxation of the assignment: every plan assigns each group to
/// one allowed robot, and Σ_k slope_k·E_k is the sum over groups of its robot's
/// slope_k·ΔS_g,k).
pub fn fade_bound(req: &FleetRequest, ctxs: &[RobotCtx]) -> f64 {
    let lines = robot_lines(req, ctxs);
    let fixed: f64 = lines.iter().map(|l| l.intercept).sum();
    let per_group: f64 = (0..req.task_groups.len())
        .map(|g| {
            (0..ctxs.len())
                .filter(|&k| ctxs[k].allowed[g])
                .map(|k| lines[k].slope * ctxs[k].ds[g])
                .fold(f64::INFINITY, f64::min)
        })
        .filter(|c| c.is_finite())
        .sum();
    fixed + per_group
}
