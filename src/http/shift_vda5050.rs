//! `GET /shifts/{id}/vda5050` (docs/api.md "Shifts", docs/fleet.md §10): a shift's time
//! line as the VDA 5050 `instantActions` it implies, per robot, rendered by the same code
//! as a fleet plan's ([`crate::vda5050::render_shift`], [`crate::vda5050::render_lines`]),
//! with what became of each message the shift publishes (`dispatch.vda5050` with the
//! server's `--vda5050-publish`) and the `actionStatus` its robot reported.

use std::collections::HashMap;

use axum::extract::{Path, State};
use axum::Json;
use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;

use super::error::{ApiError, Problem, Result};
use super::AppState;
use crate::model::shift::ShiftTimeline;
use crate::store::ShiftRecord;
use crate::vda5050::{render_shift, Addressee, OutboundRecord, RobotRendering, VERSION};

/// A shift told to its robots: what `GET /shifts/{id}/vda5050` returns.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ShiftRendering {
    /// The shift's id.
    pub shift: String,
    /// The wall-clock time of shift second 0 (its `starts_at`).
    pub starts_at: DateTime<Utc>,
    /// The revision whose time line this is (the current one).
    pub revision: u32,
    /// The VDA 5050 version of the messages.
    pub version: String,
    /// Whether the shift publishes its messages (`dispatch.vda5050`; sent only by a
    /// server started with `--vda5050-publish`).
    pub dispatch: bool,
    /// Every robot of the shift, in request order: its charges, drives and messages, in
    /// shift seconds (`t_s`, `start_s`, `end_s`) and wall-clock times.
    pub robots: Vec<RobotRendering>,
    /// What became of each message the shift was to publish, in sending order: sent
    /// (with its `headerId`, and `early` when a `stopCharging` went out at its target
    /// SOC), pending, withdrawn by a revision, or expired; with the `actionStatus` its
    /// robot last reported in its `actionStates`. Empty when `dispatch` is false.
    pub outgoing: Vec<OutboundRecord>,
}

impl ShiftRendering {
    /// `record`'s time line rendered, its robots addressed by `addressee`, with its
    /// outgoing messages.
    pub fn of(
        record: &ShiftRecord,
        addressee: impl Fn(&str) -> Option<Addressee>,
        outgoing: Vec<OutboundRecord>,
    ) -> ShiftRendering {
        rendering(
            &record.id,
            &record.state.timeline,
            record.starts_at,
            record.state.current,
            record.doc.dispatch.vda5050,
            addressee,
            outgoing,
        )
    }
}

/// The rendering of a time line (see [`ShiftRendering::of`]).
pub(super) fn rendering(
    id: &str,
    timeline: &ShiftTimeline,
    starts_at: DateTime<Utc>,
    revision: u32,
    dispatch: bool,
    addressee: impl Fn(&str) -> Option<Addressee>,
    outgoing: Vec<OutboundRecord>,
) -> ShiftRendering {
    ShiftRendering {
        shift: id.to_string(),
        starts_at,
        revision,
        version: VERSION.to_string(),
        dispatch,
        robots: render_shift(id, timeline, starts_at, addressee),
        outgoing,
    }
}

/// This route, documented (behind the API keys with the other `/shifts` routes).
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(utoipa_axum::routes!(shift_vda5050))
}

/// A shift as VDA 5050 instant actions, per robot.
///
/// Renders the shift's time line (the committed segments of earlier revisions and the
/// current plan) as `render` does a fleet plan's (`GET /fleet-plans/{id}/vda5050`), its
/// 0 s at the shift's `starts_at`: `startCharging` at each charge's start and
/// `stopCharging` at its end, each with its `send_at`, a unique `actionId` (the same
/// across revisions for a charge a revision keeps) and the `blockingType` the robot's
/// factsheet allows; each drive's speed as `maxSpeed`. With `dispatch.vda5050` and a
/// server started with `--vda5050-publish`, these messages are published at their
/// times (a `stopCharging` early when the robot's live `batteryCharge` reaches the
/// charge's target); `outgoing` says what became of each, with the `actionStatus` the
/// robot reported.
#[utoipa::path(
    get,
    path = "/shifts/{id}/vda5050",
    tag = "shifts",
    params(("id" = String, Path, description = "Shift id")),
    responses(
        (status = 200, description = "The messages, per robot, and what became of them", body = ShiftRendering),
        (status = 404, description = "No such shift", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn shift_vda5050(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<ShiftRendering>> {
    let record = state
        .store
        .get_shift(&id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no shift has id {id}")))?;
    let mut addressees = HashMap::new();
    for r in &record.doc.request.robots {
        if let Some(robot) = state.store.get_robot(&r.id).await? {
            let addressee = Addressee {
                key: robot.key(),
                charging: robot.charging_actions(),
            };
            addressees.insert(r.id.clone(), addressee);
        }
    }
    let outgoing = state.store.outgoing_of(&id).await?;
    Ok(Json(ShiftRendering::of(
        &record,
        |robot| addressees.get(robot).cloned(),
        outgoing,
    )))
}
