//! The SOC blocks of seeded real plans and their figures under our fitted cell models,
//! for scripts/cells.sh to compare with the `blast-lite` package (docs/model.md §3.4
//! item 1): `cargo run --release --example cells_profiles -- OUT.json`.
//!
//! Each case is one plan's or one baseline's duty (its horizon's SOC path repeated to a
//! day, sampled every 60 s) under one cell, for a new battery, with our capacity at
//! min(`years_at`, end of life) and our years to end of life capped at `years_cap`.
//! BLAST-Lite is slow (about 7 ms per window, one window a day), so the cases keep its
//! run short where the cell would live long: the LTO cell is run at 45 °C, inside its
//! tested 30–60 °C, and some cases end life at 10 % fade instead of 20 %.
#[path = "../benches/common/mod.rs"]
mod common;

use amr_planner::model::cells::{data::CELLS, duty_block, reference_figures, CellModel};
use amr_planner::model::{solve, ScheduleEntry};
use serde_json::{json, Value};

fn main() {
    let out = std::env::args()
        .nth(1)
        .expect("usage: cells_profiles OUT.json");
    let mut cases = Vec::new();
    let plans = [
        ("paper", 24_001, 4, 0.2),
        ("per_group", 24_002, 5, 0.2),
        ("per_group", 24_003, 3, 0.1),
    ];
    for (mode, seed, n, end_of_life_fade) in plans {
        for temperature_c in [25.0, 45.0] {
            let req = common::request(
                n,
                seed,
                json!({"decisions": mode, "vehicle": {"temperature_c": temperature_c}}),
            );
            let result = solve(&req).expect("seeded plan solves");
            for cell in CELLS
                .iter()
                .filter(|c| temperature(c.model) == temperature_c)
            {
                for (series, schedule) in [
                    ("plan", &result.schedule),
                    ("baseline", &result.baseline.schedule),
                ] {
                    cases.push(case(
                        format!("{mode}-{seed}-{series}"),
                        cell.model,
                        temperature_c,
                        1.0 - end_of_life_fade,
                        schedule,
                    ));
                }
            }
        }
    }
    let doc = json!({"cases": cases});
    std::fs::write(&out, serde_json::to_string(&doc).expect("serialises")).expect("writes OUT");
    eprintln!(
        "cells_profiles: {} cases in {out}",
        doc["cases"].as_array().map_or(0, Vec::len)
    );
}

/// The LTO cell barely ages at 25 °C (30 years of it take BLAST-Lite over a minute);
/// 45 °C is inside its tested range and ends its life sooner.
fn temperature(model: CellModel) -> f64 {
    if model == CellModel::NmcLto10ah {
        45.0
    } else {
        25.0
    }
}

fn case(
    name: String,
    model: CellModel,
    temperature_c: f64,
    q_end: f64,
    schedule: &[ScheduleEntry],
) -> Value {
    let cell = model.cell().expect("a fitted cell");
    let (block, repeats) = duty_block(schedule);
    let (years_at, years_cap) = (10.0, 30.0);
    let (q_at, years) = reference_figures(cell, temperature_c, &block, q_end, years_at, years_cap);
    json!({
        "name": name, "cell": model.as_str(), "temperature_c": temperature_c,
        "horizons_per_block": repeats, "q_end": q_end, "years_at": years_at, "years_cap": years_cap,
        "time_s": block.time_s, "soc": block.soc,
        "ours": {"q_at": q_at, "years": years},
    })
}
