//! The SOC blocks of seeded real plans and their figures under our fitted cell models,
//! for scripts/cells.sh to compare with the `blast-lite` package (docs/model.md §3.4
//! item 1): `cargo run --release --example cells_profiles -- OUT.json`.
//!
//! Each case is one plan's or one baseline's duty (its horizon's SOC path repeated to a
//! day, sampled every 60 s) under one cell, for a new battery, with our capacity at
//! min(`years_at`, end of life) and our years to end of life capped at `years_cap`.
//! The cases are listed in `plans()`, with why they are what they are.
#[path = "../benches/common/mod.rs"]
mod common;

use amr_planner::model::cells::{duty_block, reference_figures, CellModel};
use amr_planner::model::{solve, ScheduleEntry};
use serde_json::{json, Value};

/// One comparison: a seeded plan (`mode`, `seed`, `groups`) and the cell it runs under.
struct Plan {
    mode: &'static str,
    seed: u64,
    groups: usize,
    model: CellModel,
    temperature_c: f64,
    end_of_life_fade: f64,
    years_cap: f64,
}

/// The cases, chosen so that blast-lite runs for about three minutes in all (it takes
/// about 7 ms a window, and a window is at most a day): the MJ1 cell ends its life in
/// under two years; the LFP cell in 9–13 years, so one plan runs to 20 % fade and the
/// others to 10 %; the LTO cell does not reach end of life in 30 years on these duties
/// (a full run of it takes blast-lite 90–200 s), so it is compared at 45 °C (inside its
/// tested 30–60 °C) over 5 years: its capacity then, and the years capped at 5.
fn plans() -> Vec<Plan> {
    use CellModel::*;
    let p = |mode, seed, groups, model, temperature_c, end_of_life_fade, years_cap| Plan {
        mode,
        seed,
        groups,
        model,
        temperature_c,
        end_of_life_fade,
        years_cap,
    };
    vec![
        p("paper", 24_001, 4, Nmc811GrsiLgmj1, 25.0, 0.2, 30.0),
        p("per_group", 24_002, 5, Nmc811GrsiLgmj1, 25.0, 0.2, 30.0),
        p("per_group", 24_003, 3, Nmc811GrsiLgmj1, 25.0, 0.2, 30.0),
        p("paper", 24_001, 4, LfpGr250ah, 25.0, 0.2, 30.0),
        p("per_group", 24_002, 5, LfpGr250ah, 25.0, 0.1, 30.0),
        p("paper", 24_004, 6, LfpGr250ah, 25.0, 0.1, 30.0),
        p("paper", 24_001, 4, NmcLto10ah, 45.0, 0.2, 5.0),
        p("per_group", 24_002, 5, NmcLto10ah, 45.0, 0.2, 5.0),
    ]
}

fn main() {
    let out = std::env::args()
        .nth(1)
        .expect("usage: cells_profiles OUT.json");
    let mut cases = Vec::new();
    for p in &plans() {
        let req = common::request(
            p.groups,
            p.seed,
            json!({"decisions": p.mode, "vehicle": {"temperature_c": p.temperature_c}}),
        );
        let result = solve(&req).expect("seeded plan solves");
        for (series, schedule) in [
            ("plan", &result.schedule),
            ("baseline", &result.baseline.schedule),
        ] {
            cases.push(case(format!("{}-{}-{series}", p.mode, p.seed), p, schedule));
        }
    }
    let doc = json!({"cases": cases});
    std::fs::write(&out, serde_json::to_string(&doc).expect("serialises")).expect("writes OUT");
    eprintln!(
        "cells_profiles: {} cases in {out}",
        doc["cases"].as_array().map_or(0, Vec::len)
    );
}

fn case(name: String, p: &Plan, schedule: &[ScheduleEntry]) -> Value {
    let cell = p.model.cell().expect("a fitted cell");
    let (block, repeats) = duty_block(schedule);
    let q_end = 1.0 - p.end_of_life_fade;
    let years_at = 10.0;
    let (q_at, years) =
        reference_figures(cell, p.temperature_c, &block, q_end, years_at, p.years_cap);
    json!({
        "name": name, "cell": p.model.as_str(), "temperature_c": p.temperature_c,
        "horizons_per_block": repeats, "q_end": q_end, "years_at": years_at, "years_cap": p.years_cap,
        "time_s": block.time_s, "soc": block.soc,
        "ours": {"q_at": q_at, "years": years},
    })
}
