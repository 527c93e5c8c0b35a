//! The examples of the `/shifts` routes in the OpenAPI document: a shift of the night
//! shift's fleet two revisions in (one for drift), its list, its time line, and each
//! problem its routes answer. Each example is read back as its type, so that an example
//! that no longer matches its schema fails the document's build (and its tests).

use serde::de::DeserializeOwned;
use serde_json::{json, Value};
use utoipa::openapi::{OpenApi, RefOr};

use super::error::ApiError;
use super::shift_vda5050::{rendering, ShiftRendering};
use super::shift_view::{AddGroups, Shift, ShiftList, ShiftTimelineView};
use crate::model::shift::ShiftTimeline;
use crate::model::FieldError;
use crate::vda5050::{OutboundRecord, OutboundStatus};

/// `value` after reading it as a `T` and writing it back.
fn typed<T: DeserializeOwned + serde::Serialize>(value: Value) -> Value {
    let t: T = serde_json::from_value(value).expect("the example matches its type");
    serde_json::to_value(t).expect("the example serialises")
}

fn example_shift() -> Value {
    let plan = |n: u32| format!("01a2aa57-0000-7000-8000-00000000000{n}");
    typed::<Shift>(json!({
        "id": "01a2aa57-6136-7504-9c96-8a91a8d18999",
        "status": "active",
        "label": "night shift, hall 2",
        "starts_at": "2026-12-24T22:00:00Z",
        "horizon_s": 28800.0,
        "created_at": "2026-12-24T21:59:58.120000Z",
        "ended_at": null,
        "replan": {"soc_tolerance": 0.05, "min_interval_s": 60.0, "lead_s": 30.0},
        "dispatch": {"vda5050": false},
        "current": {"revision": 1, "fleet_plan": plan(1), "status": "succeeded"},
        "revisions": [
            {"revision": 1, "fleet_plan": plan(1), "status": "succeeded",
             "at": "2026-12-24T22:30:30Z", "t_s": 1830.0, "start_s": 1860.0,
             "reason": "drift",
             "triggers": [{"reason": "drift", "robot": "amr-01",
                           "expected_soc": 0.71, "observed_soc": 0.58}],
             "error": null},
            {"revision": 0, "fleet_plan": plan(0), "status": "succeeded",
             "at": "2026-12-24T22:00:00Z", "t_s": 0.0, "start_s": 0.0, "reason": "start",
             "triggers": [], "error": null}
        ],
        "groups": [
            {"id": "g1", "release_s": 0.0, "state": "committed", "robot": "amr-01", "revision": 1},
            {"id": "g2", "release_s": 3600.0, "state": "planned", "robot": "amr-02", "revision": 1}
        ],
        "robots": [
            {"id": "amr-01", "live": {"soc": 0.58, "state_of_health_pct": 96.0, "charging": false,
             "driving": true, "connection": "ONLINE", "operating_mode": "AUTOMATIC",
             "fatal_errors": [], "observed_at": "2026-12-24T22:30:29.500Z",
             "received_at": "2026-12-24T22:30:29.520Z", "age_s": 0.6, "usable": true,
             "why_not": null, "last_error": null}},
            {"id": "amr-02", "live": null}
        ]
    }))
}

fn example_timeline() -> Value {
    let segment = |kind: &str, start: f64, end: f64, s0: f64, s1: f64, at0: &str, at1: &str| {
        json!({"kind": kind, "start_s": start, "end_s": end, "soc_start": s0, "soc_end": s1,
               "group": if kind == "drive" { json!("g1") } else { Value::Null },
               "speed_mps": if kind == "drive" { json!(1.2) } else { Value::Null },
               "charger": null, "c_rate": null, "start_at": at0, "end_at": at1})
    };
    typed::<ShiftTimelineView>(json!({
        "shift": "01a2aa57-6136-7504-9c96-8a91a8d18999",
        "starts_at": "2026-12-24T22:00:00Z",
        "revision": 1,
        "robots": [{"id": "amr-01", "segments": [
            segment("drive", 0.0, 2500.0, 0.8, 0.55, "2026-12-24T22:00:00Z", "2026-12-24T22:41:40Z"),
            segment("idle", 2500.0, 28800.0, 0.55, 0.55, "2026-12-24T22:41:40Z", "2026-12-25T06:00:00Z")
        ]}]
    }))
}

/// The example night shift's time line (its fleet plan from 22:00 UTC) told to its
/// robots, published: the first charge's messages sent (its `stopCharging` early, at
/// its target), the rest pending.
fn example_rendering() -> Value {
    let plan = super::examples::fleet_plan();
    let result = plan
        .result
        .as_ref()
        .expect("the example fleet plan succeeded");
    let timeline = ShiftTimeline::of_plan(&result.plan, 0.0);
    let starts_at = chrono::DateTime::parse_from_rfc3339("2026-12-24T22:00:00Z")
        .expect("the example time parses")
        .with_timezone(&chrono::Utc);
    let mut rendered = rendering(
        "01a2aa57-6136-7504-9c96-8a91a8d18999",
        &timeline,
        starts_at,
        1,
        true,
        super::vda5050::example_addressee,
        Vec::new(),
    );
    let messages = rendered
        .robots
        .iter()
        .flat_map(|r| r.messages.iter().map(move |m| (r.id.clone(), m)));
    for (n, (robot, m)) in messages.take(4).enumerate() {
        let Some(action) = m.instant_actions.actions.first() else {
            continue;
        };
        let sent = n < 2;
        let early = n == 1;
        let sent_at = if early {
            m.send_at - chrono::TimeDelta::seconds(95)
        } else {
            m.send_at
        };
        rendered.outgoing.push(OutboundRecord {
            robot,
            action_id: action.action_id.clone(),
            action_type: action.action_type.clone(),
            revision: if sent { 0 } else { 1 },
            send_at: m.send_at,
            status: if sent {
                OutboundStatus::Sent
            } else {
                OutboundStatus::Pending
            },
            sent_at: sent.then_some(sent_at),
            header_id: sent.then_some(n as u32),
            early,
            action_status: sent.then(|| "FINISHED".to_string()),
            action_status_at: sent.then(|| sent_at + chrono::TimeDelta::seconds(2)),
        });
    }
    typed::<ShiftRendering>(serde_json::to_value(rendered).expect("a rendering serialises"))
}

/// `ShiftRequest` as one object: the fleet request's properties and the shift's own,
/// with the fleet request's `additionalProperties: false` and required fields (an
/// `allOf` of the two would admit no body, each part refusing the other's fields).
fn merge_request_schema(openapi: &mut OpenApi) {
    let Some(components) = openapi.components.as_mut() else {
        return;
    };
    let (Some(fleet), Some(shift)) = (
        components.schemas.get("FleetRequest"),
        components.schemas.get("ShiftRequest"),
    ) else {
        return;
    };
    let (Ok(mut merged), Ok(shift)) = (serde_json::to_value(fleet), serde_json::to_value(shift))
    else {
        return;
    };
    let own = shift
        .pointer("/allOf/1/properties")
        .and_then(Value::as_object)
        .cloned()
        .unwrap_or_default();
    if let Some(properties) = merged.get_mut("properties").and_then(Value::as_object_mut) {
        properties.extend(own);
    }
    if let (Some(m), Some(d)) = (merged.as_object_mut(), shift.get("description")) {
        m.insert("description".into(), d.clone());
    }
    if let Ok(schema) = serde_json::from_value(merged) {
        components.schemas.insert("ShiftRequest".into(), schema);
    }
}

/// Adds the examples to every `/shifts` operation (and makes `ShiftRequest` one object).
pub fn document(openapi: &mut OpenApi) {
    merge_request_schema(openapi);
    let shift = example_shift();
    let of = |f: &str| shift.get(f).cloned().unwrap_or_default();
    let list = typed::<ShiftList>(json!({
        "shifts": [{"id": of("id"), "status": "active", "label": of("label"),
                    "starts_at": of("starts_at"), "horizon_s": 28800.0,
                    "created_at": of("created_at")}],
        "next_cursor": null
    }));
    let timeline = example_timeline();
    let rendering = example_rendering();
    let groups = typed::<AddGroups>(json!({
        "task_groups": [{"id": "g9", "distance_m": 2500.0, "release_s": 5400.0}]
    }));
    let id = of("id").as_str().unwrap_or_default().to_string();
    let field = |f: &str, m: &str| {
        ApiError::Validation(vec![FieldError {
            field: f.into(),
            message: m.into(),
        }])
    };
    let problems = |status: &str, path: &str| -> Option<ApiError> {
        Some(match status {
            "400" if path == "/shifts" => {
                ApiError::MalformedJson("expected value at line 1 column 1".into())
            }
            "400" => ApiError::BadRequest("cursor is not base64url text".into()),
            "401" => ApiError::Unauthorized { invalid_key: false },
            "404" => ApiError::NotFound(format!("no shift has id {id}")),
            "409" => ApiError::Conflict(format!("shift {id} has ended")),
            "413" => ApiError::PayloadTooLarge {
                limit_bytes: crate::config::DEFAULT_MAX_BODY_BYTES,
            },
            "415" => ApiError::UnsupportedMediaType,
            "422" if path.ends_with("/groups") => field(
                "task_groups[0].id",
                "\"g1\" is the id of another group of the shift",
            ),
            "503" => ApiError::DatabaseUnavailable(crate::store::Outage::Locked),
            _ => return None,
        })
    };
    for (path, item) in openapi.paths.paths.iter_mut() {
        if !path.starts_with("/shifts") {
            continue;
        }
        for (method, operation) in [
            ("get", &mut item.get),
            ("post", &mut item.post),
            ("delete", &mut item.delete),
        ] {
            let Some(operation) = operation.as_mut() else {
                continue;
            };
            if let (Some(body), true) = (operation.request_body.as_mut(), method == "post") {
                let example = if path.ends_with("/groups") {
                    groups.clone()
                } else {
                    shift_request()
                };
                for content in body.content.values_mut() {
                    content.example = Some(example.clone());
                }
            }
            for (status, response) in operation.responses.responses.iter_mut() {
                let RefOr::T(response) = response else {
                    continue;
                };
                let example = match (status.as_str(), path.as_str(), method) {
                    ("200", "/shifts", "get") => list.clone(),
                    ("200", p, _) if p.ends_with("/timeline") => timeline.clone(),
                    ("200", p, _) if p.ends_with("/vda5050") => rendering.clone(),
                    ("200" | "201" | "202", _, _) => shift.clone(),
                    ("422", "/shifts", "get") => {
                        problem(&field("limit", "must be in [1, 500], got 0"))
                    }
                    ("422", "/shifts", _) => problem(&field(
                        "robots[1].live",
                        "every robot of a shift is live: give {\"id\": …, \"live\": true}",
                    )),
                    (status, path, _) => match problems(status, path) {
                        Some(e) => problem(&e),
                        None => continue,
                    },
                };
                for content in response.content.values_mut() {
                    content.example = Some(example.clone());
                }
            }
        }
    }
}

fn problem(e: &ApiError) -> Value {
    serde_json::to_value(e.problem()).expect("a problem serialises")
}

/// The example body of `POST /shifts`: the night shift's fleet, its robots live.
fn shift_request() -> Value {
    json!({
        "label": "night shift, hall 2",
        "starts_at": "2026-12-24T22:00:00Z",
        "horizon_s": 28800,
        "robots": [{"id": "amr-01", "live": true}, {"id": "amr-02", "live": true}],
        "chargers": [{"id": "c0"}],
        "task_groups": [{"id": "g1", "distance_m": 3000, "release_s": 0},
                        {"id": "g2", "distance_m": 2500, "release_s": 3600}],
        "replan": {"soc_tolerance": 0.05, "min_interval_s": 60, "lead_s": 30},
        "dispatch": {"vda5050": false}
    })
}
