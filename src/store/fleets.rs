//! Fleet plans, the second subject ([`FleetPlans`], docs/fleet.md): several robots with
//! shared chargers, one plan. The request and the result are kept whole as JSON (a
//! fleet result is one document, read back whole and never queried by its parts), as
//! every subject's are by default; everything a fleet plan goes through is every
//! subject's (`subjects.rs`, `lifecycle.rs`).

use super::subject::{New, Record, Subject};
use super::{rows, Result};
use crate::model::fleet::{FleetRequest, FleetResult};

/// Fleet plans: `POST /fleet-plans`, solved by the fleet engine
/// ([`crate::model::fleet::solve_fleet_observed`]).
#[derive(Debug, Clone, Copy)]
pub struct FleetPlans;

/// A stored fleet plan.
pub type FleetPlanRecord = Record<FleetPlans>;

/// A fleet request to store with its job.
pub type NewFleetPlan = New<FleetPlans>;

impl Subject for FleetPlans {
    const KIND: &'static str = "fleet_plan";
    const TABLE: &'static str = "fleet_plans";
    const ROOT: &'static str = "/fleet-plans";
    const NOUN: &'static str = "fleet plan";
    const OWNER: Option<&'static str> = Some("shift_id");
    type Request = FleetRequest;
    type Result = FleetResult;

    fn summary(result: &FleetResult) -> serde_json::Value {
        serde_json::json!({
            "objective_ah": result.plan.objective.total_ah,
            "total_delay_s": result.plan.estimate.total_delay_s,
            "savings": result.savings,
        })
    }

    /// One stored before the aim costed each robot over the horizon reads back under
    /// the settings it was planned with.
    fn parse_request(json: &str) -> Result<FleetRequest> {
        rows::parse_stored(json, "stored fleet request", &[("aim", "horizon".into())])
    }
}
