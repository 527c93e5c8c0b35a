//! The `/plans` resource: create (queue), read (or wait for), list, cancel, delete, and
//! the SOC chart.

use std::sync::Arc;

use axum::extract::{Path, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use base64::alphabet;
use base64::engine::general_purpose::{GeneralPurpose, GeneralPurposeConfig, URL_SAFE_NO_PAD};
use base64::engine::DecodePaddingMode;
use base64::Engine;
use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth::{self, ApiKeys};
use super::error::{ApiError, Problem, Result};
use super::extract::{PlanBody, QueryParams};
pub use super::wait::MAX_WAIT_S;
use super::wait::{read_waiting, wait_for, waited};
use super::AppState;
use crate::model::{FieldError, NotifySettings, PlanRequest, PlanResult, Progress, SolverSettings};
use crate::store::{
    Cancel, Enqueued, ListQuery, NewPlan, NotifyState, PlanRecord, PlanStatus, PlanSummary,
};

/// Seconds a client is told to wait when the queue is full.
pub const QUEUE_FULL_RETRY_AFTER_S: u64 = 5;
/// Plans per page when the client gives no `limit`.
pub const DEFAULT_PAGE: u32 = 50;
/// Most plans per page.
pub const MAX_PAGE: u32 = 500;
/// `Content-Security-Policy` of `soc.svg`: no scripts, no loads, inline styles only.
pub const SVG_CSP: &str = "default-src 'none'; style-src 'unsafe-inline'";
/// Longest Idempotency-Key accepted, in bytes.
pub const MAX_IDEMPOTENCY_KEY_BYTES: usize = 255;

/// The routes of this resource, behind the API-key check when `api_keys` is set.
pub fn router(api_keys: Option<Arc<ApiKeys>>) -> OpenApiRouter<AppState> {
    let router = OpenApiRouter::new()
        .routes(routes!(create_plan, list_plans))
        .routes(routes!(get_plan, delete_plan))
        .routes(routes!(cancel_plan))
        .routes(routes!(soc_chart));
    behind_keys(router, api_keys)
}

/// `router` behind the API-key check when `api_keys` is set.
pub(super) fn behind_keys(
    router: OpenApiRouter<AppState>,
    api_keys: Option<Arc<ApiKeys>>,
) -> OpenApiRouter<AppState> {
    match api_keys {
        Some(keys) => router.route_layer(axum::middleware::from_fn_with_state(
            keys,
            auth::require_api_key,
        )),
        None => router,
    }
}

/// A plan: its request, where it is, and its result or error.
// Its first six fields are a `PlanSummary`'s, written out and not flattened: the schema
// is the public contract, and `#[serde(flatten)]` would make utoipa describe it as an
// `allOf` of two schemas, which generated clients model differently. The store's
// record embeds the summary; `Plan::summary` and `From<PlanRecord>` are the one place
// that maps the two.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct Plan {
    /// Opaque id.
    pub id: String,
    /// Where the plan is in its life cycle.
    pub status: PlanStatus,
    /// The request's label.
    pub label: Option<String>,
    /// When the plan was accepted (RFC 3339 UTC).
    pub created_at: DateTime<Utc>,
    /// When its latest attempt started.
    pub started_at: Option<DateTime<Utc>>,
    /// When it succeeded, failed or was cancelled.
    pub finished_at: Option<DateTime<Utc>>,
    /// The request as normalised, with every default filled in.
    pub request: PlanRequest,
    /// The result, once `succeeded`.
    pub result: Option<PlanResult>,
    /// Why there is no plan, once `failed`: a problem whose `code` says why.
    pub error: Option<Problem>,
    /// Where the solve is, while `running` (`GET /plans/{id}` only; null otherwise, and
    /// when the solve runs in another process than the one answering).
    pub progress: Option<Progress>,
    /// The delivery of the plan's webhook event, when the request has `notify`.
    pub notify: Option<NotifyState>,
}

impl Plan {
    /// What the list shows of the plan.
    pub fn summary(&self) -> PlanSummary {
        PlanSummary {
            id: self.id.clone(),
            status: self.status,
            label: self.label.clone(),
            created_at: self.created_at,
            started_at: self.started_at,
            finished_at: self.finished_at,
        }
    }
}

impl From<PlanRecord> for Plan {
    fn from(r: PlanRecord) -> Self {
        let s = r.summary;
        Plan {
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

/// One page of plans, newest first.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct PlanList {
    /// The plans, as summaries without request or result.
    pub plans: Vec<PlanSummary>,
    /// Pass as `cursor` to get the next page; null on the last page.
    pub next_cursor: Option<String>,
}

/// Query of `GET /plans`.
#[derive(Debug, Clone, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListParams {
    /// Only plans in this status.
    pub status: Option<PlanStatus>,
    /// Plans per page, 1 to 500. Default 50.
    #[param(minimum = 1, maximum = 500)]
    pub limit: Option<u32>,
    /// `next_cursor` of the previous page (base64url, no padding).
    #[param(pattern = "^[A-Za-z0-9_-]+$")]
    pub cursor: Option<String>,
}

/// Queue a plan request.
///
/// Validates the request, stores it with its solve job and returns at once; poll
/// `GET /plans/{id}` (the Location header) for the result. A `solver.time_limit_s`
/// over the server's maximum (`--max-solve-time-s`, default 60 s) is lowered to it:
/// the plan's `request` shows the limit the solve runs with.
#[utoipa::path(
    post,
    path = "/plans",
    tag = "plans",
    request_body(content = PlanRequest, content_type = "application/json"),
    params(
        ("Idempotency-Key" = Option<String>, Header,
         description = "The same key with the same body returns the same plan; with another body, 422. \
                        1 to 255 visible ASCII characters (inner spaces allowed), bare or as a quoted sf-string.",
         min_length = 1, max_length = 255, pattern = "^[!-~]([ -~]*[!-~])?$"),
    ),
    responses(
        (status = 202, description = "Queued (or the plan an earlier request with the same Idempotency-Key made)",
         body = Plan, headers(("Location" = String, description = "/plans/{id}"))),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body over the server's limit (`--max-body-bytes`, default 4 MiB); `detail` names it",
         body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not application/json", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid request, or Idempotency-Key reused with another body",
         body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "Queue full, or the database is unavailable (locked, read-only, disk full, server unreachable); nothing was stored",
         body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn create_plan(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: PlanBody,
) -> Result<Response> {
    let idempotency_key = idempotency_key(&headers)?;
    let record = submit(&state, body.request, idempotency_key, body.sha256).await?;
    let location = HeaderValue::try_from(format!("/plans/{}", record.summary.id))
        .map_err(|e| ApiError::Internal(e.to_string()))?;
    Ok((
        StatusCode::ACCEPTED,
        [(header::LOCATION, location)],
        Json(Plan::from(record)),
    )
        .into_response())
}

/// What `POST /plans` and the request form (`POST /ui/plans`) do with a valid request:
/// check its webhook target, lower its solver time limit to the server's, and store it
/// with its job. Returns the plan stored (or the one an earlier request with the same
/// Idempotency-Key made).
pub(super) async fn submit(
    state: &AppState,
    mut request: PlanRequest,
    idempotency_key: Option<String>,
    body_sha256: String,
) -> Result<PlanRecord> {
    admit(state, request.notify.as_ref(), &mut request.solver)?;
    let new = NewPlan {
        request,
        idempotency_key,
        body_sha256,
    };
    let enqueued = state.store.enqueue(new, state.queue_capacity).await?;
    let record = stored(state, enqueued, "amr_planner_plans_accepted_total")?;
    tracing::Span::current().record("plan_id", record.summary.id.as_str());
    Ok(record)
}

/// What a valid request of either kind goes through before it is stored: its webhook
/// target must be allowed, and its solver time limit is lowered to the server's.
pub(super) fn admit(
    state: &AppState,
    notify: Option<&NotifySettings>,
    solver: &mut SolverSettings,
) -> Result<()> {
    if let Some(notify) = notify {
        state.webhooks.check(&notify.url).map_err(|message| {
            ApiError::Validation(vec![FieldError {
                field: "notify.url".into(),
                message,
            }])
        })?;
    }
    solver.time_limit_s = solver.time_limit_s.min(state.limits.max_solve_time_s);
    Ok(())
}

/// The record an enqueue stored (a worker is woken and `accepted` counted) or replayed,
/// or the error of a reused key or a full queue.
pub(super) fn stored<R>(
    state: &AppState,
    enqueued: Enqueued<R>,
    accepted: &'static str,
) -> Result<R> {
    match enqueued {
        Enqueued::Created(record) => {
            state.wake.notify_one();
            metrics::counter!(accepted).increment(1);
            Ok(record)
        }
        Enqueued::Replayed(record) => Ok(record),
        Enqueued::KeyReused => Err(ApiError::IdempotencyKeyReused),
        Enqueued::QueueFull => Err(ApiError::QueueFull {
            retry_after_s: QUEUE_FULL_RETRY_AFTER_S,
        }),
    }
}

/// An SVG drawing as a response: nothing in it may run or load anything, even if an
/// escaped label in it were not.
pub(super) fn svg_response(svg: String) -> Response {
    (
        [
            (header::CONTENT_TYPE, "image/svg+xml"),
            (header::CONTENT_SECURITY_POLICY, SVG_CSP),
            (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
        ],
        svg,
    )
        .into_response()
}

pub(super) fn idempotency_key(headers: &HeaderMap) -> Result<Option<String>> {
    let Some(value) = headers.get("idempotency-key") else {
        return Ok(None);
    };
    let key = value
        .to_str()
        .map_err(|_| ApiError::BadRequest("Idempotency-Key must be visible ASCII".into()))?
        .trim();
    // The draft makes the key an sf-string: a quoted string. Accept it bare as well.
    let key = match key.strip_prefix('"').and_then(|k| k.strip_suffix('"')) {
        Some(inner) if !inner.is_empty() => inner,
        _ => key,
    };
    if key.is_empty() || key.len() > MAX_IDEMPOTENCY_KEY_BYTES {
        return Err(ApiError::BadRequest(format!(
            "Idempotency-Key must be 1 to {MAX_IDEMPOTENCY_KEY_BYTES} characters"
        )));
    }
    Ok(Some(key.to_string()))
}

/// List plans, newest first.
///
/// Cursor pagination: pass the body's `next_cursor` (also in the `Link: rel="next"`
/// header) as `cursor`.
#[utoipa::path(
    get,
    path = "/plans",
    tag = "plans",
    params(ListParams),
    responses(
        (status = 200, description = "A page of plans", body = PlanList,
         headers(("Link" = String, description = "<…>; rel=\"next\" when there is a next page"))),
        (status = 400, description = "Malformed query or cursor", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "limit out of range", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable (locked, read-only, disk full, server unreachable)",
         body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn list_plans(
    State(state): State<AppState>,
    QueryParams(params): QueryParams<ListParams>,
) -> Result<Response> {
    let query = list_query(&params)?;
    let page = state.store.list(&query).await?;
    let (headers, next_cursor) = next_page("/plans", &params, &page);
    Ok((
        headers,
        Json(PlanList {
            plans: page.plans,
            next_cursor,
        }),
    )
        .into_response())
}

/// The store query of a list request: 422 for a `limit` out of range, 400 for a
/// malformed cursor.
pub(super) fn list_query(params: &ListParams) -> Result<ListQuery> {
    let limit = params.limit.unwrap_or(DEFAULT_PAGE);
    if !(1..=MAX_PAGE).contains(&limit) {
        return Err(ApiError::Validation(vec![FieldError {
            field: "limit".into(),
            message: format!("must be in [1, {MAX_PAGE}], got {limit}"),
        }]));
    }
    Ok(ListQuery {
        status: params.status,
        limit,
        before_id: params.cursor.as_deref().map(decode_cursor).transpose()?,
    })
}

/// The `Link: rel="next"` header of a page of the list at `root`, and its cursor.
pub(super) fn next_page(
    root: &str,
    params: &ListParams,
    page: &crate::store::Page,
) -> (HeaderMap, Option<String>) {
    let limit = params.limit.unwrap_or(DEFAULT_PAGE);
    let next_cursor = page.next_before_id.as_deref().map(encode_cursor);
    let mut headers = HeaderMap::new();
    if let Some(cursor) = &next_cursor {
        let mut link = format!("<{root}?limit={limit}&cursor={cursor}");
        if let Some(status) = params.status {
            link.push_str("&status=");
            link.push_str(status.as_str());
        }
        link.push_str(">; rel=\"next\"");
        if let Ok(value) = HeaderValue::try_from(link) {
            headers.insert(header::LINK, value);
        }
    }
    (headers, next_cursor)
}

/// Cursors are opaque to clients: the last id of the page, base64url-encoded.
pub(super) fn encode_cursor(id: &str) -> String {
    URL_SAFE_NO_PAD.encode(id)
}

/// Most characters a cursor may have: one this service gives out is 48 (a 36-byte
/// UUID in base64url), so anything much longer is not a cursor, and its decoding
/// is not worth the work.
pub(super) const MAX_CURSOR_CHARS: usize = 128;

/// Any base64url text of at most [`MAX_CURSOR_CHARS`] characters is a cursor: it
/// decodes (trailing bits ignored, bytes that are not UTF-8 replaced) to the id the
/// page starts below, so a cursor this service did not give out yields a page too,
/// never an error. Other text (empty, too long, or with a character outside the
/// base64url alphabet, such as any non-ASCII one) is 400.
pub(super) fn decode_cursor(cursor: &str) -> Result<String> {
    const LENIENT: GeneralPurpose = GeneralPurpose::new(
        &alphabet::URL_SAFE,
        GeneralPurposeConfig::new()
            .with_encode_padding(false)
            .with_decode_allow_trailing_bits(true)
            .with_decode_padding_mode(DecodePaddingMode::RequireNone),
    );
    if cursor.is_empty() {
        return Err(ApiError::BadRequest("cursor must not be empty".into()));
    }
    if cursor.len() > MAX_CURSOR_CHARS {
        return Err(ApiError::BadRequest(format!(
            "cursor must be at most {MAX_CURSOR_CHARS} characters"
        )));
    }
    let is_base64url = |b: u8| b.is_ascii_alphanumeric() || b == b'-' || b == b'_';
    if !cursor.bytes().all(is_base64url) {
        return Err(ApiError::BadRequest("cursor is not base64url text".into()));
    }
    // Every character is one ASCII byte now, so the bytes are the characters. A lone
    // final character carries no whole byte; drop it.
    let bytes = cursor.as_bytes();
    let usable = match bytes.split_last() {
        Some((_, whole)) if bytes.len() % 4 == 1 => whole,
        _ => bytes,
    };
    LENIENT
        .decode(usable)
        .map(|b| String::from_utf8_lossy(&b).into_owned())
        .map_err(|_| ApiError::BadRequest("cursor is not base64url text".into()))
}

pub(super) async fn find(state: &AppState, id: &str) -> Result<PlanRecord> {
    tracing::Span::current().record("plan_id", id);
    state
        .store
        .get(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no plan has id {id}")))
}

/// Get a plan, with its result once it has succeeded.
///
/// With `Prefer: wait=N` (N ≤ 60 s, and under the server's request timeout), a queued or
/// running plan is held until it is final, cancelled or deleted, or N seconds pass; the
/// response says `Preference-Applied: wait=N` with the N used. A malformed preference is
/// ignored (RFC 7240). Waiting holds no database connection.
#[utoipa::path(
    get,
    path = "/plans/{id}",
    tag = "plans",
    params(
        ("id" = String, Path, description = "Plan id"),
        ("Prefer" = Option<String>, Header,
         description = "`wait=N`: hold the answer until the plan is final or N seconds pass \
                        (clamped to 60 and to the request timeout less 1 s)"),
    ),
    responses(
        (status = 200, description = "The plan", body = Plan,
         headers(
             ("Preference-Applied" = String, description = "`wait=N`, the wait used, when `Prefer: wait` was honoured"),
             ("Vary" = String, description = "`Prefer`, on answers to requests that sent it"),
         )),
        (status = 404, description = "No such plan", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable (locked, read-only, disk full, server unreachable)",
         body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn get_plan(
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
    let mut plan = Plan::from(record);
    if plan.status == PlanStatus::Running {
        plan.progress = state.progress.get(&id);
    }
    Ok(waited(Json(plan).into_response(), wait, prefers))
}

/// Cancel a queued or running plan, and keep its record.
///
/// A queued plan is cancelled at once; a running one is cancelled, its solve abandoned
/// (its worker is free within milliseconds) and its result dropped.
#[utoipa::path(
    post,
    path = "/plans/{id}/cancel",
    tag = "plans",
    params(("id" = String, Path, description = "Plan id")),
    responses(
        (status = 200, description = "Cancelled", body = Plan),
        (status = 404, description = "No such plan", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The plan has finished already (succeeded, failed or cancelled)",
         body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable (locked, read-only, disk full, server unreachable)",
         body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn cancel_plan(State(state): State<AppState>, Path(id): Path<String>) -> Result<Json<Plan>> {
    tracing::Span::current().record("plan_id", id.as_str());
    match state.store.cancel(&id).await? {
        Cancel::Cancelled(record) => {
            ended(&state, id);
            Ok(Json(record.into()))
        }
        Cancel::AlreadyFinished(record) => Err(ApiError::Conflict(format!(
            "plan {id} is {} and cannot be cancelled",
            record.summary.status.as_str()
        ))),
        Cancel::NotFound => Err(ApiError::NotFound(format!("no plan has id {id}"))),
    }
}

/// A plan was cancelled or deleted: its solve, if it runs here, is abandoned, and its
/// `Prefer: wait` readers are woken.
pub(super) fn ended(state: &AppState, id: String) {
    state.progress.abandon(&id);
    let _ = state.finished.send(id);
}

/// Delete a plan: its record, job and result, and its Idempotency-Key.
///
/// A queued or running plan is cancelled first (a running solve is abandoned). Every
/// route on the id answers 404 afterwards.
#[utoipa::path(
    delete,
    path = "/plans/{id}",
    tag = "plans",
    params(("id" = String, Path, description = "Plan id")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such plan", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable (locked, read-only, disk full, server unreachable)",
         body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn delete_plan(State(state): State<AppState>, Path(id): Path<String>) -> Result<StatusCode> {
    tracing::Span::current().record("plan_id", id.as_str());
    if !state.store.delete(&id).await? {
        return Err(ApiError::NotFound(format!("no plan has id {id}")));
    }
    ended(&state, id);
    metrics::counter!("amr_planner_plans_deleted_total").increment(1);
    Ok(StatusCode::NO_CONTENT)
}

/// SOC over time of the plan and the baseline, as SVG.
///
/// Titled with the plan's label (or its id). The reserve SOC is a dashed line, each
/// group's release a vertical mark with its id (staggered so that ids do not overlap),
/// and each charge of the plan a shaded band with its C-rate. The plan page
/// `/ui/plans/{id}` shows the same drawing.
#[utoipa::path(
    get,
    path = "/plans/{id}/soc.svg",
    tag = "plans",
    params(("id" = String, Path, description = "Plan id")),
    responses(
        (status = 200, description = "The chart", body = String, content_type = "image/svg+xml",
         headers(
             ("Content-Security-Policy" = String,
              description = "`default-src 'none'; style-src 'unsafe-inline'`: nothing in the drawing runs or loads"),
             ("X-Content-Type-Options" = String, description = "`nosniff`"),
         )),
        (status = 404, description = "No such plan", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The plan has no result (yet)", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable (locked, read-only, disk full, server unreachable)",
         body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn soc_chart(State(state): State<AppState>, Path(id): Path<String>) -> Result<Response> {
    let record = find(&state, &id).await?;
    let Some(result) = &record.result else {
        return Err(ApiError::Conflict(format!(
            "plan {id} is {}: only a succeeded plan has a chart",
            record.summary.status.as_str()
        )));
    };
    let title = record
        .summary
        .label
        .as_deref()
        .unwrap_or(&record.summary.id);
    let svg = crate::svg::soc_chart(result, record.request.vehicle.reserve_soc, title)
        .map_err(ApiError::Internal)?;
    Ok(svg_response(svg))
}
