//! Shifts (docs/fleet.md §9): a fleet request that stays
//! open while the day runs and is planned again as it unfolds. Everything here is pure:
//! the service and the shift simulator call the same functions with the same inputs.
//!
//! - `timeline`: the shift's time line (every robot's segments in shift seconds), the
//!   SOC it gives at a moment, and a revision's plan merged into it;
//! - `revise`: one revision at time t: what is committed before t′ = t + `lead_s`, the
//!   robots' state at the end of their commitments (their live SOC carried through
//!   them), and the fleet request over [t′, H] that the fleet engine plans;
//! - `machine`: a shift's life as the service runs it, one pure tick of (shift, state,
//!   what was observed) → steps;
//! - `triggers`: when a revision starts (drift, groups added, a robot becoming usable or
//!   not, by hand), folded to at most one per `min_interval_s` and none while one runs;
//! - `world`, `simulator` and `report`: the shift simulator (docs/fleet.md §9), a shift in
//!   simulated time against noisy energy under each policy on the same seeded world, and
//!   what it reports of each.

mod machine;
mod report;
mod revise;
mod simulator;
mod timeline;
mod triggers;
mod world;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

pub use machine::{
    Dispatch, Observed, Outcome, RevisionRecord, RevisionStatus, ShiftDoc, ShiftGroup, ShiftState,
    Step,
};
pub use report::{Policy, PolicyReport, SimulationReport};
pub use revise::{revise, GroupState, GroupStatus, LiveRobot, Revision};
pub use simulator::{
    simulate_policies, simulate_policy, simulate_shift, SIM_MAX_MOVES, STATE_EVERY_S,
};
pub use timeline::{RobotLine, ShiftTimeline};
pub use triggers::{Event, Reason, Start, Trigger, Triggers};
pub use world::{energy_factors, Scenario};

/// When and how a shift is planned again (docs/fleet.md §9, `replan`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
#[schema(default)]
pub struct ReplanSettings {
    /// A robot drifts when its live SOC differs from the SOC the shift's time line gives
    /// at the state's `observed_at` by more than this, on two states in a row. Default
    /// 0.05.
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub soc_tolerance: f64,
    /// At most one revision starts per this many seconds. Default 60.
    #[schema(minimum = 0.0)]
    pub min_interval_s: f64,
    /// A revision at t plans from t′ = t + `lead_s`, so that its plan is ready before the
    /// robots need it; its solve gets at most `lead_s`/2. Default 30.
    #[schema(minimum = 0.0)]
    pub lead_s: f64,
}

impl Default for ReplanSettings {
    fn default() -> Self {
        ReplanSettings {
            soc_tolerance: 0.05,
            min_interval_s: 60.0,
            lead_s: 30.0,
        }
    }
}
