//! The `/plans` resource ([`Plans`]): create (queue), read (or wait for), list, cancel
//! and delete, served by the generic handlers of `resource.rs` behind wrappers stamped
//! for the OpenAPI document; and the SOC chart, which is a plan's alone.

use axum::extract::{Path, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::Response;
use axum::Json;

use super::error::{ApiError, Problem, Result};
use super::extract::{accept_plan_request, QueryParams};
use super::list::ListParams;
pub use super::list::{DEFAULT_PAGE, MAX_PAGE};
use super::resource::{self, Body, Resource};
pub use super::resource::{MAX_IDEMPOTENCY_KEY_BYTES, QUEUE_FULL_RETRY_AFTER_S, SVG_CSP};
pub use super::wait::MAX_WAIT_S;
use super::AppState;
use crate::model::{PlanRequest, PlanResult, SolverSettings};
use crate::store::{PlanRecord, PlanSummary, Plans};

crate::resource_view! {
    /// A plan: its request, where it is, and its result or error.
    pub struct Plan for Plans { request: PlanRequest, result: PlanResult }
    id: "Opaque id.", status: "Where the plan is in its life cycle.",
    created_at: "When the plan was accepted (RFC 3339 UTC).",
    error: "Why there is no plan, once `failed`: a problem whose `code` says why.",
    progress: "Where the solve is, while `running` (`GET /plans/{id}` only; null otherwise, and\n\
               when the solve runs in another process than the one answering).",
    notify: "The delivery of the plan's webhook event, when the request has `notify`.",
}

impl Plan {
    /// What the list shows of the plan.
    pub fn summary(&self) -> PlanSummary {
        PlanSummary {
            id: self.id.clone(),
            status: self.status,
            label: self.label.clone(),
            created_at: self.created_at,
            started_at: self.started_at,
            finished_at: self.finished_at,
        }
    }
}

crate::resource_routes! {
    resource = Plans, view = Plan, request = PlanRequest,
    parse = accept_plan_request, noun = "plan", title = "Plan", root = "/plans", item = "/plans/{id}",
    unavailable = " (locked, read-only, disk full, server unreachable)",
    /// One page of plans, newest first.
    list PlanList {
        /// The plans, as summaries without request or result.
        plans
    }
    /// Queue a plan request.
    ///
    /// Validates the request, stores it with its solve job and returns at once; poll
    /// `GET /plans/{id}` (the Location header) for the result. A `solver.time_limit_s`
    /// over the server's maximum (`--max-solve-time-s`, default 60 s) is lowered to it:
    /// the plan's `request` shows the limit the solve runs with.
    fn create_plan, too_large = " (`--max-body-bytes`, default 4 MiB); `detail` names it";
    /// List plans, newest first.
    ///
    /// Cursor pagination: pass the body's `next_cursor` (also in the `Link: rel="next"`
    /// header) as `cursor`.
    fn list_plans;
    /// Get a plan, with its result once it has succeeded.
    ///
    /// With `Prefer: wait=N` (N ≤ 60 s, and under the server's request timeout), a queued or
    /// running plan is held until it is final, cancelled or deleted, or N seconds pass; the
    /// response says `Preference-Applied: wait=N` with the N used. A malformed preference is
    /// ignored (RFC 7240). Waiting holds no database connection.
    fn get_plan;
    /// Cancel a queued or running plan, and keep its record.
    ///
    /// A queued plan is cancelled at once; a running one is cancelled, its solve abandoned
    /// (its worker is free within milliseconds) and its result dropped.
    fn cancel_plan, finished = " (succeeded, failed or cancelled)";
    /// Delete a plan: its record, job and result, and its Idempotency-Key.
    ///
    /// A queued or running plan is cancelled first (a running solve is abandoned). Every
    /// route on the id answers 404 afterwards.
    fn delete_plan;
    /// SOC over time of the plan and the baseline, as SVG.
    ///
    /// Titled with the plan's label (or its id). The reserve SOC is a dashed line, each
    /// group's release a vertical mark with its id (staggered so that ids do not overlap),
    /// and each charge of the plan a shaded band with its C-rate. The plan page
    /// `/ui/plans/{id}` shows the same drawing.
    fn soc_chart at "/plans/{id}/soc.svg" = |request: &PlanRequest, result: &PlanResult, title: &str| {
        crate::chart::soc::soc_chart(result, request.vehicle.reserve_soc, title)
            .map_err(ApiError::Internal)
    };
}

/// The plan of `id`, or 404 (the pages read it too).
pub(super) async fn find(state: &AppState, id: &str) -> Result<PlanRecord> {
    resource::find::<Plans>(state, id).await
}
