//! Telling the robots, the pure part (docs/service.md "Telling the robots"): the
//! rendering of a fleet plan into VDA 5050 `instantActions`, checked against the
//! standard's own schema (tests/fixtures/vda5050/) with the walker of
//! `tests/common/vda5050_schema.rs`, and against the standard's text (§6.9, §6.6), field
//! by field; and the walker itself shown to fail where it should.

use std::collections::HashSet;

use amr_planner::model::fleet::{FleetRequest, FleetResult};
use amr_planner::vda5050::{
    render, Addressee, BlockingType, ChargingActions, RenderStatus, Rendering, RobotKey,
};
use chrono::{DateTime, TimeDelta, Utc};
use serde_json::{json, Value};

use crate::common::vda5050_schema::{at, load, violations};

const NIGHT_SHIFT: &str = include_str!("../../examples/fleet-night-shift.json");
const STORED_PLAN: &str = include_str!("../../examples/fleet-plan-night-shift.json");

fn starts_at() -> DateTime<Utc> {
    "2026-12-16T22:00:00Z".parse().unwrap()
}

/// The example registry: every robot registered as `acme`/`SN-0k`, `amr-02` with a
/// factsheet that allows SOFT charging, `amr-03` NONE, the others with no factsheet.
fn registered(robot: &str) -> Option<Addressee> {
    let blocking = match robot {
        "amr-02" => Some(BlockingType::Soft),
        "amr-03" => Some(BlockingType::None),
        _ => None,
    };
    Some(Addressee {
        key: RobotKey {
            manufacturer: "acme".into(),
            serial_number: robot.replace("amr-", "SN-"),
        },
        charging: blocking.map(|blocking_type| ChargingActions {
            start: true,
            stop: true,
            blocking_type,
        }),
    })
}

/// The example night shift, solved by the engine.
fn solved_night_shift() -> FleetResult {
    let request = amr_planner::model::validate::parse_body::<FleetRequest>(NIGHT_SHIFT.as_bytes())
        .unwrap()
        .normalized()
        .unwrap();
    amr_planner::model::fleet::solve_fleet(&request)
}

fn stored_result() -> Value {
    serde_json::from_str::<Value>(STORED_PLAN).unwrap()["result"].clone()
}

/// A field and the test of its value.
type Rule = (&'static str, fn(&Value) -> bool);

/// One message as the standard's text describes it (§6.9 instantActions, §6.6 action),
/// field by field: required fields with their data types, optional ones typed when
/// present, nothing else. Returns what is wrong.
fn against_the_text(message: &Value) -> Vec<String> {
    let mut wrong = Vec::new();
    let object = message.as_object().unwrap();
    let top: [Rule; 6] = [
        // headerId | uint32
        ("headerId", |v| {
            v.as_u64().is_some_and(|n| n <= u32::MAX as u64)
        }),
        // timestamp | string | ISO 8601, UTC; YYYY-MM-DDTHH:mm:ss.ffZ
        ("timestamp", |v| {
            v.as_str().is_some_and(|s| {
                s.ends_with('Z') && s.len() >= 22 && DateTime::parse_from_rfc3339(s).is_ok()
            })
        }),
        // version | string | [Major].[Minor].[Patch]
        ("version", |v| {
            v.as_str().is_some_and(|s| {
                let parts: Vec<&str> = s.split('.').collect();
                parts.len() == 3 && parts.iter().all(|p| p.parse::<u32>().is_ok())
            })
        }),
        ("manufacturer", Value::is_string),
        ("serialNumber", Value::is_string),
        ("actions", Value::is_array),
    ];
    for (field, ok) in top {
        match object.get(field) {
            Some(v) if ok(v) => {}
            other => wrong.push(format!("{field}: {other:?}")),
        }
    }
    for key in object.keys() {
        if !top.iter().any(|(f, _)| f == key) {
            wrong.push(format!("{key}: not in §6.9"));
        }
    }
    for action in object["actions"].as_array().into_iter().flatten() {
        let action = action.as_object().unwrap();
        let required: [Rule; 3] = [
            ("actionType", Value::is_string),
            ("actionId", Value::is_string),
            // Enum {'NONE', 'SOFT', 'HARD'}
            ("blockingType", |v| {
                ["NONE", "SOFT", "HARD"].contains(&v.as_str().unwrap_or(""))
            }),
        ];
        for (field, ok) in required {
            match action.get(field) {
                Some(v) if ok(v) => {}
                other => wrong.push(format!("action.{field}: {other:?}")),
            }
        }
        for (key, v) in action {
            let optional_ok = match key.as_str() {
                "actionDescription" => v.is_string(),
                "actionParameters" => v.is_array(),
                k => required.iter().any(|(f, _)| *f == k),
            };
            if !optional_ok {
                wrong.push(format!("action.{key}: {v}"));
            }
        }
    }
    wrong
}

/// The "Done when" of issue 36: every message rendered for the example shift is valid
/// against instantActions.schema and the standard's text, and every drive's speed
/// against an order edge's `maxSpeed`.
#[test]
fn every_message_of_the_night_shift_is_valid_vda5050() {
    let result = solved_night_shift();
    let rendering = render("night", &result, starts_at(), registered);
    let schema = load("instantActions");
    let order = load("order");
    let max_speed = at(&order, "/properties/edges/items/properties/maxSpeed");
    let mut messages = 0;
    for robot in &rendering.robots {
        assert_eq!(robot.status, RenderStatus::Rendered, "{}", robot.id);
        for outgoing in &robot.messages {
            let message = serde_json::to_value(&outgoing.instant_actions).unwrap();
            assert_eq!(
                violations(&schema, &message),
                Vec::<String>::new(),
                "{message}"
            );
            assert_eq!(
                against_the_text(&message),
                Vec::<String>::new(),
                "{message}"
            );
            assert_eq!(message["version"], "2.1.0");
            messages += 1;
        }
        for drive in &robot.drives {
            let edge = serde_json::to_value(drive.edge).unwrap();
            assert_eq!(edge.as_object().unwrap().len(), 1, "{edge}");
            assert_eq!(
                violations(max_speed, &edge["maxSpeed"]),
                Vec::<String>::new()
            );
        }
    }
    // Two messages for each charge of the plan, counted from the result itself.
    let plan = serde_json::to_value(&result).unwrap();
    let charges = plan["robots"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| r["segments"].as_array().unwrap())
        .filter(|s| s["kind"] == "charge" && s["end_s"].as_f64() > s["start_s"].as_f64())
        .count();
    assert!(charges > 0);
    assert_eq!(messages, 2 * charges);
}

/// The walker is not a rubber stamp: a missing required field, a wrong type, a value
/// outside an enum, a field the schema does not define and a bad date-time each fail,
/// at their path, and a valid message passes.
#[test]
fn the_schema_checker_fails_where_it_should() {
    let schema = load("instantActions");
    let valid = json!({
        "headerId": 7, "timestamp": "2026-12-16T22:00:00.000Z", "version": "2.1.0",
        "manufacturer": "acme", "serialNumber": "SN-01",
        "actions": [{"actionType": "startCharging", "actionId": "a-1", "blockingType": "HARD"}]
    });
    assert_eq!(violations(&schema, &valid), Vec::<String>::new());
    let broken = |edit: fn(&mut Value)| {
        let mut message = valid.clone();
        edit(&mut message);
        violations(&schema, &message)
    };
    let missing = broken(|m| {
        m["actions"][0].as_object_mut().unwrap().remove("actionId");
    });
    assert_eq!(
        missing,
        ["$.actions[0]: the required field actionId is missing"]
    );
    let missing_top = broken(|m| {
        m.as_object_mut().unwrap().remove("serialNumber");
    });
    assert_eq!(
        missing_top,
        ["$: the required field serialNumber is missing"]
    );
    let wrong_type = broken(|m| m["headerId"] = json!("7"));
    assert_eq!(
        wrong_type,
        ["$.headerId: a string where the schema wants integer"]
    );
    let fraction = broken(|m| m["headerId"] = json!(7.5));
    assert_eq!(
        fraction,
        ["$.headerId: a number where the schema wants integer"]
    );
    let outside = broken(|m| m["actions"][0]["blockingType"] = json!("FIRM"));
    assert_eq!(
        outside,
        [r#"$.actions[0].blockingType: "FIRM" is not one of ["NONE","SOFT","HARD"]"#]
    );
    let lower = broken(|m| m["actions"][0]["blockingType"] = json!("hard"));
    assert_eq!(lower.len(), 1, "{lower:?}");
    let extra = broken(|m| m["actions"][0]["targetSoc"] = json!(0.8));
    assert_eq!(
        extra,
        ["$.actions[0].targetSoc: a field the schema does not define"]
    );
    let date = broken(|m| m["timestamp"] = json!("tonight"));
    assert_eq!(
        date,
        [r#"$.timestamp: "tonight" is not an RFC 3339 date-time"#]
    );
    let not_array = broken(|m| m["actions"] = json!({}));
    assert_eq!(
        not_array,
        ["$.actions: a object where the schema wants array"]
    );
    let parameter = broken(|m| {
        m["actions"][0]["actionParameters"] = json!([{"key": "duration", "value": null}])
    });
    assert_eq!(
        parameter,
        ["$.actions[0].actionParameters[0].value: a null where the schema wants array or boolean or number or string or object"]
    );
    // And the text's own check agrees on the same faults.
    assert!(against_the_text(&valid).is_empty());
    let mut big = valid.clone();
    big["headerId"] = json!(u64::from(u32::MAX) + 1);
    assert_eq!(against_the_text(&big).len(), 1);
}

/// The rendering says what the plan says: times from `starts_at` to the millisecond,
/// a start and a stop per charge, the charge's `soc_end` and C-rate beside them, the
/// drives' speeds, and the blocking type of each robot's factsheet.
#[test]
fn the_rendering_follows_the_stored_example_plan() {
    let result: FleetResult = serde_json::from_value(stored_result()).unwrap();
    let rendering = render("0193e7a2", &result, starts_at(), registered);
    let raw = stored_result();
    for (robot, raw_robot) in rendering
        .robots
        .iter()
        .zip(raw["robots"].as_array().unwrap())
    {
        let charges: Vec<&Value> = raw_robot["segments"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|s| s["kind"] == "charge")
            .collect();
        assert_eq!(robot.charges.len(), charges.len(), "{}", robot.id);
        assert_eq!(robot.messages.len(), 2 * charges.len());
        for (charge, raw_charge) in robot.charges.iter().zip(&charges) {
            let start_s = raw_charge["start_s"].as_f64().unwrap();
            let end_s = raw_charge["end_s"].as_f64().unwrap();
            let ms = |s: f64| TimeDelta::milliseconds((s * 1000.0).round() as i64);
            assert_eq!(charge.start_at, starts_at() + ms(start_s));
            assert_eq!(charge.end_at, starts_at() + ms(end_s));
            assert_eq!(charge.soc_end, raw_charge["soc_end"].as_f64().unwrap());
            assert_eq!(charge.c_rate, raw_charge["c_rate"].as_f64());
            let percent = raw_charge["soc_end"].as_f64().unwrap() * 100.0;
            assert!((charge.stop_at_battery_charge - percent).abs() < 1e-9);
            // Its start and stop messages, by actionId, at its times.
            let sent = |id: &Option<String>| {
                robot
                    .messages
                    .iter()
                    .find(|m| Some(&m.instant_actions.actions[0].action_id) == id.as_ref())
                    .unwrap()
            };
            let start = sent(&charge.start_action_id);
            let stop = sent(&charge.stop_action_id);
            assert_eq!(
                start.instant_actions.actions[0].action_type,
                "startCharging"
            );
            assert_eq!(stop.instant_actions.actions[0].action_type, "stopCharging");
            assert_eq!(start.send_at, charge.start_at);
            assert_eq!(stop.send_at, charge.end_at);
            assert_eq!(
                start.instant_actions.timestamp,
                charge.start_at.format("%Y-%m-%dT%H:%M:%S%.3fZ").to_string()
            );
        }
        let drives = raw_robot["segments"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|s| s["kind"] == "drive");
        let speeds: Vec<(Option<String>, f64)> = drives
            .map(|d| {
                (
                    d["group"].as_str().map(str::to_string),
                    d["speed_mps"].as_f64().unwrap(),
                )
            })
            .collect();
        let rendered: Vec<(Option<String>, f64)> = robot
            .drives
            .iter()
            .map(|d| (d.group.clone(), d.edge.max_speed))
            .collect();
        assert_eq!(rendered, speeds);
        // In send order, header ids counting up from 0, one action each, the robot's
        // identity and factsheet's blocking type on every one.
        let expected_blocking = match robot.id.as_str() {
            "amr-02" => BlockingType::Soft,
            "amr-03" => BlockingType::None,
            _ => BlockingType::Hard,
        };
        assert_eq!(robot.blocking_type, Some(expected_blocking));
        for (n, m) in robot.messages.iter().enumerate() {
            assert_eq!(m.instant_actions.header_id, n as u32);
            assert_eq!(m.instant_actions.actions.len(), 1);
            assert_eq!(
                m.instant_actions.actions[0].blocking_type,
                expected_blocking
            );
            assert_eq!(m.instant_actions.manufacturer, "acme");
            assert_eq!(
                m.instant_actions.serial_number,
                robot.id.replace("amr-", "SN-")
            );
            assert!(m.instant_actions.actions[0].action_parameters.is_empty());
        }
        assert!(robot
            .messages
            .windows(2)
            .all(|w| w[0].send_at <= w[1].send_at));
    }
    // amr-01's first charge, by hand: 8246.031249999998 s after 22:00 is 00:17:26.031.
    let first = &rendering.robots[0].messages[0];
    assert_eq!(first.instant_actions.timestamp, "2026-12-17T00:17:26.031Z");
}

fn action_ids(rendering: &Rendering) -> Vec<String> {
    rendering
        .robots
        .iter()
        .flat_map(|r| &r.messages)
        .flat_map(|m| &m.instant_actions.actions)
        .map(|a| a.action_id.clone())
        .collect()
}

/// `actionId`s are UUIDs, unique in a rendering and across renderings of other plans
/// or other starts, and the same when the same plan is rendered at the same start.
#[test]
fn action_ids_are_unique_and_stable() {
    let result: FleetResult = serde_json::from_value(stored_result()).unwrap();
    let one = render("plan-a", &result, starts_at(), registered);
    let ids = action_ids(&one);
    assert_eq!(ids.iter().collect::<HashSet<_>>().len(), ids.len());
    for id in &ids {
        assert!(uuid::Uuid::parse_str(id).is_ok(), "{id}");
    }
    assert_eq!(
        action_ids(&render("plan-a", &result, starts_at(), registered)),
        ids
    );
    let later = render(
        "plan-a",
        &result,
        starts_at() + TimeDelta::hours(24),
        registered,
    );
    let other = render("plan-b", &result, starts_at(), registered);
    let all: HashSet<String> = ids
        .iter()
        .chain(&action_ids(&later))
        .chain(&action_ids(&other))
        .cloned()
        .collect();
    assert_eq!(all.len(), 3 * ids.len());
}

/// A robot with no registered identity gets its charges and drives, no message; one
/// whose factsheet lacks `stopCharging` likewise; a stop and a start at the same time go
/// out stop first.
#[test]
fn unregistered_robots_get_no_message_and_a_stop_goes_before_a_start() {
    let mut raw = stored_result();
    // amr-01 charges at dock-1 and then, at once, at dock-2.
    let segments = raw["robots"][0]["segments"].as_array_mut().unwrap();
    segments[3]["end_s"] = json!(8500.0);
    segments.insert(
        4,
        json!({"kind": "charge", "start_s": 8500.0, "end_s": 9000.0, "soc_start": 0.5,
               "soc_end": 0.5547178819444446, "charger": "dock-2", "c_rate": 0.5}),
    );
    segments[3]["soc_end"] = json!(0.5);
    let result: FleetResult = serde_json::from_value(raw).unwrap();
    let lookup = |robot: &str| match robot {
        "amr-03" => None,
        "amr-04" => registered(robot).map(|a| Addressee {
            charging: Some(ChargingActions {
                start: true,
                stop: false,
                blocking_type: BlockingType::Hard,
            }),
            ..a
        }),
        _ => registered(robot),
    };
    let rendering = render("p", &result, starts_at(), lookup);
    let amr01 = &rendering.robots[0];
    let at_8500: Vec<&str> = amr01
        .messages
        .iter()
        .filter(|m| m.t_s == 8500.0)
        .map(|m| m.instant_actions.actions[0].action_type.as_str())
        .collect();
    assert_eq!(at_8500, ["stopCharging", "startCharging"]);
    let amr03 = &rendering.robots[2];
    assert_eq!(amr03.status, RenderStatus::Unregistered);
    assert_eq!(amr03.vda5050, None);
    assert_eq!(amr03.blocking_type, None);
    assert!(amr03.messages.is_empty());
    assert_eq!(amr03.charges.len(), 1);
    assert_eq!(amr03.charges[0].start_action_id, None);
    assert_eq!(amr03.drives.len(), 1);
    let amr04 = &rendering.robots[3];
    assert_eq!(amr04.status, RenderStatus::NoChargingActions);
    assert!(amr04.messages.is_empty());
    assert_eq!(amr04.charges.len(), 3);
    // Its JSON: the standard's names inside the messages and edges, ours outside.
    let json = serde_json::to_value(&rendering).unwrap();
    assert_eq!(json["robots"][2]["status"], "unregistered");
    assert_eq!(json["robots"][3]["status"], "no_charging_actions");
    assert_eq!(json["robots"][0]["drives"][0]["edge"]["maxSpeed"], 2.0);
    let message = &json["robots"][0]["messages"][0];
    assert_eq!(
        message["instantActions"]["actions"][0]["blockingType"],
        "HARD"
    );
    assert_eq!(message["instantActions"]["serialNumber"], "SN-01");
}
