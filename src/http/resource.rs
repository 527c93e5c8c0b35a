//! Any subject over HTTP, written once: a [`Resource`] is a [`Subject`] with how its
//! body is read and how one is shown, and the handlers here serve every resource
//! alike: create (with Idempotency-Key), get (with `Prefer: wait`), list, cancel and
//! delete. A resource's router ([`Resource::router`]) is these handlers on its URL root;
//! the resources in the OpenAPI document stamp their `#[utoipa::path]` wrappers with
//! [`resource_routes!`](crate::resource_routes), which cannot be generic (utoipa reads
//! each path from a function of its own), and add what is theirs alone (a chart).

use std::sync::Arc;

use axum::extract::{FromRequest, Path, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::Json;
use serde::Serialize;
use sha2::{Digest, Sha256};
use utoipa_axum::router::OpenApiRouter;

use super::error::Problem;
use super::error::{ApiError, Result};
use super::extract::{json_bytes, parse_json, QueryParams};
use super::list::{list_query, next_page, ListParams};
use super::wait::{read_waiting, wait_for, waited};
use super::AppState;
use crate::model::{FieldError, NotifySettings, Progress, SolverSettings};
use crate::store::{
    Cancel, Common, Engine, Enqueued, Kinds, New, NotifyState, PlanStatus, PlanSummary, Record,
    Subject,
};

/// Seconds a client is told to wait when the queue is full.
pub const QUEUE_FULL_RETRY_AFTER_S: u64 = 5;
/// Longest Idempotency-Key accepted, in bytes.
pub const MAX_IDEMPOTENCY_KEY_BYTES: usize = 255;

/// How a resource shows one of its subjects (`GET {root}/{id}`): made from its record,
/// with the progress of its solve while it runs here.
pub trait Shown<S: Subject>: Serialize + From<Record<S>> + Send {
    /// Where the solve's progress goes.
    fn progress(&mut self) -> &mut Option<Progress>;
}

/// A subject served over HTTP at [`Subject::ROOT`].
pub trait Resource: Subject {
    /// What `GET {root}/{id}` returns (`Plan`, `FleetPlan`; [`View`] for a resource
    /// outside the OpenAPI document).
    type View: Shown<Self>;
    /// The name of the array in a page of the list (`plans`, `fleet_plans`).
    const LIST_FIELD: &'static str = Self::TABLE;

    /// Parses, validates and normalises a request body: 400 when it is not JSON, 422
    /// with every violated field's path otherwise. By default the JSON alone.
    fn parse(body: &[u8]) -> Result<Self::Request> {
        parse_json(body)
    }

    /// Accepts a request body: [`Resource::parse`], with what the request names by
    /// reference read into it when it is accepted (a live robot's state: docs/service.md#robots),
    /// which takes the store. By default `parse` alone.
    fn accept(
        state: &AppState,
        body: axum::body::Bytes,
    ) -> impl std::future::Future<Output = Result<Self::Request>> + Send {
        let _ = state;
        let parsed = Self::parse(&body);
        async move { parsed }
    }

    /// The request's solver settings, if it has any: their time limit is lowered to the
    /// server's before the request is stored.
    fn solver(request: &mut Self::Request) -> Option<&mut SolverSettings> {
        let _ = request;
        None
    }

    /// Its routes: by default the generic handlers on [`Subject::ROOT`], outside the
    /// OpenAPI document; a documented resource stamps its own ([`resource_routes!`](crate::resource_routes)).
    fn router() -> OpenApiRouter<AppState> {
        let root = Self::ROOT;
        OpenApiRouter::new()
            .route(root, post(create::<Self>).get(list::<Self>))
            .route(
                &format!("{root}/{{id}}"),
                get(read::<Self>).delete(delete::<Self>),
            )
            .route(&format!("{root}/{{id}}/cancel"), post(cancel::<Self>))
    }
}

/// One subject as a resource outside the OpenAPI document shows it: its summary's
/// fields (flattened: no schema describes this view), its request, its result or
/// error, its progress and its event's delivery.
#[derive(Serialize)]
pub struct View<S: Subject> {
    /// Id, status, label and times.
    #[serde(flatten)]
    pub summary: PlanSummary,
    /// The request as normalised.
    pub request: S::Request,
    /// The result, once `succeeded`.
    pub result: Option<S::Result>,
    /// Why it failed, once `failed`.
    pub error: Option<Problem>,
    /// Where the solve is, while `running` here.
    pub progress: Option<Progress>,
    /// The delivery of its webhook event, when the request has `notify`.
    pub notify: Option<NotifyState>,
}

impl<S: Subject> From<Record<S>> for View<S> {
    fn from(r: Record<S>) -> Self {
        View {
            summary: r.summary,
            request: r.request,
            result: r.result,
            error: r.error.as_ref().map(Problem::from_solve_error),
            progress: None,
            notify: r.notify,
        }
    }
}

impl<S: Subject> Shown<S> for View<S> {
    fn progress(&mut self) -> &mut Option<Progress> {
        &mut self.progress
    }
}

/// The subjects a service serves, each with its engine (the store's kinds) and its
/// routes: what the composition root (`src/service.rs`) registers.
#[derive(Clone, Default)]
pub struct Resources {
    kinds: Kinds,
    routers: Vec<fn() -> OpenApiRouter<AppState>>,
}

impl Resources {
    /// These resources with `R`, solved by `engine`.
    pub fn with<R: Resource>(mut self, engine: Engine<R>) -> Resources {
        self.kinds = self.kinds.with::<R>(engine);
        self.documented::<R>()
    }

    /// These resources with `R`'s routes alone, without an engine: what the OpenAPI
    /// document describes.
    pub fn documented<R: Resource>(mut self) -> Resources {
        self.routers.push(R::router);
        self
    }

    /// Their kinds of job, for the store.
    pub fn kinds(&self) -> Kinds {
        self.kinds.clone()
    }

    /// Their routes.
    pub(super) fn routers(&self) -> impl Iterator<Item = OpenApiRouter<AppState>> + '_ {
        self.routers.iter().map(|router| router())
    }
}

/// A request body of resource `R`: within the body limit, JSON, parsed, resolved,
/// validated and normalised ([`Resource::accept`]), with the hash of its bytes (for
/// Idempotency-Key).
pub struct Body<R: Resource> {
    /// The normalised request, every default filled in.
    pub request: R::Request,
    /// Hex SHA-256 of the body bytes.
    pub sha256: String,
}

impl<R: Resource> FromRequest<AppState> for Body<R> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, Self::Rejection> {
        let bytes = json_bytes(req, state).await?;
        let sha256 = hex::encode(Sha256::digest(&bytes));
        Ok(Body {
            request: R::accept(state, bytes).await?,
            sha256,
        })
    }
}

/// `POST {root}`: stores the request with its job and answers 202 with it (or with
/// the one an earlier request with the same Idempotency-Key made).
pub async fn create<R: Resource>(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Body<R>,
) -> Result<Response> {
    let key = idempotency_key(&headers)?;
    let record = submit::<R>(&state, body.request, key, body.sha256).await?;
    let location = HeaderValue::try_from(format!("{}/{}", R::ROOT, record.summary.id))
        .map_err(|e| ApiError::Internal(e.to_string()))?;
    Ok((
        StatusCode::ACCEPTED,
        [(header::LOCATION, location)],
        Json(R::View::from(record)),
    )
        .into_response())
}

/// What `POST {root}` (and the request form of the pages) does with a valid request:
/// check its webhook target, lower its solver time limit to the server's, and store
/// it with its job. Returns the record stored (or the one an earlier request with the
/// same Idempotency-Key made).
pub(super) async fn submit<R: Resource>(
    state: &AppState,
    mut request: R::Request,
    idempotency_key: Option<String>,
    body_sha256: String,
) -> Result<Record<R>> {
    admit(state, Common::of(&request)?.notify.as_ref())?;
    if let Some(solver) = R::solver(&mut request) {
        solver.time_limit_s = solver.time_limit_s.min(state.limits.max_solve_time_s);
    }
    let new = New::<R> {
        request,
        idempotency_key,
        body_sha256,
    };
    let record = match state.store.enqueue(new, state.queue_capacity).await? {
        Enqueued::Created(record) => {
            state.wake.notify_one();
            metrics::counter!(format!("amr_planner_{}_accepted_total", R::TABLE)).increment(1);
            record
        }
        Enqueued::Replayed(record) => record,
        Enqueued::KeyReused => return Err(ApiError::IdempotencyKeyReused),
        Enqueued::QueueFull => {
            return Err(ApiError::QueueFull {
                retry_after_s: QUEUE_FULL_RETRY_AFTER_S,
            })
        }
    };
    tracing::Span::current().record("plan_id", record.summary.id.as_str());
    Ok(record)
}

/// A request's webhook target must be one the server may call.
pub(super) fn admit(state: &AppState, notify: Option<&NotifySettings>) -> Result<()> {
    if let Some(notify) = notify {
        state.webhooks.check(&notify.url).map_err(|message| {
            ApiError::Validation(vec![FieldError {
                field: "notify.url".into(),
                message,
            }])
        })?;
    }
    Ok(())
}

/// The Idempotency-Key header, bare or as a quoted sf-string: 400 when it is not 1 to
/// [`MAX_IDEMPOTENCY_KEY_BYTES`] visible ASCII characters.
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

/// `GET {root}`: a page, newest first, with its `Link: rel="next"`.
pub async fn list<R: Resource>(
    State(state): State<AppState>,
    QueryParams(params): QueryParams<ListParams>,
) -> Result<Response> {
    let page = state.store.list::<R>(&list_query(&params)?).await?;
    let (headers, next_cursor) = next_page(R::ROOT, &params, &page);
    let mut body = serde_json::Map::new();
    body.insert(
        R::LIST_FIELD.into(),
        serde_json::to_value(&page.plans).map_err(|e| ApiError::Internal(e.to_string()))?,
    );
    body.insert("next_cursor".into(), next_cursor.into());
    Ok((headers, Json(serde_json::Value::Object(body))).into_response())
}

/// The record of `id`, or 404.
pub(super) async fn find<R: Resource>(state: &AppState, id: &str) -> Result<Record<R>> {
    tracing::Span::current().record("plan_id", id);
    state
        .store
        .get::<R>(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no {} has id {id}", R::NOUN)))
}

/// `GET {root}/{id}`, held with `Prefer: wait=N` until it is final or N seconds pass.
pub async fn read<R: Resource>(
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
        || find::<R>(&state, &id),
        |r| r.summary.status,
    )
    .await?;
    let running = record.summary.status == PlanStatus::Running;
    let mut view = R::View::from(record);
    if running {
        *view.progress() = state.progress.get(&id);
    }
    Ok(waited(Json(view).into_response(), wait, prefers))
}

/// `POST {root}/{id}/cancel`: cancels a queued or running one and keeps its record.
pub async fn cancel<R: Resource>(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<R::View>> {
    tracing::Span::current().record("plan_id", id.as_str());
    owned::<R>(&state, &id, "cancelled").await?;
    match state.store.cancel::<R>(&id).await? {
        Cancel::Cancelled(record) => {
            ended(&state, id);
            Ok(Json(record.into()))
        }
        Cancel::AlreadyFinished(record) => Err(ApiError::Conflict(format!(
            "{} {id} is {} and cannot be cancelled",
            R::NOUN,
            record.summary.status.as_str()
        ))),
        Cancel::NotFound => Err(ApiError::NotFound(format!("no {} has id {id}", R::NOUN))),
    }
}

/// `DELETE {root}/{id}`: deletes it with its job, result and Idempotency-Key.
pub async fn delete<R: Resource>(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<StatusCode> {
    tracing::Span::current().record("plan_id", id.as_str());
    owned::<R>(&state, &id, "deleted").await?;
    if !state.store.delete::<R>(&id).await? {
        return Err(ApiError::NotFound(format!("no {} has id {id}", R::NOUN)));
    }
    ended(&state, id);
    metrics::counter!(format!("amr_planner_{}_deleted_total", R::TABLE)).increment(1);
    Ok(StatusCode::NO_CONTENT)
}

/// A 409 for a subject another resource owns (a shift's fleet plan): it goes with its
/// owner, never `done` by hand on its own.
async fn owned<R: Resource>(state: &AppState, id: &str, done: &str) -> Result<()> {
    match state.store.owner_of::<R>(id).await? {
        Some(owner) => Err(ApiError::Conflict(format!(
            "{} {id} belongs to shift {owner} and cannot be {done} by itself: \
             end or delete the shift (/shifts/{owner})",
            R::NOUN
        ))),
        None => Ok(()),
    }
}

/// A subject was cancelled or deleted: its solve, if it runs here, is abandoned, and
/// its `Prefer: wait` readers are woken.
fn ended(state: &AppState, id: String) {
    state.progress.abandon(&id);
    let _ = state.finished.send(id);
}

/// `GET {root}/{id}/…svg`: a succeeded one's chart, as `draw` draws its request and
/// result under its title (its label, or its id), or 409 when it has no result.
pub async fn chart<R: Resource>(
    State(state): State<AppState>,
    Path(id): Path<String>,
    draw: fn(&R::Request, &R::Result, &str) -> Result<String>,
) -> Result<Response> {
    let record = find::<R>(&state, &id).await?;
    let Some(result) = &record.result else {
        return Err(ApiError::Conflict(format!(
            "{noun} {id} is {}: only a succeeded {noun} has a chart",
            record.summary.status.as_str(),
            noun = R::NOUN,
        )));
    };
    let title = record
        .summary
        .label
        .as_deref()
        .unwrap_or(&record.summary.id);
    Ok(svg_response(draw(&record.request, result, title)?))
}

/// `Content-Security-Policy` of a chart (`soc.svg`, `gantt.svg`): no scripts, no loads,
/// inline styles only.
pub const SVG_CSP: &str = "default-src 'none'; style-src 'unsafe-inline'";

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

/// Shared by the resources' routers: `router` behind the API-key check when `api_keys`
/// is set.
pub(super) fn behind_keys(
    router: OpenApiRouter<AppState>,
    api_keys: Option<Arc<super::auth::ApiKeys>>,
) -> OpenApiRouter<AppState> {
    match api_keys {
        Some(keys) => router.route_layer(axum::middleware::from_fn_with_state(
            keys,
            super::auth::require_api_key,
        )),
        None => router,
    }
}
