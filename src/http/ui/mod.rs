//! Pages for people (docs/ui.md): the plan list, the plan page and the request form
//! (and the fleet plan page, the robots page and the shift pages),
//! served under `/ui` as plain HTML with one small stylesheet, no JavaScript, and
//! nothing fetched from elsewhere.
//!
//! The templates (`templates/ui/*.html`) are askama templates: compiled into the
//! binary, checked against the view types of [`view`] when the crate builds, and
//! HTML-escaped by default, so a label or a request text is always shown as text. The
//! views are built from the same [`Plan`] that `GET /plans/{id}` returns; they only
//! format it.
//!
//! Security: every page is sent with a `Content-Security-Policy` that allows no
//! script and no load from elsewhere, and `X-Content-Type-Options: nosniff`. The form
//! is protected against cross-site request forgery by a same-origin check of the
//! POST ([`cross_origin`]). With API keys on, the pages ask for the key as the HTTP
//! Basic password.
//!
//! The pages are not in the OpenAPI document: it describes the machine interface,
//! and these are its view for people (docs/api.md, "Pages for people").

mod fleet_view;
mod format;
mod result_view;
mod robots_view;
mod shifts_view;
pub mod view;

use std::sync::Arc;

use askama::Template;
use axum::body::Bytes;
use axum::extract::{FromRequest, Path, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{Html, IntoResponse, Redirect, Response};
use axum::routing::get;
use axum::Router;
use serde::Deserialize;
use sha2::{Digest, Sha256};

use super::auth::{self, ApiKeys};
use super::error::ApiError;
use super::extract::{accept_plan_request, QueryParams};
use super::plans::{self, Plan};
use super::AppState;
use crate::model::FieldError;
use crate::store::{FleetPlans, ListQuery, PlanStatus, Plans};
use view::{ErrorPage, FormPage, ListPage, PlanPage};

/// `Content-Security-Policy` of every page: nothing but this origin's stylesheet and
/// images, no script at all, forms posting only here, and no framing.
pub const PAGE_CSP: &str = "default-src 'none'; style-src 'self'; img-src 'self'; \
                            form-action 'self'; frame-ancestors 'none'; base-uri 'none'";
/// The realm of the Basic challenge when API keys are on.
pub const REALM: &str = "amr-planner";
/// Plans per page of the list.
pub const LIST_PAGE: u32 = 25;
/// Seconds between the refreshes of a plan page while the plan is queued or running.
pub const REFRESH_S: u32 = 2;
/// The stylesheet, compiled in.
const STYLESHEET: &str = include_str!("../../../templates/ui/style.css");

/// The page routes, behind the Basic key check when `api_keys` is set, every answer
/// with the page security headers.
pub fn router(api_keys: Option<Arc<ApiKeys>>) -> Router<AppState> {
    let router = Router::new()
        .route("/ui", get(to_list))
        .route("/ui/", get(to_list))
        .route("/ui/plans", get(list).post(create))
        .route("/ui/plans/new", get(new_form))
        .route("/ui/plans/{id}", get(show))
        .route("/ui/fleet-plans/{id}", get(show_fleet))
        .route("/ui/robots", get(robots))
        .route("/ui/shifts", get(shifts_view::shifts))
        .route("/ui/shifts/{id}", get(shifts_view::shift))
        .route("/ui/style.css", get(stylesheet))
        .route("/ui/{*rest}", get(no_such_page));
    let router = match api_keys {
        Some(keys) => {
            router.route_layer(axum::middleware::from_fn_with_state(keys, require_page_key))
        }
        None => router,
    };
    router.layer(axum::middleware::from_fn(security_headers))
}

/// Middleware: the security headers of every page (set unless the handler set them).
async fn security_headers(request: Request, next: Next) -> Response {
    let mut response = next.run(request).await;
    let headers = response.headers_mut();
    let defaults = [
        (header::CONTENT_SECURITY_POLICY, PAGE_CSP),
        (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
        (header::REFERRER_POLICY, "same-origin"),
        (header::X_FRAME_OPTIONS, "DENY"),
        (header::CACHE_CONTROL, "no-store"),
    ];
    for (name, value) in defaults {
        if !headers.contains_key(&name) {
            headers.insert(name, HeaderValue::from_static(value));
        }
    }
    response
}

/// Middleware of the pages when API keys are on: the key is the HTTP Basic password
/// (any user name), so that a browser asks for it; without a valid one, 401 with a
/// `Basic` challenge.
async fn require_page_key(
    State(keys): State<Arc<ApiKeys>>,
    mut request: Request,
    next: Next,
) -> Response {
    match auth::page_key(request.headers()) {
        Some(key) if keys.accepts(&key) => {
            request.headers_mut().remove(header::AUTHORIZATION);
            next.run(request).await
        }
        presented => {
            let mut response = error_page(
                StatusCode::UNAUTHORIZED,
                if presented.is_some() {
                    "That API key is not valid. Enter a valid key as the password (any user name)."
                } else {
                    "This service needs an API key. Enter it as the password (any user name)."
                },
            );
            let challenge = format!("Basic realm=\"{REALM}\", charset=\"UTF-8\"");
            if let Ok(value) = HeaderValue::try_from(challenge) {
                response
                    .headers_mut()
                    .insert(header::WWW_AUTHENTICATE, value);
            }
            response
        }
    }
}

/// Why a POST is refused as cross-site, or `None` when it may go on.
///
/// The check of Go's `net/http.CrossOriginProtection`: a browser says where a request
/// comes from in `Sec-Fetch-Site` (all current browsers), or else in `Origin`; a
/// request that is `same-origin`, or that the person made directly (`none`), passes,
/// as does an `Origin` whose host is this request's `Host`. A request with neither
/// header is not from a browser (or from one too old to send them), which is what a
/// forged request needs, so it passes too.
pub fn cross_origin(headers: &HeaderMap) -> Option<String> {
    if let Some(site) = headers.get("sec-fetch-site") {
        return match site.as_bytes() {
            b"same-origin" | b"none" => None,
            other => Some(format!(
                "the form was sent from another site (Sec-Fetch-Site: {})",
                String::from_utf8_lossy(other)
            )),
        };
    }
    let origin = headers.get(header::ORIGIN)?;
    let origin = origin.to_str().unwrap_or_default();
    let host = headers
        .get(header::HOST)
        .and_then(|h| h.to_str().ok())
        .unwrap_or_default();
    let origin_host = origin
        .strip_prefix("http://")
        .or_else(|| origin.strip_prefix("https://"));
    match origin_host {
        Some(h) if !host.is_empty() && h.eq_ignore_ascii_case(host) => None,
        _ => Some(format!(
            "the form was sent from another origin (Origin: {origin})"
        )),
    }
}

/// A page with its status.
fn page(status: StatusCode, template: &impl Template) -> Response {
    match template.render() {
        Ok(html) => (status, Html(html)).into_response(),
        Err(e) => {
            tracing::error!(error = %e, "rendering a page failed");
            (
                StatusCode::INTERNAL_SERVER_ERROR,
                Html("<!doctype html><title>Error</title><p>The page could not be drawn; the error was logged.</p>".to_string()),
            )
                .into_response()
        }
    }
}

/// An error as a page: its status, and what to do about it.
fn error_page(status: StatusCode, detail: &str) -> Response {
    page(
        status,
        &ErrorPage {
            title: status.canonical_reason().unwrap_or("Error").to_string(),
            status: status.as_u16(),
            detail: detail.to_string(),
        },
    )
}

/// An [`ApiError`] as a page: the detail of its problem (never internal text).
fn api_error_page(error: ApiError) -> Response {
    if let ApiError::Internal(text) = &error {
        tracing::error!(error = %text, "internal error");
    }
    let problem = error.problem();
    let detail = problem.detail.unwrap_or(problem.title);
    let mut response = error_page(error.status(), &detail);
    error.set_retry_after(&mut response);
    response
}

async fn no_such_page() -> Response {
    error_page(
        StatusCode::NOT_FOUND,
        "There is no such page. The plans are listed at /ui/plans.",
    )
}

async fn to_list() -> Redirect {
    Redirect::to("/ui/plans")
}

async fn stylesheet() -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/css; charset=utf-8"),
            (header::CACHE_CONTROL, "max-age=300"),
        ],
        STYLESHEET,
    )
        .into_response()
}

/// Query of the list page: the status filter (empty for all) and the cursor.
#[derive(Debug, Deserialize)]
struct ListPageParams {
    status: Option<String>,
    cursor: Option<String>,
}

/// `GET /ui/plans`: plans newest first, with a status filter and cursor paging.
async fn list(
    State(state): State<AppState>,
    query: Result<QueryParams<ListPageParams>, ApiError>,
) -> Response {
    let params = match query {
        Ok(QueryParams(params)) => params,
        Err(e) => return api_error_page(e),
    };
    let status = match params.status.as_deref().filter(|s| !s.is_empty()) {
        None => None,
        Some(name) => match PlanStatus::parse(name) {
            Some(status) => Some(status),
            None => {
                return error_page(
                    StatusCode::BAD_REQUEST,
                    &format!("there is no status {name:?}; pick one from the list"),
                )
            }
        },
    };
    let before_id = match params
        .cursor
        .as_deref()
        .filter(|c| !c.is_empty())
        .map(super::list::decode_cursor)
        .transpose()
    {
        Ok(id) => id,
        Err(e) => return api_error_page(e),
    };
    let paged = before_id.is_some();
    let page_of = state
        .store
        .list_figures(&ListQuery {
            status,
            limit: LIST_PAGE,
            before_id,
        })
        .await;
    let page_of = match page_of {
        Ok(p) => p,
        Err(e) => return api_error_page(e.into()),
    };
    let rows = page_of.plans.iter().map(view::ListRow::new).collect();
    let next = page_of.next_before_id.as_deref().map(|id| {
        let mut href = format!("/ui/plans?cursor={}", super::list::encode_cursor(id));
        if let Some(status) = status {
            href.push_str("&status=");
            href.push_str(status.as_str());
        }
        href
    });
    let mut list = ListPage::new(rows, status, next, paged);
    if !paged {
        let query = ListQuery {
            status,
            limit: LIST_PAGE,
            before_id: None,
        };
        match state.store.list::<FleetPlans>(&query).await {
            Ok(p) => list.fleets = p.plans.iter().map(fleet_view::FleetListRow::new).collect(),
            Err(e) => return api_error_page(e.into()),
        }
    }
    page(StatusCode::OK, &list)
}

/// `GET /ui/fleet-plans/{id}`: the fleet plan page.
async fn show_fleet(State(state): State<AppState>, Path(id): Path<String>) -> Response {
    let record = match state.store.get::<FleetPlans>(&id).await {
        Ok(Some(record)) => record,
        Ok(None) => {
            return error_page(
                StatusCode::NOT_FOUND,
                "There is no fleet plan with this id. It may have been deleted, or swept after its retention time.",
            )
        }
        Err(e) => return api_error_page(e.into()),
    };
    let plan = crate::http::fleet_plans::FleetPlan::from(record);
    page(StatusCode::OK, &fleet_view::FleetPage::new(&plan))
}

/// Query of the robots page: the id the page starts after.
#[derive(Debug, Deserialize)]
struct RobotsPageParams {
    after: Option<String>,
}

/// `GET /ui/robots`: the registered robots with their live state, in id order, and the
/// identities heard but not registered.
async fn robots(
    State(state): State<AppState>,
    query: Result<QueryParams<RobotsPageParams>, ApiError>,
) -> Response {
    let params = match query {
        Ok(QueryParams(params)) => params,
        Err(e) => return api_error_page(e),
    };
    let after = params.after.as_deref().filter(|a| !a.is_empty());
    let listed = match state
        .store
        .list_robots(robots_view::ROBOTS_PAGE, after)
        .await
    {
        Ok(listed) => listed,
        Err(e) => return api_error_page(e.into()),
    };
    let sightings = match after {
        Some(_) => Vec::new(),
        None => match state.store.unregistered(robots_view::SIGHTINGS_SHOWN).await {
            Ok(sightings) => sightings,
            Err(e) => return api_error_page(e.into()),
        },
    };
    let view = robots_view::RobotsPage::new(
        &listed.robots,
        &sightings,
        chrono::Utc::now(),
        state.limits.vda5050_stale_after_s,
        listed.next_after_id.as_deref(),
        after.is_some(),
    );
    page(StatusCode::OK, &view)
}

/// `GET /ui/plans/{id}`: the plan page.
async fn show(State(state): State<AppState>, Path(id): Path<String>) -> Response {
    let record = match plans::find(&state, &id).await {
        Ok(record) => record,
        Err(ApiError::NotFound(_)) => {
            return error_page(
                StatusCode::NOT_FOUND,
                "There is no plan with this id. It may have been deleted, or swept after its retention time.",
            )
        }
        Err(e) => return api_error_page(e),
    };
    let mut plan = Plan::from(record);
    if plan.status == PlanStatus::Running {
        plan.progress = state.progress.get(&id);
    }
    page(StatusCode::OK, &PlanPage::new(&plan))
}

/// `GET /ui/plans/new`: the request form, with the paper's case study.
async fn new_form() -> Response {
    page(
        StatusCode::OK,
        &FormPage::new(super::examples::REQUEST.to_string(), None, Vec::new()),
    )
}

/// The field of the form that holds the request's JSON text.
pub const REQUEST_FIELD: &str = "request";

/// `POST /ui/plans`: the form's request, queued as `POST /plans` would; `303` to the
/// plan's page, or the form again with every violation listed.
async fn create(State(state): State<AppState>, request: Request) -> Response {
    if let Some(why) = cross_origin(request.headers()) {
        tracing::warn!(%why, "cross-origin form post refused");
        return error_page(
            StatusCode::FORBIDDEN,
            &format!("{why}. Plans can be requested only from this service's own form."),
        );
    }
    let is_form = request
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .is_some_and(|v| {
            v.trim()
                .eq_ignore_ascii_case("application/x-www-form-urlencoded")
        });
    if !is_form {
        return error_page(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "send the form as application/x-www-form-urlencoded, as a browser does",
        );
    }
    let body = match Bytes::from_request(request, &state).await {
        Ok(body) => body,
        Err(rejection) if rejection.status() == StatusCode::PAYLOAD_TOO_LARGE => {
            return api_error_page(ApiError::PayloadTooLarge {
                limit_bytes: state.limits.max_body_bytes,
            })
        }
        Err(rejection) => return error_page(rejection.status(), &rejection.body_text()),
    };
    let text = url::form_urlencoded::parse(&body)
        .find(|(name, _)| name == REQUEST_FIELD)
        .map(|(_, value)| value.into_owned())
        .unwrap_or_default();
    let form_again = |status: StatusCode, message: Option<String>, errors: Vec<FieldError>| {
        page(status, &FormPage::new(text.clone(), message, errors))
    };
    let request = match accept_plan_request(&state, text.as_bytes()).await {
        Ok(request) => request,
        Err(ApiError::MalformedJson(detail)) => {
            return form_again(
                StatusCode::BAD_REQUEST,
                Some(format!("The text is not JSON: {detail}")),
                Vec::new(),
            )
        }
        Err(ApiError::Validation(errors)) => {
            return form_again(StatusCode::UNPROCESSABLE_ENTITY, None, errors)
        }
        Err(e) => return api_error_page(e),
    };
    let sha256 = hex::encode(Sha256::digest(text.as_bytes()));
    match super::resource::submit::<Plans>(&state, request, None, sha256).await {
        Ok(record) => Redirect::to(&format!("/ui/plans/{}", record.summary.id)).into_response(),
        Err(ApiError::Validation(errors)) => {
            form_again(StatusCode::UNPROCESSABLE_ENTITY, None, errors)
        }
        Err(e @ (ApiError::QueueFull { .. } | ApiError::DatabaseUnavailable(_))) => {
            let status = e.status();
            let detail = e.problem().detail.unwrap_or_default();
            form_again(
                status,
                Some(format!("Nothing was stored: {detail}.")),
                Vec::new(),
            )
        }
        Err(e) => api_error_page(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn headers(pairs: &[(&'static str, &'static str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (k, v) in pairs {
            h.insert(*k, HeaderValue::from_static(v));
        }
        h
    }

    #[test]
    fn same_origin_posts_pass_and_cross_site_ones_do_not() {
        let host = ("host", "127.0.0.1:8080");
        assert_eq!(cross_origin(&headers(&[host])), None, "not a browser");
        assert_eq!(
            cross_origin(&headers(&[host, ("sec-fetch-site", "same-origin")])),
            None
        );
        assert_eq!(
            cross_origin(&headers(&[host, ("sec-fetch-site", "none")])),
            None
        );
        assert!(cross_origin(&headers(&[host, ("sec-fetch-site", "cross-site")])).is_some());
        assert!(cross_origin(&headers(&[host, ("sec-fetch-site", "same-site")])).is_some());
        // Sec-Fetch-Site decides when present, whatever Origin says.
        assert!(cross_origin(&headers(&[
            host,
            ("sec-fetch-site", "cross-site"),
            ("origin", "http://127.0.0.1:8080")
        ]))
        .is_some());
        assert_eq!(
            cross_origin(&headers(&[host, ("origin", "http://127.0.0.1:8080")])),
            None
        );
        assert!(cross_origin(&headers(&[host, ("origin", "http://evil.example")])).is_some());
        assert!(cross_origin(&headers(&[host, ("origin", "null")])).is_some());
        assert!(cross_origin(&headers(&[host, ("origin", "http://127.0.0.1:8081")])).is_some());
    }
}
