//! Operations routes: liveness, readiness and Prometheus metrics.

use std::sync::atomic::Ordering;
use std::sync::OnceLock;
use std::time::Instant;

use axum::extract::{MatchedPath, Request, State};
use axum::http::{header, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use metrics_exporter_prometheus::{PrometheusBuilder, PrometheusHandle};
use utoipa::openapi::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::error::{ApiError, Problem, Result};
use super::AppState;

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(healthz))
        .routes(routes!(readyz))
        .routes(routes!(metrics))
}

/// Every route refuses a declared body over `--max-body-bytes` from its headers,
/// these ones too, although they read no body.
const BODY_TOO_LARGE: &str =
    "A Content-Length over the server's body limit (`--max-body-bytes`), refused from the headers";

/// Histogram buckets in seconds, shared by request latency and solve time.
const BUCKETS_S: [f64; 14] = [
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 10.0, 60.0, 600.0,
];

/// The process-wide Prometheus recorder (the `metrics` facade has one global recorder,
/// so every server in a process, as in the tests, shares it).
pub fn metrics_handle() -> PrometheusHandle {
    static HANDLE: OnceLock<PrometheusHandle> = OnceLock::new();
    HANDLE
        .get_or_init(|| {
            let recorder = PrometheusBuilder::new()
                .set_buckets(&BUCKETS_S)
                .expect("the bucket list is not empty")
                .build_recorder();
            let handle = recorder.handle();
            if metrics::set_global_recorder(recorder).is_err() {
                tracing::warn!("a metrics recorder was installed already; /metrics will be empty");
            }
            handle
        })
        .clone()
}

/// Middleware: request count and latency by method, route and status.
pub async fn track_requests(request: Request, next: Next) -> Response {
    let started = Instant::now();
    let method = request.method().to_string();
    let route = request
        .extensions()
        .get::<MatchedPath>()
        .map_or_else(|| "unmatched".to_string(), |p| p.as_str().to_string());
    let response = next.run(request).await;
    let status = response.status().as_u16().to_string();
    let labels = [("method", method), ("route", route), ("status", status)];
    metrics::histogram!("amr_planner_http_request_duration_seconds", &labels)
        .record(started.elapsed().as_secs_f64());
    metrics::counter!("amr_planner_http_requests_total", &labels).increment(1);
    response
}

/// The operations routes are open on purpose: probes and scrapers carry no key.
/// Say so in `openapi` with an empty requirement list (`security: []`).
pub fn document(openapi: &mut OpenApi) {
    for path in OPEN_PATHS {
        let operation = openapi
            .paths
            .paths
            .get_mut(path)
            .and_then(|item| item.get.as_mut())
            .unwrap_or_else(|| panic!("no GET {path}"));
        operation.security = Some(Vec::new());
    }
}

/// The routes of this module, which need no API key.
const OPEN_PATHS: [&str; 3] = ["/healthz", "/readyz", "/metrics"];

/// Liveness: the process answers.
#[utoipa::path(get, path = "/healthz", tag = "operations",
    responses(
        (status = 200, description = "Alive", body = String, content_type = "text/plain"),
        (status = 413, description = BODY_TOO_LARGE, body = Problem, content_type = "application/problem+json"),
    ))]
async fn healthz() -> &'static str {
    "ok"
}

/// Readiness: 200 only when the database answers and the workers run.
#[utoipa::path(get, path = "/readyz", tag = "operations",
    responses(
        (status = 200, description = "Ready", body = String, content_type = "text/plain"),
        (status = 413, description = BODY_TOO_LARGE, body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "Not ready", body = Problem, content_type = "application/problem+json"),
    ))]
async fn readyz(State(state): State<AppState>) -> Result<&'static str> {
    let unavailable = |detail: &str| ApiError::Http {
        status: StatusCode::SERVICE_UNAVAILABLE,
        detail: detail.into(),
    };
    if *state.shutting_down.borrow() {
        return Err(unavailable("shutting down"));
    }
    if state.workers_alive.load(Ordering::SeqCst) == 0 {
        return Err(unavailable("no worker is running"));
    }
    if let Err(e) = state.store.ping().await {
        tracing::error!(error = %e, "readiness: database does not answer");
        return Err(unavailable("the database does not answer"));
    }
    Ok("ready")
}

/// Prometheus metrics: queue depth (plans and fleet plans), plans and fleet plans by status,
/// solve-time and request-latency histograms.
#[utoipa::path(get, path = "/metrics", tag = "operations",
    responses(
        (status = 200, description = "Prometheus text exposition", body = String,
         content_type = "text/plain; version=0.0.4"),
        (status = 413, description = BODY_TOO_LARGE, body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable (locked, read-only, disk full, server unreachable)",
         body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    ))]
async fn metrics(State(state): State<AppState>) -> Result<Response> {
    // Every registered kind's subjects by status, as `amr_planner_{table}`: a kind
    // cannot be left out.
    for (table, counts) in state.store.status_counts().await? {
        for (status, n) in &counts.counts {
            metrics::gauge!(format!("amr_planner_{table}"), "status" => status.as_str())
                .set(*n as f64);
        }
    }
    // Every queued job, of any kind.
    metrics::gauge!("amr_planner_queue_depth").set(state.store.queue_depth().await? as f64);
    metrics::gauge!("amr_planner_workers_alive")
        .set(state.workers_alive.load(Ordering::SeqCst) as f64);
    Ok((
        [(header::CONTENT_TYPE, "text/plain; version=0.0.4")],
        state.metrics.render(),
    )
        .into_response())
}
