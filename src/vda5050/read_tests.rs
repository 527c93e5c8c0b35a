//! One test per rule of docs/service.md#vda-5050-listener that [`read`] applies, on messages written out by
//! hand from VDA 5050 2.1's text (§6.10, §6.14, §6.15).

use serde_json::{json, Value};

use super::*;
use crate::vda5050::ConnectionState;

const STATE_TOPIC: &str = "uagv/v2/acme/amr-01/state";

/// A full 2.1 state as a robot sends it, with the fields the service does not read.
fn state_message() -> Value {
    json!({
        "headerId": 17, "timestamp": "2026-12-24T10:00:03.12Z", "version": "2.1.0",
        "manufacturer": "acme", "serialNumber": "amr-01",
        "orderId": "", "orderUpdateId": 0, "lastNodeId": "", "lastNodeSequenceId": 0,
        "nodeStates": [], "edgeStates": [], "driving": true, "actionStates": [],
        "batteryState": {"batteryCharge": 62.5, "batteryHealth": 96, "charging": false,
                         "batteryVoltage": 48.2, "reach": 1200},
        "operatingMode": "AUTOMATIC",
        "errors": [
            {"errorType": "laserScannerDirty", "errorLevel": "FATAL", "errorDescription": "…"},
            {"errorType": "maintenanceDue", "errorLevel": "WARNING"}
        ],
        "safetyState": {"eStop": "NONE", "fieldViolation": false},
        "agvPosition": {"x": 1.0, "y": 2.0, "theta": 0.0, "mapId": "m", "positionInitialized": true}
    })
}

fn read_json(topic: &str, message: &Value) -> Result<Report, Rejection> {
    read("uagv", topic, message.to_string().as_bytes())
}

fn reason(topic: &str, message: &Value) -> String {
    let rejection = read_json(topic, message).expect_err("rejected");
    assert_eq!(rejection.robot, Some(key("acme", "amr-01")));
    rejection.reason
}

fn key(manufacturer: &str, serial_number: &str) -> RobotKey {
    RobotKey {
        manufacturer: manufacturer.into(),
        serial_number: serial_number.into(),
    }
}

#[test]
fn a_state_reads_into_its_report() {
    let Ok(Report::State(s)) = read_json(STATE_TOPIC, &state_message()) else {
        panic!("not a state report");
    };
    assert_eq!(s.robot, key("acme", "amr-01"));
    let s = s.reading;
    assert_eq!(s.header_id, 17);
    assert_eq!(s.observed_at.to_rfc3339(), "2026-12-24T10:00:03.120+00:00");
    assert_eq!(s.soc, 0.625);
    assert_eq!(s.state_of_health_pct, Some(96.0));
    assert!(!s.charging && s.driving);
    assert_eq!(s.operating_mode, "AUTOMATIC");
    // Only the FATAL error is kept.
    assert_eq!(s.fatal_errors, vec!["laserScannerDirty".to_string()]);
}

#[test]
fn battery_health_may_be_absent_and_the_bounds_are_inside() {
    for (charge, health) in [(0.0, None), (100.0, Some(0.0)), (1e-9, Some(100.0))] {
        let mut m = state_message();
        m["batteryState"]["batteryCharge"] = json!(charge);
        match health {
            Some(h) => m["batteryState"]["batteryHealth"] = json!(h),
            None => drop(
                m["batteryState"]
                    .as_object_mut()
                    .unwrap()
                    .remove("batteryHealth"),
            ),
        }
        let Ok(Report::State(s)) = read_json(STATE_TOPIC, &m) else {
            panic!("{charge} {health:?} rejected");
        };
        assert_eq!(s.reading.soc, charge / 100.0);
        assert_eq!(s.reading.state_of_health_pct, health);
    }
}

#[test]
fn charge_and_health_outside_0_to_100_are_rejected() {
    for (field, value) in [
        ("batteryCharge", 140.0),
        ("batteryCharge", -3.0),
        ("batteryCharge", 100.000001),
        ("batteryHealth", 101.0),
        ("batteryHealth", -0.5),
    ] {
        let mut m = state_message();
        m["batteryState"][field] = json!(value);
        let r = reason(STATE_TOPIC, &m);
        assert_eq!(
            r,
            format!("batteryState.{field}: {value} is outside [0, 100]")
        );
    }
}

#[test]
fn a_missing_required_field_is_named() {
    let cases = [
        ("headerId", "missing field `headerId`"),
        ("timestamp", "missing field `timestamp`"),
        ("manufacturer", "missing field `manufacturer`"),
        ("serialNumber", "missing field `serialNumber`"),
        ("operatingMode", "missing field `operatingMode`"),
        ("errors", "missing field `errors`"),
    ];
    for (field, wanted) in cases {
        let mut m = state_message();
        m.as_object_mut().unwrap().remove(field);
        let r = reason(STATE_TOPIC, &m);
        assert!(r.starts_with(wanted), "{field}: {r}");
    }
    for field in ["batteryCharge", "charging"] {
        let mut m = state_message();
        m["batteryState"].as_object_mut().unwrap().remove(field);
        let r = reason(STATE_TOPIC, &m);
        assert!(
            r.starts_with(&format!("batteryState: missing field `{field}`")),
            "{r}"
        );
    }
}

#[test]
fn a_wrong_type_is_named_with_its_path() {
    type Break = fn(&mut Value);
    let cases: [(&str, Break); 6] = [
        ("batteryState.batteryCharge", |m| {
            m["batteryState"]["batteryCharge"] = json!("62")
        }),
        ("batteryState.charging", |m| {
            m["batteryState"]["charging"] = json!(0)
        }),
        ("headerId", |m| m["headerId"] = json!(-1)),
        ("timestamp", |m| m["timestamp"] = json!("yesterday")),
        ("operatingMode", |m| m["operatingMode"] = json!("AUTOPILOT")),
        ("errors[0].errorLevel", |m| {
            m["errors"][0]["errorLevel"] = json!("SEVERE")
        }),
    ];
    for (path, break_it) in cases {
        let mut m = state_message();
        break_it(&mut m);
        let r = reason(STATE_TOPIC, &m);
        assert!(r.starts_with(&format!("{path}: ")), "{path}: {r}");
    }
}

#[test]
fn not_json_is_rejected() {
    let mut trailing = state_message().to_string().into_bytes();
    trailing.extend_from_slice(b" {}");
    for payload in [
        &b"not json"[..],
        b"",
        b"{\"headerId\": 1",
        b"\xff\xfe",
        &trailing,
    ] {
        let r = read("uagv", STATE_TOPIC, payload).expect_err("rejected");
        assert!(
            r.reason.starts_with("not JSON: "),
            "{payload:?}: {}",
            r.reason
        );
        assert_eq!(r.topic, Some(Topic::State));
    }
    // JSON, but not an object of the message's fields.
    let r = read("uagv", STATE_TOPIC, b"\"a string\"").expect_err("rejected");
    assert!(r.reason.starts_with("invalid type: string"), "{}", r.reason);
}

#[test]
fn a_payload_over_the_cap_is_dropped_unread() {
    // Valid JSON, but too long: the cap is checked before any parsing.
    let mut m = state_message();
    m["padding"] = json!("x".repeat(1024 * 1024));
    let r = reason(STATE_TOPIC, &m);
    assert!(r.starts_with("payload: 10"), "{r}");
    assert!(
        r.ends_with("over the 262144-byte cap (dropped unread)"),
        "{r}"
    );
    // Just under the cap is read.
    let mut m = state_message();
    let room = MAX_PAYLOAD_BYTES - m.to_string().len() - "\"padding\":\"\",".len();
    m["padding"] = json!("x".repeat(room));
    assert_eq!(m.to_string().len(), MAX_PAYLOAD_BYTES);
    assert!(read_json(STATE_TOPIC, &m).is_ok());
}

#[test]
fn a_header_naming_another_robot_is_rejected() {
    for (field, other) in [("manufacturer", "rival"), ("serialNumber", "amr-02")] {
        let mut m = state_message();
        m[field] = json!(other);
        let r = reason(STATE_TOPIC, &m);
        assert!(r.starts_with("header: manufacturer/serialNumber "), "{r}");
        assert!(
            r.contains(other) && r.ends_with("the topic's acme/amr-01"),
            "{r}"
        );
    }
    let mut m = connection_message("ONLINE");
    m["serialNumber"] = json!("amr-02");
    assert!(reason("uagv/v2/acme/amr-01/connection", &m).starts_with("header: "));
}

#[test]
fn only_the_vda5050_topics_of_the_interface_are_read() {
    let good = state_message();
    for topic in [
        "other/v2/acme/amr-01/state",
        "uagv/v1/acme/amr-01/state",
        "uagv/v2/acme/amr-01/order",
        "uagv/v2/acme/amr-01/state/extra",
        "uagv/v2//amr-01/state",
        "uagv/v2/acme",
    ] {
        let r = read_json(topic, &good).expect_err(topic);
        assert_eq!((r.topic, r.robot.clone()), (None, None), "{topic}");
        assert_eq!(r.topic_label(), "other");
    }
    assert_eq!(
        parse_topic("fleet-a", "fleet-a/v2/acme/amr-01/factsheet"),
        Some((key("acme", "amr-01"), Topic::Factsheet))
    );
}

fn connection_message(state: &str) -> Value {
    json!({"headerId": 3, "timestamp": "2026-12-24T09:00:00.00Z", "version": "2.1.0",
           "manufacturer": "acme", "serialNumber": "amr-01", "connectionState": state})
}

#[test]
fn connections_read_each_state_and_refuse_others() {
    let topic = "uagv/v2/acme/amr-01/connection";
    for (sent, wanted) in [
        ("ONLINE", ConnectionState::Online),
        ("OFFLINE", ConnectionState::Offline),
        ("CONNECTIONBROKEN", ConnectionState::ConnectionBroken),
    ] {
        let Ok(Report::Connection(c)) = read_json(topic, &connection_message(sent)) else {
            panic!("{sent} rejected");
        };
        assert_eq!((c.state, c.header_id), (wanted, 3));
        assert_eq!(c.robot, key("acme", "amr-01"));
    }
    let r = reason(topic, &connection_message("DISCONNECTED"));
    assert!(r.starts_with("connectionState: unknown variant"), "{r}");
}

fn factsheet_with(actions: Value, speed_min: Value) -> Value {
    json!({"headerId": 1, "timestamp": "2026-12-24T09:00:00.00Z", "version": "2.1.0",
           "manufacturer": "acme", "serialNumber": "amr-01",
           "typeSpecification": {"seriesName": "A1"},
           "physicalParameters": {"speedMin": speed_min, "speedMax": 2.0,
                                  "accelerationMax": 1.0, "decelerationMax": 1.0,
                                  "heightMax": 1.0, "width": 0.8, "length": 1.2},
           "protocolFeatures": {"optionalParameters": [], "agvActions": actions}})
}

fn read_factsheet(m: &Value) -> FactsheetReport {
    match read_json("uagv/v2/acme/amr-01/factsheet", m) {
        Ok(Report::Factsheet(f)) => f,
        other => panic!("{other:?}"),
    }
}

#[test]
fn factsheet_blocking_types_follow_the_lenient_rule() {
    let action = |t: &str, b: Value| json!({"actionType": t, "actionScopes": ["INSTANT"], "blockingTypes": b});
    let cases = [
        // HARD when listed, or when nothing is.
        (json!(["NONE", "SOFT", "HARD"]), BlockingType::Hard),
        (json!([]), BlockingType::Hard),
        (Value::Null, BlockingType::Hard),
        (json!(["SOFT", "NONE"]), BlockingType::Soft),
        (json!(["NONE"]), BlockingType::None),
        // Not an array as 2.1.0's schema has it: a lone string, read too.
        (json!("SOFT"), BlockingType::Soft),
        (json!({"odd": true}), BlockingType::Hard),
    ];
    for (listed, wanted) in cases {
        let m = factsheet_with(
            json!([
                action("startCharging", listed.clone()),
                action("stopCharging", listed.clone()),
                action("pick", json!(["NONE"]))
            ]),
            json!(0.1),
        );
        let f = read_factsheet(&m);
        assert_eq!(f.charging.blocking_type, wanted, "{listed}");
        assert!(f.charging.start && f.charging.stop);
    }
    // No charging action: neither taken, HARD by default.
    let f = read_factsheet(&factsheet_with(
        json!([action("pick", json!(["NONE"]))]),
        json!(0.1),
    ));
    assert!(!f.charging.start && !f.charging.stop);
    assert_eq!(f.charging.blocking_type, BlockingType::Hard);
    // startCharging listed without blockingTypes at all.
    let f = read_factsheet(&factsheet_with(
        json!([{"actionType": "startCharging", "actionScopes": ["INSTANT"]}]),
        json!(0.1),
    ));
    assert!(f.charging.start && !f.charging.stop);
    assert_eq!(f.charging.blocking_type, BlockingType::Hard);
}

#[test]
fn factsheet_speeds_apply_only_when_speed_min_is_above_0() {
    let f = read_factsheet(&factsheet_with(json!([]), json!(0.1)));
    assert_eq!((f.speed_min_mps, f.speed_max_mps), (Some(0.1), Some(2.0)));
    for speed_min in [json!(0.0), json!(-1.0), Value::Null] {
        let f = read_factsheet(&factsheet_with(json!([]), speed_min.clone()));
        assert_eq!(
            (f.speed_min_mps, f.speed_max_mps),
            (None, None),
            "{speed_min}"
        );
    }
    // Everything but the robot's identity may be absent.
    let bare = json!({"manufacturer": "acme", "serialNumber": "amr-01"});
    let f = read_factsheet(&bare);
    assert_eq!((f.speed_min_mps, f.charging.start), (None, false));
}

#[test]
fn a_long_reason_is_cut_by_characters() {
    let mut m = state_message();
    m["batteryState"]["batteryCharge"] = json!("é".repeat(1000));
    let r = reason(STATE_TOPIC, &m);
    assert_eq!(r.chars().count(), MAX_REASON_CHARS);
    assert!(r.ends_with('…'));
}
