//! The `/fleet-plans` resource ([`FleetPlans`], docs/api.md "Fleet plans",
//! docs/fleet.md): create (queue), read (or wait for), list, cancel and delete, with
//! the life of `/plans` (the same queue, workers, Idempotency-Key, retention,
//! `Prefer: wait` and webhooks, and the same generic handlers of `resource.rs`), and
//! the Gantt chart.

use axum::extract::{Path, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::Response;
use axum::Json;

use super::error::{Problem, Result};
use super::extract::{accept_fleet_request, QueryParams};
use super::list::ListParams;
use super::resource::{self, Body, Resource};
use super::AppState;
use crate::model::fleet::{FleetRequest, FleetResult};
use crate::model::SolverSettings;
use crate::store::FleetPlans;

crate::resource_view! {
    /// A fleet plan: its request, where it is, and its result or error.
    pub struct FleetPlan for FleetPlans { request: FleetRequest, result: FleetResult }
    id: "Opaque id; no plan has the same.", status: "Where the fleet plan is in its life cycle.",
    created_at: "When it was accepted (RFC 3339 UTC).", error: "Why there is no plan, once `failed`.",
    progress: "Where the solve is, while `running` and solved by this process.",
    notify: "The delivery of its webhook event, when the request has `notify`.",
}

crate::resource_routes! {
    resource = FleetPlans, view = FleetPlan, request = FleetRequest,
    parse = accept_fleet_request, noun = "fleet plan", title = "Fleet plan", root = "/fleet-plans",
    item = "/fleet-plans/{id}",
    /// One page of fleet plans, newest first.
    list FleetPlanList {
        /// The fleet plans, as summaries without request or result.
        fleet_plans
    }
    /// Queue a fleet plan request.
    ///
    /// Validates the request (docs/fleet.md §5), stores it with its solve job and returns
    /// at once; poll `GET /fleet-plans/{id}` (the Location header) for the result. A
    /// `solver.time_limit_s` over the server's maximum is lowered to it.
    fn create_fleet_plan;
    /// List fleet plans, newest first.
    ///
    /// Cursor pagination: pass the body's `next_cursor` (also in the `Link: rel="next"`
    /// header) as `cursor`.
    fn list_fleet_plans;
    /// Get a fleet plan, with its result once it has succeeded.
    ///
    /// `Prefer: wait=N` holds a queued or running fleet plan's answer as for plans.
    fn get_fleet_plan;
    /// Cancel a queued or running fleet plan, and keep its record.
    fn cancel_fleet_plan;
    /// Delete a fleet plan: its record, job and result, and its Idempotency-Key.
    fn delete_fleet_plan;
    /// The fleet plan as a Gantt chart, as SVG.
    ///
    /// A row per robot (drives with their group, charges with their C-rate, idle time, the
    /// SOC as a line, each release as a tick and each delay as a red bar) and a row per
    /// charger (its sessions, with the robot), against time in hours; titled with the
    /// label (or the id).
    fn gantt_chart at "/fleet-plans/{id}/gantt.svg" = |request: &FleetRequest, result: &FleetResult, title: &str| {
        Ok(crate::chart::gantt::gantt(request, result, title))
    };
}
