//! Brute-force cross-check of the planning MILP (docs/model.md §8), independent of `model::milp`.
//!
//! On seeded random small instances shaped like `examples/paper-5.json`:
//!
//! - **paper mode** (N = 1–5, plus the paper-5 scenario): an exhaustive search over (v, c) on
//!   an 81 × 81 grid, refined by nested golden-section searches (the objective is convex in
//!   1/v, 1/c), at the lowest feasible S̄ = S_min + max ΔS_i, each point evaluated by this
//!   file's own exact evaluator (docs/model.md §2 timeline, §4 objective); higher S̄ are checked
//!   to be no better;
//! - **per-group mode** (N ≤ 3): for each target-SOC vector S̄ of a grid, refined by pattern
//!   searches from every discrete local minimum of the grid, an LP (good_lp + HiGHS, written
//!   here) over the drive, charge, delay and idle times.
//!   With S̄ fixed every q_i is fixed, the products S̄_i·(time) are linear, and so is the SOC
//!   path: its rainflow cycles (docs/model.md §3.1, counted here by the four-point rule, not
//!   the engine's stack) cost C_rf at 1 C, and the charge term C_rf·F̄ is
//!   (C_rf/Q)·Σ_i q_i·e^{β(c_i−1)}, the perspective of ψ(c) = c·e^{β(c−1)} in each
//!   (q_i, t_ci), represented by 200 tangent cuts. When delay is
//!   cheaper than idling at a lower SOC (λ/3600 ≤ b_s·(S_max − S_min), docs/model.md §4), the
//!   no-late-idling complementarity is not automatic; the fixed-S̄ problem is then the minimum
//!   of one LP per complementarity pattern (each group either on time or without idle).
//!   Every LP's decisions are simulated exactly and must reproduce its value; the plan must
//!   also be no better than the LP at its own S̄ (a lower bound for any plan with that S̄).
//!
//! The plan's exact objective must be ≥ the brute force (up to numerical tolerance) and within
//! 1 % of it in paper mode and 2 % in per-group mode, for both calendar forms and both charge
//! timings (`objective.charge_timing`, docs/model.md §2.1: the just-in-time families are the
//! after-tasks instances with each idle at L_i). A just-in-time plan must also be no higher than
//! the same request's after-tasks plan (within the same "below the brute force" tolerance). The evaluator's
//! physics is derived here from docs/model.md's formulas and defaults, and is checked against the
//! engine's coefficients and against the engine's `simulate` + `exact_objective`.
//!
//! 2 × 13 paper-mode and 2 × 12 per-group instances run by default (about 15 s in release on
//! 2 busy cores, ~18 000 LPs); `AMR_BF_INSTANCES=100` runs 100 per family. Three idle_only
//! instances that once broke the 2 % bar are kept as a regression test:
//! `per_group_idle_only_zero_idle_rectangle_bias`.

use std::time::Instant;

use amr_planner::model::degradation::Physics;
use amr_planner::model::simulate::{exact_objective, simulate, GroupDecision};
use amr_planner::model::{
    solve, solve_with, ChargeForm, ChargeTiming, MilpOptions, PlanRequest, PlanResult, SolverStatus,
};
use good_lp::solvers::highs::highs;
use good_lp::{variable, Expression, ProblemVariables, Solution, SolverModel, Variable};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

use crate::rainflow::closed_rainflow;

// ---------------------------------------------------------------------------------------------
// docs/model.md §1 and §3 defaults, restated here so that the brute force does not read them from
// the engine.

/// R in J/(mol K).
const GAS_CONSTANT: f64 = 8.314;
/// T_ref in K.
const T_REF_K: f64 = 298.15;
/// C_nom in Ah.
const CAPACITY_AH: f64 = 100.0;
/// V_nom in V.
const VOLTAGE_V: f64 = 48.0;
/// e in kWh/km (= Wh/m).
const ENERGY_WH_PER_M: f64 = 0.1;
/// [v^L, v^U] in m/s.
const SPEED: (f64, f64) = (0.5, 2.0);
/// [c^L, c^U] in 1/h.
const C_RATE: (f64, f64) = (0.5, 2.0);
/// S_min and S_max.
const RESERVE_SOC: f64 = 0.2;
const MAX_SOC: f64 = 1.0;
/// Default S_0 (per-group mode).
const INITIAL_SOC: f64 = 0.8;
/// Lam & Bauer k1..k4, Ea (J/mol), and Wang's B_c (J/mol per C).
const K_CYCLE: [f64; 4] = [-4.092e-4, -2.167, 1.408e-5, 6.130];
const EA_CYCLE: f64 = 78_060.0;
const B_C: f64 = 370.3;
/// Calendar k_A, k_B (1/s), E_A, E_B (J/mol), α.
const K_A: f64 = 1.84e-9;
const K_B: f64 = 6.13e-10;
const E_A: f64 = 50_000.0;
const E_B: f64 = 50_000.0;
const ALPHA: f64 = 30.0;

/// Tangent cuts of the per-group LP's charge term.
const LP_CUTS: usize = 200;
/// The LP objective is handed to HiGHS in µAh, so that its tolerances are far below the
/// objective's size (a few 10 mAh).
const LP_SCALE: f64 = 1e6;

/// Acceptance bars of the issue.
const PAPER_BAR: f64 = 1.01;
const PER_GROUP_BAR: f64 = 1.02;

/// Float tolerances: the evaluator against the engine (same formulas, other arithmetic).
const EVAL_REL: f64 = 1e-9;
const EVAL_ABS: f64 = 1e-12;
/// "Never below the brute force": paper mode refines (v, c) to ~1e-13 of their ranges.
const PAPER_BELOW_REL: f64 = 1e-9;
/// Per-group mode refines S̄ to steps of 1e-8 and solves LPs with HiGHS's tolerances (the
/// cut gap bound is added to it). The absolute part covers instances whose optimum costs
/// nothing, where the last 1e-8 step leaves a few seconds' worth of idle (~1e-11 Ah).
const PER_GROUP_BELOW_REL: f64 = 1e-6;
const PER_GROUP_BELOW_ABS: f64 = 1e-10;
/// LP value against the exact simulation of its decisions (beyond the cut gap bound).
const LP_REL: f64 = 1e-8;

// ---------------------------------------------------------------------------------------------
// Instances.

/// One instance: the request for the engine and everything the brute force needs.
struct Instance {
    /// Human-readable description.
    name: String,
    /// The normalised request handed to the engine.
    req: PlanRequest,
    per_group: bool,
    whole_horizon: bool,
    /// `objective.charge_timing` is `just_in_time`: each idle is at L_i (docs/model.md §2.1).
    jit: bool,
    /// d_i in m and ξ_i in s.
    distance_m: Vec<f64>,
    window_s: Vec<f64>,
    /// ΔS_i = k_v·d_i.
    delta_soc: Vec<f64>,
    /// C_nom times the Arrhenius factor of cycling: K = this · bracket(μ, σ) (docs/model.md §3.1).
    cycle_scale: f64,
    /// S_0 and S_end (per-group mode).
    s0: f64,
    s_end: f64,
    /// a_s, b_s in Ah/s; β per C; λ/3600 in Ah/s.
    a_s: f64,
    b_s: f64,
    beta: f64,
    delay_per_s: f64,
}

impl Instance {
    fn n(&self) -> usize {
        self.distance_m.len()
    }

    fn horizon_s(&self) -> f64 {
        self.window_s.iter().sum()
    }

    /// Delay is cheaper than idling at a lower SOC: complementarity must be imposed (docs/model.md §4).
    fn cheap_delay(&self) -> bool {
        self.delay_per_s <= self.b_s * (MAX_SOC - RESERVE_SOC)
    }

    /// lo_i of S̄_i in per-group mode (docs/model.md §4).
    fn soc_lo(&self, i: usize) -> f64 {
        if i + 1 < self.n() {
            RESERVE_SOC + self.delta_soc[i + 1]
        } else {
            RESERVE_SOC.max(self.s_end)
        }
    }

    /// The charge coefficient of a charge from `low` up to `high` at its own swing and level
    /// (docs/model.md §4, the revised charge term), in Ah per unit SOC at 1 C.
    fn k(&self, low: f64, high: f64) -> f64 {
        self.cycle_scale * bracket((low + high) / 2.0, (high - low).max(0.0) / 2.0)
    }

    /// The cycling fade at 1 C, in Ah, of the SOC path S_0, L_1, S̄_1, … counted by rainflow
    /// for a repeating horizon (docs/model.md §3.1): Σ over cycles of K(lo, hi)·(hi − lo).
    fn path_cost(&self, path: &[f64]) -> f64 {
        closed_rainflow(path)
            .iter()
            .map(|&(lo, hi)| self.k(lo, hi) * (hi - lo))
            .sum()
    }

    /// The SOC path of a target-SOC vector from S_0 (per-group mode): S_0, L_1, S̄_1, ….
    fn path_at(&self, soc: &[f64]) -> Vec<f64> {
        let mut path = vec![self.s0];
        let mut prev = self.s0;
        for (i, &s) in soc.iter().enumerate() {
            let low = prev - self.delta_soc[i];
            path.extend([low, s.max(low)]);
            prev = s.max(low);
        }
        path
    }

    /// The charge coefficient of every group at a fixed target-SOC vector (per-group mode,
    /// from S_0): with S̄ fixed the path and its cycles are fixed, and the charge term is
    /// (C_rf/Q)·Σ_i q_i·e^{β(c_i−1)} (F̄ weighs each C-rate factor by its q), so every
    /// charge has the coefficient C_rf/Q.
    fn k_at(&self, soc: &[f64]) -> Vec<f64> {
        let q_total: f64 = charges(self, soc)
            .map(|q| q.iter().filter(|&&q| q > NO_CHARGE_SOC).sum())
            .unwrap_or(0.0);
        let per_unit = if q_total > 0.0 {
            self.path_cost(&self.path_at(soc)) / q_total
        } else {
            0.0
        };
        vec![per_unit; soc.len()]
    }

    /// The lowest feasible S̄ of paper mode.
    fn paper_soc(&self) -> f64 {
        RESERVE_SOC + self.delta_soc.iter().cloned().fold(0.0, f64::max)
    }
}

fn arrhenius(activation: f64, t_k: f64) -> f64 {
    (-(activation / GAS_CONSTANT) * (1.0 / t_k - 1.0 / T_REF_K)).exp()
}

/// Lam & Bauer bracket (docs/model.md §3.1), clipped at 0.
fn bracket(mean_soc: f64, half_swing: f64) -> f64 {
    let [k1, k2, k3, k4] = K_CYCLE;
    (k1 * half_swing * (k2 * mean_soc).exp() + k3 * (k4 * half_swing).exp()).max(0.0)
}

/// Everything random about an instance.
struct Params {
    name: String,
    per_group: bool,
    whole_horizon: bool,
    distance_m: Vec<f64>,
    window_s: Vec<f64>,
    /// None: the default λ (not sent).
    delay_weight_ah_per_h: Option<f64>,
    temperature_c: f64,
    capacity_fade_ah: f64,
    initial_soc: Option<f64>,
    final_soc: Option<f64>,
}

fn build(p: Params) -> Instance {
    let groups: Vec<_> = p
        .distance_m
        .iter()
        .zip(&p.window_s)
        .map(|(d, w)| json!({"distance_m": d, "window_s": w}))
        .collect();
    let mut vehicle = json!({
        "temperature_c": p.temperature_c,
        "capacity_fade_ah": p.capacity_fade_ah,
    });
    if let Some(s0) = p.initial_soc {
        vehicle["initial_soc"] = json!(s0);
    }
    if let Some(se) = p.final_soc {
        vehicle["final_soc"] = json!(se);
    }
    // The plain optimum of one horizon's objective, which the brute force searches for
    // (docs/model.md §3.5: with the guard off).
    let mut objective = json!({
        "calendar_aging": if p.whole_horizon { "whole_horizon" } else { "idle_only" },
        "aim": "horizon",
        "baseline_guard": false,
    });
    if let Some(l) = p.delay_weight_ah_per_h {
        objective["delay_weight_ah_per_h"] = json!(l);
    }
    let body = json!({
        "label": p.name,
        "decisions": if p.per_group { "per_group" } else { "paper" },
        "vehicle": vehicle,
        "task_groups": groups,
        "objective": objective,
    });
    let req: PlanRequest = serde_json::from_value(body).expect("request deserialises");
    let req = req
        .normalized()
        .unwrap_or_else(|e| panic!("{}: request rejected: {e:?}", p.name));

    // Physics from docs/model.md §1, §3.2, §4.
    let t_k = p.temperature_c + 273.15;
    let k_v = ENERGY_WH_PER_M / (CAPACITY_AH * VOLTAGE_V);
    let delta_soc: Vec<f64> = p.distance_m.iter().map(|d| k_v * d).collect();
    let cycle_scale = CAPACITY_AH * arrhenius(EA_CYCLE, t_k);
    let fade = (1.0 + p.capacity_fade_ah / CAPACITY_AH).powf(-ALPHA);
    let s0 = p.initial_soc.unwrap_or(INITIAL_SOC);
    Instance {
        name: p.name,
        req,
        per_group: p.per_group,
        whole_horizon: p.whole_horizon,
        jit: false,
        distance_m: p.distance_m,
        window_s: p.window_s,
        delta_soc,
        cycle_scale,
        s0,
        s_end: p.final_soc.unwrap_or(s0),
        a_s: CAPACITY_AH * K_B * arrhenius(E_B, t_k) * fade,
        b_s: CAPACITY_AH * K_A * arrhenius(E_A, t_k) * fade,
        beta: B_C / (GAS_CONSTANT * t_k),
        delay_per_s: p.delay_weight_ah_per_h.unwrap_or(0.1) / 3600.0,
    }
}

/// The same instance with `objective.charge_timing` = `just_in_time` (docs/model.md §2.1)
/// when `jit`, else the instance as it is.
fn timed(mut inst: Instance, jit: bool) -> Instance {
    if jit {
        inst.req.objective.charge_timing = ChargeTiming::JustInTime;
        inst.name = format!("{} just_in_time", inst.name);
        inst.jit = true;
    }
    inst
}

/// A just-in-time plan is never above the same request's `after_tasks` plan: for the same
/// decisions it never costs more (L_i ≤ S̄_i, docs/model.md §2.1), so a plan as good as the
/// after_tasks one exists. `plan_exact` is the JIT plan's exact objective; the after_tasks
/// plan is solved with `opts`. The tolerance is the brute force's own (`below_rel`, `abs`).
fn check_not_above_after_tasks(
    inst: &Instance,
    plan_exact: f64,
    opts: &MilpOptions,
    (below_rel, abs): (f64, f64),
    failures: &mut Vec<String>,
) {
    let mut req = inst.req.clone();
    req.objective.charge_timing = ChargeTiming::AfterTasks;
    match solve_with(&req, opts) {
        Ok(after) => {
            let bar = after.objective.total_ah * (1.0 + below_rel) + abs;
            if plan_exact > bar {
                failures.push(format!(
                    "{}: just-in-time plan {plan_exact:.12e} is above the after_tasks plan {:.12e}",
                    inst.name, after.objective.total_ah
                ));
            }
        }
        Err(e) => failures.push(format!("{}: after_tasks solve failed: {e}", inst.name)),
    }
}

fn log_uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    (rng.random_range(lo.ln()..hi.ln())).exp()
}

/// b_s·(S_max − S_min) expressed as a delay weight in Ah/h, at (T, Q_0).
fn complementarity_threshold_ah_per_h(temperature_c: f64, capacity_fade_ah: f64) -> f64 {
    let t_k = temperature_c + 273.15;
    let fade = (1.0 + capacity_fade_ah / CAPACITY_AH).powf(-ALPHA);
    3600.0 * CAPACITY_AH * K_A * arrhenius(E_A, t_k) * fade * (MAX_SOC - RESERVE_SOC)
}

/// Instance number `idx` of a family. Four kinds, by idx % 4:
/// 0 relaxed (d 3–19 km, ξ 2–4 h, default λ); 1 tight windows (d 12–19 km, ξ 2–3 h, so that
/// long groups are late even at full speed); 2 tight windows with cheap delay; 3 relaxed
/// windows, another temperature and fade so far, λ 0.01–1 Ah/h.
/// Per-group kinds 1 and 3 also draw S_0 and S_end.
fn random_instance(family: u64, idx: u64, per_group: bool, whole_horizon: bool) -> Instance {
    let mut rng = ChaCha8Rng::seed_from_u64(family * 1000 + idx);
    let kind = idx % 4;
    let n = if per_group {
        1 + (idx / 4) as usize % 3
    } else {
        1 + (idx % 5) as usize
    };
    let tight = kind == 1 || kind == 2;
    let (d_lo, d_hi, w_lo, w_hi) = if tight {
        (12_000.0, 19_000.0, 7_200.0, 10_800.0)
    } else {
        (3_000.0, 19_000.0, 7_200.0, 14_400.0)
    };
    let distance_m: Vec<f64> = (0..n)
        .map(|_| (rng.random_range(d_lo..d_hi) / 10.0_f64).round() * 10.0)
        .collect();
    let window_s: Vec<f64> = (0..n)
        .map(|_| (rng.random_range(w_lo..w_hi) / 60.0_f64).round() * 60.0)
        .collect();
    let (temperature_c, capacity_fade_ah) = if kind == 3 {
        (rng.random_range(5.0..40.0), rng.random_range(0.0..5.0))
    } else {
        (25.0, 0.0)
    };
    let threshold = complementarity_threshold_ah_per_h(temperature_c, capacity_fade_ah);
    let delay_weight_ah_per_h = match kind {
        0 | 1 => None,
        2 if per_group && n == 3 => Some(log_uniform(&mut rng, 1.5 * threshold, 1e-2)),
        2 if per_group => Some(log_uniform(&mut rng, 1e-5, 0.9 * threshold)),
        2 => Some(log_uniform(&mut rng, 1e-5, 1e-2)),
        _ => Some(log_uniform(&mut rng, 1e-2, 1.0)),
    };
    let k_v = ENERGY_WH_PER_M / (CAPACITY_AH * VOLTAGE_V);
    let (initial_soc, final_soc) = if per_group && (kind == 1 || kind == 3) {
        let lo = RESERVE_SOC + k_v * distance_m[0];
        (
            Some(rng.random_range(lo..MAX_SOC)),
            Some(rng.random_range(RESERVE_SOC..0.9)),
        )
    } else {
        (None, None)
    };
    let name = format!(
        "{}-{}-{idx:02} kind {kind} N={n} λ={} T={temperature_c:.1} Q0={capacity_fade_ah:.2}{}",
        if per_group { "per_group" } else { "paper" },
        if whole_horizon { "whole" } else { "idle" },
        delay_weight_ah_per_h.map_or("0.1 (default)".to_string(), |l| format!("{l:.3e}")),
        match (initial_soc, final_soc) {
            (Some(a), Some(b)) => format!(" S0={a:.3} Send={b:.3}"),
            _ => String::new(),
        }
    );
    build(Params {
        name,
        per_group,
        whole_horizon,
        distance_m,
        window_s,
        delay_weight_ah_per_h,
        temperature_c,
        capacity_fade_ah,
        initial_soc,
        final_soc,
    })
}

// ---------------------------------------------------------------------------------------------
// The exact evaluator (docs/model.md §2 timeline, §4 objective with exact products).

/// Decisions of one group.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Dec {
    /// S̄_i.
    soc: f64,
    /// v_i in m/s.
    speed: f64,
    /// c_i in 1/h.
    c_rate: f64,
}

/// The objective's parts, in Ah, and the feasibility of the decisions.
#[derive(Debug, Clone, Copy)]
struct Eval {
    charge: f64,
    calendar: f64,
    delay: f64,
    total: f64,
    feasible: bool,
}

/// A charge below this SOC is numerical noise and takes no time: the engine's convention
/// (`simulate::NO_CHARGE_SOC`), which docs/model.md leaves open. The brute force's pattern search
/// lands on such charges (q_i = 0 is a kink of the objective).
const NO_CHARGE_SOC: f64 = 1e-9;

fn evaluate(inst: &Instance, s0: f64, decs: &[Dec]) -> Eval {
    const FEAS: f64 = 1e-9;
    let mut feasible = true;
    let mut prev = s0;
    let mut late = 0.0; // Δt_i
    let mut soc_integral = 0.0;
    let mut idle_calendar = 0.0;
    let mut delay_sum = 0.0; // Σ_{i=2}^{N+1} Δt_i
                             // The SOC path for the rainflow count, and Σ q_i and Σ q_i·F(c_i) for F̄ (§3.1).
    let mut path = vec![s0];
    let (mut charged, mut weighted) = (0.0, 0.0);
    for (i, d) in decs.iter().enumerate() {
        let drive = inst.distance_m[i] / d.speed;
        let low = prev - inst.delta_soc[i];
        let q = d.soc - low;
        feasible &= low >= RESERVE_SOC - FEAS && d.soc <= MAX_SOC + FEAS && q >= -FEAS;
        feasible &= d.speed >= SPEED.0 * (1.0 - FEAS) && d.speed <= SPEED.1 * (1.0 + FEAS);
        path.extend([low, d.soc.max(low)]);
        let charge_s = if q > NO_CHARGE_SOC {
            feasible &= d.c_rate >= C_RATE.0 * (1.0 - FEAS) && d.c_rate <= C_RATE.1 * (1.0 + FEAS);
            charged += q;
            weighted += q * (inst.beta * (d.c_rate - 1.0)).exp();
            3600.0 * q / d.c_rate
        } else {
            0.0
        };
        let busy = late + drive + charge_s;
        let idle = (inst.window_s[i] - busy).max(0.0);
        late = (busy - inst.window_s[i]).max(0.0);
        let idle_soc = if inst.jit { low } else { d.soc };
        soc_integral +=
            drive * (prev + low) / 2.0 + charge_s * (low + d.soc) / 2.0 + idle * idle_soc;
        idle_calendar += (inst.a_s + inst.b_s * idle_soc) * idle;
        delay_sum += late;
        prev = d.soc;
    }
    if inst.per_group {
        feasible &= prev >= inst.s_end - FEAS;
    }
    let f_bar = if charged > 0.0 {
        weighted / charged
    } else {
        1.0
    };
    let charge = inst.path_cost(&path) * f_bar;
    let calendar = if inst.whole_horizon {
        inst.a_s * (inst.horizon_s() + late) + inst.b_s * soc_integral
    } else {
        idle_calendar
    };
    let delay = inst.delay_per_s * delay_sum;
    Eval {
        charge,
        calendar,
        delay,
        total: charge + calendar + delay,
        feasible,
    }
}

/// The engine's simulation and exact objective of the same decisions (docs/model.md §5).
fn engine_exact(inst: &Instance, s0: f64, decs: &[Dec]) -> f64 {
    let phys = Physics::new(&inst.req);
    let gd: Vec<GroupDecision> = decs
        .iter()
        .map(|d| GroupDecision {
            target_soc: d.soc,
            speed_mps: d.speed,
            c_rate: d.c_rate,
        })
        .collect();
    let sim = simulate(&inst.req, &phys, s0, &gd);
    exact_objective(&inst.req, &phys, &sim).total_ah
}

fn close(a: f64, b: f64, rel: f64, abs: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()) + abs
}

/// The plan's decisions and S̄_0, read from its schedule.
fn plan_decisions(inst: &Instance, plan: &PlanResult) -> (f64, Vec<Dec>) {
    let decs = plan
        .schedule
        .iter()
        .map(|e| Dec {
            soc: e.soc_after_charge,
            speed: e.speed_mps,
            c_rate: e.c_rate.unwrap_or(C_RATE.0),
        })
        .collect();
    let s0 = if inst.per_group {
        inst.s0
    } else {
        plan.decisions.target_soc.expect("paper mode reports S̄")
    };
    (s0, decs)
}

/// Checks that don't depend on the brute force: the engine's coefficients are docs/model.md's, and
/// this file's evaluator reproduces the plan's exact objective. Returns the plan's exact value.
fn check_plan(inst: &Instance, plan: &PlanResult, failures: &mut Vec<String>) -> f64 {
    let co = &plan.coefficients;
    // K_i at the swing and level of each of the plan's charge events.
    let k_plan: Vec<f64> = plan
        .schedule
        .iter()
        .map(|e| inst.k(e.soc_after_tasks, e.soc_after_charge))
        .collect();
    let coeff_ok = close(co.calendar_ah_per_h / 3600.0, inst.a_s, 1e-12, 0.0)
        && close(co.calendar_ah_per_soc_h / 3600.0, inst.b_s, 1e-12, 0.0)
        && close(co.c_rate_stress_per_c, inst.beta, 1e-12, 0.0)
        && close(co.delay_ah_per_h / 3600.0, inst.delay_per_s, 1e-12, 0.0)
        && co.charge_ah_per_soc.len() == inst.n()
        && co
            .charge_ah_per_soc
            .iter()
            .zip(&k_plan)
            .all(|(a, b)| close(*a, *b, 1e-12, 0.0));
    if !coeff_ok {
        failures.push(format!(
            "{}: engine coefficients {co:?} differ from docs/model.md's: a_s={} b_s={} β={} K={:?}",
            inst.name,
            inst.a_s * 3600.0,
            inst.b_s * 3600.0,
            inst.beta,
            k_plan
        ));
    }
    if plan.solver.status != SolverStatus::Optimal {
        failures.push(format!(
            "{}: solver status {:?}",
            inst.name, plan.solver.status
        ));
    }
    let (s0, decs) = plan_decisions(inst, plan);
    let mine = evaluate(inst, s0, &decs);
    if !mine.feasible {
        failures.push(format!("{}: plan {decs:?} is infeasible", inst.name));
    }
    let total = plan.objective.total_ah;
    if !close(mine.total, total, EVAL_REL, EVAL_ABS)
        || !close(mine.charge, plan.objective.charge_ah, EVAL_REL, EVAL_ABS)
        || !close(
            mine.calendar,
            plan.objective.calendar_ah,
            EVAL_REL,
            EVAL_ABS,
        )
        || !close(mine.delay, plan.objective.delay_ah, EVAL_REL, EVAL_ABS)
    {
        failures.push(format!(
            "{}: engine's exact objective {:?} != this evaluator's {mine:?}",
            inst.name, plan.objective
        ));
    }
    total
}

// ---------------------------------------------------------------------------------------------
// Paper mode: exhaustive search over (v, c) at a fixed S̄.

/// Golden-section search for the minimum of `f` over [a, b], to a bracket of `tol`; the ends
/// are evaluated too, since optima often sit on a bound. Exact for convex (and unimodal) `f`.
fn golden(a0: f64, b0: f64, tol: f64, f: impl Fn(f64) -> f64) -> (f64, f64) {
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = (a0, b0);
    let (mut x1, mut x2) = (b - g * (b - a), a + g * (b - a));
    let (mut f1, mut f2) = (f(x1), f(x2));
    while b - a > tol {
        if f1 <= f2 {
            b = x2;
            (x2, f2) = (x1, f1);
            x1 = b - g * (b - a);
            f1 = f(x1);
        } else {
            a = x1;
            (x1, f1) = (x2, f2);
            x2 = a + g * (b - a);
            f2 = f(x2);
        }
    }
    [(f1, x1), (f2, x2), (f(a0), a0), (f(b0), b0)]
        .into_iter()
        .min_by(|p, q| p.0.total_cmp(&q.0))
        .expect("four candidates")
}

/// Minimum of the exact objective over (v, c) at S̄ = `soc`, starting from S_0 = S̄.
///
/// First an exhaustive 81 × 81 grid over (v, c), bounds included. Then the refinement: with
/// S̄ fixed, q_i = ΔS_i, and in the paces p = 1/v, r = 1/c the drive and charge times are
/// linear, every Δt_i (the max{} recursion of affine maps) is convex, Σ t_wi = H + Δt_{N+1} −
/// Σ (t_i + t_ci), ∫SOC dt = S̄·H_tot − Σ ΔS_i (t_i + t_ci)/2 and the charge term is A·e^{β(1/r − 1)}:
/// the objective is convex in (p, r) in both calendar forms, and so is its minimum over p as a
/// function of r. Nested golden-section searches (r outside, p inside) therefore find the
/// minimum; the test asserts that they do not do worse than the grid.
///
/// Just in time (docs/model.md §2.1) the idle after group i is at S̄ − ΔS_i, so Σ_i ΔS_i·t_wi
/// enters with weights that differ by group and no longer telescopes: with delays the
/// objective need not be convex. There the grid's discrete local minima (the best 8) are
/// refined too, each by the same nested searches within one grid step around it, and the
/// result is the best of the global search, the local ones and the grid.
fn paper_search(inst: &Instance, soc: f64) -> (f64, Dec, f64) {
    let n = inst.n();
    let value = |v: f64, c: f64| {
        let d = Dec {
            soc,
            speed: v,
            c_rate: c,
        };
        let e = evaluate(inst, soc, &vec![d; n]);
        assert!(e.feasible, "{}: paper point {d:?} infeasible", inst.name);
        e.total
    };
    const G: usize = 81;
    let axis = |lo: f64, hi: f64, k: usize| {
        if k + 1 == G {
            hi
        } else {
            lo + (hi - lo) * k as f64 / (G - 1) as f64
        }
    };
    let mut grid_best = (f64::INFINITY, SPEED.1, C_RATE.1);
    let mut grid = vec![[0.0; G]; G];
    for (a, row) in grid.iter_mut().enumerate() {
        for (b, cell) in row.iter_mut().enumerate() {
            let (v, c) = (axis(SPEED.0, SPEED.1, a), axis(C_RATE.0, C_RATE.1, b));
            let f = value(v, c);
            *cell = f;
            if f < grid_best.0 {
                grid_best = (f, v, c);
            }
        }
    }
    // Nested golden-section searches over the box [p_lo, p_hi] × [r_lo, r_hi] of paces.
    let search = |(p_lo, p_hi): (f64, f64), (r_lo, r_hi): (f64, f64)| {
        let best_pace = |r: f64| {
            golden(p_lo, p_hi, 1e-13 * (p_hi - p_lo), |p| {
                value(1.0 / p, 1.0 / r)
            })
        };
        let (f, r) = golden(r_lo, r_hi, 1e-13 * (r_hi - r_lo), |r| best_pace(r).0);
        let (_, p) = best_pace(r);
        (f, 1.0 / p, 1.0 / r)
    };
    let mut best = search(
        (1.0 / SPEED.1, 1.0 / SPEED.0),
        (1.0 / C_RATE.1, 1.0 / C_RATE.0),
    );
    if inst.jit {
        let mut minima: Vec<(f64, usize, usize)> = Vec::new();
        for a in 0..G {
            for b in 0..G {
                let neighbours = (a.saturating_sub(1)..=(a + 1).min(G - 1))
                    .flat_map(|x| (b.saturating_sub(1)..=(b + 1).min(G - 1)).map(move |y| (x, y)));
                if neighbours
                    .into_iter()
                    .all(|(x, y)| grid[x][y] >= grid[a][b])
                {
                    minima.push((grid[a][b], a, b));
                }
            }
        }
        minima.sort_by(|x, y| x.0.total_cmp(&y.0));
        for &(_, a, b) in minima.iter().take(8) {
            let span = |lo: f64, hi: f64, k: usize| {
                let (x, y) = (
                    axis(lo, hi, k.saturating_sub(1)),
                    axis(lo, hi, (k + 1).min(G - 1)),
                );
                (1.0 / y, 1.0 / x)
            };
            let local = search(span(SPEED.0, SPEED.1, a), span(C_RATE.0, C_RATE.1, b));
            if local.0 < best.0 {
                best = local;
            }
        }
        if grid_best.0 < best.0 {
            best = grid_best;
        }
    }
    let refined = Dec {
        soc,
        speed: best.1,
        c_rate: best.2,
    };
    (best.0, refined, grid_best.0)
}

/// plan/BF, with objectives below 1e-10 Ah counted as 1e-10 Ah (an instance can cost nothing:
/// no charge needed, no idle, no delay).
fn ratio(plan: f64, bf: f64) -> f64 {
    plan.max(PER_GROUP_BELOW_ABS) / bf.max(PER_GROUP_BELOW_ABS)
}

/// Number of instances per family: 50, or `AMR_BF_INSTANCES` for a longer or shorter run.
fn instances() -> u64 {
    std::env::var("AMR_BF_INSTANCES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(50)
}

/// The engine's options for the per-group runs: the defaults, or the charge-term form named
/// by `AMR_BF_CHARGE_FORM` (`reserve`, `reference`, `swing`; unset: the default, `Auto`) to
/// compare formulations.
fn charge_options() -> MilpOptions {
    let charge = match std::env::var("AMR_BF_CHARGE_FORM").as_deref() {
        Ok("reserve") => ChargeForm::Reserve,
        Ok("reference") => ChargeForm::Reference,
        Ok("swing") => ChargeForm::Swing,
        Err(_) => ChargeForm::Auto,
        Ok(other) => panic!("AMR_BF_CHARGE_FORM={other}: use reserve, reference or swing"),
    };
    MilpOptions {
        charge,
        ..MilpOptions::default()
    }
}

/// Worst plan/brute-force ratio of a family, for the summary.
#[derive(Default)]
struct Worst {
    ratio: f64,
    name: String,
}

impl Worst {
    fn update(&mut self, ratio: f64, name: &str) {
        if ratio > self.ratio {
            self.ratio = ratio;
            self.name = name.to_string();
        }
    }
}

/// The case study `examples/paper-5.json` (docs/model.md §8: S̄ = 0.59).
fn paper_five(whole_horizon: bool) -> Instance {
    build(Params {
        name: format!(
            "paper-5 scenario, {}",
            if whole_horizon { "whole" } else { "idle" }
        ),
        per_group: false,
        whole_horizon,
        distance_m: vec![9000.0, 14000.0, 18720.0, 11000.0, 7000.0],
        window_s: vec![10800.0, 14400.0, 14400.0, 10800.0, 7200.0],
        delay_weight_ah_per_h: None,
        temperature_c: 25.0,
        capacity_fade_ah: 0.0,
        initial_soc: None,
        final_soc: None,
    })
}

fn run_paper(family: u64, whole_horizon: bool, jit: bool, count: u64) {
    let started = Instant::now();
    let mut failures = Vec::new();
    let mut worst = Worst::default();
    let mut min_ratio = f64::INFINITY;
    let cases = std::iter::once(paper_five(whole_horizon))
        .chain((0..count).map(|idx| random_instance(family, idx, false, whole_horizon)))
        .map(|inst| timed(inst, jit));
    let count = count + 1;
    for inst in cases {
        let t = Instant::now();
        let plan = match solve(&inst.req) {
            Ok(p) => p,
            Err(e) => {
                failures.push(format!("{}: solve failed: {e}", inst.name));
                continue;
            }
        };
        let milp_ms = t.elapsed().as_secs_f64() * 1e3;
        let plan_exact = check_plan(&inst, &plan, &mut failures);

        let s_lo = inst.paper_soc();
        let (bf, best, grid_bf) = paper_search(&inst, s_lo);
        if bf > grid_bf * (1.0 + 1e-12) {
            failures.push(format!(
                "{}: the golden-section refinement {bf} is worse than the grid {grid_bf}: the objective is not convex in (1/v, 1/c)?",
                inst.name
            ));
        }
        // The brute force's optimum, through the engine's simulation too.
        let engine_bf = engine_exact(&inst, s_lo, &vec![best; inst.n()]);
        if !close(engine_bf, bf, EVAL_REL, EVAL_ABS) {
            failures.push(format!(
                "{}: at the brute-force optimum {best:?} the engine's exact objective is {engine_bf}, this evaluator's {bf}",
                inst.name
            ));
        }
        // docs/model.md §8: S̄ only raises the cost, so the lowest S̄ is optimal.
        for k in 1..=4 {
            let s = s_lo + (MAX_SOC - s_lo) * k as f64 / 4.0;
            let (f, _, _) = paper_search(&inst, s);
            if f < bf * (1.0 - PAPER_BELOW_REL) {
                failures.push(format!(
                    "{}: S̄ = {s} gives {f} < {bf} at the lowest S̄ {s_lo}",
                    inst.name
                ));
            }
        }
        let ratio = ratio(plan_exact, bf);
        worst.update(ratio, &inst.name);
        min_ratio = min_ratio.min(ratio);
        let d = &plan.decisions;
        println!(
            "{}: plan S̄={:.6} v={:.6} c={:.6} exact={:.9e} (MILP {:.9e}, {:.0} ms) | BF S̄={s_lo:.6} v={:.6} c={:.6} {bf:.9e} | ratio {ratio:.6} delay {:.1} s",
            inst.name,
            d.target_soc.unwrap_or(f64::NAN),
            d.speed_mps.unwrap_or(f64::NAN),
            d.c_rate.unwrap_or(f64::NAN),
            plan_exact,
            plan.solver.objective_ah,
            milp_ms,
            best.speed,
            best.c_rate,
            plan.estimate.total_delay_s,
        );
        if plan_exact < bf * (1.0 - PAPER_BELOW_REL) - EVAL_ABS {
            failures.push(format!(
                "{}: plan exact {plan_exact} is below the brute force {bf} (ratio {ratio})",
                inst.name
            ));
        }
        if plan_exact > PAPER_BAR * bf {
            failures.push(format!(
                "{}: plan exact {plan_exact} > {PAPER_BAR}·BF {bf} (ratio {ratio})",
                inst.name
            ));
        }
        if jit {
            let tol = (PAPER_BELOW_REL, EVAL_ABS);
            check_not_above_after_tasks(
                &inst,
                plan_exact,
                &MilpOptions::default(),
                tol,
                &mut failures,
            );
        }
    }
    println!(
        "paper mode, {}{}: {count} instances, plan/BF in [{min_ratio:.6}, {:.6}] (worst: {}), {:.1} s",
        if whole_horizon { "whole_horizon" } else { "idle_only" },
        if jit { ", just_in_time" } else { "" },
        worst.ratio,
        worst.name,
        started.elapsed().as_secs_f64()
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn paper_mode_matches_exhaustive_search_whole_horizon() {
    run_paper(1, true, false, instances());
}

#[test]
fn paper_mode_matches_exhaustive_search_idle_only() {
    run_paper(2, false, false, instances());
}

#[test]
fn paper_mode_matches_exhaustive_search_whole_horizon_just_in_time() {
    run_paper(1, true, true, instances());
}

#[test]
fn paper_mode_matches_exhaustive_search_idle_only_just_in_time() {
    run_paper(2, false, true, instances());
}

// ---------------------------------------------------------------------------------------------
// Per-group mode: an LP for each fixed target-SOC vector.

/// ψ(c) = c·e^{β(c−1)} and ψ'(c).
fn psi(beta: f64, c: f64) -> (f64, f64) {
    let e = (beta * (c - 1.0)).exp();
    (c * e, e * (1.0 + beta * c))
}

fn cut_points() -> Vec<f64> {
    (0..LP_CUTS)
        .map(|k| C_RATE.0 + (C_RATE.1 - C_RATE.0) * k as f64 / (LP_CUTS - 1) as f64)
        .collect()
}

/// Largest under-estimate of the charge term by the cuts, per unit of K_i·q_i. The cut at c_k
/// is K·(q/c)·[ψ(c_k) + ψ'(c_k)(c − c_k)] and η = K·(q/c)·ψ(c); for a convex f between tangents
/// at a < b the gap is at most (b − a)(f'(b) − f'(a))/4, and q/c ≤ q/c^L.
fn cut_gap(beta: f64) -> f64 {
    let c = cut_points();
    c.windows(2)
        .map(|w| (w[1] - w[0]) * (psi(beta, w[1]).1 - psi(beta, w[0]).1) / 4.0)
        .fold(0.0, f64::max)
        / C_RATE.0
}

/// An LP solution at a fixed S̄: its value, its decisions and their exact value.
#[derive(Debug, Clone)]
struct LpPoint {
    soc: Vec<f64>,
    lp_value: f64,
    exact: f64,
    /// Bound on the cuts' under-estimate at this S̄: the exact fixed-S̄ optimum is at least
    /// `exact − cut_gap`.
    cut_gap: f64,
    /// The smallest LP value over the complementarity patterns: a lower bound on every plan
    /// with this S̄ (the cuts under-estimate the charge term).
    lower_bound: f64,
    decs: Vec<Dec>,
}

/// The charged amounts q_i at a fixed S̄, or None when some q_i < 0 (not reachable).
fn charges(inst: &Instance, soc: &[f64]) -> Option<Vec<f64>> {
    let mut prev = inst.s0;
    let mut q = Vec::with_capacity(soc.len());
    for (i, &s) in soc.iter().enumerate() {
        let qi = s - (prev - inst.delta_soc[i]);
        if qi < -1e-12 {
            return None;
        }
        q.push(qi.max(0.0));
        prev = s;
    }
    Some(q)
}

/// The LP at fixed S̄ (docs/model.md §2, §4 with S̄ fixed). `pattern`, when given, imposes
/// complementarity: bit i set means group i+1 starts on time (Δt_{i+1} = 0), clear means no
/// idle after group i (t_wi = 0). Returns the LP value and its decisions; None when a pattern
/// is infeasible (a group cannot be on time).
fn solve_lp(
    inst: &Instance,
    soc: &[f64],
    q: &[f64],
    pattern: Option<u32>,
) -> Option<(f64, Vec<Dec>)> {
    let n = inst.n();
    let mut vars = ProblemVariables::new();
    let drive: Vec<Variable> = (0..n)
        .map(|i| {
            vars.add(
                variable()
                    .min(inst.distance_m[i] / SPEED.1)
                    .max(inst.distance_m[i] / SPEED.0),
            )
        })
        .collect();
    // c^L·t_c ≤ 3600 q ≤ c^U·t_c as bounds, since q is fixed.
    let charge: Vec<Option<Variable>> = q
        .iter()
        .map(|&qi| {
            (qi > 0.0).then(|| {
                vars.add(
                    variable()
                        .min(3600.0 * qi / C_RATE.1)
                        .max(3600.0 * qi / C_RATE.0),
                )
            })
        })
        .collect();
    // With S̄ fixed the SOC path and its rainflow cycles are fixed: every charge's
    // coefficient is the constant C_rf/Q.
    let k_charge = inst.k_at(soc);
    let on_time = |i: usize| pattern.map(|p| p & (1 << i) != 0);
    // late[i] is Δt_{i+1} of docs/model.md (1-based): the delay group i causes to the next group,
    // and late[N−1] is the overrun past the horizon.
    let late: Vec<Variable> = (0..n)
        .map(|i| match on_time(i) {
            Some(true) => vars.add(variable().min(0.0).max(0.0)),
            _ => vars.add(variable().min(0.0)),
        })
        .collect();
    let idle: Vec<Variable> = (0..n)
        .map(|i| match on_time(i) {
            Some(false) => vars.add(variable().min(0.0).max(0.0)),
            _ => vars.add(variable().min(0.0)),
        })
        .collect();
    let eta: Vec<Option<Variable>> = (0..n)
        .map(|i| (q[i] > 0.0 && k_charge[i] > 0.0).then(|| vars.add(variable().min(0.0))))
        .collect();

    let charge_expr =
        |i: usize| -> Expression { charge[i].map_or(Expression::from(0.0), Expression::from) };
    let mut objective = Expression::from(0.0);
    let mut soc_integral = Expression::from(0.0);
    let mut prev = inst.s0;
    for i in 0..n {
        if let Some(e) = eta[i] {
            // η_i is in µAh (see the cuts).
            objective += e / LP_SCALE;
        }
        objective += inst.delay_per_s * late[i];
        let low = prev - inst.delta_soc[i];
        let idle_soc = if inst.jit { low } else { soc[i] };
        // ∫SOC dt of group i: linear drive and charge segments, flat idle.
        soc_integral += ((prev + low) / 2.0) * drive[i]
            + ((low + soc[i]) / 2.0) * charge_expr(i)
            + idle_soc * idle[i];
        if !inst.whole_horizon {
            objective += (inst.a_s + inst.b_s * idle_soc) * idle[i];
        }
        prev = soc[i];
    }
    if inst.whole_horizon {
        objective += inst.a_s * (inst.horizon_s() + late[n - 1]) + inst.b_s * soc_integral;
    }
    // One thread, as the engine sets it (HiGHS refuses a change once its scheduler runs);
    // presolve off, which makes these small LPs about 6× faster.
    let mut problem = vars
        .minimise(LP_SCALE * objective)
        .using(highs)
        .set_threads(1)
        .set_parallel(good_lp::solvers::highs::HighsParallelType::Off)
        .set_presolve(good_lp::solvers::highs::HighsPresolveType::Off);
    problem.set_verbose(false);
    // Balance Δt_{i+1} − t_wi = Δt_i + t_i + t_ci − ξ_i (paper eqs. 9–10 without the max).
    for i in 0..n {
        let before: Expression = if i == 0 {
            Expression::from(0.0)
        } else {
            late[i - 1].into()
        };
        problem.add_constraint(
            (late[i] - idle[i]).eq(before + drive[i] + charge_expr(i) - inst.window_s[i]),
        );
    }
    // η_i ≥ K_i·[ψ'(c_k)·q_i + (ψ(c_k) − c_k ψ'(c_k))·t_ci/3600] (perspective of ψ), in µAh:
    // in Ah these rows would be of the size of HiGHS's primal feasibility tolerance.
    for c in cut_points() {
        let (f, df) = psi(inst.beta, c);
        for i in 0..n {
            if let (Some(e), Some(tc)) = (eta[i], charge[i]) {
                let k = LP_SCALE * k_charge[i];
                problem.add_constraint(
                    (Expression::from(e)).geq(k * df * q[i] + (k * (f - c * df) / 3600.0) * tc),
                );
            }
        }
    }
    let sol = match problem.solve() {
        Ok(sol) => sol,
        Err(good_lp::ResolutionError::Infeasible) if pattern.is_some() => return None,
        Err(e) => panic!("{}: LP at S̄ = {soc:?} failed: {e}", inst.name),
    };
    let mut value = 0.0;
    for i in 0..n {
        if let Some(e) = eta[i] {
            value += sol.value(e) / LP_SCALE;
        }
        value += inst.delay_per_s * sol.value(late[i]);
    }
    let mut integral = 0.0;
    let mut prev = inst.s0;
    for i in 0..n {
        let low = prev - inst.delta_soc[i];
        let idle_soc = if inst.jit { low } else { soc[i] };
        let tc = charge[i].map_or(0.0, |v| sol.value(v));
        integral += (prev + low) / 2.0 * sol.value(drive[i])
            + (low + soc[i]) / 2.0 * tc
            + idle_soc * sol.value(idle[i]);
        if !inst.whole_horizon {
            value += (inst.a_s + inst.b_s * idle_soc) * sol.value(idle[i]);
        }
        prev = soc[i];
    }
    if inst.whole_horizon {
        value += inst.a_s * (inst.horizon_s() + sol.value(late[n - 1])) + inst.b_s * integral;
    }
    let decs = (0..n)
        .map(|i| {
            let t = sol.value(drive[i]);
            let c_rate = match charge[i] {
                Some(tc) => (3600.0 * q[i] / sol.value(tc)).clamp(C_RATE.0, C_RATE.1),
                None => C_RATE.0,
            };
            Dec {
                soc: soc[i],
                speed: (inst.distance_m[i] / t).clamp(SPEED.0, SPEED.1),
                c_rate,
            }
        })
        .collect();
    Some((value, decs))
}

/// Counts LPs and holds the cut-gap bound of an instance.
struct LpOracle<'a> {
    inst: &'a Instance,
    gap_per_soc: f64,
    lps: usize,
}

impl<'a> LpOracle<'a> {
    fn new(inst: &'a Instance) -> Self {
        Self {
            inst,
            gap_per_soc: cut_gap(inst.beta),
            lps: 0,
        }
    }

    /// The best LP solution at S̄ (the minimum over complementarity patterns when delay is
    /// cheap), with the sanity check that the exact simulation of its decisions gives the LP
    /// value. None when S̄ is not reachable (some q_i < 0).
    fn at(&mut self, soc: &[f64]) -> Option<LpPoint> {
        let inst = self.inst;
        let q = charges(inst, soc)?;
        let patterns: Vec<Option<u32>> = if inst.cheap_delay() {
            (0..1u32 << inst.n()).map(Some).collect()
        } else {
            vec![None]
        };
        let gap: f64 = q
            .iter()
            .zip(&inst.k_at(soc))
            .map(|(q, k)| q * k * self.gap_per_soc)
            .sum();
        let mut best: Option<LpPoint> = None;
        let mut lower_bound = f64::INFINITY;
        for p in patterns {
            self.lps += 1;
            let Some((lp_value, decs)) = solve_lp(inst, soc, &q, p) else {
                continue;
            };
            lower_bound = lower_bound.min(lp_value);
            let e = evaluate(inst, inst.s0, &decs);
            assert!(
                e.feasible,
                "{}: LP decisions {decs:?} at S̄ = {soc:?} infeasible",
                inst.name
            );
            // The exact value of the LP's decisions is the LP value, up to the cut gap (the
            // cuts under-estimate) and the LP's tolerances.
            let tol = gap + LP_REL * lp_value.abs() + EVAL_ABS;
            assert!(
                e.total >= lp_value - LP_REL * lp_value.abs() - EVAL_ABS
                    && e.total <= lp_value + tol,
                "{}: LP at S̄ = {soc:?} (pattern {p:?}) has value {lp_value:.12e} but its decisions {decs:?} simulate to {:.12e} (cut gap bound {gap:.3e})",
                inst.name,
                e.total
            );
            if best.as_ref().is_none_or(|b| e.total < b.exact) {
                best = Some(LpPoint {
                    soc: soc.to_vec(),
                    lp_value,
                    exact: e.total,
                    cut_gap: gap,
                    lower_bound: f64::NAN,
                    decs,
                });
            }
        }
        best.map(|b| LpPoint { lower_bound, ..b })
    }
}

/// Grid points per S̄_i axis, bounds included.
fn grid_points(n: usize) -> usize {
    match n {
        1 => 41,
        2 => 21,
        _ => 9,
    }
}

/// Pattern search over S̄ from `start`, polling all 3^N − 1 directions with one step for all
/// axes, so that the diagonals keep the charges q_{i+1} = S̄_{i+1} − S̄_i + ΔS_{i+1} fixed
/// (ridges of the value function, such as q_i = 0 or a window becoming tight, run along them),
/// halving the step until it is below `min_step`.
fn pattern_search(oracle: &mut LpOracle, start: LpPoint, step0: f64, min_step: f64) -> LpPoint {
    let inst = oracle.inst;
    let n = inst.n();
    let lo: Vec<f64> = (0..n).map(|i| inst.soc_lo(i)).collect();
    let mut best = start;
    let mut step = step0;
    while step > min_step {
        let mut improved: Option<LpPoint> = None;
        for d in directions(n) {
            let y: Vec<f64> = (0..n)
                .map(|i| (best.soc[i] + d[i] as f64 * step).clamp(lo[i], MAX_SOC))
                .collect();
            if y == best.soc {
                continue;
            }
            if let Some(p) = oracle.at(&y) {
                let target = improved.as_ref().map_or(best.exact, |b| b.exact);
                if p.exact < target - 1e-15 * target.abs() {
                    improved = Some(p);
                }
            }
        }
        match improved {
            Some(p) => best = p,
            None => step *= 0.5,
        }
    }
    best
}

/// {−1, 0, 1}^N without 0.
fn directions(n: usize) -> Vec<Vec<i32>> {
    (0..3usize.pow(n as u32))
        .map(|mut k| {
            (0..n)
                .map(|_| {
                    let d = (k % 3) as i32 - 1;
                    k /= 3;
                    d
                })
                .collect::<Vec<i32>>()
        })
        .filter(|d| d.iter().any(|&x| x != 0))
        .collect()
}

/// The per-group brute force. A grid over S̄ (bounds included); every discrete local minimum
/// of the grid (no better grid neighbour, diagonals included; the best 8) is refined by a
/// pattern search to a step of 1e-4, and the best 3 of those further to 1e-8. The value
/// function is not convex in S̄ (idle_only rewards filling idle time with charge), hence the
/// many starts.
fn per_group_search(oracle: &mut LpOracle) -> LpPoint {
    let inst = oracle.inst;
    let n = inst.n();
    assert!(n <= 3, "the per-group brute force is for N ≤ 3");
    let g = grid_points(n);
    let axes: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            let lo = inst.soc_lo(i);
            (0..g)
                .map(|j| {
                    if j + 1 == g {
                        MAX_SOC
                    } else {
                        lo + (MAX_SOC - lo) * j as f64 / (g - 1) as f64
                    }
                })
                .collect()
        })
        .collect();
    let index = |k: usize| -> Vec<usize> {
        let mut r = k;
        (0..n)
            .map(|_| {
                let j = r % g;
                r /= g;
                j
            })
            .collect()
    };
    let points: Vec<Option<LpPoint>> = (0..g.pow(n as u32))
        .map(|k| {
            let soc: Vec<f64> = index(k)
                .iter()
                .enumerate()
                .map(|(i, &j)| axes[i][j])
                .collect();
            oracle.at(&soc)
        })
        .collect();
    let mut minima: Vec<LpPoint> = Vec::new();
    for (k, p) in points.iter().enumerate() {
        let Some(p) = p else { continue };
        let ix = index(k);
        let is_min = directions(n).iter().all(|d| {
            let mut kk = 0;
            let mut mul = 1;
            for i in 0..n {
                let j = ix[i] as i64 + d[i] as i64;
                if j < 0 || j >= g as i64 {
                    return true;
                }
                kk += j as usize * mul;
                mul *= g;
            }
            points[kk].as_ref().is_none_or(|q| q.exact >= p.exact)
        });
        if is_min {
            minima.push(p.clone());
        }
    }
    assert!(!minima.is_empty(), "{}: no reachable grid point", inst.name);
    minima.sort_by(|a, b| a.exact.total_cmp(&b.exact));
    let step0 = (0..n)
        .map(|i| (MAX_SOC - inst.soc_lo(i)) / (g - 1) as f64 / 2.0)
        .fold(0.0, f64::max);
    let mut coarse: Vec<LpPoint> = minima
        .into_iter()
        .take(8)
        .map(|p| pattern_search(oracle, p, step0, 1e-4))
        .collect();
    coarse.sort_by(|a, b| a.exact.total_cmp(&b.exact));
    coarse
        .into_iter()
        .take(3)
        .map(|p| pattern_search(oracle, p, 1e-4, 1e-8))
        .min_by(|a, b| a.exact.total_cmp(&b.exact))
        .expect("at least one start")
}

fn run_per_group(
    family: u64,
    whole_horizon: bool,
    jit: bool,
    cases: impl IntoIterator<Item = u64>,
) {
    let started = Instant::now();
    let mut failures = Vec::new();
    let mut worst = Worst::default();
    let mut min_ratio = f64::INFINITY;
    let mut total_lps = 0;
    let mut count = 0;
    for idx in cases {
        count += 1;
        let inst = timed(random_instance(family, idx, true, whole_horizon), jit);
        if let Some(dir) = std::env::var_os("DBG_DUMP") {
            std::fs::write(
                std::path::Path::new(&dir).join(format!("{}.json", inst.name)),
                serde_json::to_string_pretty(&inst.req).unwrap(),
            )
            .unwrap();
        }
        let t = Instant::now();
        let plan = match solve_with(&inst.req, &charge_options()) {
            Ok(p) => p,
            Err(e) => {
                failures.push(format!("{}: solve failed: {e}", inst.name));
                continue;
            }
        };
        let milp_ms = t.elapsed().as_secs_f64() * 1e3;
        let plan_exact = check_plan(&inst, &plan, &mut failures);

        let t = Instant::now();
        let mut oracle = LpOracle::new(&inst);
        let bf = per_group_search(&mut oracle);
        let engine_bf = engine_exact(&inst, inst.s0, &bf.decs);
        if !close(engine_bf, bf.exact, EVAL_REL, EVAL_ABS) {
            failures.push(format!(
                "{}: at the brute-force optimum {:?} the engine's exact objective is {engine_bf}, this evaluator's {}",
                inst.name, bf.decs, bf.exact
            ));
        }
        // The LP at the plan's own S̄ bounds what its other decisions can reach.
        let (_, plan_decs) = plan_decisions(&inst, &plan);
        let plan_soc: Vec<f64> = plan_decs.iter().map(|d| d.soc).collect();
        let at_plan = oracle.at(&plan_soc);
        let bf_ms = t.elapsed().as_secs_f64() * 1e3;
        total_lps += oracle.lps;

        let ratio = ratio(plan_exact, bf.exact);
        worst.update(ratio, &inst.name);
        min_ratio = min_ratio.min(ratio);
        println!(
            "{}: plan S̄={:?} exact={plan_exact:.9e} (MILP {:.9e}, {milp_ms:.0} ms, {} binaries) | BF S̄={:?} {:.9e} (LP {:.9e}; {} LPs, {bf_ms:.0} ms) | LP at plan S̄ {:.9e} | ratio {ratio:.6} delay {:.1} s",
            inst.name,
            plan_soc.iter().map(|s| format!("{s:.5}")).collect::<Vec<_>>(),
            plan.solver.objective_ah,
            plan.solver.binaries,
            bf.soc.iter().map(|s| format!("{s:.5}")).collect::<Vec<_>>(),
            bf.exact,
            bf.lp_value,
            oracle.lps,
            at_plan.as_ref().map_or(f64::NAN, |p| p.lower_bound),
            plan.estimate.total_delay_s,
        );
        let below_tol = PER_GROUP_BELOW_REL * bf.exact.abs() + bf.cut_gap + PER_GROUP_BELOW_ABS;
        if plan_exact < bf.exact - below_tol {
            failures.push(format!(
                "{}: plan exact {plan_exact} is below the brute force {} (ratio {ratio})",
                inst.name, bf.exact
            ));
        }
        if plan_exact > PER_GROUP_BAR * bf.exact {
            failures.push(format!(
                "{}: plan exact {plan_exact} > {PER_GROUP_BAR}·BF {} (ratio {ratio})",
                inst.name, bf.exact
            ));
        }
        match at_plan {
            Some(p) => {
                if plan_exact < p.lower_bound - (LP_REL * p.lower_bound.abs() + EVAL_ABS) {
                    failures.push(format!(
                        "{}: plan exact {plan_exact} is below the LP {} at its own S̄ {plan_soc:?}",
                        inst.name, p.lower_bound
                    ));
                }
            }
            None => failures.push(format!(
                "{}: the plan's S̄ {plan_soc:?} is not reachable",
                inst.name
            )),
        }
        if jit {
            let tol = (PER_GROUP_BELOW_REL, PER_GROUP_BELOW_ABS);
            check_not_above_after_tasks(&inst, plan_exact, &charge_options(), tol, &mut failures);
        }
    }
    println!(
        "per-group mode, {}{}: {count} instances, plan/BF in [{min_ratio:.6}, {:.6}] (worst: {}), {total_lps} LPs, {:.1} s",
        if whole_horizon { "whole_horizon" } else { "idle_only" },
        if jit { ", just_in_time" } else { "" },
        worst.ratio,
        worst.name,
        started.elapsed().as_secs_f64()
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn per_group_mode_matches_fixed_soc_lps_whole_horizon() {
    run_per_group(3, true, false, 0..instances());
}

#[test]
fn per_group_mode_matches_fixed_soc_lps_idle_only() {
    run_per_group(4, false, false, 0..instances());
}

#[test]
fn per_group_mode_matches_fixed_soc_lps_whole_horizon_just_in_time() {
    run_per_group(3, true, true, 0..instances());
}

#[test]
fn per_group_mode_matches_fixed_soc_lps_idle_only_just_in_time() {
    run_per_group(4, false, true, 0..instances());
}

/// Regression: three idle_only instances found by this brute force with
/// `AMR_BF_INSTANCES=100`, 2.1–3.7 % above it before the zero-edge planes. All defaults
/// except as listed; no idle and no delay in either plan or optimum:
///
/// | idx | N | d (m) | ξ (s) | old plan S̄ | old plan exact (MILP) | optimum S̄ | optimum | old ratio |
/// |---|---|---|---|---|---|---|---|---|
/// | 28 | 2 | 6190, 9630 | 7680, 12120 | 0.70031, 0.8 | 1.45385e-4 (1.21183e-4) | 0.67104, 0.8 | 1.41576e-4 | 1.0269 |
/// | 55 | 2 | 7600, 12880 | 8640, 9420 | 0.73417, 0.69600 | 1.01951e-4 (9.35013e-5) | 0.96433, 0.69600 | 9.82909e-5 | 1.0372 |
/// | 92 | 3 | 10580, 11630, 5150 | 12540, 12060, 11340 | 0.72115, 0.76285, 0.8 | 2.81774e-4 (2.39255e-4) | 1.0, 0.76285, 0.8 | 2.75913e-4 | 1.0212 |
///
/// (55 also has T = 21.5 °C, Q_0 = 2.09 Ah, λ = 0.01234, S_0 = 0.825, S_end = 0.696.)
/// The old plan's S̄_1 was exactly the lower edge of the upper SOC cell, (lo_1 + S_max)/2:
/// with t_w1 = 0 the exact product S̄_1·t_w1 is 0, but the cell-centre plane gives
/// w = X_c·(S̄_1 − S_c), most negative at a cell's lower SOC edge, so the MILP saw a saving
/// that does not exist. The engine now uses planes exact on the X = 0 edge for the first
/// time interval (`MilpOptions::zero_edge`), and all three meet the 2 % bar (ratio 1.0000).
#[test]
fn per_group_idle_only_zero_idle_rectangle_bias() {
    run_per_group(4, false, false, [28, 55, 92]);
}

// ---------------------------------------------------------------------------------------------
// The evaluator itself.

/// This file's evaluator and the engine's simulation + exact objective agree on random
/// decisions (both modes, both calendar forms, with delays and with idle).
#[test]
fn evaluator_matches_engine_on_random_decisions() {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut checked = 0;
    for (family, per_group, whole, jit) in [
        (1, false, true, false),
        (2, false, false, false),
        (3, true, true, false),
        (4, true, false, false),
        (1, false, true, true),
        (2, false, false, true),
        (3, true, true, true),
        (4, true, false, true),
    ] {
        for idx in 0..12 {
            let inst = timed(random_instance(family, idx, per_group, whole), jit);
            let n = inst.n();
            for _ in 0..50 {
                let (s0, decs) = if per_group {
                    let mut prev = inst.s0;
                    let decs: Vec<Dec> = (0..n)
                        .map(|i| {
                            let lo = inst.soc_lo(i).max(prev - inst.delta_soc[i]);
                            let soc = rng.random_range(lo..=MAX_SOC);
                            prev = soc;
                            Dec {
                                soc,
                                speed: rng.random_range(SPEED.0..=SPEED.1),
                                c_rate: rng.random_range(C_RATE.0..=C_RATE.1),
                            }
                        })
                        .collect();
                    (inst.s0, decs)
                } else {
                    let soc = rng.random_range(inst.paper_soc()..=MAX_SOC);
                    let d = Dec {
                        soc,
                        speed: rng.random_range(SPEED.0..=SPEED.1),
                        c_rate: rng.random_range(C_RATE.0..=C_RATE.1),
                    };
                    (soc, vec![d; n])
                };
                let mine = evaluate(&inst, s0, &decs);
                assert!(mine.feasible, "{}: {decs:?}", inst.name);
                let engine = engine_exact(&inst, s0, &decs);
                assert!(
                    close(mine.total, engine, EVAL_REL, EVAL_ABS),
                    "{}: {decs:?}: evaluator {} vs engine {engine}",
                    inst.name,
                    mine.total
                );
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 8 * 12 * 50);
}

// ---------------------------------------------------------------------------------------------
// The accuracy–speed trade-off of the rectangle grid (docs/performance.md).

/// Per-grid figures over a family.
#[derive(Default)]
struct GridRow {
    product_err: Vec<f64>,
    objective_err: Vec<f64>,
    ratio: Vec<f64>,
    ms: Vec<f64>,
    binaries: Vec<f64>,
    not_optimal: usize,
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn max(v: &[f64]) -> f64 {
    v.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
}

/// The `q`-quantile (nearest rank) of `v`.
fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1]
}

/// For every Ns × Nt in {1..4} × {1, 2, 4, 8}: the MILP's bilinear-product error, the
/// plan's exact objective against the brute-force optimum, and the solve time, on the
/// per-group families of this file (`AMR_BF_INSTANCES` each). Prints a Markdown table.
/// Every grid's plan must be feasible and no better than the brute force.
/// `AMR_BF_TIMING=just_in_time` plans the charges just in time; `AMR_BF_GRIDS=2x2,2x4`
/// measures only those grids.
///
/// `AMR_BF_INSTANCES=100 cargo test --release --test engine bruteforce -- --ignored
/// grid_accuracy_table --nocapture`
#[test]
#[ignore = "a measurement of 16 grids (minutes); run it by name"]
fn grid_accuracy_table() {
    let grids: Vec<(u32, u32)> = match std::env::var("AMR_BF_GRIDS") {
        Ok(list) => list
            .split(',')
            .map(|g| {
                let (s, t) = g.split_once('x').expect("AMR_BF_GRIDS is NsxNt,…");
                (s.parse().expect("Ns"), t.parse().expect("Nt"))
            })
            .collect(),
        Err(_) => (1..=4).flat_map(|s| [1, 2, 4, 8].map(|t| (s, t))).collect(),
    };
    let jit = std::env::var("AMR_BF_TIMING").as_deref() == Ok("just_in_time");
    let mut failures = Vec::new();
    println!("| calendar | Ns×Nt | binaries (mean) | product error mean / max | MILP objective error mean / max | exact/BF − 1 mean / max | ms median / p90 / max | not optimal |");
    println!("|---|---|---|---|---|---|---|---|");
    for (family, whole_horizon) in [(3, true), (4, false)] {
        let mut rows: Vec<GridRow> = grids.iter().map(|_| GridRow::default()).collect();
        for idx in 0..instances() {
            let inst = timed(random_instance(family, idx, true, whole_horizon), jit);
            let mut oracle = LpOracle::new(&inst);
            let bf = per_group_search(&mut oracle);
            for (&(ns, nt), row) in grids.iter().zip(rows.iter_mut()) {
                let mut req = inst.req.clone();
                req.linearization.soc_intervals = Some(ns);
                req.linearization.time_intervals = Some(nt);
                let t = Instant::now();
                let plan = match solve(&req) {
                    Ok(p) => p,
                    Err(e) => {
                        failures.push(format!("{} {ns}×{nt}: solve failed: {e}", inst.name));
                        continue;
                    }
                };
                row.ms.push(t.elapsed().as_secs_f64() * 1e3);
                let plan_exact = check_plan(&inst, &plan, &mut failures);
                let below_tol =
                    PER_GROUP_BELOW_REL * bf.exact.abs() + bf.cut_gap + PER_GROUP_BELOW_ABS;
                if plan_exact < bf.exact - below_tol {
                    failures.push(format!(
                        "{} {ns}×{nt}: plan exact {plan_exact} is below the brute force {}",
                        inst.name, bf.exact
                    ));
                }
                row.ratio.push(ratio(plan_exact, bf.exact) - 1.0);
                row.product_err.push(plan.approximation.product_rel_error);
                row.objective_err
                    .push(plan.approximation.objective_rel_error.abs());
                row.binaries.push(plan.solver.binaries as f64);
                row.not_optimal += usize::from(plan.solver.status != SolverStatus::Optimal);
            }
        }
        let calendar = if whole_horizon {
            "whole_horizon"
        } else {
            "idle_only"
        };
        for (&(ns, nt), r) in grids.iter().zip(&rows) {
            println!(
                "| {calendar} | {ns}×{nt} | {:.1} | {:.2} % / {:.2} % | {:.2} % / {:.2} % | {:.4} % / {:.4} % | {:.0} / {:.0} / {:.0} | {} of {} |",
                mean(&r.binaries),
                100.0 * mean(&r.product_err),
                100.0 * max(&r.product_err),
                100.0 * mean(&r.objective_err),
                100.0 * max(&r.objective_err),
                100.0 * mean(&r.ratio),
                100.0 * max(&r.ratio),
                quantile(&r.ms, 0.5),
                quantile(&r.ms, 0.9),
                max(&r.ms),
                r.not_optimal,
                r.ms.len()
            );
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
