//! The HTTP layer (docs/api.md): axum routers, one per resource, the extractors,
//! the one error type (problem+json) and the OpenAPI document generated from the
//! same types with utoipa; and the pages for people under `/ui` ([`ui`]), which are
//! not part of the OpenAPI document.

// A client's bytes reach this layer: no index or slice that could panic on them.
#![warn(clippy::indexing_slicing)]

pub mod auth;
pub mod error;
pub mod examples;
pub mod extract;
pub mod fleet_plans;
pub mod list;
mod live;
pub mod ops;
pub mod plans;
pub mod resource;
pub mod robots;
mod shift_examples;
pub mod shift_gantt;
pub mod shift_vda5050;
pub mod shift_view;
pub mod shifts;
mod stamp;
pub mod ui;
pub mod vda5050;
mod wait;

use std::sync::atomic::AtomicUsize;
use std::sync::Arc;

use axum::extract::{DefaultBodyLimit, Request, State};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::Router;
use metrics_exporter_prometheus::PrometheusHandle;
use tokio::sync::{watch, Notify};
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::limit::RequestBodyLimitLayer;
use tower_http::trace::{DefaultOnResponse, TraceLayer};
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_swagger_ui::SwaggerUi;

use crate::config::Limits;
use crate::store::Store;
use auth::ApiKeys;
use error::ApiError;
pub use resource::Resources;

/// Default largest request body, in bytes (`--max-body-bytes`).
pub const BODY_LIMIT_BYTES: usize = crate::config::DEFAULT_MAX_BODY_BYTES;

/// Most bytes of request headers (names, values and their separators) the service
/// reads; past it, a 431 problem.
pub const MAX_HEADER_BYTES: usize = 64 * 1024;
/// Most request header fields; past it, a 431 problem.
pub const MAX_HEADERS: usize = 100;
/// hyper's read buffer: a request whose line and headers do not fit is answered by
/// hyper itself, with a bare 431.
pub const HYPER_MAX_BUF_BYTES: usize = 1024 * 1024;
/// hyper's own header count limit, above [`MAX_HEADERS`].
pub const HYPER_MAX_HEADERS: usize = 1000;

/// What every handler can reach.
#[derive(Clone)]
pub struct AppState {
    /// Plans, jobs and results.
    pub store: Store,
    /// Wakes a sleeping worker when a plan is queued.
    pub wake: Arc<Notify>,
    /// Most queued plans before POST answers 503.
    pub queue_capacity: u64,
    /// Workers running their loop; readiness needs at least one.
    pub workers_alive: Arc<AtomicUsize>,
    /// Turns true on SIGTERM / Ctrl-C; readiness then fails.
    pub shutting_down: watch::Receiver<bool>,
    /// Renders `/metrics`.
    pub metrics: PrometheusHandle,
    /// Body size, request time and solve time limits.
    pub limits: Limits,
    /// The accepted API keys; `None` when authentication is off.
    pub api_keys: Option<Arc<ApiKeys>>,
    /// The progress of the solves running in this process.
    pub progress: Arc<crate::worker::ProgressBoard>,
    /// Told the id of every plan that becomes final or is deleted: wakes the
    /// `Prefer: wait` readers (the same event the workers send when a job ends).
    pub finished: tokio::sync::broadcast::Sender<String>,
    /// Which webhook targets `notify.url` may name.
    pub webhooks: Arc<crate::webhooks::WebhookConfig>,
}

#[derive(OpenApi)]
#[openapi(
    info(
        title = "amr-planner",
        description = "Plans how an autonomous mobile robot drives and charges so that its battery \
                       lasts longer without making tasks late. Every error is an RFC 9457 problem \
                       (application/problem+json)."
    ),
    servers((url = "/", description = "The server that serves this document")),
    tags(
        (name = "plans", description = "Plan requests, their solve jobs and results"),
        (name = "fleet plans", description = "Fleet plan requests (several robots, shared chargers), their solve jobs and results"),
        (name = "robots", description = "Registered robots with their live VDA 5050 state (docs/service.md#robots)"),
        (name = "shifts", description = "Shifts: fleet plans that plan again as the day unfolds (docs/fleet.md §9)"),
        (name = "operations", description = "Health, readiness and metrics"),
    ),
    components(schemas(error::Problem))
)]
struct ApiDoc;

/// The API routes (every resource's behind the key check when `api_keys` is set) and
/// their OpenAPI document, which is the same with keys and without.
fn api_parts(
    resources: &Resources,
    api_keys: Option<Arc<ApiKeys>>,
) -> (Router<AppState>, utoipa::openapi::OpenApi) {
    let subjects = resources
        .routers()
        .fold(OpenApiRouter::new(), |all, router| all.merge(router))
        .merge(vda5050::router())
        .merge(robots::router())
        .merge(shifts::router())
        .merge(shift_gantt::router())
        .merge(shift_vda5050::router());
    let (router, mut openapi) = OpenApiRouter::with_openapi(ApiDoc::openapi())
        .merge(resource::behind_keys(subjects, api_keys))
        .merge(ops::router())
        .split_for_parts();
    auth::document(&mut openapi);
    ops::document(&mut openapi);
    vda5050::document(&mut openapi);
    examples::document(&mut openapi);
    robots::document(&mut openapi);
    shift_examples::document(&mut openapi);
    shift_gantt::document(&mut openapi);
    (router, openapi)
}

/// The OpenAPI 3.1 document of a service of `resources`, as served at `/openapi.json`.
pub fn openapi_of(resources: &Resources) -> utoipa::openapi::OpenApi {
    api_parts(resources, None).1
}

/// The OpenAPI 3.1 document of the service (plans and fleet plans), as committed.
pub fn openapi() -> utoipa::openapi::OpenApi {
    let documented = Resources::default()
        .documented::<crate::store::Plans>()
        .documented::<crate::store::FleetPlans>();
    openapi_of(&documented)
}

/// The OpenAPI document as the pretty JSON committed at `openapi/openapi.json`.
pub fn openapi_json() -> String {
    let mut json = openapi()
        .to_pretty_json()
        .expect("the OpenAPI document serialises");
    json.push('\n');
    json
}

/// The whole application: every route of docs/api.md, the pages of `/ui`, Swagger UI at
/// `/docs`, and the layers
/// that give each request a span, metrics, a time limit, a body limit, the API-key
/// check of `/plans` (when keys are configured) and problem+json errors (a panicking
/// handler answers a 500 problem).
pub fn app(state: AppState, resources: &Resources) -> Router {
    let limits = state.limits;
    let (router, openapi) = api_parts(resources, state.api_keys.clone());
    router
        .merge(ui::router(state.api_keys.clone()))
        .merge(SwaggerUi::new("/docs").url("/openapi.json", openapi))
        .fallback(not_found)
        .with_state(state)
        .layer(DefaultBodyLimit::max(limits.max_body_bytes))
        // A Content-Length over the limit is refused from the headers, before any of
        // the body is read (the client is not left writing into a closed connection).
        .layer(RequestBodyLimitLayer::new(limits.max_body_bytes))
        .layer(CatchPanicLayer::custom(|_panic| {
            ApiError::Internal("a handler panicked".into()).into_response()
        }))
        .layer(axum::middleware::from_fn_with_state(limits, time_limit))
        .layer(axum::middleware::from_fn_with_state(
            limits,
            error::problem_for_bare_errors,
        ))
        .layer(axum::middleware::from_fn(header_limits))
        .layer(axum::middleware::from_fn(ops::track_requests))
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(|request: &Request| {
                    tracing::info_span!(
                        "request",
                        method = %request.method(),
                        path = %request.uri().path(),
                        plan_id = tracing::field::Empty,
                    )
                })
                .on_response(DefaultOnResponse::new().level(tracing::Level::INFO)),
        )
}

/// Middleware: request headers over [`MAX_HEADER_BYTES`] or [`MAX_HEADERS`] fields are
/// refused with a 431 problem (RFC 6585) that says which limit.
async fn header_limits(request: Request, next: Next) -> Response {
    let headers = request.headers();
    let bytes: usize = headers
        .iter()
        .map(|(name, value)| name.as_str().len() + value.len() + 4)
        .sum();
    let detail = if headers.len() > MAX_HEADERS {
        format!(
            "{} header fields; the limit is {MAX_HEADERS}",
            headers.len()
        )
    } else if bytes > MAX_HEADER_BYTES {
        format!("{bytes} bytes of headers; the limit is {MAX_HEADER_BYTES}")
    } else {
        return next.run(request).await;
    };
    ApiError::Http {
        status: axum::http::StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE,
        detail,
    }
    .into_response()
}

/// Middleware: a request still unanswered after `--request-timeout-s` (a slow body
/// upload included) is dropped and answered 408.
async fn time_limit(State(limits): State<Limits>, request: Request, next: Next) -> Response {
    match tokio::time::timeout(limits.request_timeout, next.run(request)).await {
        Ok(response) => response,
        Err(_) => ApiError::RequestTimeout {
            limit_s: limits.request_timeout.as_secs(),
        }
        .into_response(),
    }
}

async fn not_found() -> ApiError {
    ApiError::NotFound(error::NO_SUCH_ROUTE.into())
}
