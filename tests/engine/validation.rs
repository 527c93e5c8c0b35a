//! Every rule of docs/model.md §7 reports the field path that breaks it.

use amr_planner::model::{parse_request, ParseError, PlanRequest};
use serde_json::{json, Value};

fn base() -> Value {
    serde_json::from_str(include_str!("../../examples/paper-5.json")).unwrap()
}

/// Sets `path` (dotted, with `[i]` for arrays) of the JSON to `value`.
fn set(mut v: Value, path: &str, value: Value) -> Value {
    let mut cur = &mut v;
    let parts: Vec<&str> = path.split('.').collect();
    for (n, part) in parts.iter().enumerate() {
        let (key, index) = match part.find('[') {
            Some(i) => {
                let (key, index) = part.split_at(i);
                let index = index.trim_start_matches('[').trim_end_matches(']');
                (key, Some(index.parse::<usize>().unwrap()))
            }
            None => (*part, None),
        };
        let last = n + 1 == parts.len();
        if last && index.is_none() {
            cur[key] = value;
            return v;
        }
        if cur.get(key).is_none() {
            cur[key] = json!({});
        }
        cur = &mut cur[key];
        if let Some(i) = index {
            if last {
                cur[i] = value;
                return v;
            }
            cur = &mut cur[i];
        }
    }
    v
}

/// The field paths the request is rejected with (parse or validation).
fn rejected_fields(v: &Value) -> Vec<String> {
    let body = serde_json::to_vec(v).unwrap();
    match parse_request(&body) {
        Err(ParseError::Invalid(errors)) => errors.into_iter().map(|e| e.field).collect(),
        Err(ParseError::Syntax(e)) => panic!("syntax error for valid JSON: {e}"),
        Ok(req) => match req.normalized() {
            Ok(_) => vec![],
            Err(errors) => errors.into_iter().map(|e| e.field).collect(),
        },
    }
}

fn assert_rejects(path: &str, value: Value, field: &str) {
    let v = set(base(), path, value.clone());
    let fields = rejected_fields(&v);
    assert!(
        fields.iter().any(|f| f == field),
        "{path} = {value}: expected an error at {field}, got {fields:?}"
    );
}

#[test]
fn the_reference_request_is_valid() {
    assert!(rejected_fields(&base()).is_empty());
    let per_group = set(base(), "decisions", json!("per_group"));
    assert!(rejected_fields(&per_group).is_empty());
}

#[test]
fn min_above_max_is_rejected() {
    assert_rejects(
        "vehicle.speed_mps",
        json!({"min": 2.5, "max": 2.0}),
        "vehicle.speed_mps",
    );
    assert_rejects(
        "vehicle.c_rate",
        json!({"min": 1.0, "max": 0.5}),
        "vehicle.c_rate",
    );
    let v = set(
        set(base(), "vehicle.max_soc", json!(0.5)),
        "vehicle.reserve_soc",
        json!(0.6),
    );
    assert!(rejected_fields(&v).contains(&"vehicle.reserve_soc".to_string()));
}

#[test]
fn values_outside_their_physical_range_are_rejected() {
    for field in [
        "vehicle.reserve_soc",
        "vehicle.max_soc",
        "vehicle.initial_soc",
        "vehicle.final_soc",
        "baseline.target_soc",
    ] {
        assert_rejects(field, json!(1.2), field);
        assert_rejects(field, json!(-0.1), field);
    }
    for field in [
        "vehicle.capacity_ah",
        "vehicle.nominal_voltage_v",
        "vehicle.energy_kwh_per_km",
    ] {
        assert_rejects(field, json!(0.0), field);
        assert_rejects(field, json!(-1.0), field);
    }
    assert_rejects(
        "vehicle.speed_mps",
        json!({"min": 0.0, "max": 2.0}),
        "vehicle.speed_mps.min",
    );
    assert_rejects(
        "vehicle.c_rate",
        json!({"min": -1.0, "max": 2.0}),
        "vehicle.c_rate.min",
    );
    assert_rejects(
        "vehicle.temperature_c",
        json!(-41.0),
        "vehicle.temperature_c",
    );
    assert_rejects(
        "vehicle.temperature_c",
        json!(81.0),
        "vehicle.temperature_c",
    );
    assert_rejects(
        "vehicle.capacity_fade_ah",
        json!(-1.0),
        "vehicle.capacity_fade_ah",
    );
    assert_rejects(
        "vehicle.capacity_fade_ah",
        json!(100.0),
        "vehicle.capacity_fade_ah",
    );
    assert_rejects(
        "objective.delay_weight_ah_per_h",
        json!(-0.1),
        "objective.delay_weight_ah_per_h",
    );
    assert_rejects(
        "degradation.end_of_life_fade",
        json!(0.0),
        "degradation.end_of_life_fade",
    );
    assert_rejects(
        "degradation.cycle.c_rate_j_per_mol",
        json!(-1.0),
        "degradation.cycle.c_rate_j_per_mol",
    );
}

#[test]
fn task_group_counts_distances_and_windows_are_checked() {
    assert_rejects("task_groups", json!([]), "task_groups");
    let many: Vec<Value> = (0..10_001)
        .map(|_| json!({"distance_m": 100, "window_s": 600}))
        .collect();
    assert_rejects("task_groups", json!(many), "task_groups");
    assert_rejects(
        "task_groups[2].distance_m",
        json!(-5.0),
        "task_groups[2].distance_m",
    );
    assert_rejects(
        "task_groups[2].distance_m",
        json!(0.0),
        "task_groups[2].distance_m",
    );
    assert_rejects(
        "task_groups[4].window_s",
        json!(0.0),
        "task_groups[4].window_s",
    );
    assert_rejects("task_groups[1].id", json!("g1"), "task_groups[1].id");
}

#[test]
fn grid_and_solver_limits_are_checked() {
    for v in [0, 17] {
        assert_rejects(
            "linearization.soc_intervals",
            json!(v),
            "linearization.soc_intervals",
        );
        assert_rejects(
            "linearization.time_intervals",
            json!(v),
            "linearization.time_intervals",
        );
    }
    assert_rejects("solver.time_limit_s", json!(0.0), "solver.time_limit_s");
    assert_rejects("solver.time_limit_s", json!(600.5), "solver.time_limit_s");
    assert!(rejected_fields(&set(base(), "solver.time_limit_s", json!(600.0))).is_empty());
    assert_rejects("solver.mip_rel_gap", json!(-0.1), "solver.mip_rel_gap");
}

#[test]
fn a_group_that_cannot_be_done_on_one_charge_names_its_delta_soc_and_the_limit() {
    // ΔS = 40 000 m · 0.1 Wh/m / 4800 Wh = 0.8333 > 1.0 − 0.2.
    let v = set(base(), "task_groups[3].distance_m", json!(40_000.0));
    let req: PlanRequest = serde_json::from_value(v).unwrap();
    let errors = req.normalized().unwrap_err();
    let e = errors
        .iter()
        .find(|e| e.field == "task_groups[3].distance_m")
        .expect("error at task_groups[3].distance_m");
    assert!(e.message.contains("g4"), "{}", e.message);
    assert!(e.message.contains("0.8333"), "{}", e.message);
    assert!(e.message.contains("0.8000"), "{}", e.message);
}

#[test]
fn per_group_mode_checks_the_initial_and_final_soc() {
    // g1 needs ΔS = 0.1875: from 0.3 that leaves 0.1125 < 0.2.
    let v = set(
        set(base(), "decisions", json!("per_group")),
        "vehicle.initial_soc",
        json!(0.3),
    );
    assert!(rejected_fields(&v).contains(&"vehicle.initial_soc".to_string()));
    // The same start is fine in paper mode, where the robot starts at the target SOC.
    let v = set(base(), "vehicle.initial_soc", json!(0.3));
    assert!(rejected_fields(&v).is_empty());
    let v = set(
        set(base(), "decisions", json!("per_group")),
        "vehicle.final_soc",
        json!(0.1),
    );
    assert!(rejected_fields(&v).contains(&"vehicle.final_soc".to_string()));
    let v = set(
        set(
            set(base(), "decisions", json!("per_group")),
            "vehicle.max_soc",
            json!(0.7),
        ),
        "vehicle.final_soc",
        json!(0.75),
    );
    assert!(rejected_fields(&v).contains(&"vehicle.final_soc".to_string()));
}

#[test]
fn non_finite_numbers_are_rejected() {
    let mut req: PlanRequest = serde_json::from_value(base()).unwrap();
    req.vehicle.capacity_ah = f64::NAN;
    req.task_groups[1].window_s = f64::INFINITY;
    req.degradation.cycle.k1 = f64::NEG_INFINITY;
    let fields: Vec<String> = req
        .normalized()
        .unwrap_err()
        .into_iter()
        .map(|e| e.field)
        .collect();
    for f in [
        "vehicle.capacity_ah",
        "task_groups[1].window_s",
        "degradation.cycle.k1",
    ] {
        assert!(
            fields.contains(&f.to_string()),
            "{f} missing from {fields:?}"
        );
    }
}

#[test]
fn all_violations_are_reported_at_once() {
    let v = set(
        set(
            set(base(), "task_groups[0].distance_m", json!(-1.0)),
            "task_groups[4].window_s",
            json!(-2.0),
        ),
        "vehicle.temperature_c",
        json!(100.0),
    );
    let fields = rejected_fields(&v);
    for f in [
        "task_groups[0].distance_m",
        "task_groups[4].window_s",
        "vehicle.temperature_c",
    ] {
        assert!(
            fields.contains(&f.to_string()),
            "{f} missing from {fields:?}"
        );
    }
}

#[test]
fn unknown_and_mistyped_fields_name_their_path() {
    assert_eq!(
        rejected_fields(&set(base(), "vehicle.capacity_amps", json!(3))),
        ["vehicle.capacity_amps"]
    );
    let fields = rejected_fields(&set(base(), "task_groups[1].distance_m", json!("far")));
    assert_eq!(fields, ["task_groups[1].distance_m"]);
    let fields = rejected_fields(&set(base(), "decisions", json!("greedy")));
    assert_eq!(fields, ["decisions"]);
    let fields = rejected_fields(&set(base(), "objective.charge_timing", json!("later")));
    assert_eq!(fields, ["objective.charge_timing"]);
    let body = br#"{"task_groups": [{"distance_m": 1}]"#;
    assert!(matches!(parse_request(body), Err(ParseError::Syntax(_))));
}

#[test]
fn defaults_are_filled_in_the_normalised_request() {
    let v = json!({"decisions": "per_group", "vehicle": {"initial_soc": 0.7},
                   "task_groups": [{"distance_m": 1000, "window_s": 600}, {"id": "x", "distance_m": 1000, "window_s": 600}]});
    let req = serde_json::from_value::<PlanRequest>(v)
        .unwrap()
        .normalized()
        .unwrap();
    let out = serde_json::to_value(&req).unwrap();
    assert_eq!(out["vehicle"]["final_soc"], json!(0.7));
    assert_eq!(out["task_groups"][0]["id"], json!("g1"));
    assert_eq!(out["task_groups"][1]["id"], json!("x"));
    assert_eq!(out["vehicle"]["capacity_ah"], json!(100.0));
    assert_eq!(
        out["linearization"],
        json!({"soc_intervals": 1, "time_intervals": 1})
    );
    assert_eq!(out["degradation"]["calendar"]["alpha"], json!(30.0));
    assert_eq!(out["objective"]["calendar_aging"], json!("whole_horizon"));
    assert_eq!(out["objective"]["charge_timing"], json!("after_tasks"));
}

#[test]
fn the_default_grid_depends_on_the_calendar_form_and_timing_and_a_given_count_is_kept() {
    let grid = |fields: serde_json::Value| {
        let mut v = json!({"task_groups": [{"distance_m": 1000, "window_s": 600}]});
        for (k, x) in fields.as_object().unwrap() {
            v[k] = x.clone();
        }
        let req = serde_json::from_value::<PlanRequest>(v)
            .unwrap()
            .normalized()
            .unwrap();
        (
            req.linearization.soc_intervals.unwrap(),
            req.linearization.time_intervals.unwrap(),
        )
    };
    assert_eq!(grid(json!({})), (1, 1));
    assert_eq!(
        grid(json!({"objective": {"calendar_aging": "idle_only"}})),
        (2, 4)
    );
    assert_eq!(
        grid(json!({"objective": {"calendar_aging": "idle_only",
                                  "charge_timing": "just_in_time"}})),
        (2, 2)
    );
    assert_eq!(
        grid(json!({"objective": {"charge_timing": "just_in_time"}})),
        (1, 1)
    );
    assert_eq!(
        grid(json!({"objective": {"calendar_aging": "idle_only"},
                    "linearization": {"time_intervals": 8}})),
        (2, 8)
    );
    assert_eq!(
        grid(json!({"linearization": {"soc_intervals": 3, "time_intervals": null}})),
        (3, 1)
    );
}

/// serde's derived `Deserialize` would also read a struct from an array of its fields
/// in order; the schema says objects, so arrays are rejected at their path.
#[test]
fn a_struct_given_as_an_array_of_its_fields_is_rejected_at_its_path() {
    for (path, value) in [
        ("solver", json!([10, 0.0001])),
        ("linearization", json!([null, null])),
        ("linearization", json!([2, 4])),
        ("vehicle", json!([100])),
        ("vehicle.speed_mps", json!([0.5, 2.0])),
        ("vehicle.c_rate", json!([0.5, 2.0])),
        ("objective", json!(["whole_horizon", 0.01])),
        ("baseline", json!([0.8])),
        ("degradation", json!([])),
        (
            "degradation.cycle",
            json!([-4.092e-4, -2.167, 1.408e-5, 6.130]),
        ),
        ("degradation.calendar", json!([])),
        ("task_groups[1]", json!([1000, 600])),
    ] {
        let body = serde_json::to_vec(&set(base(), path, value.clone())).unwrap();
        match parse_request(&body) {
            Err(ParseError::Invalid(errors)) => {
                assert_eq!(errors.len(), 1, "{path} = {value}: {errors:?}");
                assert_eq!(errors[0].field, path, "{value}");
                assert!(
                    errors[0].message.contains("expected an object"),
                    "{path}: {}",
                    errors[0].message
                );
            }
            other => panic!("{path} = {value} was not rejected: {other:?}"),
        }
    }
    let whole = serde_json::to_vec(&json!([[{"distance_m": 1000, "window_s": 600}]])).unwrap();
    assert!(matches!(parse_request(&whole), Err(ParseError::Invalid(e)) if e[0].field.is_empty()));
}

/// A per-group request whose model would hold more than `MAX_GROUP_CELLS` groups × grid
/// cells is refused at `linearization`; at the cap it is accepted, and paper mode, which
/// has no products, has no cap.
#[test]
fn per_group_models_past_the_groups_times_cells_cap_are_refused() {
    use amr_planner::model::validate::MAX_GROUP_CELLS;
    let request = |n: u64, mode: &str, grid: (u32, u32)| {
        let groups: Vec<Value> = (0..n)
            .map(|_| json!({"distance_m": 9000, "window_s": 10800}))
            .collect();
        json!({"decisions": mode, "task_groups": groups,
               "objective": {"calendar_aging": "idle_only"},
               "linearization": {"soc_intervals": grid.0, "time_intervals": grid.1}})
    };
    // 10 000 groups × 2 × 4 = 80 000 = the cap.
    assert_eq!(MAX_GROUP_CELLS, 10_000 * 2 * 4);
    assert!(rejected_fields(&request(10_000, "per_group", (2, 4))).is_empty());
    assert_eq!(
        rejected_fields(&request(10_000, "per_group", (2, 5))),
        ["linearization"]
    );
    assert_eq!(
        rejected_fields(&request(313, "per_group", (16, 16))),
        ["linearization"]
    );
    assert!(rejected_fields(&request(312, "per_group", (16, 16))).is_empty());
    assert!(rejected_fields(&request(10_000, "paper", (16, 16))).is_empty());
}
