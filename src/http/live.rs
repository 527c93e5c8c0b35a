//! Live robots in requests (docs/service.md#robots): a plan request's `robot` and a fleet
//! request's `{"id": …, "live": true}` are read from the store when the request is
//! accepted, before it is validated. The stored request then holds the robot's whole
//! `vehicle` (`initial_soc` the live SOC, `capacity_fade_ah` from the live state of
//! health when reported), its own `degradation` and `live_source`, so that the plan can
//! be reproduced from what is stored. A robot that is not registered, or not usable by
//! the one rule ([`why_not`]), is a 422 at its field path naming the rule. Never a
//! default SOC.

use chrono::{DateTime, Utc};
use serde_json::Value;

use super::error::{ApiError, Result};
use super::AppState;
use crate::model::fleet::FleetRequest;
use crate::model::robot::{why_not, WhyNot};
use crate::model::{DegradationParams, FieldError, LiveSource, PlanRequest, Vehicle};
use crate::store::RobotRecord;

/// What a usable robot gives a request.
struct Resolved {
    vehicle: Vehicle,
    degradation: Option<DegradationParams>,
    source: LiveSource,
}

/// Reads `request.robot`, if any, into the request (`body` is its JSON text, to tell
/// the fields it gave from the defaults).
pub(super) async fn resolve_plan(
    state: &AppState,
    body: &[u8],
    mut request: PlanRequest,
) -> Result<PlanRequest> {
    let Some(id) = request.robot.clone() else {
        return Ok(request);
    };
    let given: Value = serde_json::from_slice(body).unwrap_or_default();
    let mut errors = Vec::new();
    refuse_given(&given, "", &["vehicle", "live_source"], &mut errors);
    let record = state.store.get_robot(&id).await?;
    match robot_for(state, "robot", &id, record.as_ref(), &request.degradation) {
        Ok(resolved) => {
            if resolved.degradation.is_some() {
                refuse_given(&given, "", &["degradation"], &mut errors);
            }
            if !errors.is_empty() {
                return Err(ApiError::Validation(errors));
            }
            request.vehicle = resolved.vehicle;
            if let Some(d) = resolved.degradation {
                request.degradation = d;
            }
            request.live_source = Some(resolved.source);
            Ok(request)
        }
        Err(e) => {
            errors.push(e);
            Err(ApiError::Validation(errors))
        }
    }
}

/// Reads every `live` robot of `request` into it (`body` as for [`resolve_plan`]);
/// every robot that fails is reported at once.
pub(super) async fn resolve_fleet(
    state: &AppState,
    body: &[u8],
    mut request: FleetRequest,
) -> Result<FleetRequest> {
    if !request.robots.iter().any(|r| r.live) {
        return Ok(request);
    }
    let given: Value = serde_json::from_slice(body).unwrap_or_default();
    let mut errors = Vec::new();
    for (k, robot) in request.robots.iter_mut().enumerate() {
        if !robot.live {
            continue;
        }
        let at = format!("robots[{k}]");
        let raw = given
            .get("robots")
            .and_then(|r| r.get(k))
            .unwrap_or(&Value::Null);
        refuse_given(raw, &at, &["vehicle", "live_source"], &mut errors);
        let record = state.store.get_robot(&robot.id).await?;
        let fallback = robot.degradation.as_ref().unwrap_or(&request.degradation);
        match robot_for(state, &at, &robot.id, record.as_ref(), fallback) {
            Ok(resolved) => {
                if resolved.degradation.is_some() {
                    refuse_given(raw, &at, &["degradation"], &mut errors);
                    robot.degradation = resolved.degradation;
                }
                robot.vehicle = resolved.vehicle;
                robot.live_source = Some(resolved.source);
            }
            Err(e) => errors.push(e),
        }
    }
    if errors.is_empty() {
        Ok(request)
    } else {
        Err(ApiError::Validation(errors))
    }
}

/// A 422 at `{at}.{field}` for each of `fields` the client gave in `given`: a live
/// robot's are the service's to fill.
fn refuse_given(given: &Value, at: &str, fields: &[&str], errors: &mut Vec<FieldError>) {
    for field in fields {
        if given.get(field).is_some() {
            let path = if at.is_empty() {
                (*field).to_string()
            } else {
                format!("{at}.{field}")
            };
            let message = match *field {
                "vehicle" => {
                    "a live robot's vehicle comes from its registration and its live \
                              state: leave it out"
                }
                "degradation" => {
                    "this robot is registered with a degradation of its own: \
                                  leave it out"
                }
                _ => "written by the service when it reads the robot's live state: leave it out",
            };
            errors.push(FieldError::new(path, message));
        }
    }
}

/// What robot `id` (its `record`, if registered) gives a request, at `now`, judged
/// with `fallback` as its degradation when it has none of its own; else the error at
/// `at` that names the rule it fails.
fn robot_for(
    state: &AppState,
    at: &str,
    id: &str,
    record: Option<&RobotRecord>,
    fallback: &DegradationParams,
) -> Result<Resolved, FieldError> {
    let Some(record) = record else {
        return Err(FieldError::new(
            at,
            format!("robot {id:?} is not registered (PUT /robots/{{id}} registers one)"),
        ));
    };
    let now: DateTime<Utc> = Utc::now();
    let condition = record.condition(fallback);
    let stale = state.limits.vda5050_stale_after_s;
    let (Some(state), None) = (record.state.as_ref(), why_not(&condition, now, stale)) else {
        let why = why_not(&condition, now, stale).unwrap_or(WhyNot::NotSeen);
        return Err(FieldError::new(
            at,
            format!(
                "robot {id:?} is not usable: why_not {} ({})",
                why.as_str(),
                explain(why, stale)
            ),
        ));
    };
    let registration = &record.registration;
    let reading = &state.reading;
    Ok(Resolved {
        vehicle: registration.vehicle.vehicle(
            reading.soc,
            reading.state_of_health_pct,
            record.factsheet.as_ref(),
        ),
        degradation: registration.degradation.clone(),
        source: LiveSource {
            observed_at: reading.observed_at,
            received_at: state.received_at,
            soc: reading.soc,
            state_of_health_pct: reading.state_of_health_pct,
        },
    })
}

/// What a rule means, for the message of its 422.
fn explain(why: WhyNot, stale_after_s: f64) -> String {
    match why {
        WhyNot::NotSeen => "no VDA 5050 state has been received from it".into(),
        WhyNot::Offline => "its connectionState is OFFLINE".into(),
        WhyNot::ConnectionBroken => "its connectionState is CONNECTIONBROKEN".into(),
        WhyNot::Stale => format!("its newest state was received more than {stale_after_s} s ago"),
        WhyNot::Mode => "its operatingMode is neither AUTOMATIC nor SEMIAUTOMATIC".into(),
        WhyNot::FatalError => "it reports an error of errorLevel FATAL".into(),
        WhyNot::EndOfLife => {
            "its state of health is at or below (1 − end_of_life_fade) · 100".into()
        }
    }
}
