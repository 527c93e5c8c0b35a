//! The fleet result (docs/fleet.md, docs/api.md "Fleet plans"): every robot's segments
//! end to end, the chargers' sessions, the fleet's objective and estimate, and the
//! three comparisons with the savings against each.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::model::types::{
    CellModel, Estimate, ModelLife, ObjectiveBreakdown, SolverStatus, StoppedBy,
};

/// What a robot does during a segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SegmentKind {
    /// Waiting at a constant SOC.
    Idle,
    /// Driving a task group's round trip; the SOC falls linearly.
    Drive,
    /// Charging at a charger; the SOC rises linearly.
    Charge,
}

/// One piece of a robot's time line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Segment {
    /// Idle, drive or charge.
    pub kind: SegmentKind,
    /// Start, in s from the plan's start.
    pub start_s: f64,
    /// End, in s.
    pub end_s: f64,
    /// SOC at the start.
    pub soc_start: f64,
    /// SOC at the end.
    pub soc_end: f64,
    /// The group driven (drives only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub group: Option<String>,
    /// The speed in m/s (drives only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_mps: Option<f64>,
    /// The charger used (charges only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub charger: Option<String>,
    /// The C-rate in 1/h (charges only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub c_rate: Option<f64>,
}

/// Which robot serves a group, and when it starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct GroupAssignment {
    /// The group's id.
    pub id: String,
    /// The robot that serves it.
    pub robot: String,
    /// When its drive starts, in s.
    pub start_s: f64,
    /// start_s − release_s, in s.
    pub delay_s: f64,
}

/// The linear coefficients a client needs to re-cost a robot's calendar term
/// (docs/fleet.md §3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RobotCoefficients {
    /// a: calendar fade per hour at SOC 0, at the robot's temperature and state of
    /// health, in Ah/h.
    pub calendar_ah_per_h: f64,
    /// b: calendar fade per hour per unit of SOC, in Ah/h.
    pub calendar_ah_per_soc_h: f64,
    /// β: the C-rate stress of the charge term, e^{β(c−1)}, per C.
    pub c_rate_stress_per_c: f64,
}

/// One robot's part of a fleet plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RobotPlan {
    /// The robot's id.
    pub id: String,
    /// The groups it serves, in the order it serves them.
    pub groups: Vec<String>,
    /// Its time line from 0 to H_k ≥ H, end to end.
    pub segments: Vec<Segment>,
    /// Its objective terms, exact (docs/fleet.md §3); `delay_ah` counts its groups'
    /// delays and its overrun.
    pub objective: ObjectiveBreakdown,
    /// Its degradation estimate and projected life over [0, H_k].
    pub estimate: Estimate,
    /// The coefficients of its objective under the paper's physics (a robot whose model
    /// is a fitted cell is costed by the cell, not by them).
    pub coefficients: RobotCoefficients,
    /// The model it is costed, planned and judged under: its own `degradation.model`,
    /// or the fleet's.
    pub model: CellModel,
    /// In the plan (empty in the comparisons): its life under every built-in model, the
    /// plan's against its own part of the `dispatcher` comparison (the fleet's baseline),
    /// as a plan's `life_by_model` is against its baseline (docs/fleet.md §3).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub life_by_model: Vec<ModelLife>,
}

/// One charge at a charger.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ChargerSession {
    /// The robot charging.
    pub robot: String,
    /// Start, in s.
    pub start_s: f64,
    /// End, in s.
    pub end_s: f64,
}

/// A charger's sessions in time order; they never overlap.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ChargerUse {
    /// The charger's id.
    pub id: String,
    /// Its sessions.
    pub sessions: Vec<ChargerSession>,
}

/// The fleet's objective terms (docs/fleet.md §3), in Ah.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FleetObjectiveBreakdown {
    /// Σ_k cycling (charge) term.
    pub charge_ah: f64,
    /// Σ_k calendar term.
    pub calendar_ah: f64,
    /// λ·(Σ delays + Σ overruns)/3600.
    pub delay_ah: f64,
    /// μ·C̄·(rise of the fleet's worst relative fade).
    pub balance_ah: f64,
    /// The sum of the four.
    pub total_ah: f64,
}

/// The fleet's degradation estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FleetEstimate {
    /// Σ_k estimated fade, in Ah.
    pub total_fade_ah: f64,
    /// The largest robot's estimated fade, in Ah.
    pub max_fade_ah: f64,
    /// Σ delays + Σ overruns, in s.
    pub total_delay_s: f64,
    /// The shortest projected life of any robot, in days.
    pub shortest_life_days: f64,
}

/// A feasible fleet plan, costed: the plan itself or one comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FleetSchedule {
    /// The fleet's objective terms.
    pub objective: FleetObjectiveBreakdown,
    /// The fleet's estimate.
    pub estimate: FleetEstimate,
    /// Every group once, in request order.
    pub groups: Vec<GroupAssignment>,
    /// Every robot, in request order.
    pub robots: Vec<RobotPlan>,
    /// Every charger, in request order.
    pub chargers: Vec<ChargerUse>,
}

/// The charger-unaware comparison: the plan made with a charger per robot, run on the
/// real chargers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ChargerUnaware {
    /// The plan run on the real chargers.
    #[serde(flatten)]
    pub schedule: FleetSchedule,
    /// The robots as planned with a charger of their own each.
    pub planned_robots: Vec<RobotPlan>,
}

/// The three comparisons of docs/fleet.md §4.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Comparisons {
    /// The rule-based nearest-available dispatcher.
    pub dispatcher: FleetSchedule,
    /// This service's plan with a charger per robot, run on the real chargers.
    pub charger_unaware: ChargerUnaware,
    /// The energy-aware recharge-threshold manager.
    pub threshold: FleetSchedule,
}

/// What the plan saves against one comparison.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FleetSavings {
    /// Objective saved, in % of the comparison's.
    pub objective_pct: f64,
    /// Estimated fade saved, in % of the comparison's.
    pub fade_pct: f64,
    /// Days the shortest projected life gains.
    pub shortest_life_days: f64,
}

/// The savings against each comparison.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FleetSavingsSet {
    /// Against `dispatcher`.
    pub dispatcher: FleetSavings,
    /// Against `charger_unaware`.
    pub charger_unaware: FleetSavings,
    /// Against `threshold`.
    pub threshold: FleetSavings,
}

/// How the fleet solve went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FleetSolverStats {
    /// `optimal` when proven: the objective is within 1e-6 (relative) of
    /// `best_bound_ah`; else `feasible`, a feasible plan with no proof, `stopped_by`
    /// saying how the search ended (docs/fleet.md §6, "Status").
    pub status: SolverStatus,
    /// The plan's objective, in Ah.
    pub objective_ah: f64,
    /// A proven lower bound on the least objective of any feasible fleet plan of the
    /// request, the best plan's (docs/fleet.md §6, "Lower bound"), in Ah; null where
    /// the method gives none (a robot under a fitted cell model).
    pub best_bound_ah: Option<f64>,
    /// (objective_ah − best_bound_ah)/objective_ah: how far above the best possible
    /// plan this one may be, at most; null without a bound (0 when the objective is 0).
    pub gap: Option<f64>,
    /// Wall time of the whole solve, in ms.
    pub total_ms: f64,
    /// What ended the search: `exhaustive` (every assignment was tried),
    /// `local_optimum` (no move of the local search lowered the objective) or
    /// `time_limit` (the deadline cut the search).
    pub stopped_by: StoppedBy,
    /// How the assignment was searched: `exhaustive` (every assignment, each robot
    /// solved exactly) or `local_search`.
    pub method: String,
    /// One-robot solves run.
    pub robot_solves: u64,
}

/// A fleet plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FleetResult {
    /// How the solve went.
    pub solver: FleetSolverStats,
    /// The plan.
    #[serde(flatten)]
    pub plan: FleetSchedule,
    /// The three comparisons.
    pub comparisons: Comparisons,
    /// The savings against each.
    pub savings: FleetSavingsSet,
}
