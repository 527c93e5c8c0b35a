//! The `/shifts` resource (docs/api.md "Shifts", docs/fleet.md §9): a fleet request that
//! stays open while the day runs and owns one fleet plan per revision. Plain handlers
//! over the store's shifts (a shift is not a job; its revisions are): each change runs
//! the pure shift machine under the shift's lock ([`crate::store::Store::with_shift`]),
//! after a tick, so that it acts on the shift as it is now.

use axum::body::Bytes;
use axum::extract::{Path, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use chrono::{DateTime, Utc};
use serde::Deserialize;
use serde_json::Value;
use utoipa::IntoParams;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::error::{ApiError, Problem, Result};
use super::extract::{accept_fleet_request, json_bytes, parse_json, QueryParams};
use super::list::{decode_cursor, encode_cursor, DEFAULT_PAGE, MAX_PAGE};
use super::resource::{admit, idempotency_key, QUEUE_FULL_RETRY_AFTER_S};
use super::shift_view::{
    AddGroups, Shift, ShiftList, ShiftListItem, ShiftRequest, ShiftTimelineView,
};
use super::AppState;
use crate::model::fleet::FleetRequest;
use crate::model::shift::{Dispatch, LiveRobot, ReplanSettings, ShiftDoc, ShiftState, Step};
use crate::model::FieldError;
use crate::shifts::{shift_seconds, step, wake_for};
use crate::store::{Enqueued, Lock, NewShift, ShiftContext, ShiftRecord};

/// How far in the past a shift may start, in s.
pub const MAX_PAST_START_S: f64 = 60.0;

/// The routes of this module (behind the API-key check with the resources').
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(create_shift, list_shifts))
        .routes(routes!(get_shift, delete_shift))
        .routes(routes!(add_groups))
        .routes(routes!(replan_shift))
        .routes(routes!(end_shift))
        .routes(routes!(shift_timeline))
}

const SHIFT_FIELDS: [&str; 3] = ["starts_at", "replan", "dispatch"];

/// Create a shift.
///
/// Takes a fleet request whose robots are all live, with `starts_at` (default now, at
/// most 60 s in the past), `replan` and `dispatch`; revision 0 is queued in the same
/// transaction as the shift. Releases and `horizon_s` are seconds from `starts_at`. The
/// shift then plans again on its triggers (groups added, drift of a robot's live SOC, a
/// robot becoming usable or not, by hand) and ends by itself at its horizon.
#[utoipa::path(
    post,
    path = "/shifts",
    tag = "shifts",
    request_body(content = ShiftRequest, content_type = "application/json"),
    params(("Idempotency-Key" = Option<String>, Header,
            description = "The same key with the same body returns the same shift; with another body, 422.")),
    responses(
        (status = 201, description = "Created, revision 0 queued (or the shift an earlier request with the same Idempotency-Key made)",
         body = Shift, headers(("Location" = String, description = "/shifts/{id}"))),
        (status = 400, description = "Malformed JSON or Idempotency-Key", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body over the server's limit", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not application/json", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid request (a robot not live, not registered or not usable; `starts_at` too far in the past)",
         body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "Queue full, or the database is unavailable; nothing was stored",
         body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn create_shift(
    State(state): State<AppState>,
    headers: HeaderMap,
    request: Request,
) -> Result<Response> {
    let key = idempotency_key(&headers)?;
    let bytes = json_bytes(request, &state).await?;
    let sha256 = hex::encode(<sha2::Sha256 as sha2::Digest>::digest(&bytes));
    let now = Utc::now();
    let (doc, starts_at, robots) = accept(&state, &bytes, now).await?;
    admit(&state, doc.request.notify.as_ref())?;
    let t0 = shift_seconds(starts_at, now).max(0.0);
    let (shift_state, steps) = ShiftState::start(&doc, &robots, t0);
    let new = NewShift {
        doc,
        state: shift_state,
        steps,
        starts_at,
        idempotency_key: key,
        body_sha256: sha256,
    };
    let id = match state.store.create_shift(new, state.queue_capacity).await? {
        Enqueued::Created(id) => {
            state.wake.notify_one();
            metrics::counter!("amr_planner_shifts_accepted_total").increment(1);
            id
        }
        Enqueued::Replayed(id) => id,
        Enqueued::KeyReused => return Err(ApiError::IdempotencyKeyReused),
        Enqueued::QueueFull => {
            return Err(ApiError::QueueFull {
                retry_after_s: QUEUE_FULL_RETRY_AFTER_S,
            })
        }
    };
    let shift = show(&state, &find(&state, &id).await?).await?;
    let location = HeaderValue::try_from(format!("/shifts/{id}"))
        .map_err(|e| ApiError::Internal(e.to_string()))?;
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        Json(shift),
    )
        .into_response())
}

/// The shift's own fields of a body.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct ShiftFields {
    #[serde(default)]
    starts_at: Option<String>,
    #[serde(default)]
    replan: ReplanSettings,
    #[serde(default)]
    dispatch: Dispatch,
}

/// Parses and accepts a `POST /shifts` body at `now`: its document, its second 0 and
/// its robots' live states (each robot's, read when its request was accepted).
async fn accept(
    state: &AppState,
    bytes: &Bytes,
    now: DateTime<Utc>,
) -> Result<(ShiftDoc, DateTime<Utc>, Vec<LiveRobot>)> {
    let mut body: serde_json::Map<String, Value> = parse_json(bytes)?;
    let mut own = serde_json::Map::new();
    for field in SHIFT_FIELDS {
        if let Some(v) = body.remove(field) {
            own.insert(field.to_string(), v);
        }
    }
    let fields: ShiftFields = parse_json(Value::Object(own).to_string().as_bytes())?;
    let mut errors = Vec::new();
    let starts_at = match fields.starts_at.as_deref() {
        None => now,
        Some(text) => match DateTime::parse_from_rfc3339(text) {
            Ok(t) => t.with_timezone(&Utc),
            Err(e) => {
                errors.push(FieldError::new("starts_at", format!("not RFC 3339: {e}")));
                now
            }
        },
    };
    if shift_seconds(starts_at, now) > MAX_PAST_START_S {
        errors.push(FieldError::new(
            "starts_at",
            format!("is more than {MAX_PAST_START_S} s in the past"),
        ));
    }
    check_replan(&fields.replan, &mut errors);
    if let Some(Value::Array(robots)) = body.get("robots") {
        for (k, r) in robots.iter().enumerate() {
            if r.get("live") != Some(&Value::Bool(true)) {
                errors.push(FieldError::new(
                    format!("robots[{k}].live"),
                    "every robot of a shift is live: give {\"id\": …, \"live\": true}",
                ));
            }
        }
    }
    if !errors.is_empty() {
        return Err(ApiError::Validation(errors));
    }
    let fleet_bytes = Value::Object(body).to_string();
    let mut request: FleetRequest = accept_fleet_request(state, fleet_bytes.as_bytes()).await?;
    request.solver.time_limit_s = request
        .solver
        .time_limit_s
        .min(state.limits.max_solve_time_s);
    let robots = request
        .robots
        .iter()
        .map(|r| {
            let source = r.live_source.as_ref();
            LiveRobot {
                id: r.id.clone(),
                usable: true,
                soc: r.vehicle.initial_soc,
                observed_s: source.map_or(0.0, |s| shift_seconds(starts_at, s.observed_at)),
            }
        })
        .collect();
    let doc = ShiftDoc {
        request,
        replan: fields.replan,
        dispatch: fields.dispatch,
    };
    Ok((doc, starts_at, robots))
}

/// `replan`'s numbers must be finite and in range.
fn check_replan(replan: &ReplanSettings, errors: &mut Vec<FieldError>) {
    let checks = [
        ("replan.soc_tolerance", replan.soc_tolerance, 1.0),
        ("replan.min_interval_s", replan.min_interval_s, 86_400.0),
        ("replan.lead_s", replan.lead_s, 3_600.0),
    ];
    for (field, value, max) in checks {
        if !(value.is_finite() && (0.0..=max).contains(&value)) {
            errors.push(FieldError::new(
                field,
                format!("must be in [0, {max}], got {value}"),
            ));
        }
    }
}

/// Query of `GET /shifts`.
#[derive(Debug, Clone, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ShiftListParams {
    /// Shifts per page, 1 to 500. Default 50.
    #[param(minimum = 1, maximum = 500)]
    pub limit: Option<u32>,
    /// `next_cursor` of the previous page.
    #[param(pattern = "^[A-Za-z0-9_-]+$")]
    pub cursor: Option<String>,
}

/// List shifts, newest first.
#[utoipa::path(
    get,
    path = "/shifts",
    tag = "shifts",
    params(ShiftListParams),
    responses(
        (status = 200, description = "A page of shifts", body = ShiftList),
        (status = 400, description = "Malformed cursor", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "limit out of range", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn list_shifts(
    State(state): State<AppState>,
    QueryParams(params): QueryParams<ShiftListParams>,
) -> Result<Response> {
    let limit = params.limit.unwrap_or(DEFAULT_PAGE);
    if !(1..=MAX_PAGE).contains(&limit) {
        return Err(ApiError::Validation(vec![FieldError::new(
            "limit",
            format!("must be in [1, {MAX_PAGE}], got {limit}"),
        )]));
    }
    let before = params.cursor.as_deref().map(decode_cursor).transpose()?;
    let (shifts, more) = state.store.list_shifts(limit, before.as_deref()).await?;
    let next_cursor = more
        .then(|| shifts.last().map(|s| encode_cursor(&s.id)))
        .flatten();
    let mut headers = HeaderMap::new();
    if let Some(cursor) = &next_cursor {
        let link = format!("</shifts?limit={limit}&cursor={cursor}>; rel=\"next\"");
        if let Ok(value) = HeaderValue::try_from(link) {
            headers.insert(header::LINK, value);
        }
    }
    let body = ShiftList {
        shifts: shifts.into_iter().map(ShiftListItem::from).collect(),
        next_cursor,
    };
    Ok((headers, Json(body)).into_response())
}

/// Get a shift: its revisions, its groups and its robots, live.
#[utoipa::path(
    get,
    path = "/shifts/{id}",
    tag = "shifts",
    params(("id" = String, Path, description = "Shift id")),
    responses(
        (status = 200, description = "The shift", body = Shift),
        (status = 404, description = "No such shift", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn get_shift(State(state): State<AppState>, Path(id): Path<String>) -> Result<Json<Shift>> {
    let record = find(&state, &id).await?;
    Ok(Json(show(&state, &record).await?))
}

/// Delete a shift: it ends, and goes with its fleet plans and their events.
#[utoipa::path(
    delete,
    path = "/shifts/{id}",
    tag = "shifts",
    params(("id" = String, Path, description = "Shift id")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such shift", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn delete_shift(State(state): State<AppState>, Path(id): Path<String>) -> Result<StatusCode> {
    if !state.store.delete_shift(&id).await? {
        return Err(not_found(&id));
    }
    Ok(StatusCode::NO_CONTENT)
}

/// Add task groups to an active shift.
///
/// Their ids must be unique in the shift; a release in the past means now. A
/// `groups_added` trigger asks for a revision (at most one per `min_interval_s`).
#[utoipa::path(
    post,
    path = "/shifts/{id}/groups",
    tag = "shifts",
    params(("id" = String, Path, description = "Shift id")),
    request_body(content = AddGroups, content_type = "application/json"),
    responses(
        (status = 202, description = "Added; a revision will plan them", body = Shift),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such shift", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The shift has ended", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not application/json", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid groups (an id taken, a field out of range)", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn add_groups(
    State(state): State<AppState>,
    Path(id): Path<String>,
    request: Request,
) -> Result<Response> {
    let bytes = json_bytes(request, &state).await?;
    let body: AddGroups = parse_json(&bytes)?;
    change_active(&state, &id, |doc, shift, context| {
        let now_s = shift_seconds(context.starts_at, context.now).max(0.0);
        let (request, added) = with_groups(&doc.request, &body, now_s)?;
        doc.request = request;
        shift.groups_added(&added);
        Ok(())
    })
    .await
}

/// `request` with `body`'s groups added (releases in the past moved to `now_s`),
/// validated whole; the groups added, as normalised. Errors at `task_groups[i]` of the
/// body.
fn with_groups(
    request: &FleetRequest,
    body: &AddGroups,
    now_s: f64,
) -> Result<(FleetRequest, Vec<crate::model::fleet::FleetGroup>)> {
    let known = request.task_groups.len();
    let mut next = request.clone();
    for g in &body.task_groups {
        let mut g = g.clone();
        if g.release_s.is_finite() && g.release_s < now_s {
            g.release_s = now_s;
        }
        next.task_groups.push(g);
    }
    let normalized = next.normalized().map_err(|errors| {
        let errors = errors
            .into_iter()
            .map(|e| FieldError::new(rebase(&e.field, known), e.message))
            .collect();
        ApiError::Validation(errors)
    })?;
    let added = normalized
        .task_groups
        .get(known..)
        .map(<[_]>::to_vec)
        .unwrap_or_default();
    Ok((normalized, added))
}

/// A field path of the whole request as one of the body of `POST …/groups`: group
/// `known + i` is the body's `task_groups[i]`.
fn rebase(field: &str, known: usize) -> String {
    let Some(rest) = field.strip_prefix("task_groups[") else {
        return field.to_string();
    };
    let Some((index, tail)) = rest.split_once(']') else {
        return field.to_string();
    };
    match index.parse::<usize>() {
        Ok(i) if i >= known => format!("task_groups[{}]{tail}", i - known),
        _ => field.to_string(),
    }
}

/// Ask an active shift for a revision by hand.
#[utoipa::path(
    post,
    path = "/shifts/{id}/replan",
    tag = "shifts",
    params(("id" = String, Path, description = "Shift id")),
    responses(
        (status = 202, description = "Asked for (a `manual` trigger; at most one revision per `min_interval_s`)", body = Shift),
        (status = 404, description = "No such shift", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The shift has ended", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn replan_shift(State(state): State<AppState>, Path(id): Path<String>) -> Result<Response> {
    change_active(&state, &id, |_, shift, _| {
        shift.manual();
        Ok(())
    })
    .await
}

/// Changes active shift `id` by `act` under its lock, then ticks it (the tick folds the
/// trigger `act` heard into a revision when one is due); answers 202 with the shift, 409
/// when it has ended or its horizon has passed, or `act`'s error (the tick is kept).
async fn change_active<F>(state: &AppState, id: &str, act: F) -> Result<Response>
where
    F: FnOnce(&mut ShiftDoc, &mut ShiftState, &ShiftContext) -> Result<()>,
{
    let stale = state.limits.vda5050_stale_after_s;
    let mut refused = None;
    let steps = state
        .store
        .with_shift(id, Lock::Wait, |doc, shift, context| {
            let past = shift_seconds(context.starts_at, context.now) >= doc.request.horizon_s;
            let acted = if shift.ended || past {
                Err(ended(id))
            } else {
                act(doc, shift, context)
            };
            refused = acted.err();
            step(doc, shift, context, stale)
        })
        .await?;
    answer(state, id, steps, refused, StatusCode::ACCEPTED).await
}

/// End a shift: it plans no more (its fleet plans stay until it is deleted).
#[utoipa::path(
    post,
    path = "/shifts/{id}/end",
    tag = "shifts",
    params(("id" = String, Path, description = "Shift id")),
    responses(
        (status = 200, description = "Ended (or it had ended already)", body = Shift),
        (status = 404, description = "No such shift", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn end_shift(State(state): State<AppState>, Path(id): Path<String>) -> Result<Response> {
    let stale = state.limits.vda5050_stale_after_s;
    let steps = state
        .store
        .with_shift(&id, Lock::Wait, |doc, shift, context| {
            let mut steps = step(doc, shift, context, stale);
            if shift.end() {
                steps.push(Step::Ended);
            }
            steps
        })
        .await?;
    answer(&state, &id, steps, None, StatusCode::OK).await
}

/// A shift's time line: every robot's segments in shift seconds and on the wall clock.
#[utoipa::path(
    get,
    path = "/shifts/{id}/timeline",
    tag = "shifts",
    params(("id" = String, Path, description = "Shift id")),
    responses(
        (status = 200, description = "The time line", body = ShiftTimelineView),
        (status = 404, description = "No such shift", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn shift_timeline(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<ShiftTimelineView>> {
    let record = find(&state, &id).await?;
    Ok(Json(ShiftTimelineView::of(&record)))
}

/// The answer of a change of shift `id` that carried out `steps` (`None`: no such
/// shift): the shift as it is now, or `refused`.
async fn answer(
    state: &AppState,
    id: &str,
    steps: Option<Vec<Step>>,
    refused: Option<ApiError>,
    status: StatusCode,
) -> Result<Response> {
    let Some(steps) = steps else {
        return Err(not_found(id));
    };
    wake_for(&state.wake, &steps);
    if let Some(e) = refused {
        return Err(e);
    }
    let record = find(state, id).await?;
    Ok((status, Json(show(state, &record).await?)).into_response())
}

/// Shift `id`, or 404.
async fn find(state: &AppState, id: &str) -> Result<ShiftRecord> {
    state
        .store
        .get_shift(id)
        .await?
        .ok_or_else(|| not_found(id))
}

/// `record` as shown, with its robots read now.
pub(super) async fn show(state: &AppState, record: &ShiftRecord) -> Result<Shift> {
    let mut robots = Vec::with_capacity(record.doc.request.robots.len());
    for r in &record.doc.request.robots {
        robots.push(state.store.get_robot(&r.id).await?);
    }
    Ok(Shift::of(
        record,
        robots,
        Utc::now(),
        state.limits.vda5050_stale_after_s,
    ))
}

fn not_found(id: &str) -> ApiError {
    ApiError::NotFound(format!("no shift has id {id}"))
}

fn ended(id: &str) -> ApiError {
    ApiError::Conflict(format!("shift {id} has ended"))
}
