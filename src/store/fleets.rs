//! Fleet plans, the second subject ([`FleetPlans`], docs/fleet.md): several robots with
//! shared chargers, one plan. The request and the result are kept whole as JSON (a
//! fleet result is one document, read back whole and never queried by its parts), as
//! every subject's are by default; everything a fleet plan goes through is every
//! subject's (`subjects.rs`, `lifecycle.rs`).

use super::subject::{New, Record};
use super::{rows, Result};
use crate::model::fleet::{FleetRequest, FleetResult};

crate::subject! {
    /// Fleet plans: `POST /fleet-plans`, solved by the fleet engine
    /// ([`crate::model::fleet::solve_fleet_observed`]).
    pub struct FleetPlans {
        kind: "fleet_plan", table: "fleet_plans", root: "/fleet-plans", noun: "fleet plan",
    }
    FleetRequest => FleetResult;

    const OWNER: Option<&'static str> = Some("shift_id");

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

/// A stored fleet plan.
pub type FleetPlanRecord = Record<FleetPlans>;

/// A fleet request to store with its job.
pub type NewFleetPlan = New<FleetPlans>;
