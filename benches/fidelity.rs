//! Fidelity of per-group plans to the battery (issue "Plans that really spare the
//! battery"): on seeded per-group requests, how often a plan projects more fade or a
//! shorter life than the rule-based baseline, the MILP's charge-term error, how far the
//! per-event count is from the rainflow count of the plan's cycling, and the wall time of a
//! whole solve, for each charge-term formulation (`ChargeForm`), and for the default one
//! without polishing's exact moves.
//!
//! `cargo bench --bench fidelity` (add `-- --instances 100` for more, `-- --models-only` for
//! the last table alone). Two families:
//! - **random**: N = 3–10 groups shaped like paper-5 (3–19 km, 2–4 h), every other
//!   field at its default (S_0 = 0.8, the baseline's 0.8 too);
//! - **baseline-feasible**: N = 4–20, `initial_soc` = `final_soc` = 0.8, so the
//!   baseline is itself a feasible per-group plan and no plan should cost more.
//!
//! A second table sets the two charge timings side by side (`after_tasks`, `just_in_time`;
//! docs/model.md §2.1) with the default formulation: fade and projected life of plan and
//! baseline (the baseline keeps the paper's timeline in both).

mod common;

use std::time::Instant;

use amr_planner::model::degradation::Physics;
use amr_planner::model::simulate::event_cycle_fade_ah;
use amr_planner::model::{
    solve_with, CellModel, ChargeForm, ChargeTiming, MilpOptions, PlanRequest,
};
use serde_json::json;

fn requests(family: &str, count: u64, calendar: &str) -> Vec<PlanRequest> {
    (0..count)
        .map(|i| {
            let (n, seed) = match family {
                "random" => (3 + (i % 8) as usize, 9_000 + i),
                _ => (4 + (i % 17) as usize, 19_000 + i),
            };
            let vehicle = if family == "random" {
                json!({})
            } else {
                json!({"initial_soc": 0.8, "final_soc": 0.8})
            };
            common::request(
                n,
                seed,
                json!({"decisions": "per_group", "vehicle": vehicle,
                       "objective": {"calendar_aging": calendar}}),
            )
        })
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let count: u64 = args
        .iter()
        .position(|a| a == "--instances")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(30);
    if args.iter().any(|a| a == "--models-only") {
        models_table(count);
        return;
    }
    println!("| family | calendar | form | plans | more fade | shorter life | objective above baseline | mean fade saved | objective above the best form: mean / max | rainflow / per-event cycling: median / max | mean charge_rel_error | max charge_rel_error | mean ms | max ms |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for family in ["random", "baseline-feasible"] {
        for calendar in ["whole_horizon", "idle_only"] {
            let reqs = requests(family, count, calendar);
            let mut rows = Vec::new();
            let mut best = vec![f64::INFINITY; reqs.len()];
            for (name, form, exact_moves) in [
                ("reserve", ChargeForm::Reserve, true),
                ("reference", ChargeForm::Reference, true),
                ("swing", ChargeForm::Swing, true),
                ("default, no exact moves", ChargeForm::Auto, false),
            ] {
                let opts = MilpOptions {
                    charge: form,
                    exact_moves,
                    ..MilpOptions::default()
                };
                let (mut more_fade, mut shorter, mut above) = (0, 0, 0);
                let (mut fade_saved, mut err_sum, mut err_max) = (0.0, 0.0, 0.0f64);
                let (mut ms_sum, mut ms_max) = (0.0, 0.0f64);
                let mut objectives = Vec::new();
                let mut undercount = Vec::new();
                for req in &reqs {
                    let t = Instant::now();
                    let r = solve_with(req, &opts).expect("bench instance solves");
                    let ms = t.elapsed().as_secs_f64() * 1e3;
                    ms_sum += ms;
                    objectives.push(r.objective.total_ah);
                    ms_max = ms_max.max(ms);
                    more_fade += usize::from(r.savings.fade_pct < 0.0);
                    shorter += usize::from(r.savings.life_days < 0.0);
                    above += usize::from(r.objective.total_ah > r.baseline.objective.total_ah);
                    fade_saved += r.savings.fade_pct;
                    err_sum += r.approximation.charge_rel_error;
                    err_max = err_max.max(r.approximation.charge_rel_error);
                    // The plan's cycling by rainflow against the per-event count of the
                    // same schedule (docs/model.md §3.1).
                    let per_event = event_cycle_fade_ah(&Physics::new(req), &r.schedule);
                    if per_event > 0.0 {
                        undercount.push(r.estimate.cycle_fade_ah / per_event);
                    }
                }
                undercount.sort_by(f64::total_cmp);
                let median = undercount.get(undercount.len() / 2).copied().unwrap_or(1.0);
                let most = undercount.last().copied().unwrap_or(1.0);
                for (b, o) in best.iter_mut().zip(&objectives) {
                    *b = b.min(*o);
                }
                let k = reqs.len() as f64;
                let head = format!(
                    "| {family} | {calendar} | {name} | {} | {more_fade} | {shorter} | {above} | {:.1} % |",
                    reqs.len(),
                    fade_saved / k
                );
                let tail = format!(
                    " {median:.3} / {most:.3} | {:.3} | {:.3} | {:.1} | {:.1} |",
                    err_sum / k,
                    err_max,
                    ms_sum / k,
                    ms_max
                );
                rows.push((head, objectives, tail));
            }
            for (head, objectives, tail) in rows {
                let above: Vec<f64> = objectives
                    .iter()
                    .zip(&best)
                    .map(|(o, b)| 100.0 * (o / b - 1.0))
                    .collect();
                let mean = above.iter().sum::<f64>() / above.len() as f64;
                let max = above.iter().cloned().fold(0.0, f64::max);
                println!("{head} {mean:.3} % / {max:.3} % |{tail}");
            }
        }
    }
    timings_table(count);
    models_table(count);
}

/// Plan against baseline under each charge timing, on the same requests: mean fade and
/// projected life of both, the mean savings, how many plans project more fade or a
/// shorter life than the baseline, and (just in time) how many have a higher exact
/// objective than the after-tasks plan of the same request.
fn timings_table(count: u64) {
    println!("\n| family | calendar | timing | plans | plan fade (mAh) | baseline fade (mAh) | fade saved | plan life (days) | baseline life (days) | life gained (days) | more fade | shorter life | objective above after_tasks |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for family in ["random", "baseline-feasible"] {
        for calendar in ["whole_horizon", "idle_only"] {
            let reqs = requests(family, count, calendar);
            let mut after_objectives: Vec<f64> = Vec::new();
            for (name, timing) in [
                ("after_tasks", ChargeTiming::AfterTasks),
                ("just_in_time", ChargeTiming::JustInTime),
            ] {
                let (mut fade, mut base_fade, mut saved) = (0.0, 0.0, 0.0);
                let (mut life, mut base_life, mut gained) = (0.0, 0.0, 0.0);
                let (mut more_fade, mut shorter, mut above) = (0, 0, 0);
                for (i, req) in reqs.iter().enumerate() {
                    let mut req = req.clone();
                    req.objective.charge_timing = timing;
                    let r =
                        solve_with(&req, &MilpOptions::default()).expect("bench instance solves");
                    fade += r.estimate.total_fade_ah;
                    base_fade += r.baseline.estimate.total_fade_ah;
                    saved += r.savings.fade_pct;
                    life += r.estimate.projected_life_days;
                    base_life += r.baseline.estimate.projected_life_days;
                    gained += r.savings.life_days;
                    more_fade += usize::from(r.savings.fade_pct < 0.0);
                    shorter += usize::from(r.savings.life_days < 0.0);
                    match timing {
                        ChargeTiming::AfterTasks => after_objectives.push(r.objective.total_ah),
                        ChargeTiming::JustInTime => {
                            above += usize::from(r.objective.total_ah > after_objectives[i]);
                        }
                    }
                }
                let k = reqs.len() as f64;
                let above = match timing {
                    ChargeTiming::AfterTasks => "—".to_string(),
                    ChargeTiming::JustInTime => above.to_string(),
                };
                println!(
                    "| {family} | {calendar} | {name} | {} | {:.3} | {:.3} | {:.1} % | {:.0} | {:.0} | {:.0} | {more_fade} | {shorter} | {above} |",
                    reqs.len(),
                    1e3 * fade / k,
                    1e3 * base_fade / k,
                    saved / k,
                    life / k,
                    base_life / k,
                    gained / k
                );
            }
        }
    }
}

/// Plans optimised for each built-in model (`degradation.model`, docs/model.md §3.4) on
/// the same requests, under both charge timings (`whole_horizon`): under the chosen
/// model, how many plans that are not later than their baseline fade more or live
/// shorter than it, the mean fade saved and life gained; and the life the plan optimised
/// for `paper` gains under that model (its `life_by_model`), for comparison. With
/// `FIDELITY_PLANS_DIR` set, each plan and baseline schedule is written there for
/// blast-lite to judge (`scripts/cells/compare.py --judge DIR`).
fn models_table(count: u64) {
    println!("\n| family | timing | model | plans | not later than the baseline | of those: more fade | of those: shorter life | fade saved (mean) | life gained (mean) | life gained by the plan for `paper` (mean) | mean ms |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let dir = std::env::var_os("FIDELITY_PLANS_DIR").map(std::path::PathBuf::from);
    for family in ["random", "baseline-feasible"] {
        for (timing_name, timing) in [
            ("after_tasks", ChargeTiming::AfterTasks),
            ("just_in_time", ChargeTiming::JustInTime),
        ] {
            let reqs: Vec<PlanRequest> = requests(family, count, "whole_horizon")
                .into_iter()
                .map(|mut r| {
                    r.objective.charge_timing = timing;
                    r
                })
                .collect();
            let paper_plans: Vec<_> = reqs
                .iter()
                .map(|r| solve_with(r, &MilpOptions::default()).expect("bench instance solves"))
                .collect();
            for (m, model) in CellModel::ALL.iter().enumerate() {
                let (mut not_later, mut more_fade, mut shorter) = (0, 0, 0);
                let (mut saved, mut gained, mut paper_gained, mut ms) = (0.0, 0.0, 0.0, 0.0);
                for (i, req) in reqs.iter().enumerate() {
                    let mut req = req.clone();
                    req.degradation.model = *model;
                    let t = Instant::now();
                    let r =
                        solve_with(&req, &MilpOptions::default()).expect("bench instance solves");
                    ms += t.elapsed().as_secs_f64() * 1e3;
                    let (p, b) = (&r.estimate, &r.baseline.estimate);
                    if p.total_delay_s <= b.total_delay_s + 1e-9 {
                        not_later += 1;
                        more_fade += usize::from(p.total_fade_ah > b.total_fade_ah);
                        shorter += usize::from(p.projected_life_days < b.projected_life_days);
                    }
                    saved += r.savings.fade_pct;
                    gained += r.life_by_model[m].life_pct;
                    paper_gained += paper_plans[i].life_by_model[m].life_pct;
                    if let Some(dir) = &dir {
                        let body = json!({"family": family, "timing": timing_name,
                            "model": model.name(), "index": i,
                            "temperature_c": req.vehicle.temperature_c,
                            "plan": r.schedule, "baseline": r.baseline.schedule,
                            "plan_delay_s": p.total_delay_s, "baseline_delay_s": b.total_delay_s});
                        let name = format!("{family}-{timing_name}-{}-{i}.json", model.name());
                        std::fs::create_dir_all(dir).expect("plans folder");
                        std::fs::write(dir.join(name), body.to_string()).expect("plan written");
                    }
                }
                let k = reqs.len() as f64;
                println!(
                    "| {family} | {timing_name} | {} | {} | {not_later} | {more_fade} | {shorter} | {:.1} % | {:.1} % | {:.1} % | {:.1} |",
                    model.name(),
                    reqs.len(),
                    saved / k,
                    gained / k,
                    paper_gained / k,
                    ms / k
                );
            }
        }
    }
}
