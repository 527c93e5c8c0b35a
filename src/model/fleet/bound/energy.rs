//! The delay part of the fleet's lower bound with the fleet's energy and the chargers'
//! capacity (docs/fleet.md §6, "Lower bound"): a time-indexed relaxation of the drives
//! and the charges, whose Lagrangian is evaluated exactly at multipliers read from the
//! LP of its convex hull (column generation over the drives' starts). Any multipliers
//! give a bound; the LP only chooses good ones.
//!
//! The relaxation. Every group g is a job of p_g = min over its allowed robots of
//! d_g/v^U_k seconds (the first p_g seconds of its drive), released at r'_g = the later
//! of r_g and the earliest `available_from_s` of an allowed robot, that draws at least
//! ΔS⁻_g and at most ΔS⁺_g of SOC (the least and largest ΔS_g,k of an allowed robot).
//! Time is cut into slots [t_i, t_{i+1}), t_i = i·w, w = H/[`SLOTS_PER_HORIZON`], up to
//! t_T, then one slot [t_T, ∞). z_ij is the time chargers of class j charge in slot i,
//! at most Z_ij (their time free in it), adding at most ρ_j·z_ij of SOC (ρ_j the fastest
//! C-rate of the class for any robot, per second). Constraints, for every plan:
//! - robot time: in each bounded slot the jobs' time plus Σ_j z_ij is at most M_i, the
//!   time robots are available in it (a robot drives one group at a time and does not
//!   drive while it charges);
//! - energy: for every boundary t_b, the SOC of the jobs started before t_b is at most
//!   E_0 = Σ_k (S_0,k − S_min,k) plus the SOC charged before t_b (a robot starts a drive
//!   holding its ΔS above its reserve);
//! - headroom: the SOC charged before t_b is at most A = Σ_k (S_max,k − S_0,k) plus the
//!   SOC of the jobs started at or before t_b (no robot holds more than S_max);
//! - the end: the SOC charged in all is at least Σ_g ΔS⁻_g + Σ_k (S_end,k − S_0,k).
//!
//! The objective is Σ_g (s_g − r_g) plus the jobs' and the charges' time after H (a
//! robot's drives and charges after H lie within [H, H_k]: at most its overrun).

use std::time::{Duration, Instant};

use highs::{ColProblem, HighsModelStatus, Row, Sense};

use super::delay::Job;
use crate::model::fleet::request::FleetRequest;
use crate::model::fleet::robots::RobotCtx;

/// Slots of the horizon [0, H] (the drives' relaxation's, `delay.rs`).
pub const SLOTS_PER_HORIZON: usize = super::delay::SLOTS_PER_HORIZON;
/// Most rounds of column generation.
pub const MAX_ROUNDS: usize = 60;
/// Longest time the LP's rounds may take in a fleet's solve (`bound::lower_bound`).
pub const MAX_TIME: Duration = Duration::from_millis(50);
/// Above this many (job, bounded slot) pairs the LP is not built: at K = 50, N = 1 000
/// (164 000 of them) its first rounds took 94 ms and found nothing.
pub const MAX_JOB_SLOTS: usize = 60_000;

/// Chargers of one fastest rate: the SOC per second they add at most, and their free
/// time in each bounded slot.
struct Class {
    rate: f64,
    time: Vec<f64>,
}

/// The time-indexed relaxation.
struct Relaxation {
    jobs: Vec<Job>,
    width: f64,
    /// Bounded slots T; slot T is [t_T, ∞).
    slots: usize,
    /// Slots before H.
    before_h: usize,
    /// M_i.
    robot_time: Vec<f64>,
    classes: Vec<Class>,
    /// E_0.
    usable: f64,
    /// A.
    headroom: f64,
    /// The SOC the fleet must charge in all.
    need: f64,
    /// Σ_g (r'_g − r_g).
    shift: f64,
}

impl Relaxation {
    /// The relaxation of a normalised fleet request.
    fn new(req: &FleetRequest, ctxs: &[RobotCtx]) -> Self {
        let (jobs, shift) = super::delay::jobs(req, ctxs);
        let width = req.horizon_s / SLOTS_PER_HORIZON as f64;
        let mut classes: Vec<Class> = Vec::new();
        let fastest = (0..req.chargers.len())
            .flat_map(|j| ctxs.iter().filter_map(move |c| c.charger_rate[j]))
            .fold(0.0, f64::max)
            / 3600.0;
        let need: f64 = jobs.iter().map(|j| j.least_ds).sum::<f64>()
            + ctxs
                .iter()
                .map(|c| c.final_soc() - c.initial_soc())
                .sum::<f64>();
        let work: f64 = jobs.iter().map(|j| j.duration).sum();
        let longest = jobs.iter().map(|j| j.duration).fold(0.0, f64::max);
        let charging = if fastest > 0.0 {
            need.max(0.0) / fastest
        } else {
            0.0
        };
        let after = (((work + charging) / ctxs.len() as f64 + longest) / width).ceil() as usize + 1;
        let slots = SLOTS_PER_HORIZON + after.min(4 * SLOTS_PER_HORIZON);
        let free = |from: f64, i: usize| {
            let (a, b) = (i as f64 * width, (i + 1) as f64 * width);
            (b - a.max(from)).max(0.0)
        };
        let robot_time = (0..slots)
            .map(|i| ctxs.iter().map(|c| free(c.available_from_s, i)).sum())
            .collect();
        for (j, ch) in req.chargers.iter().enumerate() {
            let rate = ctxs
                .iter()
                .filter_map(|c| c.charger_rate[j])
                .fold(0.0, f64::max)
                / 3600.0;
            if rate <= 0.0 {
                continue;
            }
            let time: Vec<f64> = (0..slots).map(|i| free(ch.available_from_s, i)).collect();
            match classes.iter_mut().find(|c| c.rate == rate) {
                Some(c) => c.time.iter_mut().zip(&time).for_each(|(a, b)| *a += b),
                None => classes.push(Class { rate, time }),
            }
        }
        let sum = |f: &dyn Fn(&RobotCtx) -> f64| ctxs.iter().map(f).sum::<f64>();
        Self {
            jobs,
            width,
            slots,
            before_h: SLOTS_PER_HORIZON,
            robot_time,
            classes,
            usable: sum(&|c| c.initial_soc() - c.template.vehicle.reserve_soc),
            headroom: sum(&|c| c.template.vehicle.max_soc - c.initial_soc()),
            need,
            shift,
        }
    }

    /// t_b.
    fn boundary(&self, b: usize) -> f64 {
        b as f64 * self.width
    }

    /// The slot of a start s: the largest i ≤ T with t_i ≤ s.
    fn slot_of(&self, s: f64) -> usize {
        let mut i = ((s / self.width).floor().max(0.0) as usize).min(self.slots);
        while i > 0 && self.boundary(i) > s {
            i -= 1;
        }
        while i < self.slots && self.boundary(i + 1) <= s {
            i += 1;
        }
        i
    }

    /// The first boundary at or after s, at least 1 (T + 1 past t_T).
    fn first_at_or_after(&self, s: f64) -> usize {
        let i = self.slot_of(s);
        let b = if self.boundary(i) >= s { i } else { i + 1 };
        b.max(1)
    }

    /// The job's time in each bounded slot when it starts at s: (slot, time) pairs.
    fn occupancy(&self, j: &Job, s: f64) -> Vec<(usize, f64)> {
        let end = s + j.duration;
        let mut out = Vec::new();
        let mut i = self.slot_of(s);
        while i < self.slots && self.boundary(i) < end {
            let t = end.min(self.boundary(i + 1)) - s.max(self.boundary(i));
            if t > 0.0 {
                out.push((i, t));
            }
            i += 1;
        }
        out
    }

    /// Σ_g min h_g(s) is exact over these: r', every boundary at or after r' up to t_T
    /// (the jumps of the energy terms, where h is at most its one-sided limits), and
    /// every start whose end meets a boundary (h is linear between them; past t_T it
    /// grows).
    fn kinks(&self, j: &Job) -> Vec<f64> {
        let mut out = vec![j.release];
        let first = self.slot_of(j.release);
        for b in first..=self.slots {
            let t = self.boundary(b);
            if t > j.release {
                out.push(t);
            }
            let e = t - j.duration;
            if e > j.release {
                out.push(e);
            }
        }
        out
    }
}

/// Multipliers: π_i ≥ 0 of the robot time, ψ_b and χ_b (non-increasing, ≥ 0, b = 1..T,
/// ψ_{T+1} = χ_{T+1} = 0) the sums over b' ≥ b of the energy and headroom multipliers,
/// and τ ≥ 0 of the end, at most 1/ρ for every class.
struct Multipliers {
    pi: Vec<f64>,
    psi: Vec<f64>,
    chi: Vec<f64>,
    tau: f64,
}

impl Multipliers {
    fn zero(rel: &Relaxation) -> Self {
        Self {
            pi: vec![0.0; rel.slots],
            psi: vec![0.0; rel.slots + 2],
            chi: vec![0.0; rel.slots + 2],
            tau: 0.0,
        }
    }

    /// Makes any numbers valid multipliers: π ≥ 0, ψ and χ non-increasing from 0 at
    /// T + 1 (each the largest of itself and the next), τ in [0, 1/ρ_max].
    fn valid(rel: &Relaxation, pi: Vec<f64>, psi: Vec<f64>, chi: Vec<f64>, tau: f64) -> Self {
        let mono = |mut v: Vec<f64>| {
            v[rel.slots + 1] = 0.0;
            for b in (1..=rel.slots).rev() {
                v[b] = v[b].max(v[b + 1]).max(0.0);
            }
            v[0] = v[1];
            v
        };
        let fastest = rel.classes.iter().map(|c| c.rate).fold(0.0, f64::max);
        let top = if fastest > 0.0 { 1.0 / fastest } else { 0.0 };
        Self {
            pi: pi.into_iter().map(|p| p.max(0.0)).collect(),
            psi: mono(psi),
            chi: mono(chi),
            tau: tau.clamp(0.0, top),
        }
    }
}

/// The Lagrangian at fixed multipliers: the rate each second of the jobs costs.
struct Priced<'a> {
    rel: &'a Relaxation,
    m: &'a Multipliers,
    /// ∫_0^{t_i} of π plus 1 after H, i = 0..=T.
    cumulative: Vec<f64>,
}

impl<'a> Priced<'a> {
    fn new(rel: &'a Relaxation, m: &'a Multipliers) -> Self {
        let mut cumulative = Vec::with_capacity(rel.slots + 1);
        cumulative.push(0.0);
        for i in 0..rel.slots {
            cumulative.push(cumulative[i] + rel.width * m.pi[i] + rel.width * overrun(rel, i));
        }
        Self { rel, m, cumulative }
    }

    /// ∫_0^t of the rate (1 per second past t_T).
    fn integral(&self, t: f64) -> f64 {
        let i = self.rel.slot_of(t);
        let r = if i < self.rel.slots {
            self.m.pi[i] + overrun(self.rel, i)
        } else {
            1.0
        };
        self.cumulative[i] + r * (t - self.rel.boundary(i))
    }

    /// h_g(s): its delay past r', its priced time, and the energy terms.
    fn cost(&self, j: &Job, s: f64) -> f64 {
        let e = (self.rel.slot_of(s) + 1).min(self.rel.slots + 1);
        let u = self.rel.first_at_or_after(s).min(self.rel.slots + 1);
        s - j.release + self.integral(s + j.duration) - self.integral(s)
            + j.least_ds * self.m.psi[e]
            - j.most_ds * self.m.chi[u]
    }

    /// The least h_g and its start.
    fn cheapest(&self, j: &Job) -> (f64, f64) {
        self.rel
            .kinks(j)
            .into_iter()
            .map(|s| (self.cost(j, s), s))
            .fold((f64::INFINITY, 0.0), |a, b| if b.0 < a.0 { b } else { a })
    }

    /// The charges' part: Σ_ij Z_ij·min(0, q_ij).
    fn charges(&self) -> f64 {
        let (rel, m) = (self.rel, self.m);
        (0..rel.slots)
            .map(|i| {
                rel.classes
                    .iter()
                    .map(|c| {
                        let q = overrun(rel, i) + m.pi[i]
                            - c.rate * (m.psi[i + 1] - m.chi[i + 1] + m.tau);
                        c.time[i] * q.min(0.0)
                    })
                    .sum::<f64>()
            })
            .sum()
    }

    /// The Lagrangian's value and each job's cheapest (h, start).
    fn value(&self) -> (f64, Vec<(f64, f64)>) {
        let (rel, m) = (self.rel, self.m);
        let best: Vec<(f64, f64)> = rel.jobs.iter().map(|j| self.cheapest(j)).collect();
        let fixed = rel.shift
            - m.pi
                .iter()
                .zip(&rel.robot_time)
                .map(|(p, t)| p * t)
                .sum::<f64>()
            - rel.usable * m.psi[1]
            - rel.headroom * m.chi[1]
            + m.tau * rel.need;
        (
            fixed + best.iter().map(|b| b.0).sum::<f64>() + self.charges(),
            best,
        )
    }
}

/// 1 per second in the slots after H.
fn overrun(rel: &Relaxation, i: usize) -> f64 {
    if i >= rel.before_h {
        1.0
    } else {
        0.0
    }
}

/// The LP of the relaxation's convex hull over the columns found so far. Its rows, in
/// the order they are added (the order of its duals): one per job (its starts' weights
/// sum to 1), the robot time of each bounded slot, the energy and the headroom of each
/// boundary as flows (W_b − W_{b−1} = the SOC started in slot b − 1 less the SOC
/// charged in it, W_b ≤ E_0; V_b alike, ≤ A), and the end.
struct Master {
    model: Option<highs::Model>,
    conv: Vec<Row>,
    robot: Vec<Row>,
    energy: Vec<Row>,
    head: Vec<Row>,
}

impl Master {
    fn new(rel: &Relaxation) -> Option<Self> {
        let mut pb = ColProblem::default();
        let conv: Vec<Row> = rel.jobs.iter().map(|_| pb.add_row(1.0..=1.0)).collect();
        let robot: Vec<Row> = rel.robot_time.iter().map(|&m| pb.add_row(..=m)).collect();
        // Row b − 1 holds W_b − W_{b−1} − (starts' SOC in slot b − 1) + ρ·z_{b−1} = 0.
        let energy: Vec<Row> = (0..rel.slots).map(|_| pb.add_row(0.0..=0.0)).collect();
        let head: Vec<Row> = (0..rel.slots).map(|_| pb.add_row(0.0..=0.0)).collect();
        let end = pb.add_row(rel.need..);
        for b in 0..rel.slots {
            let mut w = vec![(energy[b], 1.0)];
            let mut v = vec![(head[b], 1.0)];
            if b + 1 < rel.slots {
                w.push((energy[b + 1], -1.0));
                v.push((head[b + 1], -1.0));
            }
            pb.add_column(0.0, ..=rel.usable, w);
            pb.add_column(0.0, ..=rel.headroom, v);
        }
        for c in &rel.classes {
            for i in 0..rel.slots {
                let f = vec![
                    (robot[i], 1.0),
                    (energy[i], c.rate),
                    (head[i], -c.rate),
                    (end, c.rate),
                ];
                pb.add_column(overrun(rel, i), 0.0..=c.time[i], f);
            }
            pb.add_column(1.0, 0.0.., vec![(end, c.rate)]);
        }
        let mut model = pb.try_optimise(Sense::Minimise).ok()?;
        model.make_quiet();
        model.try_set_option("threads", 1).ok()?;
        model.try_set_option("parallel", "off").ok()?;
        let mut master = Self {
            model: Some(model),
            conv,
            robot,
            energy,
            head,
        };
        // Each job at r' and at t_T (past every bounded slot): the LP is feasible.
        for (g, j) in rel.jobs.iter().enumerate() {
            master.add(rel, g, j.release)?;
            master.add(rel, g, rel.boundary(rel.slots))?;
        }
        Some(master)
    }

    /// Adds the column of job g started at s.
    fn add(&mut self, rel: &Relaxation, g: usize, s: f64) -> Option<()> {
        let j = &rel.jobs[g];
        let after_h = (s + j.duration - rel.boundary(rel.before_h).max(s)).max(0.0);
        let mut f: Vec<(Row, f64)> = vec![(self.conv[g], 1.0)];
        for (i, t) in rel.occupancy(j, s) {
            f.push((self.robot[i], t));
        }
        let e = rel.slot_of(s);
        if e < rel.slots {
            f.push((self.energy[e], -j.least_ds));
        }
        let u = rel.first_at_or_after(s);
        if u <= rel.slots {
            f.push((self.head[u - 1], j.most_ds));
        }
        let model = self.model.as_mut()?;
        model
            .try_add_column(s - j.release + after_h, 0.0.., f)
            .ok()
            .map(|_| ())
    }

    /// Solves, and reads the duals as multipliers, or `None` when HiGHS fails.
    fn solve(&mut self, rel: &Relaxation, until: Instant) -> Option<(Multipliers, Vec<f64>)> {
        let mut model = self.model.take()?;
        let left = until
            .saturating_duration_since(Instant::now())
            .as_secs_f64();
        let _ = model.try_set_option("time_limit", left.max(1e-3));
        let solved = model.try_solve().ok()?;
        // Any multipliers give a bound, so a solve cut by the time limit is read too.
        let ok = matches!(
            solved.status(),
            HighsModelStatus::Optimal | HighsModelStatus::ReachedTimeLimit
        );
        let sol = solved.get_solution();
        // The rows in the order they were added: conv, robot, energy, head, end.
        let y = sol.dual_rows();
        let (n, t) = (rel.jobs.len(), rel.slots);
        let alpha: Vec<f64> = y[..n].to_vec();
        let pi = y[n..n + t].iter().map(|d| -d).collect();
        let lift = |from: usize| {
            let mut v = vec![0.0];
            v.extend_from_slice(&y[from..from + t]);
            v.push(0.0);
            v
        };
        let m = Multipliers::valid(rel, pi, lift(n + t), lift(n + 2 * t), y[n + 3 * t]);
        self.model = Some(solved.into());
        ok.then_some((m, alpha))
    }
}

/// A proven lower bound of Σ_g delay_g + Σ_k overrun_k, in s, over every feasible
/// fleet plan: the best Lagrangian value met. The rounds stop at `until`, after
/// [`MAX_ROUNDS`], when no column prices out, or when the bound reaches `target_s`;
/// with more than [`MAX_JOB_SLOTS`] none is made.
pub fn least_delay_s(req: &FleetRequest, ctxs: &[RobotCtx], target_s: f64, until: Instant) -> f64 {
    let rel = Relaxation::new(req, ctxs);
    if rel.jobs.is_empty() || rel.jobs.len() * rel.slots > MAX_JOB_SLOTS {
        return 0.0;
    }
    let zero = Multipliers::zero(&rel);
    let mut best = Priced::new(&rel, &zero).value().0.max(0.0);
    if Instant::now() >= until {
        return best;
    }
    let Some(mut master) = Master::new(&rel) else {
        return best;
    };
    for _ in 0..MAX_ROUNDS {
        if best >= target_s || Instant::now() >= until {
            break;
        }
        let Some((m, alpha)) = master.solve(&rel, until) else {
            break;
        };
        let (value, cheapest) = Priced::new(&rel, &m).value();
        best = best.max(value);
        let mut added = false;
        for (g, &(h, s)) in cheapest.iter().enumerate() {
            if h - alpha[g] < -1e-7 * (1.0 + h.abs()) {
                if master.add(&rel, g, s).is_none() {
                    return best;
                }
                added = true;
            }
        }
        if !added {
            break;
        }
    }
    best
}
