//! The HTTP layer (shared/API.md): axum routers, one per resource, the extractors,
//! the one error type (problem+json) and the OpenAPI document generated from the
//! same types with utoipa.

pub mod error;
pub mod extract;
pub mod ops;
pub mod plans;

use std::sync::atomic::AtomicUsize;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::{DefaultBodyLimit, Request};
use axum::http::StatusCode;
use axum::response::IntoResponse;
use axum::Router;
use metrics_exporter_prometheus::PrometheusHandle;
use tokio::sync::{watch, Notify};
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::{DefaultOnResponse, TraceLayer};
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_swagger_ui::SwaggerUi;

use crate::store::Store;
use error::ApiError;

/// Largest request body accepted, in bytes (4 MiB: about 40 000 task groups of JSON,
/// four times what validation allows).
pub const BODY_LIMIT_BYTES: usize = 4 * 1024 * 1024;
/// Longest a request may take before it is answered 408.
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(30);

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
}

#[derive(OpenApi)]
#[openapi(
    info(
        title = "amr-planner",
        description = "Plans how an autonomous mobile robot drives and charges so that its battery \
                       lasts longer without making tasks late. Every error is an RFC 9457 problem \
                       (application/problem+json)."
    ),
    tags(
        (name = "plans", description = "Plan requests, their solve jobs and results"),
        (name = "operations", description = "Health, readiness and metrics"),
    ),
    components(schemas(error::Problem))
)]
struct ApiDoc;

fn api_router() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .merge(plans::router())
        .merge(ops::router())
}

/// The OpenAPI 3.1 document of the service, as served at `/openapi.json`.
pub fn openapi() -> utoipa::openapi::OpenApi {
    api_router().into_openapi()
}

/// The OpenAPI document as the pretty JSON committed at `openapi/openapi.json`.
pub fn openapi_json() -> String {
    let mut json = openapi()
        .to_pretty_json()
        .expect("the OpenAPI document serialises");
    json.push('\n');
    json
}

/// The whole application: every route of API.md, Swagger UI at `/docs`, and the layers
/// that give each request a span, metrics, a time limit, a body limit and
/// problem+json errors (a panicking handler answers a 500 problem).
pub fn app(state: AppState) -> Router {
    let (router, openapi) = api_router().split_for_parts();
    router
        .merge(SwaggerUi::new("/docs").url("/openapi.json", openapi))
        .fallback(not_found)
        .with_state(state)
        .layer(DefaultBodyLimit::max(BODY_LIMIT_BYTES))
        .layer(CatchPanicLayer::custom(|_panic| {
            ApiError::Internal("a handler panicked".into()).into_response()
        }))
        .layer(TimeoutLayer::with_status_code(
            StatusCode::REQUEST_TIMEOUT,
            REQUEST_TIMEOUT,
        ))
        .layer(axum::middleware::from_fn(error::problem_for_bare_errors))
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

async fn not_found() -> ApiError {
    ApiError::NotFound(error::NO_SUCH_ROUTE.into())
}
