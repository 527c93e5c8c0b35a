//! The aims side by side (docs/model.md §3.5, issue "Plans for the battery's life"): on
//! seeded requests, how many plans project a shorter life than their baseline or are later
//! than it, the mean life gain against the baseline, this horizon's fade against the
//! baseline, and whether J reported equals J recomputed from the schedule, for
//! `aim: horizon` without the guard (the objective before the aim), `horizon` with the
//! guard and `life` with the guard (the default).
//!
//! `cargo bench --bench aims` (add `-- --instances 30` for the count per family,
//! `-- --models` to add the fitted cells, `-- --plans-dir DIR` to write the default
//! per-group plans' `amr-planner solve` output as DIR/AIM-K.json for
//! `scripts/lfp-judge.py judge DIR AIM`, whose requests `scripts/lfp-judge.py gen DIR`
//! writes as DIR/req-K.json: pass `--from-dir DIR` to plan those instead of the seeded
//! families). Two families of per-group requests shaped like paper-5 (N = 3–10, every
//! other field at its default): seeds 9 000 + i (the fidelity bench's) and 40 000 + i.

mod common;

use std::path::{Path, PathBuf};
use std::time::Instant;

use amr_planner::model::cells::Judge;
use amr_planner::model::degradation::{soc_integral, Physics};
use amr_planner::model::simulate::cycle_fade_ah;
use amr_planner::model::{solve, CellModel, PlanRequest, PlanResult, ScheduleEntry};
use serde_json::{json, Value};

/// The objective settings compared: a name, the aim and the guard.
const AIMS: [(&str, &str, bool); 3] = [
    ("horizon, no guard", "horizon", false),
    ("horizon", "horizon", true),
    ("life", "life", true),
];

/// H_tot of a schedule: its windows plus the overrun.
fn duration(req: &PlanRequest, r_delay: f64, schedule: &[ScheduleEntry]) -> f64 {
    let windows: f64 = req.task_groups.iter().map(|g| g.window_s).sum();
    let rows: f64 = schedule.iter().map(|e| e.delay_s).sum();
    windows + (r_delay - rows)
}

/// n of a schedule (docs/model.md §3.5): by bisection on the paper's fade after n
/// horizons, or a fitted cell's uncapped life over the horizon.
fn horizons(
    req: &PlanRequest,
    judge: Option<&Judge>,
    schedule: &[ScheduleEntry],
    delay: f64,
) -> f64 {
    let h = duration(req, delay, schedule);
    if let Some(j) = judge {
        return j.life_days_uncapped(schedule) * 86_400.0 / h;
    }
    let phys = Physics::new(req);
    let k = phys.k_a * soc_integral(schedule) + phys.k_b * h;
    let y = cycle_fade_ah(&phys, schedule);
    let eol = phys.end_of_life_ah;
    common::horizons_by_bisection(phys.q0_ah, phys.c_nom, phys.alpha, k, y, eol).0
}

#[derive(Default)]
struct Row {
    plans: usize,
    shorter: usize,
    later: usize,
    gain_pct: f64,
    worst_gain_pct: f64,
    fade_pct: f64,
    delay_s: f64,
    j_rel_error: f64,
    ms: f64,
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
    };
    let count: u64 = arg("--instances")
        .and_then(|s| s.parse().ok())
        .unwrap_or(30);
    let plans_dir = arg("--plans-dir").map(PathBuf::from);
    let from_dir = arg("--from-dir").map(PathBuf::from);
    let models: &[CellModel] = if args.iter().any(|a| a == "--models") {
        &CellModel::ALL
    } else {
        &CellModel::ALL[..1]
    };
    let families: Vec<(String, Vec<Value>)> = match &from_dir {
        Some(dir) => vec![(dir.display().to_string(), read_dir_requests(dir))],
        None => [("seeds 9000+", 9_000), ("seeds 40000+", 40_000)]
            .iter()
            .map(|(name, base)| {
                let bodies = (0..count)
                    .map(|i| {
                        json!({"task_groups": common::task_groups(3 + (i % 8) as usize, base + i)})
                    })
                    .collect();
                (name.to_string(), bodies)
            })
            .collect(),
    };
    println!("| family | model | decisions | timing | aim | plans | shorter life | later | mean life gain | worst life gain | mean horizon fade saved | mean delay (s) | max J rel. error | mean ms |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (family, bodies) in &families {
        for &model in models {
            for decisions in ["per_group", "paper"] {
                for timing in ["after_tasks", "just_in_time"] {
                    for (name, aim, guard) in AIMS {
                        let mut row = Row {
                            worst_gain_pct: f64::INFINITY,
                            ..Row::default()
                        };
                        for (k, body) in bodies.iter().enumerate() {
                            let mut b = body.clone();
                            b["decisions"] = json!(decisions);
                            b["objective"] = json!({"aim": aim, "baseline_guard": guard,
                                                    "charge_timing": timing});
                            b["degradation"] = json!({"model": model.name()});
                            let req = serde_json::from_value::<PlanRequest>(b)
                                .unwrap()
                                .normalized()
                                .unwrap();
                            let started = Instant::now();
                            let r = solve(&req).expect("solves");
                            row.ms += started.elapsed().as_secs_f64() * 1e3;
                            tally(&req, &r, aim == "life", &mut row);
                            let default_plan = decisions == "per_group"
                                && timing == "after_tasks"
                                && model == CellModel::Paper;
                            if let (Some(dir), true) = (&plans_dir, default_plan && guard) {
                                let path = dir.join(format!("{aim}-{k}.json"));
                                std::fs::write(path, serde_json::to_string(&r).unwrap()).unwrap();
                            }
                        }
                        let n = row.plans as f64;
                        println!(
                            "| {family} | {} | {decisions} | {timing} | {name} | {} | {} | {} | {:+.1} % | {:+.1} % | {:+.2} % | {:.0} | {:.1e} | {:.1} |",
                            model.name(),
                            row.plans,
                            row.shorter,
                            row.later,
                            row.gain_pct / n,
                            row.worst_gain_pct,
                            row.fade_pct / n,
                            row.delay_s / n,
                            row.j_rel_error,
                            row.ms / n
                        );
                    }
                }
            }
        }
    }
}

/// One plan's figures into `row`: its life against the baseline's (n, the guard's
/// measure, and the reported days), its delay, its horizon fade and, under the life aim,
/// J reported against J recomputed from the schedule.
fn tally(req: &PlanRequest, r: &PlanResult, life: bool, row: &mut Row) {
    let v = &req.vehicle;
    let judge = req.degradation.model.fit().map(|fit| {
        Judge::new(
            fit,
            v.temperature_c,
            v.capacity_fade_ah / v.capacity_ah,
            req.degradation.end_of_life_fade,
            &r.baseline.schedule,
        )
    });
    let b = &r.baseline;
    let (pd, bd) = (r.estimate.total_delay_s, b.estimate.total_delay_s);
    let n_plan = horizons(req, judge.as_ref(), &r.schedule, pd);
    let n_base = horizons(req, judge.as_ref(), &b.schedule, bd);
    row.plans += 1;
    if n_plan < n_base * (1.0 - 1e-9) {
        row.shorter += 1;
    }
    if pd > bd + 1.0 {
        row.later += 1;
    }
    let gain = 100.0 * (n_plan / n_base - 1.0);
    let gain = if gain.is_finite() { gain } else { 0.0 };
    row.gain_pct += gain;
    row.worst_gain_pct = row.worst_gain_pct.min(gain);
    row.fade_pct += r.savings.fade_pct;
    row.delay_s += pd;
    if life {
        let d = req.degradation.end_of_life_fade * v.capacity_ah - v.capacity_fade_ah;
        let j = d / n_plan + req.objective.delay_weight_ah_per_h * pd / 3600.0;
        let err = (j - r.objective.total_ah).abs() / j;
        row.j_rel_error = row.j_rel_error.max(err);
    }
}

/// The request bodies DIR/req-K.json (as `scripts/lfp-judge.py gen` writes them), in K's
/// order.
fn read_dir_requests(dir: &Path) -> Vec<Value> {
    let mut out = Vec::new();
    for k in 0.. {
        let path = dir.join(format!("req-{k}.json"));
        let Ok(text) = std::fs::read_to_string(&path) else {
            break;
        };
        let mut v: Value = serde_json::from_str(&text).unwrap();
        if let Some(o) = v.as_object_mut() {
            o.remove("decisions");
            o.remove("objective");
        }
        out.push(v);
    }
    out
}
