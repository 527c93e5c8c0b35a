//! The independent checker's cost of a fleet plan (docs/fleet.md §3), beside its
//! feasibility check (`fleet_check.rs`). It reads only the request and the plan as JSON:
//! each robot's cycling term from its SOC path counted by this suite's own rainflow
//! (`rainflow.rs`, the four-point rule, not the engine's stack), its C-rate factor, its
//! calendar term, the delays and overruns, and the fleet's balance term, with the model's
//! defaults (docs/model.md §1, §3) restated here rather than read from the engine.
//!
//! Under `aim: horizon` (J_k = ΔQ_k) only, and the default degradation parameters: the
//! tests that use it say so in their requests.

use serde_json::Value;

use crate::rainflow::closed_rainflow;

/// R in J/(mol K), T_ref in K.
const GAS_CONSTANT: f64 = 8.314;
const T_REF_K: f64 = 298.15;
/// Lam & Bauer k1..k4, E_a of cycling (J/mol), Wang's B_c (J/mol per C).
const K_CYCLE: [f64; 4] = [-4.092e-4, -2.167, 1.408e-5, 6.130];
const EA_CYCLE: f64 = 78_060.0;
const B_C: f64 = 370.3;
/// Calendar k_A, k_B (1/s), E_A, E_B (J/mol), α.
const K_A: f64 = 1.84e-9;
const K_B: f64 = 6.13e-10;
const E_A: f64 = 50_000.0;
const E_B: f64 = 50_000.0;
const ALPHA: f64 = 30.0;

/// One robot's terms, in Ah.
#[derive(Debug, Clone, Copy, Default)]
pub struct RobotTerms {
    /// Rainflow cycles at 1 C times the charges' mean C-rate factor F̄.
    pub charge: f64,
    /// The calendar term of the request's form.
    pub calendar: f64,
    /// λ · (its groups' delays + its overrun) / 3600.
    pub delay: f64,
    /// Q_0,k and C_k, for the balance term.
    pub q0: f64,
    pub c_nom: f64,
}

/// The fleet's terms, in Ah.
#[derive(Debug, Clone, Default)]
pub struct FleetTerms {
    /// Each robot's, in the request's order.
    pub robots: Vec<RobotTerms>,
    pub charge: f64,
    pub calendar: f64,
    pub delay: f64,
    pub balance: f64,
    pub total: f64,
}

fn num_or(v: &Value, key: &str, default: f64) -> f64 {
    v.get(key).and_then(Value::as_f64).unwrap_or(default)
}

fn arrhenius(activation: f64, t_k: f64) -> f64 {
    (-(activation / GAS_CONSTANT) * (1.0 / t_k - 1.0 / T_REF_K)).exp()
}

/// The Lam & Bauer bracket, clipped at 0.
fn bracket(mean_soc: f64, half_swing: f64) -> f64 {
    let [k1, k2, k3, k4] = K_CYCLE;
    (k1 * half_swing * (k2 * mean_soc).exp() + k3 * (k4 * half_swing).exp()).max(0.0)
}

/// One robot's terms from its vehicle (JSON, defaults applied here) and its segments.
pub fn robot_terms(
    req: &Value,
    vehicle: &Value,
    segments: &[Value],
    groups: &[Value],
) -> RobotTerms {
    let t_k = num_or(vehicle, "temperature_c", 25.0) + 273.15;
    let c_nom = num_or(vehicle, "capacity_ah", 100.0);
    let q0 = num_or(vehicle, "capacity_fade_ah", 0.0);
    let fade = (1.0 + q0 / c_nom).powf(-ALPHA);
    let a_s = c_nom * K_B * arrhenius(E_B, t_k) * fade;
    let b_s = c_nom * K_A * arrhenius(E_A, t_k) * fade;
    let beta = B_C / (GAS_CONSTANT * t_k);
    let f = |s: &Value, k: &str| s[k].as_f64().unwrap_or_else(|| panic!("segment {k}: {s}"));
    // The SOC path: every segment's ends (an idle's two are equal and count once).
    let mut path = vec![f(&segments[0], "soc_start")];
    let (mut integral, mut idle, mut charged, mut weighted) = (0.0, 0.0, 0.0, 0.0);
    for s in segments {
        let (s0, s1, dur) = (
            f(s, "soc_start"),
            f(s, "soc_end"),
            f(s, "end_s") - f(s, "start_s"),
        );
        path.push(s1);
        integral += dur * (s0 + s1) / 2.0;
        match s["kind"].as_str() {
            Some("idle") => idle += (a_s + b_s * s0) * dur,
            Some("charge") => {
                charged += s1 - s0;
                weighted += (s1 - s0) * (beta * (f(s, "c_rate") - 1.0)).exp();
            }
            _ => {}
        }
    }
    let at_1c: f64 = closed_rainflow(&path)
        .iter()
        .map(|&(lo, hi)| {
            c_nom * arrhenius(EA_CYCLE, t_k) * bracket((lo + hi) / 2.0, (hi - lo) / 2.0) * (hi - lo)
        })
        .sum();
    let f_bar = if charged > 0.0 {
        weighted / charged
    } else {
        1.0
    };
    let h = req["horizon_s"].as_f64().unwrap();
    let end = f(segments.last().unwrap(), "end_s");
    let calendar = if req["objective"]["calendar_aging"] == "idle_only" {
        idle
    } else {
        a_s * end + b_s * integral
    };
    let delays: f64 = groups.iter().map(|g| g["delay_s"].as_f64().unwrap()).sum();
    let lambda = num_or(&req["objective"], "delay_weight_ah_per_h", 0.1);
    RobotTerms {
        charge: at_1c * f_bar,
        calendar,
        delay: lambda * (delays + (end - h).max(0.0)) / 3600.0,
        q0,
        c_nom,
    }
}

/// The balance term μ·C̄·[max_k (Q_0,k + ΔQ_k)/C_k − max_k Q_0,k/C_k], ΔQ_k = charge +
/// calendar.
pub fn balance(mu: f64, robots: &[RobotTerms]) -> f64 {
    if mu == 0.0 {
        return 0.0;
    }
    let mean_c = robots.iter().map(|r| r.c_nom).sum::<f64>() / robots.len() as f64;
    let worst = |with: bool| {
        robots
            .iter()
            .map(|r| (r.q0 + if with { r.charge + r.calendar } else { 0.0 }) / r.c_nom)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    mu * mean_c * (worst(true) - worst(false))
}

/// The fleet terms of `plan` (the plan or one comparison, as JSON: its `robots` with
/// segments, and `groups` with robot and delay) of `request` (aim `horizon`, default
/// degradation). Panics on a request this costing does not cover.
pub fn recost(request: &Value, plan: &Value) -> FleetTerms {
    assert_eq!(
        request["objective"]["aim"], "horizon",
        "the independent cost covers aim horizon only"
    );
    assert!(
        request.get("degradation").is_none(),
        "default degradation only"
    );
    let mut t = FleetTerms::default();
    for r in request["robots"].as_array().unwrap() {
        assert!(r.get("degradation").is_none(), "default degradation only");
        let id = &r["id"];
        let line = plan["robots"]
            .as_array()
            .unwrap()
            .iter()
            .find(|x| &x["id"] == id)
            .unwrap_or_else(|| panic!("robot {id} not in the plan"));
        let groups: Vec<Value> = plan["groups"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|g| &g["robot"] == id)
            .cloned()
            .collect();
        let null = Value::Null;
        let vehicle = r.get("vehicle").unwrap_or(&null);
        let segs = line["segments"].as_array().unwrap();
        t.robots.push(robot_terms(request, vehicle, segs, &groups));
    }
    t.charge = t.robots.iter().map(|r| r.charge).sum();
    t.calendar = t.robots.iter().map(|r| r.calendar).sum();
    t.delay = t.robots.iter().map(|r| r.delay).sum();
    t.balance = balance(
        num_or(&request["objective"], "balance_weight", 0.0),
        &t.robots,
    );
    t.total = t.charge + t.calendar + t.delay + t.balance;
    t
}
