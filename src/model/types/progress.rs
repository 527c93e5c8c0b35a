//! The progress of a running solve, as `GET /plans/{id}` shows it.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Where a running solve is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SolvePhase {
    /// Bounds, the warm start (polished in per-group mode) and the MILP.
    Building,
    /// HiGHS is searching.
    Solving,
    /// Improving the MILP's plan on the true objective (per-group mode).
    Polishing,
    /// Simulating the plan and the baseline, estimating fade and life.
    Estimating,
}

/// The progress of a running solve, as `GET /plans/{id}` shows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Progress {
    /// The phase the solve is in.
    pub phase: SolvePhase,
    /// Time since the solve started, in ms.
    pub elapsed_ms: f64,
    /// Time left before the solve's deadline (`solver.time_limit_s`), in ms; 0 once it
    /// has passed (the short post-processing still runs).
    pub remaining_ms: f64,
    /// While HiGHS searches a MILP: the objective of its best plan so far, in Ah.
    /// Absent in other phases, and when the model is a pure LP (HiGHS's simplex reports
    /// no incumbent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub incumbent_ah: Option<f64>,
    /// While HiGHS searches a MILP: its lower bound on the objective, in Ah.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bound_ah: Option<f64>,
    /// While HiGHS searches a MILP: (incumbent − bound)/|incumbent|.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gap: Option<f64>,
}
