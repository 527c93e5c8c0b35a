//! What the fitted cell models (docs/model.md §3.4) cost per call, on the schedules of
//! paper-5 and of a seeded per-group N = 10 request (plan and baseline, 25 °C):
//!
//! - `life`: `Judge::life_days` of a new cell (to end of life at 0.8, capped at 30 years);
//! - `uncapped`: `Judge::life_days_uncapped`, the same without the cap;
//! - `stepper`: the same life window by window (`Cell::run`, the reference);
//! - `used`: `Judge::new` of a battery that has lost 5 % (a new cell aged on the
//!   baseline's duty until it has);
//! - `year`: `Judge::capacity_after` a year (the guard's);
//! - `solve`: a whole solve with the cell chosen (its estimates, the guard, the descent and
//!   `life_by_model`), and under `paper` for reference.
//!
//! `cargo bench --bench cells` runs criterion, then prints a Markdown table for
//! docs/performance.md ("Cell models"): the median per call. A positional filter (a
//! substring of `KIND/MODEL/SCHEDULE`) runs some.

mod common;

use amr_planner::model::cells::profile::{Block, Path};
use amr_planner::model::cells::sim::{Cell, State, Stop};
use amr_planner::model::cells::Judge;
use amr_planner::model::degradation::MAX_LIFE_DAYS;
use amr_planner::model::{solve, CellModel, PlanRequest, ScheduleEntry};
use criterion::Criterion;
use serde_json::{json, Value};
use std::path::{Path as FsPath, PathBuf};
use std::time::Duration;

const FITTED: [CellModel; 3] = [
    CellModel::LfpGr250ah,
    CellModel::Nmc811GrsiLgmj1,
    CellModel::NmcLto10ah,
];

fn paper_5(model: CellModel) -> PlanRequest {
    let mut body: Value =
        serde_json::from_str(include_str!("../examples/paper-5.json")).expect("paper-5 parses");
    body["degradation"] = json!({"model": model.name()});
    serde_json::from_value::<PlanRequest>(body)
        .expect("paper-5 parses")
        .normalized()
        .expect("paper-5 is valid")
}

fn per_group_10(model: CellModel) -> PlanRequest {
    common::request(
        10,
        52,
        json!({"decisions": "per_group", "degradation": {"model": model.name()}}),
    )
}

/// The median per call in ms of one benchmark, from criterion's `new/estimates.json`.
fn median_ms(dir: &FsPath) -> Option<f64> {
    let text = std::fs::read_to_string(dir.join("new").join("estimates.json")).ok()?;
    let v: Value = serde_json::from_str(&text).ok()?;
    Some(v["median"]["point_estimate"].as_f64()? / 1e6)
}

fn main() {
    let out = std::env::var_os("CARGO_TARGET_DIR")
        .map_or_else(|| PathBuf::from("target"), PathBuf::from)
        .join("criterion");
    let mut c = Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(2))
        .output_directory(&out)
        .configure_from_args();
    let filter = std::env::args().skip(1).find(|a| !a.starts_with('-'));
    let selected = |id: &str| filter.as_deref().is_none_or(|f| id.contains(f));
    let paper = solve(&paper_5(CellModel::Paper)).expect("paper-5 solves");
    let group = solve(&per_group_10(CellModel::Paper)).expect("the N = 10 request solves");
    let schedules: [(&str, &[ScheduleEntry]); 4] = [
        ("paper-5 plan", &paper.schedule),
        ("paper-5 baseline", &paper.baseline.schedule),
        ("per_group-10 plan", &group.schedule),
        ("per_group-10 baseline", &group.baseline.schedule),
    ];
    let mut ids = Vec::new();
    let mut bench = |id: String, f: &mut dyn FnMut()| {
        if selected(&id) {
            c.bench_function(&id, |b| b.iter(&mut *f));
            ids.push(id);
        }
    };
    for model in FITTED {
        let fit = model.fit().expect("a fitted model");
        let new = Judge::new(fit, 25.0, 0.0, 0.2, &[]);
        for (name, schedule) in schedules {
            let m = model.name();
            bench(format!("life/{m}/{name}"), &mut || {
                std::hint::black_box(new.life_days(schedule));
            });
            bench(format!("uncapped/{m}/{name}"), &mut || {
                std::hint::black_box(new.life_days_uncapped(schedule));
            });
            bench(format!("stepper/{m}/{name}"), &mut || {
                let block = Block::of(&Path::of(schedule)).expect("a block");
                let mut cell = Cell::new(fit, &block, 25.0);
                let stop = Stop {
                    days: MAX_LIFE_DAYS,
                    capacity: 0.8,
                };
                std::hint::black_box(cell.run(State::default(), stop, false));
            });
            bench(format!("year/{m}/{name}"), &mut || {
                std::hint::black_box(new.capacity_after(schedule, 365.0));
            });
        }
        let base = &group.baseline.schedule;
        bench(
            format!("used/{}/per_group-10 baseline", model.name()),
            &mut || {
                std::hint::black_box(Judge::new(fit, 25.0, 0.05, 0.2, base));
            },
        );
    }
    for model in CellModel::ALL {
        for (name, req) in [
            ("paper-5", paper_5(model)),
            ("per_group-10", per_group_10(model)),
        ] {
            bench(format!("solve/{}/{name}", model.name()), &mut || {
                std::hint::black_box(solve(&req).expect("solves"));
            });
        }
    }
    println!("\n| benchmark | median ms |\n|---|---|");
    for id in ids {
        let dir = out.join(id.replace('/', "_"));
        match median_ms(&dir) {
            Some(ms) => println!("| {id} | {ms:.4} |"),
            None => println!("| {id} | - |"),
        }
    }
}
