//! The `/fleet-plans` resource (docs/api.md "Fleet plans", docs/fleet.md): create
//! (queue), read (or wait for), list, cancel and delete, with the life of `/plans` (the
//! same queue, workers, Idempotency-Key, retention, `Prefer: wait` and webhooks), and
//! the Gantt chart.

use std::sync::Arc;

use axum::extract::{Path, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth::ApiKeys;
use super::error::{ApiError, Problem, Result};
use super::extract::{FleetBody, QueryParams};
use super::plans::{
    admit, behind_keys, ended, idempotency_key, list_query, next_page, stored, svg_response,
    ListParams,
};
use super::wait::{read_waiting, wait_for, waited};
use super::AppState;
use crate::model::fleet::{FleetRequest, FleetResult};
use crate::model::Progress;
use crate::store::{Cancel, FleetPlanRecord, NewFleetPlan, NotifyState, PlanStatus, PlanSummary};

/// The routes of this resource, behind the API-key check when `api_keys` is set.
pub fn router(api_keys: Option<Arc<ApiKeys>>) -> OpenApiRouter<AppState> {
    let router = OpenApiRouter::new()
        .routes(routes!(create_fleet_plan, list_fleet_plans))
        .routes(routes!(get_fleet_plan, delete_fleet_plan))
        .routes(routes!(cancel_fleet_plan))
        .routes(routes!(gantt_chart));
    behind_keys(router, api_keys)
}

/// A fleet plan: its request, where it is, and its result or error.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct FleetPlan {
    /// Opaque id; no plan has the same.
    pub id: String,
    /// Where the fleet plan is in its life cycle.
    pub status: PlanStatus,
    /// The request's label.
    pub label: Option<String>,
    /// When it was accepted (RFC 3339 UTC).
    pub created_at: DateTime<Utc>,
    /// When its latest attempt started.
    pub started_at: Option<DateTime<Utc>>,
    /// When it succeeded, failed or was cancelled.
    pub finished_at: Option<DateTime<Utc>>,
    /// The request as normalised, with every default filled in.
    pub request: FleetRequest,
    /// The result, once `succeeded`.
    pub result: Option<FleetResult>,
    /// Why there is no plan, once `failed`.
    pub error: Option<Problem>,
    /// Where the solve is, while `running` and solved by this process.
    pub progress: Option<Progress>,
    /// The delivery of its webhook event, when the request has `notify`.
    pub notify: Option<NotifyState>,
}

impl From<FleetPlanRecord> for FleetPlan {
    fn from(r: FleetPlanRecord) -> Self {
        let s = r.summary;
        FleetPlan {
            id: s.id,
            status: s.status,
            label: s.label,
            created_at: s.created_at,
            started_at: s.started_at,
            finished_at: s.finished_at,
            request: r.request,
            result: r.result,
            error: r.error.as_ref().map(Problem::from_solve_error),
            progress: None,
            notify: r.notify,
        }
    }
}

/// One page of fleet plans, newest first.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct FleetPlanList {
    /// The fleet plans, as summaries without request or result.
    pub fleet_plans: Vec<PlanSummary>,
    /// Pass as `cursor` to get the next page; null on the last page.
    pub next_cursor: Option<String>,
}

/// Queue a fleet plan request.
///
/// Validates the request (docs/fleet.md §5), stores it with its solve job and returns
/// at once; poll `GET /fleet-plans/{id}` (the Location header) for the result. A
/// `solver.time_limit_s` over the server's maximum is lowered to it.
#[utoipa::path(
    post,
    path = "/fleet-plans",
    tag = "fleet plans",
    request_body(content = FleetRequest, content_type = "application/json"),
    params(
        ("Idempotency-Key" = Option<String>, Header,
         description = "The same key with the same body returns the same fleet plan; with another body, 422. \
                        1 to 255 visible ASCII characters (inner spaces allowed), bare or as a quoted sf-string.",
         min_length = 1, max_length = 255, pattern = "^[!-~]([ -~]*[!-~])?$"),
    ),
    responses(
        (status = 202, description = "Queued (or the fleet plan an earlier request with the same Idempotency-Key made)",
         body = FleetPlan, headers(("Location" = String, description = "/fleet-plans/{id}"))),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body over the server's limit", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not application/json", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid request, or Idempotency-Key reused with another body",
         body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "Queue full, or the database is unavailable; nothing was stored",
         body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn create_fleet_plan(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: FleetBody,
) -> Result<Response> {
    let key = idempotency_key(&headers)?;
    let mut request = body.request;
    admit(&state, request.notify.as_ref(), &mut request.solver)?;
    let new = NewFleetPlan {
        request,
        idempotency_key: key,
        body_sha256: body.sha256,
    };
    let enqueued = state.store.enqueue_fleet(new, state.queue_capacity).await?;
    let record = stored(&state, enqueued, "amr_planner_fleet_plans_accepted_total")?;
    tracing::Span::current().record("plan_id", record.summary.id.as_str());
    let location = HeaderValue::try_from(format!("/fleet-plans/{}", record.summary.id))
        .map_err(|e| ApiError::Internal(e.to_string()))?;
    Ok((
        StatusCode::ACCEPTED,
        [(header::LOCATION, location)],
        Json(FleetPlan::from(record)),
    )
        .into_response())
}

/// List fleet plans, newest first.
///
/// Cursor pagination: pass the body's `next_cursor` (also in the `Link: rel="next"`
/// header) as `cursor`.
#[utoipa::path(
    get,
    path = "/fleet-plans",
    tag = "fleet plans",
    params(ListParams),
    responses(
        (status = 200, description = "A page of fleet plans", body = FleetPlanList,
         headers(("Link" = String, description = "<…>; rel=\"next\" when there is a next page"))),
        (status = 400, description = "Malformed query or cursor", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "limit out of range", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem,
         content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn list_fleet_plans(
    State(state): State<AppState>,
    QueryParams(params): QueryParams<ListParams>,
) -> Result<Response> {
    let page = state.store.list_fleets(&list_query(&params)?).await?;
    let (headers, next_cursor) = next_page("/fleet-plans", &params, &page);
    let list = FleetPlanList {
        fleet_plans: page.plans,
        next_cursor,
    };
    Ok((headers, Json(list)).into_response())
}

async fn find(state: &AppState, id: &str) -> Result<FleetPlanRecord> {
    tracing::Span::current().record("plan_id", id);
    state
        .store
        .get_fleet(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no fleet plan has id {id}")))
}

/// Get a fleet plan, with its result once it has succeeded.
///
/// `Prefer: wait=N` holds a queued or running fleet plan's answer as for plans.
#[utoipa::path(
    get,
    path = "/fleet-plans/{id}",
    tag = "fleet plans",
    params(
        ("id" = String, Path, description = "Fleet plan id"),
        ("Prefer" = Option<String>, Header,
         description = "`wait=N`: hold the answer until the fleet plan is final or N seconds pass \
                        (clamped to 60 and to the request timeout less 1 s)"),
    ),
    responses(
        (status = 200, description = "The fleet plan", body = FleetPlan,
         headers(
             ("Preference-Applied" = String, description = "`wait=N`, the wait used, when `Prefer: wait` was honoured"),
             ("Vary" = String, description = "`Prefer`, on answers to requests that sent it"),
         )),
        (status = 404, description = "No such fleet plan", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem,
         content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn get_fleet_plan(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Result<Response> {
    let prefers = headers.contains_key("prefer");
    let wait = wait_for(&state, &headers);
    let record = read_waiting(
        &state,
        &id,
        wait,
        || find(&state, &id),
        |r| r.summary.status,
    )
    .await?;
    let mut plan = FleetPlan::from(record);
    if plan.status == PlanStatus::Running {
        plan.progress = state.progress.get(&id);
    }
    Ok(waited(Json(plan).into_response(), wait, prefers))
}

/// Cancel a queued or running fleet plan, and keep its record.
#[utoipa::path(
    post,
    path = "/fleet-plans/{id}/cancel",
    tag = "fleet plans",
    params(("id" = String, Path, description = "Fleet plan id")),
    responses(
        (status = 200, description = "Cancelled", body = FleetPlan),
        (status = 404, description = "No such fleet plan", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The fleet plan has finished already", body = Problem,
         content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem,
         content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn cancel_fleet_plan(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<FleetPlan>> {
    tracing::Span::current().record("plan_id", id.as_str());
    match state.store.cancel_fleet(&id).await? {
        Cancel::Cancelled(record) => {
            ended(&state, id);
            Ok(Json(record.into()))
        }
        Cancel::AlreadyFinished(record) => Err(ApiError::Conflict(format!(
            "fleet plan {id} is {} and cannot be cancelled",
            record.summary.status.as_str()
        ))),
        Cancel::NotFound => Err(ApiError::NotFound(format!("no fleet plan has id {id}"))),
    }
}

/// Delete a fleet plan: its record, job and result, and its Idempotency-Key.
#[utoipa::path(
    delete,
    path = "/fleet-plans/{id}",
    tag = "fleet plans",
    params(("id" = String, Path, description = "Fleet plan id")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such fleet plan", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem,
         content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn delete_fleet_plan(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<StatusCode> {
    tracing::Span::current().record("plan_id", id.as_str());
    if !state.store.delete_fleet(&id).await? {
        return Err(ApiError::NotFound(format!("no fleet plan has id {id}")));
    }
    ended(&state, id);
    metrics::counter!("amr_planner_fleet_plans_deleted_total").increment(1);
    Ok(StatusCode::NO_CONTENT)
}

/// The fleet plan as a Gantt chart, as SVG.
///
/// A row per robot (drives with their group, charges with their C-rate, idle time, the
/// SOC as a line, each release as a tick and each delay as a red bar) and a row per
/// charger (its sessions, with the robot), against time in hours; titled with the
/// label (or the id).
#[utoipa::path(
    get,
    path = "/fleet-plans/{id}/gantt.svg",
    tag = "fleet plans",
    params(("id" = String, Path, description = "Fleet plan id")),
    responses(
        (status = 200, description = "The chart", body = String, content_type = "image/svg+xml",
         headers(
             ("Content-Security-Policy" = String,
              description = "`default-src 'none'; style-src 'unsafe-inline'`: nothing in the drawing runs or loads"),
             ("X-Content-Type-Options" = String, description = "`nosniff`"),
         )),
        (status = 404, description = "No such fleet plan", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The fleet plan has no result (yet)", body = Problem,
         content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem,
         content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn gantt_chart(State(state): State<AppState>, Path(id): Path<String>) -> Result<Response> {
    let record = find(&state, &id).await?;
    let Some(result) = &record.result else {
        return Err(ApiError::Conflict(format!(
            "fleet plan {id} is {}: only a succeeded fleet plan has a chart",
            record.summary.status.as_str()
        )));
    };
    let title = record
        .summary
        .label
        .as_deref()
        .unwrap_or(&record.summary.id);
    Ok(svg_response(crate::gantt::gantt(
        &record.request,
        result,
        title,
    )))
}
