//! `GET /shifts/{id}/gantt.svg` (docs/api.md "Shifts"): a shift's time line as the
//! fleet plans' Gantt chart ([`crate::chart::gantt`]), a row per robot and per charger,
//! with a vertical line at now; and its example in the OpenAPI document, drawn from the
//! examples of `GET /shifts/{id}` and `GET /shifts/{id}/timeline` already there. The
//! shift page (`/ui/shifts/{id}`) embeds the same drawing.

use axum::extract::{Path, State};
use axum::response::Response;
use chrono::{DateTime, Utc};
use serde_json::Value;
use utoipa::openapi::{OpenApi, RefOr};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::error::{ApiError, Problem, Result};
use super::resource::svg_response;
use super::shift_view::{Shift, ShiftTimelineView};
use super::AppState;
use crate::chart::gantt::{draw, Lines};
use crate::model::shift::{RobotLine, ShiftGroup, ShiftTimeline};
use crate::shifts::shift_seconds;
use crate::store::ShiftRecord;

/// What the chart says it is, for screen readers.
const WHAT: &str = "Shift over time, robots and chargers, a line at now";

/// The route of this module (behind the API-key check with the shifts').
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(shift_gantt))
}

/// A shift's time line as a Gantt chart, as SVG.
///
/// A row per robot (its drives with their group, charges with their C-rate, idle time,
/// the SOC as a line, each release as a tick and each delay as a red bar) and a row per
/// charger (its sessions, with the robot), against shift time in hours, with a dashed
/// vertical line at now; titled with the label (or the id). Before revision 0 has
/// succeeded the robots' rows are empty.
#[utoipa::path(
    get,
    path = "/shifts/{id}/gantt.svg",
    tag = "shifts",
    params(("id" = String, Path, description = "Shift id")),
    responses(
        (status = 200, description = "The chart", body = String, content_type = "image/svg+xml",
         headers(
             ("Content-Security-Policy" = String,
              description = "`default-src 'none'; style-src 'unsafe-inline'`: nothing in the drawing runs or loads"),
             ("X-Content-Type-Options" = String, description = "`nosniff`"),
         )),
        (status = 404, description = "No such shift", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database is unavailable", body = Problem, content_type = "application/problem+json",
         headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn shift_gantt(State(state): State<AppState>, Path(id): Path<String>) -> Result<Response> {
    let record = state
        .store
        .get_shift(&id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no shift has id {id}")))?;
    Ok(svg_response(chart(&record, Utc::now())))
}

/// The title of shift `id` labelled `label`: the label, or `Shift {id}`.
pub fn title(id: &str, label: Option<&str>) -> String {
    label.map_or_else(|| format!("Shift {id}"), str::to_string)
}

/// `record`'s chart at `now`: its request's robots and chargers, its time line and its
/// groups.
pub fn chart(record: &ShiftRecord, now: DateTime<Utc>) -> String {
    let request = &record.doc.request;
    let robots: Vec<&str> = request.robots.iter().map(|r| r.id.as_str()).collect();
    let chargers: Vec<&str> = request.chargers.iter().map(|c| c.id.as_str()).collect();
    let lines = Lines::of_shift(
        &robots,
        &chargers,
        &record.state.timeline,
        &record.state.groups,
        request.horizon_s,
        shift_seconds(record.starts_at, now),
    );
    draw(&lines, WHAT, &title(&record.id, record.label.as_deref()))
}

/// Adds the example of `GET /shifts/{id}/gantt.svg`: the chart of the example shift and
/// time line at its current revision's t. Call after `shift_examples::document`.
pub fn document(openapi: &mut OpenApi) {
    let example = |path: &str, status: &str| -> Value {
        let op = openapi
            .paths
            .paths
            .get(path)
            .and_then(|item| item.get.as_ref());
        let response = op.and_then(|op| op.responses.responses.get(status));
        let Some(RefOr::T(response)) = response else {
            return Value::Null;
        };
        response
            .content
            .values()
            .find_map(|c| c.example.clone())
            .unwrap_or_default()
    };
    let shift: Shift = serde_json::from_value(example("/shifts/{id}", "200"))
        .expect("the example shift is a Shift");
    let timeline: ShiftTimelineView =
        serde_json::from_value(example("/shifts/{id}/timeline", "200"))
            .expect("the example time line is a time line");
    let svg = example_chart(&shift, &timeline, &["c0"]);
    let op = openapi
        .paths
        .paths
        .get_mut("/shifts/{id}/gantt.svg")
        .and_then(|item| item.get.as_mut());
    if let Some(RefOr::T(response)) = op.and_then(|op| op.responses.responses.get_mut("200")) {
        for content in response.content.values_mut() {
            content.example = Some(Value::from(svg.clone()));
        }
    }
}

/// The chart of `shift` (a view) with `timeline` and `chargers`, at its current
/// revision's t.
fn example_chart(shift: &Shift, timeline: &ShiftTimelineView, chargers: &[&str]) -> String {
    let lines = ShiftTimeline {
        robots: timeline
            .robots
            .iter()
            .map(|r| RobotLine {
                id: r.id.clone(),
                segments: r.segments.iter().map(|s| s.segment.clone()).collect(),
            })
            .collect(),
    };
    let robots: Vec<&str> = shift.robots.iter().map(|r| r.id.as_str()).collect();
    let groups: &[ShiftGroup] = &shift.groups;
    let now_s = shift
        .revisions
        .iter()
        .find(|r| r.revision == shift.current.revision)
        .map_or(0.0, |r| r.t_s);
    let lines = Lines::of_shift(&robots, chargers, &lines, groups, shift.horizon_s, now_s);
    draw(&lines, WHAT, &title(&shift.id, shift.label.as_deref()))
}
