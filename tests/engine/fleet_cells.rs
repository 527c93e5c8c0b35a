//! Fleets under fitted cells (docs/fleet.md §1, §3): each robot is costed, planned and
//! judged under its own `degradation.model`. Every plan passes the independent checker;
//! each robot's objective is re-costed here from its reported segments by the cell
//! (the SOC path built by this file, not by the engine), J_k by its own arithmetic; the
//! plan is never above a comparison under the robots' models; and the robots' lives under
//! every model are reported. blast-lite's own lives of such a fleet are CI's
//! (scripts/cells/fleet_compare.py).

use amr_planner::model::cells::Judge;
use amr_planner::model::{CellModel, ScheduleEntry};
use serde_json::{json, Value};

use crate::fleet::solve_checked;

/// Three robots (one used), two chargers (one capped at 1 C), eight groups over an 8-hour
/// shift; `fleet_degradation` for the fleet, robot r3's own when given.
fn request(fleet_degradation: Value, r3: Option<Value>, aim: &str) -> Value {
    let groups: Vec<Value> = [
        (9000, 0),
        (6500, 0),
        (12000, 1800),
        (4000, 5400),
        (15000, 9000),
        (8000, 14400),
        (7000, 18000),
        (11000, 21600),
    ]
    .iter()
    .enumerate()
    .map(|(i, (d, r))| json!({"id": format!("g{}", i + 1), "distance_m": d, "release_s": r}))
    .collect();
    let mut robots = vec![
        json!({"id": "r1", "vehicle": {"initial_soc": 0.7}}),
        json!({"id": "r2", "vehicle": {"initial_soc": 0.6, "capacity_fade_ah": 3.0}}),
        json!({"id": "r3", "vehicle": {"initial_soc": 0.8}}),
    ];
    if let Some(d) = r3 {
        robots[2]["degradation"] = d;
    }
    json!({
        "horizon_s": 28800,
        "robots": robots,
        "chargers": [{"id": "c1"}, {"id": "c2", "max_c_rate": 1.0}],
        "task_groups": groups,
        "degradation": fleet_degradation,
        "objective": {"aim": aim},
        "solver": {"time_limit_s": 20}
    })
}

/// A robot's reported segments as schedule rows, one segment a row, by this file's own
/// reading of docs/api.md (kind, start_s, end_s, soc_start, soc_end).
fn rows(robot: &Value) -> Vec<ScheduleEntry> {
    let segs = robot["segments"].as_array().unwrap();
    segs.iter()
        .map(|s| {
            let f = |k: &str| s[k].as_f64().unwrap();
            let dur = f("end_s") - f("start_s");
            let kind = s["kind"].as_str().unwrap();
            let (soc0, soc1) = (f("soc_start"), f("soc_end"));
            ScheduleEntry {
                id: String::new(),
                release_s: f("start_s"),
                start_s: f("start_s"),
                delay_s: 0.0,
                drive_s: if kind == "drive" { dur } else { 0.0 },
                charge_s: if kind == "charge" { dur } else { 0.0 },
                charge_start_s: (kind == "charge").then(|| f("start_s")),
                idle_s: if kind == "idle" { dur } else { 0.0 },
                speed_mps: 0.0,
                c_rate: None,
                soc_start: soc0,
                soc_after_tasks: if kind == "drive" { soc1 } else { soc0 },
                soc_after_charge: soc1,
            }
        })
        .collect()
}

/// The robot's fade term re-costed under `model` (a new battery: this file's fleets give
/// the used robot the paper's law or compare it only to itself): one horizon's fade from
/// the cell, and under `life` J_k = (F_EOL − Q_0)/n_k with n_k = life · 86 400 / H_k.
fn recost(robot: &Value, model: CellModel, eol: f64, aim: &str) -> f64 {
    let c_nom = 100.0;
    let judge = Judge::new(model.fit().unwrap(), 25.0, 0.0, eol, &[]);
    let schedule = rows(robot);
    let h_k = robot["segments"].as_array().unwrap().last().unwrap()["end_s"]
        .as_f64()
        .unwrap();
    if aim == "horizon" {
        let f = judge.horizon_fade(&schedule);
        (f.cycling + f.calendar) * c_nom
    } else {
        let n = judge.life_days_uncapped(&schedule) * 86_400.0 / h_k;
        eol * c_nom / n
    }
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs())
}

#[test]
fn a_fleet_of_lfp_robots_is_costed_planned_and_judged_by_its_cell() {
    for aim in ["life", "horizon"] {
        let lfp = json!({"model": "lfp_gr_250ah"});
        // r2 is used: it keeps the paper's law here, so that every cell robot is new.
        let mut v = request(lfp, None, aim);
        v["robots"][1]["degradation"] = json!({"model": "paper"});
        let (_, out) = solve_checked(&v);
        for (k, robot) in out["robots"].as_array().unwrap().iter().enumerate() {
            let want = if k == 1 { "paper" } else { "lfp_gr_250ah" };
            assert_eq!(robot["model"], want, "{aim}: robot {k}");
            let lives = robot["life_by_model"].as_array().unwrap();
            assert_eq!(lives.len(), CellModel::ALL.len());
            let own = lives.iter().find(|m| m["model"] == want).unwrap();
            assert_eq!(
                own["plan_life_days"], robot["estimate"]["projected_life_days"],
                "{aim}: robot {k}'s life under its own model is its estimate's"
            );
            if k == 1 {
                continue;
            }
            let o = &robot["objective"];
            let fade = o["total_ah"].as_f64().unwrap() - o["delay_ah"].as_f64().unwrap();
            let again = recost(robot, CellModel::LfpGr250ah, 0.2, aim);
            assert!(
                close(fade, again, 1e-9),
                "{aim}: robot {k}: reported {fade}, re-costed {again}"
            );
        }
        let plan = out["objective"]["total_ah"].as_f64().unwrap();
        for name in ["dispatcher", "charger_unaware", "threshold"] {
            let theirs = out["comparisons"][name]["objective"]["total_ah"]
                .as_f64()
                .unwrap();
            assert!(plan <= theirs, "{aim}: plan {plan} above {name} {theirs}");
        }
        // The comparisons carry no lives: only the plan's robots are judged against the
        // dispatcher's.
        let d = &out["comparisons"]["dispatcher"]["robots"][0];
        assert!(d.get("life_by_model").is_none(), "{d}");
    }
}

#[test]
fn a_robot_with_a_model_of_its_own_is_planned_by_it_and_the_others_by_the_fleets() {
    let own = json!({"model": "nmc811_grsi_lgmj1", "end_of_life_fade": 0.3});
    let (_, out) = solve_checked(&request(json!({}), Some(own), "life"));
    let robots = out["robots"].as_array().unwrap();
    assert_eq!(robots[0]["model"], "paper");
    assert_eq!(robots[1]["model"], "paper");
    assert_eq!(robots[2]["model"], "nmc811_grsi_lgmj1");
    let o = &robots[2]["objective"];
    let fade = o["total_ah"].as_f64().unwrap() - o["delay_ah"].as_f64().unwrap();
    // Its own end of life (0.3), not the fleet's default 0.2.
    let again = recost(&robots[2], CellModel::Nmc811GrsiLgmj1, 0.3, "life");
    assert!(
        close(fade, again, 1e-9),
        "reported {fade}, re-costed {again}"
    );
    let wrong = recost(&robots[2], CellModel::Nmc811GrsiLgmj1, 0.2, "life");
    assert!(
        !close(fade, wrong, 1e-3),
        "{fade} is the fleet's end of life's {wrong}"
    );
}

#[test]
fn a_fleet_that_names_the_papers_law_is_the_default_fleet() {
    let default = solve_checked(&request(json!({}), None, "life")).1;
    let named = solve_checked(&request(json!({"model": "paper"}), None, "life")).1;
    for key in ["objective", "robots", "comparisons"] {
        assert_eq!(default[key], named[key], "{key}");
    }
}
