//! Pages of a list, alike for every resource: the query (`status`, `limit`, `cursor`),
//! the store's query from it, the `Link: rel="next"` header, and the opaque cursors.

use axum::http::{header, HeaderMap, HeaderValue};
use base64::alphabet;
use base64::engine::general_purpose::{GeneralPurpose, GeneralPurposeConfig, URL_SAFE_NO_PAD};
use base64::engine::DecodePaddingMode;
use base64::Engine;
use serde::Deserialize;
use utoipa::IntoParams;

use super::error::{ApiError, Result};
use crate::model::FieldError;
use crate::store::{ListQuery, PlanStatus};

/// Items per page when the client gives no `limit`.
pub const DEFAULT_PAGE: u32 = 50;
/// Most items per page.
pub const MAX_PAGE: u32 = 500;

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
