//! Examples in the OpenAPI document, so that Swagger UI (`/docs`) and generated
//! clients show real values.
//!
//! Every example comes from real code rather than being typed in: the request is
//! `examples/paper-5.json`, the paper's case study; the succeeded plan is
//! `examples/plan-paper-5.json`, which `tests/service/openapi.rs` checks against a
//! fresh solve of that request (and rewrites with `UPDATE_EXAMPLES=1`). The same case
//! study charging just in time (`examples/paper-5-just-in-time.json` and its plan,
//! checked the same way) is the second named example of `POST /plans` and of
//! `GET /plans/{id}`. The queued,
//! cancelled and listed forms are derived from that plan, the chart is rendered by
//! `crate::svg`, the 422 problem is what the validator says of a bad request, and every
//! other error response shows the problem its route answers with (`error_for`).
//! Only the `/metrics` excerpt is written out: two lines of the exposition format.

use serde_json::Value;
use utoipa::openapi::path::Operation;
use utoipa::openapi::{OpenApi, PathItem, RefOr};

use super::error::ApiError;
use super::fleet_plans::{FleetPlan, FleetPlanList};
use super::plans::{Plan, PlanList};
use crate::model::{parse_request, FieldError, PlanRequest};
use crate::store::{Outage, PlanStatus};

/// The request example of `POST /plans`: the paper's case study.
pub const REQUEST: &str = include_str!("../../examples/paper-5.json");
/// The plan `GET /plans/{id}` returns once that request has succeeded.
pub const PLAN: &str = include_str!("../../examples/plan-paper-5.json");

/// The request example that charges just in time (docs/model.md §2.1).
pub const REQUEST_JUST_IN_TIME: &str = include_str!("../../examples/paper-5-just-in-time.json");
/// The plan `GET /plans/{id}` returns once that request has succeeded.
pub const PLAN_JUST_IN_TIME: &str = include_str!("../../examples/plan-paper-5-just-in-time.json");

/// The request example of `POST /fleet-plans`: a night shift of 4 robots and 2 docks.
pub const FLEET_REQUEST: &str = include_str!("../../examples/fleet-night-shift.json");
/// The fleet plan `GET /fleet-plans/{id}` returns once that request has succeeded.
pub const FLEET_PLAN: &str = include_str!("../../examples/fleet-plan-night-shift.json");

/// The succeeded fleet plan of the example.
pub fn fleet_plan() -> FleetPlan {
    serde_json::from_str(FLEET_PLAN).expect("examples/fleet-plan-night-shift.json is a fleet plan")
}

/// The succeeded plan of the example.
pub fn plan() -> Plan {
    serde_json::from_str(PLAN).expect("examples/plan-paper-5.json is a plan")
}

/// The succeeded plan of the just-in-time example.
pub fn plan_just_in_time() -> Plan {
    serde_json::from_str(PLAN_JUST_IN_TIME)
        .expect("examples/plan-paper-5-just-in-time.json is a plan")
}

/// Sets named examples, `(name, summary, value)`, on every media type of a request body's
/// or a response's content, in place of a single example.
fn named<'a>(
    content: impl Iterator<Item = &'a mut utoipa::openapi::Content>,
    examples: &[(&str, &str, Value)],
) {
    for media in content {
        media.example = None;
        media.examples = examples
            .iter()
            .map(|(name, summary, value)| {
                let example = utoipa::openapi::example::ExampleBuilder::new()
                    .summary(*summary)
                    .value(Some(value.clone()))
                    .build();
                (name.to_string(), RefOr::T(example))
            })
            .collect();
    }
}

/// The example plan as `POST /plans` answers it: queued, with nothing run yet.
fn queued(plan: &Plan) -> Plan {
    Plan {
        status: PlanStatus::Queued,
        started_at: None,
        finished_at: None,
        result: None,
        error: None,
        ..plan.clone()
    }
}

/// The example plan cancelled while it was running.
fn cancelled(plan: &Plan) -> Plan {
    Plan {
        status: PlanStatus::Cancelled,
        result: None,
        error: None,
        ..plan.clone()
    }
}

/// What the validator answers when the first group of the example drives −1 m.
fn invalid_request() -> Value {
    let mut body: Value = serde_json::from_str(REQUEST).expect("the example is JSON");
    *body
        .pointer_mut("/task_groups/0/distance_m")
        .expect("the example has a first group") = Value::from(-1.0);
    let bytes = serde_json::to_vec(&body).expect("JSON serialises");
    let errors = parse_request(&bytes)
        .ok()
        .and_then(|req: PlanRequest| req.normalized().err())
        .expect("a negative distance is invalid");
    serde_json::to_value(ApiError::Validation(errors).problem()).expect("a problem serialises")
}

fn json<T: serde::Serialize>(value: &T) -> Value {
    serde_json::to_value(value).expect("examples serialise")
}

type Pick = fn(&mut PathItem) -> &mut Option<Operation>;

/// The operation `pick` chooses on `path`; panics when there is none.
fn operation<'a>(openapi: &'a mut OpenApi, path: &str, pick: Pick) -> &'a mut Operation {
    let item = openapi
        .paths
        .paths
        .get_mut(path)
        .unwrap_or_else(|| panic!("no path {path}"));
    pick(item)
        .as_mut()
        .unwrap_or_else(|| panic!("no such operation on {path}"))
}

/// Sets the example of `operation`'s `status` response (every media type it has).
fn response(operation: &mut Operation, status: &str, example: Value) {
    if let Some(RefOr::T(response)) = operation.responses.responses.get_mut(status) {
        for content in response.content.values_mut() {
            content.example = Some(example.clone());
        }
    }
}

/// The error a route answers with `status`, for the example of that response.
fn error_for(path: &str, method: &str, status: &str, id: &str) -> Option<ApiError> {
    Some(match (status, method) {
        ("400", "post") => ApiError::MalformedJson("expected value at line 1 column 1".into()),
        ("400", _) => ApiError::BadRequest("cursor is not base64url text".into()),
        ("401", _) => ApiError::Unauthorized { invalid_key: false },
        ("404", _) if path.starts_with("/fleet-plans") => {
            ApiError::NotFound(format!("no fleet plan has id {id}"))
        }
        ("404", _) => ApiError::NotFound(format!("no plan has id {id}")),
        ("409", "post") if path.starts_with("/fleet-plans") => ApiError::Conflict(format!(
            "fleet plan {id} is succeeded and cannot be cancelled"
        )),
        ("409", "post") => {
            ApiError::Conflict(format!("plan {id} is succeeded and cannot be cancelled"))
        }
        ("409", _) => ApiError::Conflict(format!(
            "plan {id} is queued: only a succeeded plan has a chart"
        )),
        ("413", _) => ApiError::PayloadTooLarge {
            limit_bytes: crate::config::DEFAULT_MAX_BODY_BYTES,
        },
        ("415", _) => ApiError::UnsupportedMediaType,
        ("422", "get") if path == "/plans" || path == "/fleet-plans" => {
            ApiError::Validation(vec![FieldError {
                field: "limit".into(),
                message: format!("must be in [1, {}], got 0", super::plans::MAX_PAGE),
            }])
        }
        ("503", "post") if path == "/plans" || path == "/fleet-plans" => ApiError::QueueFull {
            retry_after_s: super::plans::QUEUE_FULL_RETRY_AFTER_S,
        },
        ("503", _) if path == "/readyz" => ApiError::Http {
            status: axum::http::StatusCode::SERVICE_UNAVAILABLE,
            detail: "no worker is running".into(),
        },
        ("503", _) => ApiError::DatabaseUnavailable(Outage::Locked),
        _ => return None,
    })
}

/// Gives every error response of `openapi` that has no example yet the problem its
/// route answers with (see `error_for`).
fn errors(openapi: &mut OpenApi, id: &str) {
    for (path, item) in openapi.paths.paths.iter_mut() {
        let operations = [
            ("get", &mut item.get),
            ("post", &mut item.post),
            ("delete", &mut item.delete),
        ];
        for (method, operation) in operations {
            let Some(operation) = operation.as_mut() else {
                continue;
            };
            for (status, response) in operation.responses.responses.iter_mut() {
                let RefOr::T(response) = response else {
                    continue;
                };
                let Some(error) = error_for(path, method, status, id) else {
                    continue;
                };
                let example = json(&error.problem());
                for content in response.content.values_mut() {
                    content.example.get_or_insert_with(|| example.clone());
                }
            }
        }
    }
}

/// Adds the examples to `openapi`. Panics when an operation they belong to is missing,
/// so that renaming a route cannot drop its examples silently.
pub fn document(openapi: &mut OpenApi) {
    let plan = plan();
    let request: Value = serde_json::from_str(REQUEST).expect("the example is JSON");
    let svg = crate::chart::soc::soc_chart(
        plan.result.as_ref().expect("the example plan succeeded"),
        plan.request.vehicle.reserve_soc,
        plan.label.as_deref().unwrap_or(&plan.id),
    )
    .expect("the example plan has a chart");
    let page = PlanList {
        plans: vec![Plan::summary(&plan)],
        next_cursor: None,
    };
    let request_jit: Value =
        serde_json::from_str(REQUEST_JUST_IN_TIME).expect("the example is JSON");
    const AFTER: &str = "The paper's case study, charging right after each group's tasks";
    const JIT: &str = "The same case study, charging just in time";
    let create = operation(openapi, "/plans", |i| &mut i.post);
    if let Some(body) = create.request_body.as_mut() {
        named(
            body.content.values_mut(),
            &[
                ("after_tasks", AFTER, request.clone()),
                ("just_in_time", JIT, request_jit),
            ],
        );
    }
    response(create, "202", json(&queued(&plan)));
    response(create, "422", invalid_request());
    response(
        operation(openapi, "/plans", |i| &mut i.get),
        "200",
        json(&page),
    );
    let read = operation(openapi, "/plans/{id}", |i| &mut i.get);
    if let Some(RefOr::T(ok)) = read.responses.responses.get_mut("200") {
        named(
            ok.content.values_mut(),
            &[
                ("after_tasks", AFTER, json(&plan)),
                ("just_in_time", JIT, json(&plan_just_in_time())),
            ],
        );
    }
    response(
        operation(openapi, "/plans/{id}/cancel", |i| &mut i.post),
        "200",
        json(&cancelled(&plan)),
    );
    response(
        operation(openapi, "/plans/{id}/soc.svg", |i| &mut i.get),
        "200",
        Value::from(svg),
    );
    response(
        operation(openapi, "/healthz", |i| &mut i.get),
        "200",
        Value::from("ok"),
    );
    response(
        operation(openapi, "/readyz", |i| &mut i.get),
        "200",
        Value::from("ready"),
    );
    response(
        operation(openapi, "/metrics", |i| &mut i.get),
        "200",
        Value::from(
            "# TYPE amr_planner_queue_depth gauge\namr_planner_queue_depth 0\n\
             # TYPE amr_planner_plans gauge\namr_planner_plans{status=\"succeeded\"} 1\n",
        ),
    );
    fleet_examples(openapi);
    errors(openapi, &plan.id);
}

/// The examples of `/fleet-plans`: the night shift, queued, succeeded, listed and
/// cancelled, and what the validator says of a fleet with no robots.
fn fleet_examples(openapi: &mut OpenApi) {
    let plan = fleet_plan();
    let request: Value = serde_json::from_str(FLEET_REQUEST).expect("the example is JSON");
    let create = operation(openapi, "/fleet-plans", |i| &mut i.post);
    if let Some(body) = create.request_body.as_mut() {
        for media in body.content.values_mut() {
            media.example = Some(request.clone());
        }
    }
    let queued = FleetPlan {
        status: PlanStatus::Queued,
        started_at: None,
        finished_at: None,
        result: None,
        ..plan.clone()
    };
    response(create, "202", json(&queued));
    let mut bad = request;
    if let Some(robots) = bad.get_mut("robots") {
        *robots = Value::Array(Vec::new());
    }
    let errors = serde_json::to_vec(&bad)
        .ok()
        .and_then(|b| {
            crate::model::validate::parse_body::<crate::model::fleet::FleetRequest>(&b).ok()
        })
        .and_then(|r| r.normalized().err())
        .expect("a fleet with no robots is invalid");
    response(create, "422", json(&ApiError::Validation(errors).problem()));
    let page = FleetPlanList {
        fleet_plans: vec![crate::store::PlanSummary {
            id: plan.id.clone(),
            status: plan.status,
            label: plan.label.clone(),
            created_at: plan.created_at,
            started_at: plan.started_at,
            finished_at: plan.finished_at,
        }],
        next_cursor: None,
    };
    response(
        operation(openapi, "/fleet-plans", |i| &mut i.get),
        "200",
        json(&page),
    );
    response(
        operation(openapi, "/fleet-plans/{id}", |i| &mut i.get),
        "200",
        json(&plan),
    );
    let cancelled = FleetPlan {
        status: PlanStatus::Cancelled,
        result: None,
        ..plan.clone()
    };
    response(
        operation(openapi, "/fleet-plans/{id}/cancel", |i| &mut i.post),
        "200",
        json(&cancelled),
    );
    let result = plan
        .result
        .as_ref()
        .expect("the example fleet plan succeeded");
    let title = plan.label.as_deref().unwrap_or(&plan.id);
    response(
        operation(openapi, "/fleet-plans/{id}/gantt.svg", |i| &mut i.get),
        "200",
        Value::from(crate::chart::gantt::gantt(&plan.request, result, title)),
    );
}
