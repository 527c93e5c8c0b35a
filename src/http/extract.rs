//! Extractors whose rejections come out as [`ApiError`] problems, not axum's plain text.

use axum::body::Bytes;
use axum::extract::rejection::QueryRejection;
use axum::extract::{FromRequest, FromRequestParts, Query, Request};
use axum::http::header;
use axum::http::request::Parts;
use serde::de::DeserializeOwned;

use super::error::ApiError;
use super::AppState;
use crate::model::fleet::FleetRequest;
use crate::model::{self, ParseError, PlanRequest};

/// The bytes of a JSON body within the body limit: 415 when it is not JSON, 413 over
/// the limit.
pub(super) async fn json_bytes(req: Request, state: &AppState) -> Result<Bytes, ApiError> {
    if !is_json(req.headers().get(header::CONTENT_TYPE)) {
        return Err(ApiError::UnsupportedMediaType);
    }
    Bytes::from_request(req, state)
        .await
        .map_err(|rejection| match rejection.status().as_u16() {
            413 => ApiError::PayloadTooLarge {
                limit_bytes: state.limits.max_body_bytes,
            },
            _ => ApiError::BadRequest(rejection.body_text()),
        })
}

/// Parses, validates and normalises a plan request's JSON text (docs/model.md §7):
/// a 400 when it is not JSON, a 422 that lists every violated field otherwise.
pub fn parse_plan_request(bytes: &[u8]) -> Result<PlanRequest, ApiError> {
    let request = model::parse_request(bytes).map_err(|e| match e {
        ParseError::Syntax(detail) => ApiError::MalformedJson(detail),
        ParseError::Invalid(errors) => ApiError::Validation(errors),
    })?;
    request.normalized().map_err(ApiError::Validation)
}

/// Parses, validates and normalises a fleet request's JSON text (docs/fleet.md §5), as
/// [`parse_plan_request`] a plan's.
pub fn parse_fleet_request(bytes: &[u8]) -> Result<FleetRequest, ApiError> {
    let request: FleetRequest = parse_json(bytes)?;
    request.normalized().map_err(ApiError::Validation)
}

/// [`parse_plan_request`] when the service accepts it (`POST /plans`): a `robot` is read
/// from the store into `vehicle` first (docs/service.md#robots), and is a 422 at `robot` when it is
/// not registered or not usable.
pub async fn accept_plan_request(state: &AppState, bytes: &[u8]) -> Result<PlanRequest, ApiError> {
    let request: PlanRequest = parse_json(bytes)?;
    let request = super::live::resolve_plan(state, bytes, request).await?;
    request.normalized().map_err(ApiError::Validation)
}

/// [`parse_fleet_request`] when the service accepts it (`POST /fleet-plans`): every
/// `live` robot is read from the store first (docs/service.md#robots), a 422 at `robots[k]` when
/// it is not registered or not usable.
pub async fn accept_fleet_request(
    state: &AppState,
    bytes: &[u8],
) -> Result<FleetRequest, ApiError> {
    let request: FleetRequest = parse_json(bytes)?;
    let request = super::live::resolve_fleet(state, bytes, request).await?;
    request.normalized().map_err(ApiError::Validation)
}

/// Parses a JSON object body into any request type: a 400 when it is not JSON, a 422
/// with the field path of a schema error.
pub fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    model::validate::parse_body::<T>(bytes).map_err(|e| match e {
        ParseError::Syntax(detail) => ApiError::MalformedJson(detail),
        ParseError::Invalid(errors) => ApiError::Validation(errors),
    })
}

/// `application/json`, or any `application/…+json`, with or without parameters.
fn is_json(content_type: Option<&header::HeaderValue>) -> bool {
    let Some(essence) = content_type
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .map(|v| v.trim().to_ascii_lowercase())
    else {
        return false;
    };
    essence == "application/json"
        || (essence.starts_with("application/") && essence.ends_with("+json"))
}

/// [`Query`] with a 400 problem as its rejection.
#[derive(Debug, Clone)]
pub struct QueryParams<T>(pub T);

impl<T: DeserializeOwned, S: Send + Sync> FromRequestParts<S> for QueryParams<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        Query::<T>::from_request_parts(parts, state)
            .await
            .map(|Query(q)| QueryParams(q))
            .map_err(|e: QueryRejection| ApiError::BadRequest(e.body_text()))
    }
}

#[cfg(test)]
mod tests {
    use super::is_json;
    use axum::http::HeaderValue;

    #[test]
    fn json_media_types() {
        let ok = |s: &'static str| is_json(Some(&HeaderValue::from_static(s)));
        assert!(ok("application/json"));
        assert!(ok("Application/JSON; charset=utf-8"));
        assert!(ok("application/merge-patch+json"));
        assert!(!ok("text/plain"));
        assert!(!ok("application/x-www-form-urlencoded"));
        assert!(!is_json(None));
    }
}
