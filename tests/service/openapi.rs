//! The committed OpenAPI document is the one the code generates (issue 3, "must show" 7).
//! Regenerate it with `cargo run --release -- openapi > openapi/openapi.json`, or run
//! this test with UPDATE_OPENAPI=1.

use std::path::Path;

#[test]
fn committed_openapi_matches_the_code() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("openapi/openapi.json");
    let generated = amr_planner::http::openapi_json();
    if std::env::var_os("UPDATE_OPENAPI").is_some() {
        std::fs::write(&path, &generated).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "openapi/openapi.json differs from the code; regenerate it with \
         `cargo run --release -- openapi > openapi/openapi.json`"
    );
    let doc: serde_json::Value = serde_json::from_str(&generated).unwrap();
    assert!(doc["openapi"].as_str().unwrap().starts_with("3.1"));
}

#[test]
fn the_binary_prints_the_same_document() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_amr-planner"))
        .arg("openapi")
        .output()
        .unwrap();
    assert!(out.status.success());
    assert_eq!(
        String::from_utf8(out.stdout).unwrap(),
        amr_planner::http::openapi_json()
    );
}

/// Keys of timings, which differ from run to run.
fn is_timing(key: &str) -> bool {
    key.ends_with("_ms")
}

/// Asserts that `example` and `fresh` hold the same keys and values, numbers to a
/// relative 1e-9, timings aside.
fn assert_same(example: &serde_json::Value, fresh: &serde_json::Value, path: &str) {
    use serde_json::Value;
    match (example, fresh) {
        (Value::Object(a), Value::Object(b)) => {
            let keys_a: Vec<_> = a.keys().collect();
            let keys_b: Vec<_> = b.keys().collect();
            assert_eq!(keys_a, keys_b, "keys of {path}");
            for (key, value) in a {
                if !is_timing(key) {
                    assert_same(value, &b[key], &format!("{path}.{key}"));
                }
            }
        }
        (Value::Array(a), Value::Array(b)) => {
            assert_eq!(a.len(), b.len(), "length of {path}");
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                assert_same(x, y, &format!("{path}[{i}]"));
            }
        }
        (Value::Number(a), Value::Number(b)) => {
            let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
            assert!(
                (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1e-12),
                "{path}: example {a}, fresh solve {b}"
            );
        }
        _ => assert_eq!(example, fresh, "{path}"),
    }
}

type Time = chrono::DateTime<chrono::Utc>;

/// An example's fixed creation time, and start and finish times that add up to a solve of
/// `total_ms`.
fn example_times(total_ms: f64) -> (Time, Time, Time) {
    let created: Time = "2026-12-16T09:00:00.000412Z".parse().unwrap();
    let started = created + chrono::Duration::microseconds(493);
    let finished = started + chrono::Duration::microseconds((total_ms * 1e3) as i64);
    (created, started, finished)
}

/// Writes an example file as the API would answer it, pretty, with a final newline.
fn write_example(path: &Path, value: &impl serde::Serialize) {
    let mut text = serde_json::to_string_pretty(value).unwrap();
    text.push('\n');
    std::fs::write(path, text).unwrap();
}

/// A plan example of the OpenAPI document is what solving its request example gives
/// today. `UPDATE_EXAMPLES=1` rewrites it from a fresh solve, with a fixed id and times
/// that add up to the solve's own timings. Returns the example's result.
fn check_plan_example(
    request_text: &str,
    example: fn() -> amr_planner::http::plans::Plan,
    file: &str,
) -> amr_planner::model::PlanResult {
    use amr_planner::http::plans::Plan;
    use amr_planner::store::PlanStatus;

    let request = amr_planner::model::parse_request(request_text.as_bytes())
        .unwrap()
        .normalized()
        .unwrap();
    let result = amr_planner::model::solve(&request).unwrap();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
    if std::env::var_os("UPDATE_EXAMPLES").is_some() {
        let (created, started, finished) = example_times(result.solver.total_ms);
        let plan = Plan {
            id: "0193e7a2-5c40-7d1e-9b6a-3f2c8e4d1a07".into(),
            status: PlanStatus::Succeeded,
            label: request.label.clone(),
            created_at: created,
            started_at: Some(started),
            finished_at: Some(finished),
            request: request.clone(),
            result: Some(result.clone()),
            error: None,
            progress: None,
            notify: None,
        };
        write_example(&path, &plan);
    }
    let example = example();
    assert_eq!(example.status, PlanStatus::Succeeded);
    assert_eq!(example.label, request.label);
    assert_same(
        &serde_json::to_value(&example.request).unwrap(),
        &serde_json::to_value(&request).unwrap(),
        "request",
    );
    assert_same(
        &serde_json::to_value(example.result.as_ref().unwrap()).unwrap(),
        &serde_json::to_value(&result).unwrap(),
        "result",
    );
    example.result.unwrap()
}

/// The fleet plan example (`examples/fleet-plan-night-shift.json`) is what solving the
/// fleet request example gives today. `UPDATE_EXAMPLES=1` rewrites it.
#[test]
fn the_fleet_plan_example_is_a_solve_of_its_request() {
    use amr_planner::http::examples;
    use amr_planner::http::fleet_plans::FleetPlan;
    use amr_planner::model::fleet::{solve_fleet, FleetRequest};
    use amr_planner::store::PlanStatus;
    let request = amr_planner::model::validate::parse_body::<FleetRequest>(
        examples::FLEET_REQUEST.as_bytes(),
    )
    .unwrap()
    .normalized()
    .unwrap();
    let result = solve_fleet(&request);
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/fleet-plan-night-shift.json");
    if std::env::var_os("UPDATE_EXAMPLES").is_some() {
        let (created, started, finished) = example_times(result.solver.total_ms);
        let plan = FleetPlan {
            id: "0193e7a2-5c40-7d1e-9b6a-3f2c8e4d1b19".into(),
            status: PlanStatus::Succeeded,
            label: request.label.clone(),
            created_at: created,
            started_at: Some(started),
            finished_at: Some(finished),
            request: request.clone(),
            result: Some(result.clone()),
            error: None,
            progress: None,
            notify: None,
        };
        write_example(&path, &plan);
    }
    let example = examples::fleet_plan();
    assert_eq!(example.status, PlanStatus::Succeeded);
    assert_same(
        &serde_json::to_value(&example.request).unwrap(),
        &serde_json::to_value(&request).unwrap(),
        "request",
    );
    assert_same(
        &serde_json::to_value(example.result.as_ref().unwrap()).unwrap(),
        &serde_json::to_value(&result).unwrap(),
        "result",
    );
}

/// The plan example of the OpenAPI document (`examples/plan-paper-5.json`) is what
/// solving the request example gives today.
#[test]
fn the_plan_example_is_a_solve_of_the_request_example() {
    use amr_planner::http::examples;
    let result = check_plan_example(
        examples::REQUEST,
        examples::plan,
        "examples/plan-paper-5.json",
    );
    // The example is the paper's case study: S̄ = 0.59 (checked against the paper in
    // tests/engine_reference.rs).
    let target = result.decisions.target_soc.unwrap();
    assert!((target - 0.59).abs() < 1e-9, "{target}");
}

/// The just-in-time example (`examples/plan-paper-5-just-in-time.json`) is what solving
/// its request gives today: paper-5 charging just in time (docs/model.md §2.1, §8).
#[test]
fn the_just_in_time_plan_example_is_a_solve_of_its_request() {
    use amr_planner::http::examples;
    let result = check_plan_example(
        examples::REQUEST_JUST_IN_TIME,
        examples::plan_just_in_time,
        "examples/plan-paper-5-just-in-time.json",
    );
    // docs/model.md §8: v = 2 m/s, the charge of a group with idle ends at the next release.
    assert!((result.decisions.speed_mps.unwrap() - 2.0).abs() < 1e-9);
    let g1 = &result.schedule[0];
    assert!(g1.idle_s > 0.0);
    assert!(
        (g1.charge_start_s.unwrap() + g1.charge_s - 10_800.0).abs() < 1e-6,
        "{g1:?}"
    );
}

/// Every response of every operation carries an example, and `POST /plans` one of its
/// request body; the problems say what their status says.
#[test]
fn every_operation_has_an_example() {
    let doc: serde_json::Value = serde_json::from_str(&amr_planner::http::openapi_json()).unwrap();
    let mut operations = 0;
    for (path, item) in doc["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            operations += 1;
            for (status, response) in op["responses"].as_object().unwrap() {
                let no_content = serde_json::Map::new();
                let contents = response["content"].as_object().unwrap_or(&no_content);
                assert!(
                    !contents.is_empty() || status == "204",
                    "{method} {path} {status} has no content"
                );
                for (media, content) in contents {
                    // One example, or named ones (the first stands for them here).
                    let example = content.get("example").or_else(|| {
                        content
                            .get("examples")
                            .and_then(|e| e.as_object())
                            .and_then(|e| e.values().next())
                            .map(|e| &e["value"])
                    });
                    assert!(
                        example.is_some(),
                        "{method} {path} {status} {media} has no example"
                    );
                    if media == "application/problem+json" {
                        assert_eq!(
                            example.unwrap()["status"].as_u64().unwrap().to_string(),
                            *status,
                            "{method} {path}"
                        );
                    }
                }
            }
        }
    }
    // 15 of plans, fleet plans and operations; 1 of the fleet plans' VDA 5050
    // rendering; 5 of robots; 10 of shifts (create, list, get, delete, groups, replan,
    // end, timeline, gantt.svg, vda5050).
    assert_eq!(operations, 31);
    let body = &doc["paths"]["/plans"]["post"]["requestBody"]["content"]["application/json"];
    let examples = body["examples"].as_object().unwrap();
    assert_eq!(examples.len(), 2);
    for (name, example) in examples {
        assert_eq!(
            example["value"]["task_groups"].as_array().unwrap().len(),
            5,
            "{name}"
        );
    }
}

/// The numbers in `text` after `after` (the first of them, or both of a `[a, b]`).
fn numbers_after(text: &str, after: &str) -> Vec<f64> {
    let Some((_, rest)) = text.split_once(after) else {
        return Vec::new();
    };
    let rest = rest.trim_start();
    let token = if rest.starts_with('[') {
        rest.split_inclusive(']').next()
    } else {
        rest.split(|c: char| c.is_whitespace() || c == '|').next()
    };
    token
        .unwrap_or_default()
        .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-'))
        .filter_map(|t| t.trim_end_matches('.').parse().ok())
        .collect()
}

/// The vehicle's defaults are `Vehicle::default()`'s everywhere a reader meets them: in
/// deserialisation, in the schema's `default`, in each field's description and in the
/// table of docs/model.md §1 (issue 21, "defaults written once").
#[test]
fn vehicle_defaults_are_written_once() {
    use amr_planner::model::Vehicle;
    let defaults = serde_json::to_value(Vehicle::default()).unwrap();
    let parsed: Vehicle = serde_json::from_str("{}").unwrap();
    assert_eq!(parsed, Vehicle::default(), "serde's defaults");
    let doc: serde_json::Value = serde_json::from_str(&amr_planner::http::openapi_json()).unwrap();
    let properties = doc["components"]["schemas"]["Vehicle"]["properties"]
        .as_object()
        .unwrap();
    let model_md =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/model.md"))
            .unwrap();
    let fields = defaults.as_object().unwrap();
    assert_eq!(fields.len(), properties.len());
    for (field, value) in fields {
        let expected: Vec<f64> = match value {
            serde_json::Value::Number(n) => vec![n.as_f64().unwrap()],
            serde_json::Value::Object(range) => ["min", "max"]
                .iter()
                .map(|k| range[*k].as_f64().unwrap())
                .collect(),
            // final_soc: none, it follows initial_soc.
            _ => Vec::new(),
        };
        let property = &properties[field];
        if value.is_number() {
            assert_eq!(
                &property["default"], value,
                "the schema's default of {field}"
            );
        }
        let description = property["description"].as_str().unwrap();
        let row = model_md
            .lines()
            .find(|l| l.contains(&format!("| `vehicle.{field}` |")))
            .unwrap_or_else(|| panic!("docs/model.md §1 has no row for vehicle.{field}"));
        if expected.is_empty() {
            assert!(description.contains("equal to `initial_soc`"), "{field}");
            assert!(row.contains("= S_0"), "{field}: {row}");
            continue;
        }
        assert_eq!(
            numbers_after(description, "Default"),
            expected,
            "the description of {field}: {description}"
        );
        assert_eq!(
            numbers_after(row, &format!("`vehicle.{field}` |")),
            expected,
            "docs/model.md §1 on {field}: {row}"
        );
    }
}
