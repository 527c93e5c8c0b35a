//! The one error type of the HTTP layer, rendered as RFC 9457 `application/problem+json`.
//!
//! Handlers and extractors return [`ApiError`]; [`problem_for_bare_errors`] turns the
//! few error responses axum and tower make themselves (a 405, a 404 under /docs…) into the
//! same shape, so that no error leaves the service as plain text. The pages of `/ui`
//! answer their own errors as HTML pages (`http::ui`).

use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::config::Limits;
use crate::model::{FieldError, SolveError, SolveErrorCode};
use crate::store::{Outage, StoreError};

/// Detail of a 404 for a path no route matches.
pub const NO_SUCH_ROUTE: &str = "no such route";

/// Media type of every error body.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// An RFC 9457 problem object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Problem {
    /// A URI reference naming the problem type; `about:blank` when the title says it all.
    #[serde(rename = "type")]
    pub problem_type: String,
    /// Short human-readable summary.
    pub title: String,
    /// The HTTP status code of the response this problem belongs to.
    pub status: u16,
    /// Human-readable explanation of this occurrence.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
    /// Validation errors, one per violated field.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub errors: Option<Vec<FieldError>>,
    /// Why a plan has no result, in a failed plan's `error`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub code: Option<SolveErrorCode>,
}

impl Problem {
    /// A problem of `about:blank` type.
    pub fn new(status: StatusCode, title: &str, detail: impl Into<String>) -> Problem {
        Problem {
            problem_type: "about:blank".into(),
            title: title.into(),
            status: status.as_u16(),
            detail: Some(detail.into()),
            errors: None,
            code: None,
        }
    }

    /// The `error` of a failed plan: why the solve produced no plan.
    pub fn from_solve_error(err: &SolveError) -> Problem {
        Problem {
            code: Some(err.code),
            ..Problem::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "No plan",
                err.detail.clone(),
            )
        }
    }
}

/// Everything a request can fail with.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// The body is not JSON (400).
    #[error("malformed JSON: {0}")]
    MalformedJson(String),
    /// A query parameter or header is malformed (400).
    #[error("bad request: {0}")]
    BadRequest(String),
    /// The body is not `application/json` (415).
    #[error("unsupported media type")]
    UnsupportedMediaType,
    /// The body is over the limit (413).
    #[error("payload too large")]
    PayloadTooLarge {
        /// The limit, in bytes (`--max-body-bytes`).
        limit_bytes: usize,
    },
    /// The request was not answered within the limit (408).
    #[error("request timeout")]
    RequestTimeout {
        /// The limit, in s (`--request-timeout-s`).
        limit_s: u64,
    },
    /// A `/plans` route without a valid API key, when keys are configured (401).
    #[error("unauthorized")]
    Unauthorized {
        /// True when a bearer key was sent but is not one of the configured keys.
        invalid_key: bool,
    },
    /// The request breaks the schema or docs/model.md §7 (422).
    #[error("invalid request")]
    Validation(Vec<FieldError>),
    /// The Idempotency-Key was used before with another body (422).
    #[error("idempotency key reused with another body")]
    IdempotencyKeyReused,
    /// No such plan or route (404).
    #[error("not found: {0}")]
    NotFound(String),
    /// The plan's state does not allow this (409).
    #[error("conflict: {0}")]
    Conflict(String),
    /// The queue is full; try again in this many seconds (503).
    #[error("queue full")]
    QueueFull {
        /// Seconds for the Retry-After header.
        retry_after_s: u64,
    },
    /// The database cannot store or read plans for now (503 with Retry-After);
    /// nothing was written.
    #[error("database unavailable: {0}")]
    DatabaseUnavailable(Outage),
    /// Any other status axum or tower produced (a 405…), with its detail.
    #[error("{status}: {detail}")]
    Http {
        /// The status to answer with.
        status: StatusCode,
        /// What to tell the client (never internal text for a 5xx).
        detail: String,
    },
    /// A bug or an outage; the text is logged, never sent (500).
    #[error("internal error: {0}")]
    Internal(String),
}

/// `Result` with [`ApiError`] as the default error.
pub type Result<T, E = ApiError> = std::result::Result<T, E>;

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::Unavailable { outage, source } => {
                tracing::warn!(%outage, error = %source, "database unavailable");
                ApiError::DatabaseUnavailable(outage)
            }
            e => ApiError::Internal(e.to_string()),
        }
    }
}

/// Seconds a client is told to wait after a database outage: a lock clears in
/// seconds, and so does a server restart or failover; a read-only or full disk needs
/// an operator.
fn outage_retry_after_s(outage: Outage) -> u64 {
    match outage {
        Outage::Locked | Outage::Unreachable => 5,
        Outage::ReadOnly | Outage::DiskFull | Outage::Io => 30,
    }
}

impl ApiError {
    /// The status code this error answers with.
    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::MalformedJson(_) | ApiError::BadRequest(_) => StatusCode::BAD_REQUEST,
            ApiError::UnsupportedMediaType => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::PayloadTooLarge { .. } => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::RequestTimeout { .. } => StatusCode::REQUEST_TIMEOUT,
            ApiError::Unauthorized { .. } => StatusCode::UNAUTHORIZED,
            ApiError::Validation(_) | ApiError::IdempotencyKeyReused => {
                StatusCode::UNPROCESSABLE_ENTITY
            }
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::QueueFull { .. } | ApiError::DatabaseUnavailable(_) => {
                StatusCode::SERVICE_UNAVAILABLE
            }
            ApiError::Http { status, .. } => *status,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    /// The problem object sent to the client.
    pub fn problem(&self) -> Problem {
        let status = self.status();
        match self {
            ApiError::MalformedJson(d) => Problem::new(status, "Malformed JSON", d.clone()),
            ApiError::BadRequest(d) => Problem::new(status, "Bad request", d.clone()),
            ApiError::UnsupportedMediaType => Problem::new(
                status,
                "Unsupported media type",
                "send the body as application/json",
            ),
            ApiError::PayloadTooLarge { limit_bytes } => Problem::new(
                status,
                "Payload too large",
                format!("the body is over the limit of {limit_bytes} bytes"),
            ),
            ApiError::RequestTimeout { limit_s } => Problem::new(
                status,
                "Request timeout",
                format!(
                    "the request took longer than the limit of {limit_s} s (body upload included)"
                ),
            ),
            ApiError::Unauthorized { invalid_key } => Problem::new(
                status,
                "Unauthorized",
                if *invalid_key {
                    "the API key is not valid"
                } else {
                    "this route needs an API key: send Authorization: Bearer KEY"
                },
            ),
            ApiError::Validation(errors) => Problem {
                errors: Some(errors.clone()),
                ..Problem::new(
                    status,
                    "Invalid plan request",
                    format!("{} field(s) are invalid", errors.len()),
                )
            },
            ApiError::IdempotencyKeyReused => Problem::new(
                status,
                "Idempotency-Key reused",
                "this Idempotency-Key was used before with a different body",
            ),
            ApiError::NotFound(d) => Problem::new(status, "Not found", d.clone()),
            ApiError::Conflict(d) => Problem::new(status, "Conflict", d.clone()),
            ApiError::QueueFull { retry_after_s } => Problem::new(
                status,
                "Queue full",
                format!("the plan queue is full; retry in {retry_after_s} s"),
            ),
            ApiError::DatabaseUnavailable(outage) => Problem::new(
                status,
                "Database unavailable",
                format!(
                    "{}; retry in {} s",
                    match outage {
                        Outage::Locked => "the database is locked by another process",
                        Outage::ReadOnly => "the database is read-only",
                        Outage::DiskFull => "the disk that holds the database is full",
                        Outage::Io => "the database cannot be opened, read or written",
                        Outage::Unreachable => "the database server cannot be reached",
                    },
                    outage_retry_after_s(*outage)
                ),
            ),
            ApiError::Http { detail, .. } => Problem::new(
                status,
                status.canonical_reason().unwrap_or("Error"),
                detail.clone(),
            ),
            ApiError::Internal(_) => Problem::new(
                status,
                "Internal server error",
                "the server failed to handle the request; the error was logged",
            ),
        }
    }
}

impl ApiError {
    /// Seconds a client should wait before it tries again, for the errors that clear
    /// by themselves (a full queue, a database outage): the `Retry-After` of the API's
    /// problem and of the pages' error page alike.
    pub fn retry_after_s(&self) -> Option<u64> {
        match self {
            ApiError::QueueFull { retry_after_s } => Some(*retry_after_s),
            ApiError::DatabaseUnavailable(outage) => Some(outage_retry_after_s(*outage)),
            _ => None,
        }
    }

    /// Sets `Retry-After` on `response` when [`ApiError::retry_after_s`] has one.
    pub fn set_retry_after(&self, response: &mut Response) {
        if let Some(s) = self.retry_after_s() {
            response
                .headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if let ApiError::Internal(text) = &self {
            tracing::error!(error = %text, "internal error");
        }
        let mut response = problem_response(&self.problem());
        self.set_retry_after(&mut response);
        // RFC 6750 §3: the challenge, with an error code when a key was sent.
        if let ApiError::Unauthorized { invalid_key } = self {
            let challenge = if invalid_key {
                "Bearer error=\"invalid_token\""
            } else {
                "Bearer"
            };
            response.headers_mut().insert(
                header::WWW_AUTHENTICATE,
                HeaderValue::from_static(challenge),
            );
        }
        response
    }
}

/// Renders a problem with its status and media type.
pub fn problem_response(problem: &Problem) -> Response {
    let status = StatusCode::from_u16(problem.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
    let body = serde_json::to_vec(problem).unwrap_or_default();
    (status, [(header::CONTENT_TYPE, PROBLEM_JSON)], body).into_response()
}

/// Middleware: an error response that is not a problem yet (axum's 405, a 404 under
/// /docs) becomes one, keeping its status and headers such as `Allow`.
pub async fn problem_for_bare_errors(
    State(limits): State<Limits>,
    request: Request,
    next: Next,
) -> Response {
    let response = next.run(request).await;
    let status = response.status();
    let is_problem = response
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(PROBLEM_JSON.as_bytes()));
    // The pages of /ui answer their errors as pages.
    let is_page = response
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(b"text/html"));
    if !(status.is_client_error() || status.is_server_error()) || is_problem || is_page {
        return response;
    }
    let error = match status {
        StatusCode::NOT_FOUND => ApiError::NotFound(NO_SUCH_ROUTE.into()),
        StatusCode::PAYLOAD_TOO_LARGE => ApiError::PayloadTooLarge {
            limit_bytes: limits.max_body_bytes,
        },
        _ => ApiError::Http {
            status,
            detail: match status {
                StatusCode::METHOD_NOT_ALLOWED => "this route does not take that method",
                s if s.is_server_error() => "the server failed to handle the request",
                s => s.canonical_reason().unwrap_or("error"),
            }
            .into(),
        },
    };
    let (mut parts, _) = response.into_parts();
    let problem = error.problem();
    parts
        .headers
        .insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
    parts.headers.remove(header::CONTENT_LENGTH);
    Response::from_parts(
        parts,
        Body::from(serde_json::to_vec(&problem).unwrap_or_default()),
    )
}
