//! `Prefer: wait` (RFC 7240) on reads of a plan or a fleet plan: the answer is held
//! until the subject is final, cancelled or deleted, or the wait runs out.

use axum::http::{header, HeaderMap, HeaderValue};
use axum::response::Response;
use tokio::sync::broadcast::error::RecvError;

use super::error::Result;
use super::AppState;
use crate::store::PlanStatus;

/// The `Prefer: wait` of a read, clamped to [`MAX_WAIT_S`] and the request timeout.
pub(super) fn wait_for(state: &AppState, headers: &HeaderMap) -> Option<u64> {
    wait_preference(headers).map(|n| {
        let ceiling = state.limits.request_timeout.as_secs().saturating_sub(1);
        n.min(MAX_WAIT_S).min(ceiling)
    })
}

/// Reads subject `id` with `read`; with a `wait`, holds the answer until its status is
/// final, it is cancelled or deleted, or `wait` seconds pass. Subscribes before the
/// first read, so that an end between the read and the wait is not missed.
pub(super) async fn read_waiting<R, F, Fut>(
    state: &AppState,
    id: &str,
    wait: Option<u64>,
    read: F,
    status: impl Fn(&R) -> PlanStatus,
) -> Result<R>
where
    F: Fn() -> Fut,
    Fut: std::future::Future<Output = Result<R>>,
{
    let mut finished = state.finished.subscribe();
    let mut record = read().await?;
    if let Some(n) = wait.filter(|_| !status(&record).is_final()) {
        let until = tokio::time::Instant::now() + std::time::Duration::from_secs(n);
        loop {
            match tokio::time::timeout_at(until, finished.recv()).await {
                Ok(Ok(done)) if done != id => continue,
                // Ours, or missed events: read it again.
                Ok(Ok(_)) | Ok(Err(RecvError::Lagged(_))) => {}
                Ok(Err(RecvError::Closed)) | Err(_) => break,
            }
            record = read().await?;
            if status(&record).is_final() {
                break;
            }
        }
        if !status(&record).is_final() {
            record = read().await?;
        }
    }
    Ok(record)
}

/// A read's response with `Preference-Applied: wait=N` when it waited, and
/// `Vary: Prefer` when the request sent `Prefer`.
pub(super) fn waited(mut response: Response, wait: Option<u64>, prefers: bool) -> Response {
    if let Some(n) = wait {
        if let Ok(value) = HeaderValue::try_from(format!("wait={n}")) {
            response.headers_mut().insert("preference-applied", value);
        }
    }
    if prefers {
        response
            .headers_mut()
            .insert(header::VARY, HeaderValue::from_static("Prefer"));
    }
    response
}

/// Longest `Prefer: wait`, in s.
pub const MAX_WAIT_S: u64 = 60;

/// The `wait` preference of the request's `Prefer` headers (RFC 7240: comma-separated
/// preferences, each `token[=value]` with `;` parameters), in whole seconds. A
/// malformed one is no preference.
fn wait_preference(headers: &HeaderMap) -> Option<u64> {
    headers
        .get_all("prefer")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .find_map(|preference| {
            let main = preference.split(';').next()?.trim();
            let (token, value) = main.split_once('=')?;
            if !token.trim().eq_ignore_ascii_case("wait") {
                return None;
            }
            let value = value.trim().trim_matches('"');
            (!value.is_empty() && value.bytes().all(|b| b.is_ascii_digit()))
                .then(|| value.parse::<u64>().ok())
                .flatten()
        })
}
