//! The rule-built comparisons of docs/fleet.md §4 against schedules worked out by hand,
//! the bad input of §5 with its field paths, and `amr-planner fleet-solve`.

use amr_planner::model::fleet::{FleetRequest, FleetSchedule};
use amr_planner::model::validate::parse_body;
use amr_planner::model::ParseError;
use serde_json::{json, Value};

use crate::fleet::solve_checked;

/// Two default robots (k_v = 0.1 kWh/km / (100 Ah · 48 V): 9 600 m is ΔS = 0.2), one
/// dock (c̄ = 2 C), a 4-hour horizon.
fn two_robots(groups: Value) -> Value {
    json!({
        "horizon_s": 14400,
        "robots": [{"id": "r0", "vehicle": {"initial_soc": 0.8}},
                   {"id": "r1", "vehicle": {"initial_soc": 0.5}}],
        "chargers": [{"id": "dock"}],
        "task_groups": groups,
    })
}

/// (kind, start, end, soc_start, soc_end) of a robot's segments.
fn line(s: &FleetSchedule, robot: usize) -> Vec<(String, f64, f64, f64, f64)> {
    s.robots[robot]
        .segments
        .iter()
        .map(|x| {
            let kind = serde_json::to_value(x.kind)
                .unwrap()
                .as_str()
                .unwrap()
                .to_string();
            (kind, x.start_s, x.end_s, x.soc_start, x.soc_end)
        })
        .collect()
}

fn assert_line(got: Vec<(String, f64, f64, f64, f64)>, want: &[(&str, f64, f64, f64, f64)]) {
    assert_eq!(got.len(), want.len(), "{got:?}");
    for (g, w) in got.iter().zip(want) {
        assert_eq!(g.0, w.0, "{got:?}");
        for (a, b) in [(g.1, w.1), (g.2, w.2), (g.3, w.3), (g.4, w.4)] {
            assert!((a - b).abs() < 1e-9, "{g:?} against {w:?}");
        }
    }
}

#[test]
fn the_dispatcher_follows_its_rules() {
    // S_b = 0.8 for both. r1 starts at 0.5 and charges to 0.8 first: 3600·0.3/2 = 540 s.
    // g1 (release 0): r0 can start at 0, r1 at 540: r0 drives 9600/2 = 4800 s, then
    // charges 0.6 → 0.8 (360 s) on the dock at 4800. g2 (release 0): r1 starts at 540,
    // ends at 2940, and its charge waits for the dock, booked until 5160: 5160–5340.
    // g3 (release 3600): r0 ready at 5160, r1 at 5340: r0, 5160–9960, then 9960–10320.
    let req = two_robots(json!([
        {"id": "g1", "distance_m": 9600, "release_s": 0},
        {"id": "g2", "distance_m": 4800, "release_s": 0},
        {"id": "g3", "distance_m": 9600, "release_s": 3600},
    ]));
    let (result, _) = solve_checked(&req);
    let d = &result.comparisons.dispatcher;
    assert_line(
        line(d, 0),
        &[
            ("drive", 0.0, 4800.0, 0.8, 0.6),
            ("charge", 4800.0, 5160.0, 0.6, 0.8),
            ("drive", 5160.0, 9960.0, 0.8, 0.6),
            ("charge", 9960.0, 10320.0, 0.6, 0.8),
            ("idle", 10320.0, 14400.0, 0.8, 0.8),
        ],
    );
    assert_line(
        line(d, 1),
        &[
            ("charge", 0.0, 540.0, 0.5, 0.8),
            ("drive", 540.0, 2940.0, 0.8, 0.7),
            ("idle", 2940.0, 5160.0, 0.7, 0.7),
            ("charge", 5160.0, 5340.0, 0.7, 0.8),
            ("idle", 5340.0, 14400.0, 0.8, 0.8),
        ],
    );
    assert!((d.estimate.total_delay_s - (540.0 + 1560.0)).abs() < 1e-9);
}

#[test]
fn the_threshold_manager_follows_its_rules() {
    // g1 (0): both can start at 0 without charging; tie on time, r0 has the higher SOC.
    // g2 (0): r1 at 0 (r0 is busy until 4800). g3 (3600, 9000 m, ΔS 0.1875): r1 (ready
    // 2400, 0.4 − 0.1875 = 0.2125 is above the reserve) starts at 3600, before r0 at
    // 4800, and drives 4500 s. g4 (7200, ΔS 0.3, r1 only): r1 at 0.2125 charges to 1.0
    // first, from 8100 (0.7875 at 2 C = 1417.5 s), and drives 14400/2 = 7200 s from
    // 9517.5 to 16717.5: 2317.5 s late and as much past the horizon. After the last
    // group r0 (0.6 < S_end 0.8) charges to 0.8 when the dock is free, at 9517.5; r1
    // ends at 0.7 ≥ 0.5.
    let req = two_robots(json!([
        {"id": "g1", "distance_m": 9600, "release_s": 0},
        {"id": "g2", "distance_m": 4800, "release_s": 0},
        {"id": "g3", "distance_m": 9000, "release_s": 3600},
        {"id": "g4", "distance_m": 14400, "release_s": 7200, "robots": ["r1"]},
    ]));
    let (result, _) = solve_checked(&req);
    let t = &result.comparisons.threshold;
    assert_line(
        line(t, 0),
        &[
            ("drive", 0.0, 4800.0, 0.8, 0.6),
            ("idle", 4800.0, 9517.5, 0.6, 0.6),
            ("charge", 9517.5, 9877.5, 0.6, 0.8),
            ("idle", 9877.5, 14400.0, 0.8, 0.8),
        ],
    );
    assert_line(
        line(t, 1),
        &[
            ("drive", 0.0, 2400.0, 0.5, 0.4),
            ("idle", 2400.0, 3600.0, 0.4, 0.4),
            ("drive", 3600.0, 8100.0, 0.4, 0.2125),
            ("charge", 8100.0, 9517.5, 0.2125, 1.0),
            ("drive", 9517.5, 16717.5, 1.0, 0.7),
        ],
    );
    assert!((t.estimate.total_delay_s - 2.0 * 2317.5).abs() < 1e-9);
}

fn errors_of(v: Value) -> Vec<(String, String)> {
    let parsed = parse_body::<FleetRequest>(v.to_string().as_bytes());
    let errors = match parsed {
        Ok(req) => req.normalized().err().unwrap_or_default(),
        Err(ParseError::Invalid(e)) => e,
        Err(ParseError::Syntax(s)) => panic!("syntax: {s}"),
    };
    errors.into_iter().map(|e| (e.field, e.message)).collect()
}

fn assert_error(v: Value, field: &str, says: &str) {
    let errors = errors_of(v);
    assert!(
        errors.iter().any(|(f, m)| f == field && m.contains(says)),
        "no error at {field} saying {says:?}: {errors:?}"
    );
}

#[test]
fn bad_fleet_input_names_its_field() {
    let g = |id: &str, robots: Value| json!({"id": id, "distance_m": 5000, "release_s": 0, "robots": robots});
    let base = || two_robots(json!([g("g1", json!(null))]));
    assert!(errors_of(base()).is_empty(), "{:?}", errors_of(base()));
    let mut v = base();
    v["robots"] = json!([]);
    assert_error(v, "robots", "1 to 1000");
    let mut v = base();
    v["chargers"] = json!([]);
    assert_error(v, "chargers", "1 to 1000");
    let mut v = base();
    v["task_groups"] = json!([]);
    assert_error(v, "task_groups", "1 to 10000");
    let mut v = base();
    v["robots"][1]["id"] = json!("r0");
    assert_error(v, "robots[1].id", "unique");
    let mut v = base();
    v["chargers"] = json!([{"id": "a"}, {"id": "a"}]);
    assert_error(v, "chargers[1].id", "unique");
    let v = two_robots(json!([g("g1", json!(null)), g("g1", json!(null))]));
    assert_error(v, "task_groups[1].id", "unique");
    assert_error(
        two_robots(json!([g("g1", json!([]))])),
        "task_groups[0].robots",
        "at least one",
    );
    assert_error(
        two_robots(json!([g("g1", json!(["r9"]))])),
        "task_groups[0].robots[0]",
        "r9",
    );
    let long = json!([{"id": "far", "distance_m": 50000, "release_s": 0}]);
    assert_error(
        two_robots(long),
        "task_groups[0].distance_m",
        "38399.99999999999 m",
    );
    let mut v = base();
    v["chargers"] = json!([{"id": "slow", "max_c_rate": 0.3}]);
    assert_error(v, "robots[0].vehicle.c_rate.min", "no charger");
    let mut v = base();
    v["robots"][0]["vehicle"]["initial_soc"] = json!(0.1);
    assert_error(v, "robots[0].vehicle.initial_soc", "[reserve_soc, max_soc]");
    let mut v = base();
    v["robots"][1]["vehicle"]["final_soc"] = json!(0.1);
    assert_error(v, "robots[1].vehicle.final_soc", "[reserve_soc, max_soc]");
    let mut v = base();
    v["task_groups"][0]["release_s"] = json!(14400);
    assert_error(v, "task_groups[0].release_s", "[0, horizon_s)");
    let mut v = base();
    v["robots"][0]["available_from_s"] = json!(-1);
    assert_error(v, "robots[0].available_from_s", "[0, horizon_s)");
    // A robot's own degradation is checked as the fleet's is, at its own path, and its
    // end of life is the one its battery is judged by.
    let mut v = base();
    v["robots"][1]["degradation"] = json!({"model": "lfp_gr_250ah", "end_of_life_fade": 1.5});
    assert_error(v, "robots[1].degradation.end_of_life_fade", "(0, 1]");
    let mut v = base();
    v["robots"][1]["degradation"] = json!({"model": "lead_acid"});
    assert_error(v, "robots[1].degradation.model", "unknown variant");
    let mut v = base();
    v["robots"][1]["degradation"] = json!({"cycle": {"c_rate_j_per_mol": -1}});
    assert_error(
        v,
        "robots[1].degradation.cycle.c_rate_j_per_mol",
        "must be ≥ 0",
    );
    let mut v = base();
    v["robots"][0]["degradation"] = json!({"end_of_life_fade": 0.05});
    v["robots"][0]["vehicle"]["capacity_fade_ah"] = json!(5.0);
    assert_error(
        v,
        "robots[0].vehicle.capacity_fade_ah",
        "degradation.end_of_life_fade 0.05",
    );
    let mut v = base();
    let many: Vec<Value> = (0..400).map(|i| json!({"id": format!("r{i}")})).collect();
    let groups: Vec<Value> = (0..300).map(|i| g(&format!("g{i}"), json!(null))).collect();
    v["robots"] = json!(many);
    v["task_groups"] = json!(groups);
    assert_error(v, "task_groups", "over the limit of 100000");
}

fn cli(args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_amr-planner"))
        .args(args)
        .output()
        .unwrap();
    let text = |b: Vec<u8>| String::from_utf8(b).unwrap();
    (
        out.status.code().unwrap(),
        text(out.stdout),
        text(out.stderr),
    )
}

#[test]
fn fleet_solve_prints_the_plan_of_the_example_and_rejects_bad_input_with_exit_2() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/fleet-night-shift.json"
    );
    let (code, out, _) = cli(&["fleet-solve", path]);
    assert_eq!(code, 0);
    let result: Value = serde_json::from_str(&out).unwrap();
    let req: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    crate::fleet_check::check_result(&req, &result).unwrap();
    assert_eq!(result["groups"].as_array().unwrap().len(), 12);
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.json");
    std::fs::write(
        &bad,
        json!({"horizon_s": 100, "robots": [], "chargers": [], "task_groups": []}).to_string(),
    )
    .unwrap();
    let (code, _, err) = cli(&["fleet-solve", bad.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("\"robots\""), "{err}");
}

/// A charger busy until 3 600 s (docs/fleet.md §1, `available_from_s`): no charge of the
/// plan or of a comparison uses it before then (the checker's rule), and the dispatcher,
/// worked by hand: the robot starts at 0.3, below S_b = max(0.8, 0.2 + ΔS, S_end 0.3) = 0.8,
/// so it charges first, from 3 600 s at c̄ = 2 C for 3 600 · 0.5 / 2 = 900 s, and drives g1
/// (10 km at v^U = 2 m/s, 5 000 s) from 4 500 s: 4 500 s late.
#[test]
fn a_charger_busy_until_a_time_is_not_used_before_it() {
    let v = json!({
        "horizon_s": 28800,
        "robots": [{"id": "r1", "vehicle": {"initial_soc": 0.3}}],
        "chargers": [{"id": "c1", "available_from_s": 3600}],
        "task_groups": [{"id": "g1", "distance_m": 10000, "release_s": 0}]
    });
    let (_, out) = crate::fleet::solve_checked(&v);
    let d = &out["comparisons"]["dispatcher"];
    let segs = d["robots"][0]["segments"].as_array().unwrap();
    let charge = segs.iter().find(|s| s["kind"] == "charge").unwrap();
    assert_eq!(charge["start_s"], 3600.0);
    assert!(
        (charge["end_s"].as_f64().unwrap() - 4500.0).abs() < 1e-9,
        "{charge}"
    );
    let g1 = &d["groups"][0];
    assert!(
        (g1["start_s"].as_f64().unwrap() - 4500.0).abs() < 1e-9,
        "{g1}"
    );
    assert!(
        (g1["delay_s"].as_f64().unwrap() - 4500.0).abs() < 1e-9,
        "{g1}"
    );
    let mut v = v;
    v["chargers"][0]["available_from_s"] = json!(28800);
    assert_error(v, "chargers[0].available_from_s", "[0, horizon_s)");
}
