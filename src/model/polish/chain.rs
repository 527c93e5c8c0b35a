//! The SOC step: a dynamic program over the chain of target SOCs, each charge priced on
//! its own swing (the MILP's per-event surrogate), on a coarse grid and then a fine one.

use super::Stop;
use crate::model::degradation::{Physics, SwingEnd};
use crate::model::simulate::{simulate, GroupDecision, Simulation, NO_CHARGE_SOC};
use crate::model::types::{CalendarForm, ChargeTiming, PlanRequest};

/// Points of the coarse SOC grid of each group, [lo_i, S_max] both included.
const COARSE_POINTS: usize = 25;
/// The fine grid spans ± this many coarse steps around the coarse answer …
const FINE_SPAN: f64 = 1.5;
/// … in steps of a coarse step divided by this.
const FINE_DIVISIONS: f64 = 8.0;

/// The SOC step: dynamic programming over the target SOCs with the drive times and the
/// delay reaching each group fixed (from `current`), on a coarse grid and then on a fine
/// grid around the coarse answer.
pub(super) fn socs_dp(
    req: &PlanRequest,
    phys: &Physics,
    soc_lo: &[f64],
    current: &[GroupDecision],
    stop: Stop,
) -> Option<Vec<GroupDecision>> {
    let v = &req.vehicle;
    if v.c_rate.max - v.c_rate.min <= 0.0 && v.speed_mps.max - v.speed_mps.min <= 0.0 {
        // Nothing to trade: every q_i is pinned by its charge time (docs/model.md §4).
        return None;
    }
    let sim = simulate(req, phys, v.initial_soc, current);
    let n = current.len();
    let s_max = v.max_soc;
    let coarse_step: Vec<f64> = soc_lo
        .iter()
        .map(|lo| (s_max - lo).max(0.0) / (COARSE_POINTS - 1) as f64)
        .collect();
    let coarse: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            let mut pts: Vec<f64> = (0..COARSE_POINTS)
                .map(|j| soc_lo[i] + coarse_step[i] * j as f64)
                .collect();
            pts.push(s_max);
            pts.push(current[i].target_soc);
            pts
        })
        .collect();
    let first = chain_dp(req, phys, soc_lo, &sim, current, &coarse, stop)?;
    let fine: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            let step = coarse_step[i] / FINE_DIVISIONS;
            let reach = (FINE_SPAN * FINE_DIVISIONS) as i64;
            let mut pts: Vec<f64> = (-reach..=reach)
                .map(|j| first[i].target_soc + step * j as f64)
                .filter(|s| *s >= soc_lo[i] && *s <= s_max)
                .collect();
            pts.extend([soc_lo[i], s_max, first[i].target_soc, current[i].target_soc]);
            pts
        })
        .collect();
    chain_dp(req, phys, soc_lo, &sim, &first, &fine, stop).or(Some(first))
}

/// One dynamic program over the chain of target SOCs. `levels[i]` are the candidate
/// S̄_i; the SOC after a group that charges nothing (S̄_{i−1} − ΔS_i) is a candidate too,
/// for every level S̄_{i−1} of the previous group. Returns the decisions of the cheapest chain
/// (speeds from `current`), or `None` when no chain is feasible or `stop` passes first.
fn chain_dp(
    req: &PlanRequest,
    phys: &Physics,
    soc_lo: &[f64],
    sim: &Simulation,
    current: &[GroupDecision],
    levels: &[Vec<f64>],
    stop: Stop,
) -> Option<Vec<GroupDecision>> {
    let v = &req.vehicle;
    let n = levels.len();
    let mut layers: Vec<Vec<State>> = Vec::with_capacity(n);
    let start = [State {
        soc: v.initial_soc,
        cost: 0.0,
        pred: 0,
        c_rate: v.c_rate.min,
        speed: v.speed_mps.max,
    }];
    let feasible = |i: usize, s: f64| s >= soc_lo[i] - 1e-12 && s <= v.max_soc + 1e-12;
    for i in 0..n {
        if stop.reached() {
            return None;
        }
        let arcs = Arcs::new(req, phys, sim, current, i);
        let mut states: Vec<f64> = levels[i]
            .iter()
            .copied()
            .filter(|&s| feasible(i, s))
            .collect();
        // No charge after a grid level of the previous group (successors of successors
        // are left out, so that a layer stays the size of two grids).
        let skip_from: &[f64] = if i == 0 {
            &[v.initial_soc]
        } else {
            &levels[i - 1]
        };
        states.extend(
            skip_from
                .iter()
                .map(|p| p - arcs.ds)
                .filter(|&s| feasible(i, s)),
        );
        states.sort_by(f64::total_cmp);
        states.dedup_by(|a, b| (*a - *b).abs() <= 1e-12);
        let prev_layer = layers.last().map_or(&start[..], |l| &l[..]);
        // Each level's factors of the bracket once, not once per arc.
        let lows: Vec<(f64, SwingEnd)> = prev_layer
            .iter()
            .map(|st| {
                let low = st.soc - arcs.ds;
                (low, phys.swing_end(low))
            })
            .collect();
        let layer = states
            .iter()
            .map(|&s| arcs.cheapest_into(prev_layer, &lows, (s, phys.swing_end(s))))
            .collect();
        layers.push(layer);
    }
    let mut at = cheapest_end(phys, v.initial_soc, layers.last()?)?;
    let mut out = vec![current[0]; n];
    for i in (0..n).rev() {
        let st = &layers[i][at];
        out[i] = GroupDecision {
            target_soc: st.soc,
            speed_mps: st.speed.clamp(v.speed_mps.min, v.speed_mps.max),
            c_rate: st.c_rate,
        };
        at = st.pred;
    }
    Some(out)
}

/// The index of the cheapest state of the last layer, counting what ending there costs:
/// the horizon repeats, so a plan that ends below S_0 rises back to it before the next
/// repeat (docs/model.md §3.1), priced here as one more event, so that the chain sees what
/// ending low costs.
fn cheapest_end(phys: &Physics, start: f64, last: &[State]) -> Option<usize> {
    let closing = |end: f64| {
        if end < start {
            phys.swing_coefficient(end, start) * (start - end)
        } else {
            0.0
        }
    };
    last.iter()
        .enumerate()
        .filter(|(_, st)| st.cost.is_finite())
        .min_by(|a, b| (a.1.cost + closing(a.1.soc)).total_cmp(&(b.1.cost + closing(b.1.soc))))
        .map(|(at, _)| at)
}

/// The arcs into group i's layer: what each arc (S̄_{i−1} → S̄_i) shares.
struct Arcs<'a> {
    phys: &'a Physics,
    /// The group's decision in the current plan (its speed and C-rate are the defaults).
    current: GroupDecision,
    /// ΔS_i.
    ds: f64,
    distance: f64,
    drive_lo: f64,
    drive_hi: f64,
    /// The current plan's drive time of the group.
    drive_now: f64,
    /// The time the group has before the next release, given the delay reaching it.
    window: f64,
    c_lo: f64,
    c_hi: f64,
    /// The C-rate factors of the bounds, computed once: the common case (a charge at the
    /// slowest C-rate that fits, or the fastest).
    factor_lo: f64,
    factor_hi: f64,
    /// The C-rate factor of the current plan's C-rate (the one just in time keeps on offer).
    factor_now: f64,
    whole: bool,
    /// When the group charges, and so the SOC it idles at (docs/model.md §2.1).
    timing: ChargeTiming,
    last: bool,
}

impl<'a> Arcs<'a> {
    fn new(
        req: &PlanRequest,
        phys: &'a Physics,
        sim: &Simulation,
        current: &[GroupDecision],
        i: usize,
    ) -> Self {
        let v = &req.vehicle;
        let e = &sim.schedule[i];
        let distance = req.task_groups[i].distance_m;
        let (c_lo, c_hi) = (v.c_rate.min, v.c_rate.max);
        Arcs {
            phys,
            current: current[i],
            ds: phys.delta_soc[i],
            distance,
            drive_lo: distance / v.speed_mps.max,
            drive_hi: distance / v.speed_mps.min,
            drive_now: e.drive_s,
            window: req.task_groups[i].window_s - e.delay_s,
            c_lo,
            c_hi,
            factor_lo: phys.c_rate_factor(c_lo),
            factor_hi: phys.c_rate_factor(c_hi),
            factor_now: phys.c_rate_factor(current[i].c_rate),
            whole: req.objective.calendar_aging == CalendarForm::WholeHorizon,
            timing: req.objective.charge_timing,
            last: i + 1 == current.len(),
        }
    }

    /// The state S̄_i = `s` reached by its cheapest arc from `prev_layer` (cost ∞ when
    /// none reaches it); `lows` are the SOCs each state of `prev_layer` drives down to,
    /// with their factors of the bracket, and `s` comes with its own.
    fn cheapest_into(
        &self,
        prev_layer: &[State],
        lows: &[(f64, SwingEnd)],
        (s, s_end): (f64, SwingEnd),
    ) -> State {
        let mut best = State {
            soc: s,
            cost: f64::INFINITY,
            pred: 0,
            c_rate: self.c_lo,
            speed: self.current.speed_mps,
        };
        for (j, (&State { soc: p, cost, .. }, &low)) in prev_layer.iter().zip(lows).enumerate() {
            if !cost.is_finite() {
                continue;
            }
            if let Some((total, c_rate, speed)) = self.arc((p, low), cost, (s, s_end)) {
                if total < best.cost {
                    best = State {
                        soc: s,
                        cost: total,
                        pred: j,
                        c_rate,
                        speed,
                    };
                }
            }
        }
        best
    }

    /// The cheapest way from S̄_{i−1} = `p`, reached at `cost`, to S̄_i = `s`: the cost
    /// of the chain so far, the C-rate and the speed, or `None` when `s` is below what
    /// the drive leaves. `low` is what the drive leaves, p − ΔS_i, with its factors of the
    /// bracket, as `s` comes with its own.
    fn arc(
        &self,
        (p, (low, low_end)): (f64, (f64, SwingEnd)),
        cost: f64,
        (s, s_end): (f64, SwingEnd),
    ) -> Option<(f64, f64, f64)> {
        let phys = self.phys;
        let q = s - low;
        if q < -1e-12 {
            return None;
        }
        let k = phys.swing_coefficient_of((low, low_end), (s, s_end));
        let window = self.window;
        let t_fast = 3600.0 * q / self.c_hi;
        let t_slow = 3600.0 * q / self.c_lo;
        // A charge time and its C-rate: at t_slow the rate is c^L, at t_fast c^U (so the
        // factors computed once serve), in between the rate that fills the time.
        let slow = (t_slow, Rate::Slowest);
        let fast = (t_fast, Rate::Fastest);
        // A charge of `time` held to [t_fast, t_slow], at `between` inside it. Tested in
        // this order, not clamped: q may be −1e-12 (no charge), t_fast > t_slow.
        let held = |time: f64, between: Rate| {
            if time <= t_fast {
                fast
            } else if time >= t_slow {
                slow
            } else {
                (time, between)
            }
        };
        let fill = |drive: f64| held(window - drive, Rate::Filling);
        // (drive, charge) candidates: the current drive with the charge filling the rest
        // of the window at the slowest C-rate that fits; the fastest drive, likewise; the
        // slowest charge with the drive filling the rest; the longest drive that leaves
        // room for the fastest charge, the charge filling the rest.
        let longest = (window - t_fast).clamp(self.drive_lo, self.drive_hi);
        let candidates = [
            (self.drive_now, fill(self.drive_now)),
            (self.drive_lo, fill(self.drive_lo)),
            ((window - t_slow).clamp(self.drive_lo, self.drive_hi), slow),
            (longest, fill(longest)),
        ];
        // Just in time an idle second is at the low SOC, so the slowest C-rate that fits
        // is no longer always best: keep the current one on offer too.
        let current_rate = (self.timing == ChargeTiming::JustInTime).then(|| {
            let keep = 3600.0 * q / self.current.c_rate;
            (self.drive_now, held(keep, Rate::Current))
        });
        let mut total = f64::INFINITY;
        let mut c_rate = self.current.c_rate;
        let mut speed = self.current.speed_mps;
        let charges = q > NO_CHARGE_SOC;
        // The candidates often coincide (with time to spare the slowest charge and the
        // longest drive are two of them twice): one met already costs what it cost then.
        let mut met = [(0.0, 0.0, Rate::Slowest); 5];
        let mut count = 0;
        for (drive, (charge_s, rate)) in candidates.into_iter().chain(current_rate) {
            // With nothing to charge the rate is moot: the candidates differ by the drive.
            let (charge_s, rate) = if charges {
                (charge_s, rate)
            } else {
                (0.0, Rate::Slowest)
            };
            if met[..count].contains(&(drive, charge_s, rate)) {
                continue;
            }
            met[count] = (drive, charge_s, rate);
            count += 1;
            let (c, factor) = if !charges {
                (self.current.c_rate, 0.0)
            } else {
                match rate {
                    Rate::Slowest => (self.c_lo, self.factor_lo),
                    Rate::Fastest => (self.c_hi, self.factor_hi),
                    Rate::Current => (self.current.c_rate, self.factor_now),
                    Rate::Filling => {
                        let c = (3600.0 * q / charge_s).clamp(self.c_lo, self.c_hi);
                        (c, phys.c_rate_factor(c))
                    }
                }
            };
            let fade = k * q * factor;
            let late = (drive + charge_s - window).max(0.0);
            let idle = (window - drive - charge_s).max(0.0);
            let idle_soc = self.timing.idle_soc(low, s);
            let calendar = if self.whole {
                phys.b_s * (drive * (p + low) / 2.0 + charge_s * (low + s) / 2.0 + idle * idle_soc)
                    + if self.last { phys.a_s * late } else { 0.0 }
            } else {
                (phys.a_s + phys.b_s * idle_soc) * idle
            };
            let here = cost + fade + calendar + phys.delay_ah_per_s * late;
            if here < total {
                total = here;
                c_rate = c;
                speed = self.distance / drive;
            }
        }
        Some((total, c_rate, speed))
    }
}

/// Which C-rate a charge time of an arc is charged at.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Rate {
    /// c^L: the time is the slowest charge's.
    Slowest,
    /// c^U: the time is the fastest charge's.
    Fastest,
    /// The current plan's C-rate, between the two.
    Current,
    /// The rate that fills the time, between the two.
    Filling,
}

/// A node of the chain: a target SOC, the cheapest cost of reaching it, its predecessor in
/// the previous layer, and the C-rate and speed of the group that ends there.
#[derive(Debug, Clone, Copy)]
struct State {
    soc: f64,
    cost: f64,
    pred: usize,
    c_rate: f64,
    speed: f64,
}
