//! `GET /fleet-plans/{id}/vda5050` (docs/api.md "Telling the robots", docs/service.md):
//! a succeeded fleet plan as the VDA 5050 `instantActions` messages it implies, per
//! robot, at wall-clock times from `starts_at` ([`crate::vda5050::render`]). Behind the
//! API keys as every `/fleet-plans` route. Rendering only: nothing is published.

use std::collections::HashMap;

use axum::extract::{Path, State};
use axum::Json;
use chrono::{DateTime, Utc};
use serde::Deserialize;
use serde_json::Value;
use utoipa::openapi::{OpenApi, RefOr};
use utoipa::IntoParams;
use utoipa_axum::router::OpenApiRouter;

use super::error::{ApiError, Problem, Result};
use super::extract::QueryParams;
use super::resource::find;
use super::AppState;
use crate::model::fleet::FleetResult;
use crate::model::FieldError;
use crate::store::FleetPlans;
use crate::vda5050::{fits_wall_clock, last_s, render, Addressee, Rendering};

/// The route's path.
pub const PATH: &str = "/fleet-plans/{id}/vda5050";

/// Query of `GET /fleet-plans/{id}/vda5050`.
#[derive(Debug, Clone, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct RenderParams {
    /// The wall-clock time of the plan's 0 s (RFC 3339, any offset; the messages are in
    /// UTC). Required: a plan is made before the shift it plans, so no time the service
    /// knows (its `created_at`, now) is when it starts, and messages at wrong times would
    /// start and stop real charges.
    #[param(required = true, format = DateTime, example = "2026-12-16T22:00:00Z")]
    pub starts_at: Option<String>,
}

/// This route, documented (to go behind the API keys with the `/fleet-plans` routes).
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(utoipa_axum::routes!(fleet_plan_vda5050))
}

/// A fleet plan as VDA 5050 instant actions, per robot.
///
/// Renders, per robot, the `instantActions` messages (VDA 5050 2.1) the plan implies when
/// its 0 s is `starts_at`: `startCharging` at each charge's start and `stopCharging` at its
/// end, each with its `send_at`, a unique `actionId` and the `blockingType` the robot's
/// factsheet allows (HARD when there is none); and each drive's planned speed as
/// `maxSpeed`, for master control to put on the order's edges. VDA 5050 cannot command a
/// target SOC or a C-rate, so each charge's `soc_end` and `c_rate` are given beside the
/// messages. A robot with no registered VDA 5050 identity (`status` `unregistered`) gets
/// its charges and drives but no message. Nothing is published.
#[utoipa::path(
    get,
    path = "/fleet-plans/{id}/vda5050",
    tag = "fleet plans",
    params(("id" = String, Path, description = "Fleet plan id"), RenderParams),
    responses(
        (status = 200, description = "The messages, per robot", body = Rendering),
        (status = 400, description = "Malformed query", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such fleet plan", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The fleet plan has no result (yet)", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "`starts_at` missing, not RFC 3339, or putting the plan past year 9999",
         body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable",
         body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn fleet_plan_vda5050(
    State(state): State<AppState>,
    Path(id): Path<String>,
    QueryParams(params): QueryParams<RenderParams>,
) -> Result<Json<Rendering>> {
    let starts_at = parse_starts_at(params.starts_at.as_deref())?;
    let record = find::<FleetPlans>(&state, &id).await?;
    let Some(result) = &record.result else {
        return Err(no_result(&id, record.summary.status.as_str()));
    };
    if !fits_wall_clock(starts_at, last_s(result)) {
        return Err(starts_at_error(format!(
            "the plan ends {} s after it: past year 9999",
            last_s(result)
        )));
    }
    let addressees = addressees(&state, result).await?;
    Ok(Json(render(&id, result, starts_at, |robot| {
        addressees.get(robot).cloned()
    })))
}

/// The 409 of a fleet plan without a result.
fn no_result(id: &str, status: &str) -> ApiError {
    ApiError::Conflict(format!(
        "fleet plan {id} is {status}: only a succeeded fleet plan has VDA 5050 messages"
    ))
}

fn starts_at_error(message: String) -> ApiError {
    ApiError::Validation(vec![FieldError {
        field: "starts_at".into(),
        message,
    }])
}

/// `starts_at` as RFC 3339: a 422 at `starts_at` when it is missing or is not.
pub fn parse_starts_at(text: Option<&str>) -> Result<DateTime<Utc>> {
    let text = text.ok_or_else(|| {
        starts_at_error("required: the wall-clock time of the plan's 0 s (RFC 3339)".into())
    })?;
    DateTime::parse_from_rfc3339(text.trim())
        .map(|t| t.with_timezone(&Utc))
        .map_err(|e| {
            starts_at_error(format!(
                "must be an RFC 3339 date-time such as 2026-12-16T22:00:00Z: {e}"
            ))
        })
}

/// The VDA 5050 identities and factsheets of the plan's robots that are registered
/// (`/robots/{id}` with the fleet robot's id), read now: a robot registered or given a
/// factsheet since the plan was made is addressed as it is now.
async fn addressees(state: &AppState, result: &FleetResult) -> Result<HashMap<String, Addressee>> {
    let mut found = HashMap::new();
    for robot in &result.plan.robots {
        if let Some(record) = state.store.get_robot(&robot.id).await? {
            let addressee = Addressee {
                key: record.key(),
                charging: record.charging_actions(),
            };
            found.insert(robot.id.clone(), addressee);
        }
    }
    Ok(found)
}

/// The examples of this route in `openapi`: the example night shift rendered from
/// 22:00 UTC with `amr-01` to `amr-03` registered and `amr-04` not, and its errors.
pub fn document(openapi: &mut OpenApi) {
    let Some(operation) = openapi
        .paths
        .paths
        .get_mut(PATH)
        .and_then(|item| item.get.as_mut())
    else {
        panic!("no GET {PATH}");
    };
    let plan = super::examples::fleet_plan();
    let starts_at = parse_starts_at(Some(EXAMPLE_STARTS_AT)).expect("the example time parses");
    let result = plan
        .result
        .as_ref()
        .expect("the example fleet plan succeeded");
    let rendering = render(&plan.id, result, starts_at, example_addressee);
    let examples = [
        (
            "200",
            serde_json::to_value(rendering).expect("a rendering serialises"),
        ),
        (
            "400",
            problem(ApiError::BadRequest(
                "Failed to deserialize query string: duplicate field `starts_at`".into(),
            )),
        ),
        ("409", problem(no_result(&plan.id, "queued"))),
        (
            "422",
            problem(parse_starts_at(Some("tonight")).expect_err("not RFC 3339")),
        ),
    ];
    for (status, example) in examples {
        if let Some(RefOr::T(response)) = operation.responses.responses.get_mut(status) {
            for content in response.content.values_mut() {
                content.example = Some(example.clone());
            }
        }
    }
}

/// The example's `starts_at`.
const EXAMPLE_STARTS_AT: &str = "2026-12-16T22:00:00Z";

/// The example's registry: `amr-01` to `amr-03` made by `acme`, `amr-02` with a
/// factsheet that allows SOFT charging, `amr-04` not registered.
pub(super) fn example_addressee(robot: &str) -> Option<Addressee> {
    let charging = (robot == "amr-02").then_some(crate::vda5050::ChargingActions {
        start: true,
        stop: true,
        blocking_type: crate::vda5050::BlockingType::Soft,
    });
    (robot != "amr-04").then(|| Addressee {
        key: crate::vda5050::RobotKey {
            manufacturer: "acme".into(),
            serial_number: robot.replace("amr-", "SN-"),
        },
        charging,
    })
}

fn problem(error: ApiError) -> Value {
    serde_json::to_value(error.problem()).expect("a problem serialises")
}
