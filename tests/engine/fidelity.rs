//! The revised charge term (docs/model.md, "The charge term"): one physics for the
//! optimiser and the estimate, and per-group plans that really spare the battery.

use amr_planner::model::budget::Budget;
use amr_planner::model::degradation::Physics;
use amr_planner::model::simulate::{exact_objective, simulate, GroupDecision};
use amr_planner::model::{milp, solve, MilpOptions, PlanRequest};
use serde_json::{json, Value};

use crate::common::task_groups as groups;

use crate::rainflow;

fn request(body: Value) -> PlanRequest {
    serde_json::from_value::<PlanRequest>(body)
        .expect("request parses")
        .normalized()
        .expect("request is valid")
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()) + 1e-15
}

/// The Lam & Bauer bracket k1·σ·e^{k2 μ} + k3·e^{k4 σ} at 25 °C against values worked
/// out by hand from the published k1 = −4.092e−4, k2 = −2.167, k3 = 1.408e−5, k4 = 6.130:
///
/// - σ = 0.05, μ = 0.7: k1·0.05·e^{−1.5169} = −2.046e−5 · 0.219388 = −4.48874e−6 and
///   k3·e^{0.3065} = 1.408e−5 · 1.358662 = 1.912995e−5, so B = 1.464121e−5;
/// - σ = 0.4, μ = 0.6: k1·0.4·e^{−1.3002} = −1.6368e−4 · 0.272477 = −4.45991e−5 and
///   k3·e^{2.452} = 1.408e−5 · 11.61155 = 1.634906e−4, so B = 1.188915e−4,
///
/// 8.12 times the first ("about 8×").
#[test]
fn the_bracket_matches_hand_values() {
    let req = request(json!({"task_groups": groups(1, 1)}));
    let phys = Physics::new(&req);
    let shallow = phys.cycle_bracket(0.7, 0.05);
    let deep = phys.cycle_bracket(0.6, 0.4);
    assert!(
        close(shallow, 1.464121e-5, 1e-6),
        "B(0.7, 0.05) = {shallow:e}"
    );
    assert!(close(deep, 1.188915e-4, 1e-6), "B(0.6, 0.4) = {deep:e}");
    assert!(
        (deep / shallow - 8.12).abs() < 0.005,
        "ratio {}",
        deep / shallow
    );
    // At 25 °C the Arrhenius factor is 1: the coefficient of a 0.65 → 0.75 charge is
    // C_nom·B = 100 Ah · B(0.7, 0.05), and its fade at 1 C is that times q = 0.1.
    assert!(close(
        phys.swing_coefficient(0.65, 0.75),
        100.0 * 1.464121e-5,
        1e-6
    ));
    assert!(close(
        phys.charge_event_fade_ah(0.65, 0.75, 1.0),
        0.1 * 100.0 * 1.464121e-5,
        1e-6
    ));
    // The clip: B < 0 near SOC 0 at a moderate swing (k3·e^{0.613} = 2.60e−5 against
    // k1·0.1·e^{0} = −4.09e−5), so no charge there has negative fade.
    assert_eq!(phys.cycle_bracket(0.0, 0.1), 0.0);
    assert_eq!(phys.charge_event_fade_ah(-0.1, 0.1, 1.0), 0.0);
}

/// For the plan and for the baseline, in both modes and both calendar forms, the exact
/// objective's charge term is the estimate's cycling fade (relative 1e-9).
#[test]
fn the_charge_term_is_the_estimated_cycling_fade() {
    let mut checked = 0;
    for decisions in ["paper", "per_group"] {
        for calendar in ["whole_horizon", "idle_only"] {
            for seed in 0..8 {
                let n = 2 + seed as usize % 7;
                let req = request(json!({
                    "decisions": decisions,
                    "objective": {"calendar_aging": calendar},
                    "task_groups": groups(n, 500 + seed),
                }));
                let r = solve(&req).expect("solves");
                for (what, charge, cycle) in [
                    ("plan", r.objective.charge_ah, r.estimate.cycle_fade_ah),
                    (
                        "baseline",
                        r.baseline.objective.charge_ah,
                        r.baseline.estimate.cycle_fade_ah,
                    ),
                ] {
                    assert!(
                        cycle > 0.0,
                        "{decisions} {calendar} {seed} {what}: no cycling"
                    );
                    assert!(
                        close(charge, cycle, 1e-9),
                        "{decisions} {calendar} seed {seed} {what}: charge_ah {charge:e} vs cycle_fade_ah {cycle:e}"
                    );
                }
                // Paper mode's charge term is exact: the MILP prices every charge right.
                if decisions == "paper" {
                    assert!(
                        r.approximation.charge_rel_error < 1e-6,
                        "{:?}",
                        r.approximation
                    );
                }
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 32);
}

/// The warm start of docs/model.md §6 rules, written here: v^U, c^U, and each target the least
/// that keeps q_i ≥ 0 and the next group's reserve.
fn rule_plan(req: &PlanRequest, phys: &Physics) -> Vec<GroupDecision> {
    let v = &req.vehicle;
    let n = req.task_groups.len();
    let mut soc = v.initial_soc;
    (0..n)
        .map(|i| {
            let lo = if i + 1 < n {
                v.reserve_soc + phys.delta_soc[i + 1]
            } else {
                v.reserve_soc.max(v.final_soc.unwrap_or(v.initial_soc))
            };
            soc = lo.max(soc - phys.delta_soc[i]).min(v.max_soc);
            GroupDecision {
                target_soc: soc,
                speed_mps: v.speed_mps.max,
                c_rate: v.c_rate.max,
            }
        })
        .collect()
}

/// On 50 seeded per-group instances per calendar form (N = 4–20) that start and must end
/// at the baseline's 0.8, the baseline is itself a feasible per-group plan, so no plan may
/// cost more on the true objective. Nor may a plan cost more than the MILP's own plan
/// before polishing, or than the rule-based warm start. (One horizon's objective, with the
/// guard off: the guard may prefer a plan that costs more this horizon and lives longer,
/// tests/engine/aim.rs.)
#[test]
fn per_group_plans_never_cost_more_than_the_baseline() {
    let mut failures = Vec::new();
    let mut worst_saving = f64::INFINITY;
    for calendar in ["whole_horizon", "idle_only"] {
        for seed in 0..50u64 {
            let n = 4 + (seed % 17) as usize;
            let req = request(json!({
                "decisions": "per_group",
                "vehicle": {"initial_soc": 0.8, "final_soc": 0.8},
                "baseline": {"target_soc": 0.8},
                "objective": {"calendar_aging": calendar, "aim": "horizon",
                              "baseline_guard": false},
                "task_groups": groups(n, 7_000 + seed),
            }));
            let r = solve(&req).expect("solves");
            assert!(!r.baseline.adjusted, "{calendar} {seed}: baseline adjusted");
            let (plan, base) = (r.objective.total_ah, r.baseline.objective.total_ah);
            worst_saving = worst_saving.min(r.savings.objective_pct);
            if plan > base {
                failures.push(format!(
                    "{calendar} seed {seed} N={n}: plan {plan:e} > baseline {base:e}"
                ));
            }
            let phys = Physics::new(&req);
            let rule = rule_plan(&req, &phys);
            let rule_obj =
                exact_objective(&req, &phys, &simulate(&req, &phys, 0.8, &rule)).total_ah;
            if plan > rule_obj * (1.0 + 1e-12) {
                failures.push(format!(
                    "{calendar} seed {seed}: plan {plan:e} > warm start {rule_obj:e}"
                ));
            }
            // The MILP's own plan in the same solve (solve_milp is deterministic when no
            // deadline is reached, as here: milliseconds against 10 s), before polishing.
            let budget = Budget::unobserved(req.solver.time_limit_s, req.task_groups.len());
            let milp =
                milp::solve_milp(&req, &phys, &MilpOptions::default(), &budget).expect("solves");
            let milp_obj =
                exact_objective(&req, &phys, &simulate(&req, &phys, 0.8, &milp.decisions)).total_ah;
            if plan > milp_obj * (1.0 + 1e-12) {
                failures.push(format!(
                    "{calendar} seed {seed}: polished {plan:e} > MILP plan {milp_obj:e}"
                ));
            }
        }
    }
    println!("least objective saving against the baseline: {worst_saving:.2} %");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A schedule of two groups along the SOC path of docs/model.md §3.1's example,
/// 0.8 → 0.3 → 0.6 → 0.4 → 0.8, charged at `c1` and `c2`.
fn example_schedule(c1: f64, c2: f64) -> Vec<amr_planner::model::ScheduleEntry> {
    let row = |start: f64, low: f64, high: f64, c: f64| amr_planner::model::ScheduleEntry {
        id: String::new(),
        release_s: 0.0,
        start_s: 0.0,
        delay_s: 0.0,
        drive_s: 1.0,
        charge_s: 3600.0 * (high - low) / c,
        charge_start_s: Some(1.0),
        idle_s: 0.0,
        speed_mps: 1.0,
        c_rate: Some(c),
        soc_start: start,
        soc_after_tasks: low,
        soc_after_charge: high,
    };
    vec![row(0.8, 0.3, 0.6, c1), row(0.6, 0.4, 0.8, c2)]
}

/// docs/model.md §3.1's worked example, by hand from the published constants (25 °C, 100 Ah,
/// A_cyc = 1). Rainflow: one cycle 0.3↔0.8 (σ = 0.25, μ = 0.55) and one 0.4↔0.6 (σ = 0.1,
/// μ = 0.5):
/// - B(0.55, 0.25) = −4.092e−4·0.25·e^{−1.19185} + 1.408e−5·e^{1.5325}
///   = −3.10643e−5 + 6.51867e−5 = 3.41224e−5, times 0.5·100 Ah = 1.706119e−3;
/// - B(0.5, 0.1) = −4.092e−5·e^{−1.0835} + 1.408e−5·e^{0.613} = −1.38477e−5 + 2.59911e−5
///   = 1.21434e−5, times 0.2·100 Ah = 2.42869e−4;
///
/// 1.948988e−3 Ah in all (the spec's 0.001949). Per event: 0.3→0.6 (σ = 0.15, μ = 0.45) and
/// 0.4→0.8 (σ = 0.2, μ = 0.6), 0.001392 Ah. With 0.5 C then 2 C, F̄ = (0.3·F(0.5) + 0.4·F(2))/0.7
/// with β = 370.3/(8.314·298.15) = 0.149386: F(0.5) = 0.928029, F(2) = 1.161121, F̄ = 1.061224,
/// so 2.068313e−3 (the spec's 0.002068) against 0.001531 per event.
#[test]
fn the_rainflow_example_of_the_model() {
    use amr_planner::model::simulate::{cycle_fade_ah, event_cycle_fade_ah};
    let req = request(json!({"task_groups": groups(2, 1)}));
    let phys = Physics::new(&req);
    let at_1c = example_schedule(1.0, 1.0);
    let rainflow = cycle_fade_ah(&phys, &at_1c);
    assert!(close(rainflow, 1.948988e-3, 2e-6), "{rainflow:e}");
    let per_event = event_cycle_fade_ah(&phys, &at_1c);
    assert!((per_event - 0.001392).abs() < 5e-7, "{per_event:e}");
    assert!((rainflow / per_event - 1.40).abs() < 0.005);
    let mixed = example_schedule(0.5, 2.0);
    let rainflow = cycle_fade_ah(&phys, &mixed);
    assert!(close(rainflow, 2.068313e-3, 2e-6), "{rainflow:e}");
    let per_event = event_cycle_fade_ah(&phys, &mixed);
    assert!((per_event - 0.001531).abs() < 5e-7, "{per_event:e}");
}

/// The cycling fade of a schedule by this file's own count: the four-point rainflow of
/// `tests/engine/rainflow.rs` on the path S_0, L_1, S̄_1, …, each cycle at the engine's bracket
/// (checked by hand above), times F̄ = Σ q_i·F(c_i)/Σ q_i with F(c) = e^{β(c−1)} written here.
pub(crate) fn rainflow_fade(phys: &Physics, schedule: &[amr_planner::model::ScheduleEntry]) -> f64 {
    let mut path = vec![schedule[0].soc_start];
    let (mut charged, mut weighted) = (0.0, 0.0);
    for e in schedule {
        path.extend([e.soc_after_tasks, e.soc_after_charge]);
        if let Some(c) = e.c_rate {
            let q = e.soc_after_charge - e.soc_after_tasks;
            charged += q;
            weighted += q * (phys.beta * (c - 1.0)).exp();
        }
    }
    let f_bar = if charged > 0.0 {
        weighted / charged
    } else {
        1.0
    };
    let at_1c: f64 = rainflow::closed_rainflow(&path)
        .iter()
        .map(|&(lo, hi)| phys.swing_coefficient(lo, hi) * (hi - lo))
        .sum();
    at_1c * f_bar
}

/// On 120 seeded per-group requests (N = 3–12, both calendar forms, S_0 = S_end = 0.8 by
/// default, the baseline's 0.8 too), `objective.charge_ah` and `estimate.cycle_fade_ah` of
/// the plan and of the baseline are the rainflow count of their schedules, and no plan's
/// exact objective is above its baseline's (docs/model.md §3.1, §5.3).
#[test]
fn plans_report_the_rainflow_count_and_never_cost_more_than_the_baseline() {
    let mut failures = Vec::new();
    let mut split = 0;
    for calendar in ["whole_horizon", "idle_only"] {
        for seed in 0..60u64 {
            let n = 3 + (seed % 10) as usize;
            let req = request(json!({
                "decisions": "per_group",
                "objective": {"calendar_aging": calendar},
                "task_groups": groups(n, 31_000 + seed),
            }));
            let phys = Physics::new(&req);
            let r = solve(&req).expect("solves");
            for (what, schedule, objective, estimate) in [
                ("plan", &r.schedule, &r.objective, &r.estimate),
                (
                    "baseline",
                    &r.baseline.schedule,
                    &r.baseline.objective,
                    &r.baseline.estimate,
                ),
            ] {
                let count = rainflow_fade(&phys, schedule);
                if !close(objective.charge_ah, count, 1e-9)
                    || !close(estimate.cycle_fade_ah, count, 1e-9)
                {
                    failures.push(format!(
                        "{calendar} seed {seed} {what}: charge_ah {:e}, cycle_fade_ah {:e}, rainflow {count:e}",
                        objective.charge_ah, estimate.cycle_fade_ah
                    ));
                }
            }
            let per_event = amr_planner::model::simulate::event_cycle_fade_ah(&phys, &r.schedule);
            split += usize::from(!close(per_event, r.objective.charge_ah, 1e-9));
            if r.objective.total_ah > r.baseline.objective.total_ah {
                failures.push(format!(
                    "{calendar} seed {seed} N={n}: plan {:e} > baseline {:e}",
                    r.objective.total_ah, r.baseline.objective.total_ah
                ));
            }
        }
    }
    println!("{split} of 120 plans have a cycle that spans several charges");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
