//! The `/robots` resource (docs/service.md#robots, docs/api.md "Robots"): a robot is registered
//! with `PUT /robots/{id}` (its VDA 5050 identity, the battery facts VDA 5050 does not
//! carry, its degradation), read back with its live state (`GET /robots/{id}`, `GET
//! /robots`), and deleted; `GET /vda5050/unregistered` lists the identities heard that
//! no robot has. Robots are not jobs: plain handlers over the store's robots, the
//! pattern for a resource that is not a [`Subject`](crate::store::Subject).
//!
//! A robot's `live.usable` and `live.why_not` are computed when it is read, by the one
//! rule live requests use ([`why_not`]).

use axum::extract::{Path, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::error::{ApiError, Problem, Result};
use super::extract::{json_bytes, parse_json, QueryParams};
use super::list::{decode_cursor, encode_cursor, DEFAULT_PAGE, MAX_PAGE};
use super::AppState;
use crate::model::robot::{
    age_s, why_not, RobotRegistration, RobotVehicle, Vda5050Identity, WhyNot,
};
use crate::model::{DegradationParams, FieldError};
use crate::store::{Registered, RobotRecord, Sighting};
use crate::vda5050::{BlockingType, ConnectionState};

/// Longest robot id, in characters (as a fleet robot's).
pub const MAX_ROBOT_ID_CHARS: usize = 64;

/// The routes of this module (behind the API-key check with the resources').
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(put_robot, get_robot, delete_robot))
        .routes(routes!(list_robots))
        .routes(routes!(list_unregistered))
}

/// A registered robot: its registration and what it last said.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Robot {
    /// The robot's id (`/robots/{id}`).
    pub id: String,
    /// Its VDA 5050 identity.
    pub vda5050: Vda5050Identity,
    /// Its vehicle as registered (every default filled in; `speed_mps` null when the
    /// factsheet's, or the default, apply).
    pub vehicle: RobotVehicle,
    /// Its own degradation model, when it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub degradation: Option<DegradationParams>,
    /// Its live state, and whether it is usable now.
    pub live: Live,
    /// What its factsheet said, once one was received.
    pub factsheet: Option<FactsheetView>,
    /// When it was first registered.
    pub created_at: DateTime<Utc>,
    /// When its registration, or what it said, last changed.
    pub updated_at: DateTime<Utc>,
}

/// A robot's live state (docs/service.md#robots), from its newest VDA 5050 messages; every field
/// null before the first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Live {
    /// `batteryState.batteryCharge / 100`.
    pub soc: Option<f64>,
    /// `batteryState.batteryHealth`, in %, when the robot sends it.
    pub state_of_health_pct: Option<f64>,
    /// `batteryState.charging`.
    pub charging: Option<bool>,
    /// `driving`.
    pub driving: Option<bool>,
    /// VDA 5050's `connectionState` as sent, null before the first.
    pub connection: Option<ConnectionState>,
    /// `operatingMode` as sent (AUTOMATIC, SEMIAUTOMATIC, MANUAL, SERVICE, TEACHIN).
    pub operating_mode: Option<String>,
    /// The `errorType` of each error of `errorLevel` FATAL.
    pub fatal_errors: Vec<String>,
    /// The state's header `timestamp` (the robot's clock).
    pub observed_at: Option<DateTime<Utc>>,
    /// When the service received the state (its clock).
    pub received_at: Option<DateTime<Utc>>,
    /// Seconds since `received_at`, when read.
    pub age_s: Option<f64>,
    /// Whether a live request may plan the robot now.
    pub usable: bool,
    /// The first rule it fails when not usable, in the order of the enum (docs/service.md#vda-5050-listener).
    pub why_not: Option<WhyNot>,
    /// Why its last dropped message was dropped.
    pub last_error: Option<String>,
}

/// What a robot's factsheet said (docs/service.md#vda-5050-listener).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FactsheetView {
    /// `physicalParameters.speedMin` in m/s, when above 0.
    pub speed_min_mps: Option<f64>,
    /// `physicalParameters.speedMax` in m/s, with `speedMin`.
    pub speed_max_mps: Option<f64>,
    /// `protocolFeatures.agvActions` lists `startCharging`.
    pub start_charging: bool,
    /// `protocolFeatures.agvActions` lists `stopCharging`.
    pub stop_charging: bool,
    /// The blocking type the charging actions are sent with.
    pub blocking_type: BlockingType,
    /// When it was received.
    pub received_at: DateTime<Utc>,
}

impl Robot {
    /// The robot `record` is, read at `now` with states older than `stale_after_s`
    /// stale.
    pub fn of(record: RobotRecord, now: DateTime<Utc>, stale_after_s: f64) -> Robot {
        let condition = record.condition(&DegradationParams::default());
        let why = why_not(&condition, now, stale_after_s);
        let state = record.state.as_ref();
        let reading = state.map(|s| &s.reading);
        let live = Live {
            soc: reading.map(|s| s.soc),
            state_of_health_pct: reading.and_then(|s| s.state_of_health_pct),
            charging: reading.map(|s| s.charging),
            driving: reading.map(|s| s.driving),
            connection: record.connection.map(|c| c.state),
            operating_mode: reading.map(|s| s.operating_mode.clone()),
            fatal_errors: reading.map(|s| s.fatal_errors.clone()).unwrap_or_default(),
            observed_at: reading.map(|s| s.observed_at),
            received_at: state.map(|s| s.received_at),
            age_s: state.map(|s| age_s(s.received_at, now)),
            usable: why.is_none(),
            why_not: why,
            last_error: record.last_error.clone(),
        };
        let factsheet = record.factsheet.map(|f| FactsheetView {
            speed_min_mps: f.speed_min_mps,
            speed_max_mps: f.speed_max_mps,
            start_charging: f.charging.start,
            stop_charging: f.charging.stop,
            blocking_type: f.charging.blocking_type,
            received_at: f.received_at,
        });
        Robot {
            id: record.id,
            vda5050: record.registration.vda5050,
            vehicle: record.registration.vehicle,
            degradation: record.registration.degradation,
            live,
            factsheet,
            created_at: record.created_at,
            updated_at: record.updated_at,
        }
    }
}

/// One page of robots, in id order.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct RobotList {
    /// The robots, each with its live state.
    pub robots: Vec<Robot>,
    /// Pass as `cursor` to get the next page; null on the last page.
    pub next_cursor: Option<String>,
}

/// The VDA 5050 identities heard that no robot is registered with.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct UnregisteredList {
    /// The most recently seen first.
    pub unregistered: Vec<Sighting>,
}

/// Query of `GET /robots`.
#[derive(Debug, Clone, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct PageParams {
    /// Robots per page, 1 to 500. Default 50.
    #[param(minimum = 1, maximum = 500)]
    pub limit: Option<u32>,
    /// `next_cursor` of the previous page (base64url, no padding).
    #[param(pattern = "^[A-Za-z0-9_-]+$")]
    pub cursor: Option<String>,
}

/// Query of `GET /vda5050/unregistered`.
#[derive(Debug, Clone, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct LimitParams {
    /// Most identities listed, 1 to 500. Default 50.
    #[param(minimum = 1, maximum = 500)]
    pub limit: Option<u32>,
}

/// A `limit`: 422 out of [1, MAX_PAGE].
fn page_limit(limit: Option<u32>) -> Result<u32> {
    let limit = limit.unwrap_or(DEFAULT_PAGE);
    if !(1..=MAX_PAGE).contains(&limit) {
        return Err(ApiError::Validation(vec![FieldError {
            field: "limit".into(),
            message: format!("must be in [1, {MAX_PAGE}], got {limit}"),
        }]));
    }
    Ok(limit)
}

/// A robot id: 1 to [`MAX_ROBOT_ID_CHARS`] characters, else a 422 at `id`.
fn check_id(id: &str) -> Result<()> {
    let n = id.chars().count();
    if n == 0 || n > MAX_ROBOT_ID_CHARS {
        return Err(ApiError::Validation(vec![FieldError {
            field: "id".into(),
            message: format!("must be 1 to {MAX_ROBOT_ID_CHARS} characters, got {n}"),
        }]));
    }
    Ok(())
}

/// The registration in `bytes`: 400 when not JSON, 422 with every violated field's
/// path, and a 422 at `vehicle.initial_soc` that says why it is not taken.
pub fn parse_registration(bytes: &[u8]) -> Result<RobotRegistration> {
    let value: serde_json::Value = parse_json(bytes)?;
    if value.pointer("/vehicle/initial_soc").is_some() {
        return Err(ApiError::Validation(vec![FieldError {
            field: "vehicle.initial_soc".into(),
            message: "a robot's initial SOC is always its live batteryCharge; leave it out".into(),
        }]));
    }
    let registration: RobotRegistration = parse_json(bytes)?;
    let errors = registration.check();
    if !errors.is_empty() {
        return Err(ApiError::Validation(errors));
    }
    Ok(registration)
}

/// Seconds after which a robot's state is stale, from the server's flag.
fn stale_after_s(state: &AppState) -> f64 {
    state.limits.vda5050_stale_after_s
}

/// Register a robot, or replace its registration.
///
/// The body holds the battery facts VDA 5050 does not carry (`vehicle`: every field of a
/// plan's vehicle but `initial_soc`, which is always live), the robot's VDA 5050
/// identity (unique among the robots) and its own degradation model. Replacing keeps
/// the robot's live state unless its identity changes.
#[utoipa::path(
    put,
    path = "/robots/{id}",
    tag = "robots",
    params(("id" = String, Path, description = "Robot id, 1 to 64 characters", min_length = 1, max_length = 64)),
    request_body(content = RobotRegistration, content_type = "application/json"),
    responses(
        (status = 200, description = "Replaced", body = Robot),
        (status = 201, description = "Registered", body = Robot,
         headers(("Location" = String, description = "/robots/{id}"))),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Another robot has this VDA 5050 identity", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body over the server's limit", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not application/json", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid registration (`initial_soc` given, a field out of range)", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn put_robot(
    State(state): State<AppState>,
    Path(id): Path<String>,
    request: Request,
) -> Result<Response> {
    let bytes = json_bytes(request, &state).await?;
    check_id(&id)?;
    let registration = parse_registration(&bytes)?;
    let now = Utc::now();
    let stale = stale_after_s(&state);
    match state.store.register_robot(&id, &registration).await? {
        Registered::Created(record) => {
            let location = HeaderValue::try_from(format!("/robots/{}", urlencoding(&id)))
                .map_err(|e| ApiError::Internal(e.to_string()))?;
            Ok((
                StatusCode::CREATED,
                [(header::LOCATION, location)],
                Json(Robot::of(record, now, stale)),
            )
                .into_response())
        }
        Registered::Replaced(record) => Ok(Json(Robot::of(record, now, stale)).into_response()),
        Registered::IdentityTaken(other) => Err(ApiError::Conflict(format!(
            "robot {other} has the VDA 5050 identity manufacturer {:?}, serial_number {:?}",
            registration.vda5050.manufacturer, registration.vda5050.serial_number
        ))),
    }
}

/// A path segment, percent-encoded where a header or a URL needs it.
fn urlencoding(segment: &str) -> String {
    url::form_urlencoded::byte_serialize(segment.as_bytes())
        .collect::<String>()
        .replace('+', "%20")
}

/// Get a robot, with its live state.
///
/// `live.usable` and `live.why_not` are computed now, by the rule live requests use:
/// not_seen, offline, connection_broken, stale (`received_at` older than
/// `--vda5050-stale-after-s`), mode, fatal_error, end_of_life, in that order.
#[utoipa::path(
    get,
    path = "/robots/{id}",
    tag = "robots",
    params(("id" = String, Path, description = "Robot id")),
    responses(
        (status = 200, description = "The robot", body = Robot),
        (status = 404, description = "No such robot", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn get_robot(State(state): State<AppState>, Path(id): Path<String>) -> Result<Json<Robot>> {
    let record = find(&state, &id).await?;
    Ok(Json(Robot::of(record, Utc::now(), stale_after_s(&state))))
}

/// Robot `id`, or 404.
async fn find(state: &AppState, id: &str) -> Result<RobotRecord> {
    state
        .store
        .get_robot(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no robot has id {id}")))
}

/// Delete a robot.
///
/// Its live state goes with it; messages from its identity are then counted as
/// unregistered.
#[utoipa::path(
    delete,
    path = "/robots/{id}",
    tag = "robots",
    params(("id" = String, Path, description = "Robot id")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such robot", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn delete_robot(State(state): State<AppState>, Path(id): Path<String>) -> Result<StatusCode> {
    if !state.store.delete_robot(&id).await? {
        return Err(ApiError::NotFound(format!("no robot has id {id}")));
    }
    Ok(StatusCode::NO_CONTENT)
}

/// List robots in id order, each with its live state.
///
/// Cursor pagination: pass the body's `next_cursor` (also in the `Link: rel="next"`
/// header) as `cursor`.
#[utoipa::path(
    get,
    path = "/robots",
    tag = "robots",
    params(PageParams),
    responses(
        (status = 200, description = "A page of robots", body = RobotList,
         headers(("Link" = String, description = "<…>; rel=\"next\" when there is a next page"))),
        (status = 400, description = "Malformed query or cursor", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "limit out of range", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn list_robots(
    State(state): State<AppState>,
    QueryParams(params): QueryParams<PageParams>,
) -> Result<Response> {
    let limit = page_limit(params.limit)?;
    let after = params.cursor.as_deref().map(decode_cursor).transpose()?;
    let page = state.store.list_robots(limit, after.as_deref()).await?;
    let next_cursor = page.next_after_id.as_deref().map(encode_cursor);
    let mut headers = HeaderMap::new();
    if let Some(cursor) = &next_cursor {
        let link = format!("</robots?limit={limit}&cursor={cursor}>; rel=\"next\"");
        if let Ok(value) = HeaderValue::try_from(link) {
            headers.insert(header::LINK, value);
        }
    }
    let (now, stale) = (Utc::now(), stale_after_s(&state));
    let robots = page
        .robots
        .into_iter()
        .map(|r| Robot::of(r, now, stale))
        .collect();
    Ok((
        headers,
        Json(RobotList {
            robots,
            next_cursor,
        }),
    )
        .into_response())
}

/// List the VDA 5050 identities heard that no robot is registered with.
///
/// Each with when it was first and last heard and how many of its messages were; the
/// most recently seen first, at most `limit` of them. Registering a robot with the
/// identity takes it off the list.
#[utoipa::path(
    get,
    path = "/vda5050/unregistered",
    tag = "robots",
    params(LimitParams),
    responses(
        (status = 200, description = "The unregistered identities", body = UnregisteredList),
        (status = 400, description = "Malformed query", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "limit out of range", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn list_unregistered(
    State(state): State<AppState>,
    QueryParams(params): QueryParams<LimitParams>,
) -> Result<Json<UnregisteredList>> {
    let limit = page_limit(params.limit)?;
    Ok(Json(UnregisteredList {
        unregistered: state.store.unregistered(limit).await?,
    }))
}

/// The examples of the robots' routes in the OpenAPI document, from real values: the
/// registration of docs/service.md#robots and what it reads back as, and the problems each route
/// answers with.
pub fn document(openapi: &mut utoipa::openapi::OpenApi) {
    use utoipa::openapi::RefOr;
    let registration = serde_json::json!({
        "vda5050": {"manufacturer": "acme", "serial_number": "amr-01"},
        "vehicle": {"capacity_ah": 100, "nominal_voltage_v": 48, "reserve_soc": 0.2},
        "degradation": {"model": "lfp_gr_250ah"}
    });
    let robot = example_robot(&registration);
    let id = robot.id.clone();
    let problems: [(&str, &str, ApiError); 8] = [
        (
            "400",
            "",
            ApiError::MalformedJson("expected value at line 1 column 1".into()),
        ),
        ("401", "", ApiError::Unauthorized { invalid_key: false }),
        (
            "404",
            "",
            ApiError::NotFound(format!("no robot has id {id}")),
        ),
        (
            "409",
            "",
            ApiError::Conflict(format!(
            "robot {id} has the VDA 5050 identity manufacturer \"acme\", serial_number \"amr-01\""
        )),
        ),
        (
            "413",
            "",
            ApiError::PayloadTooLarge {
                limit_bytes: crate::config::DEFAULT_MAX_BODY_BYTES,
            },
        ),
        ("415", "", ApiError::UnsupportedMediaType),
        (
            "422",
            "put",
            ApiError::Validation(vec![FieldError {
                field: "vehicle.initial_soc".into(),
                message: "a robot's initial SOC is always its live batteryCharge; leave it out"
                    .into(),
            }]),
        ),
        (
            "503",
            "",
            ApiError::DatabaseUnavailable(crate::store::Outage::Locked),
        ),
    ];
    let limit_problem = ApiError::Validation(vec![FieldError {
        field: "limit".into(),
        message: format!("must be in [1, {MAX_PAGE}], got 0"),
    }]);
    let list = RobotList {
        robots: vec![robot.clone()],
        next_cursor: None,
    };
    let sighting = Sighting {
        manufacturer: "acme".into(),
        serial_number: "amr-07".into(),
        first_seen_at: robot.created_at,
        last_seen_at: robot.updated_at,
        messages: 42,
    };
    let unregistered = UnregisteredList {
        unregistered: vec![sighting],
    };
    for (path, item) in openapi.paths.paths.iter_mut() {
        if !(path.starts_with("/robots") || path.starts_with("/vda5050/")) {
            continue;
        }
        let operations = [
            ("get", &mut item.get),
            ("put", &mut item.put),
            ("delete", &mut item.delete),
        ];
        for (method, operation) in operations {
            let Some(operation) = operation.as_mut() else {
                continue;
            };
            if method == "put" {
                if let Some(body) = operation.request_body.as_mut() {
                    for content in body.content.values_mut() {
                        content.example = Some(registration.clone());
                    }
                }
            }
            for (status, response) in operation.responses.responses.iter_mut() {
                let RefOr::T(response) = response else {
                    continue;
                };
                let example = match status.as_str() {
                    "200" | "201" if path == "/robots" => json(&list),
                    "200" if path == "/vda5050/unregistered" => json(&unregistered),
                    "200" | "201" => json(&robot),
                    "422" if method == "get" => json(&limit_problem.problem()),
                    "400" if method == "get" => {
                        json(&ApiError::BadRequest("cursor is not base64url text".into()).problem())
                    }
                    status => match problems
                        .iter()
                        .find(|(s, m, _)| *s == status && (m.is_empty() || *m == method))
                    {
                        Some((_, _, e)) => json(&e.problem()),
                        None => continue,
                    },
                };
                for content in response.content.values_mut() {
                    content.example = Some(example.clone());
                }
            }
        }
    }
}

/// The example robot: the registration of docs/service.md#robots, read back with a fresh live state.
fn example_robot(registration: &serde_json::Value) -> Robot {
    let registration: RobotRegistration =
        serde_json::from_value(registration.clone()).expect("the example is a registration");
    let at = |s: &str| {
        DateTime::parse_from_rfc3339(s)
            .map(|t| t.with_timezone(&Utc))
            .unwrap_or_default()
    };
    Robot {
        id: "amr-01".into(),
        vda5050: registration.vda5050,
        vehicle: registration.vehicle,
        degradation: registration.degradation,
        live: Live {
            soc: Some(0.62),
            state_of_health_pct: Some(96.0),
            charging: Some(false),
            driving: Some(true),
            connection: Some(ConnectionState::Online),
            operating_mode: Some("AUTOMATIC".into()),
            fatal_errors: vec![],
            observed_at: Some(at("2026-12-24T08:00:00.200Z")),
            received_at: Some(at("2026-12-24T08:00:00.250Z")),
            age_s: Some(3.1),
            usable: true,
            why_not: None,
            last_error: None,
        },
        factsheet: Some(FactsheetView {
            speed_min_mps: Some(0.1),
            speed_max_mps: Some(1.8),
            start_charging: true,
            stop_charging: true,
            blocking_type: BlockingType::Hard,
            received_at: at("2026-12-24T07:59:58Z"),
        }),
        created_at: at("2026-12-24T07:00:00Z"),
        updated_at: at("2026-12-24T08:00:00.250Z"),
    }
}

/// A value as JSON, for an example (null if it cannot be).
fn json<T: Serialize>(value: &T) -> serde_json::Value {
    serde_json::to_value(value).unwrap_or_default()
}
