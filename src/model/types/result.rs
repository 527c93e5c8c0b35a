//! The plan result (`docs/api.md`): the solver's statistics, the decisions and
//! schedules of the plan and of the baseline, their objectives and estimates, and
//! the error of a solve that made no plan.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Outcome of the MILP search, as HiGHS reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SolverStatus {
    /// Optimal within the requested relative gap.
    Optimal,
    /// The time limit stopped the search; the best plan found is reported with its gap.
    TimeLimit,
    /// Fleet plans only: a feasible plan whose optimality is not proven (the bound
    /// does not meet the objective within 1e-6 relative, or there is no bound);
    /// `stopped_by` says how the search ended and `gap` how far from the bound it is.
    Feasible,
}

/// What ended the solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum StoppedBy {
    /// HiGHS proved the MILP optimal (gap 0) and polishing ran to its end.
    Optimal,
    /// HiGHS stopped at the time it was given (what was left of the deadline, less
    /// the share kept for polishing and estimating), or had no time at all.
    TimeLimit,
    /// HiGHS stopped within `mip_rel_gap` of its bound, short of a proof of optimality.
    Gap,
    /// The deadline stopped polishing (of the warm start or of the MILP's plan) before
    /// it had converged; the best plan found so far is reported.
    DeadlineInPolish,
    /// Fleet plans only: the local search ran until no move lowered the objective (a
    /// local optimum of its moves, not a proof).
    LocalOptimum,
    /// Fleet plans only: every assignment was tried, each robot's groups planned by the
    /// one-robot engine (a heuristic: serving orders fixed, chargers booked after), so
    /// not a proof either.
    Exhaustive,
}

/// Solver statistics of one solve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SolverStats {
    /// Why the search stopped.
    pub status: SolverStatus,
    /// The MILP's own objective value in Ah (with the rectangle approximation).
    pub objective_ah: f64,
    /// Best lower bound on the MILP objective in Ah.
    pub best_bound_ah: f64,
    /// Relative gap (objective − bound)/|objective| at the end of the search.
    pub mip_gap: f64,
    /// Time to build the model, in ms.
    pub build_ms: f64,
    /// Time HiGHS spent solving, in ms.
    pub solve_ms: f64,
    /// Wall time of the whole solve (build, HiGHS, polishing, estimating), in ms.
    pub total_ms: f64,
    /// Time spent polishing, the warm start's and the MILP plan's together, in ms
    /// (per-group mode; 0 in paper mode).
    pub polish_ms: f64,
    /// Polishing rounds run, both polishings together; a round is one SOC step and one
    /// times step.
    pub polish_rounds: u64,
    /// What ended the solve.
    pub stopped_by: StoppedBy,
    /// Number of columns of the MILP.
    pub variables: u64,
    /// Number of binary columns.
    pub binaries: u64,
    /// Number of rows of the MILP.
    pub constraints: u64,
}

/// The plan-wide decisions in paper mode; all null in per-group mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Decisions {
    /// S̄: target SOC (fraction) charged to after every group.
    pub target_soc: Option<f64>,
    /// v: driving speed in m/s.
    pub speed_mps: Option<f64>,
    /// c: charging C-rate in 1/h.
    pub c_rate: Option<f64>,
}

/// One row of a simulated schedule (docs/model.md §2), times in s from the plan start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ScheduleEntry {
    /// The group's id.
    pub id: String,
    /// R_i: release time in s.
    pub release_s: f64,
    /// R_i + Δt_i: start time in s.
    pub start_s: f64,
    /// Δt_i: how late the group starts, in s.
    pub delay_s: f64,
    /// t_i: driving time in s.
    pub drive_s: f64,
    /// t_ci: charging time in s.
    pub charge_s: f64,
    /// When the charge starts, in s from the plan start: right after the drive
    /// (`after_tasks`, or a charge that does not fit before the next release), or so
    /// that it ends at the next release (`just_in_time`). Null when the group charges
    /// nothing.
    pub charge_start_s: Option<f64>,
    /// t_wi: idle time until the next release, in s.
    pub idle_s: f64,
    /// v_i: driving speed in m/s.
    pub speed_mps: f64,
    /// c_i: charging C-rate in 1/h; null when the group charges nothing.
    pub c_rate: Option<f64>,
    /// SOC (fraction) when the group starts.
    pub soc_start: f64,
    /// L_i: SOC (fraction) after the group's tasks.
    pub soc_after_tasks: f64,
    /// S̄_i: SOC (fraction) after charging.
    pub soc_after_charge: f64,
}

/// A stretch of a schedule row over which the SOC is linear in time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SocSegment {
    /// Start, in s from the plan start.
    pub start_s: f64,
    /// Duration in s.
    pub duration_s: f64,
    /// SOC at the start.
    pub soc_from: f64,
    /// SOC at the end.
    pub soc_to: f64,
}

impl ScheduleEntry {
    /// Whether the group idles before it charges (`just_in_time`, docs/model.md §2.1):
    /// its charge starts after the drive by more than half the idle (by the whole idle,
    /// up to rounding). With no idle or no charge the order changes nothing.
    pub fn idles_before_charging(&self) -> bool {
        self.charge_start_s
            .is_some_and(|c| c - (self.start_s + self.drive_s) > 0.5 * self.idle_s)
    }

    /// The SOC while the group idles: L_i when it idles before charging, S̄_i otherwise.
    pub fn idle_soc(&self) -> f64 {
        if self.idles_before_charging() {
            self.soc_after_tasks
        } else {
            self.soc_after_charge
        }
    }

    /// The row's drive, charge and idle, in the order they happen (docs/model.md §2, §2.1).
    pub fn segments(&self) -> [SocSegment; 3] {
        let driven = self.start_s + self.drive_s;
        let drive = SocSegment {
            start_s: self.start_s,
            duration_s: self.drive_s,
            soc_from: self.soc_start,
            soc_to: self.soc_after_tasks,
        };
        let charge = |start_s| SocSegment {
            start_s,
            duration_s: self.charge_s,
            soc_from: self.soc_after_tasks,
            soc_to: self.soc_after_charge,
        };
        let idle = |start_s, soc| SocSegment {
            start_s,
            duration_s: self.idle_s,
            soc_from: soc,
            soc_to: soc,
        };
        if self.idles_before_charging() {
            [
                drive,
                idle(driven, self.soc_after_tasks),
                charge(driven + self.idle_s),
            ]
        } else {
            [
                drive,
                charge(driven),
                idle(driven + self.charge_s, self.soc_after_charge),
            ]
        }
    }
}

/// The MILP objective (docs/model.md §4) evaluated exactly on a simulated schedule, in Ah.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, Default)]
pub struct ObjectiveBreakdown {
    /// η_cyc: charging term in Ah, the cycling fade of the schedule's SOC path with its
    /// cycles counted by rainflow (docs/model.md §3.1); equal to `estimate.cycle_fade_ah`.
    pub charge_ah: f64,
    /// E_cal: calendar term in Ah, in the requested form.
    pub calendar_ah: f64,
    /// (λ/3600)·Σ Δt_i: delay term in Ah.
    pub delay_ah: f64,
    /// Sum of the three.
    pub total_ah: f64,
}

/// How far the MILP's linear approximations are from the exact quantities.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Approximation {
    /// max_i |t_i − d_i/v_i| / t_i (the paper's 1.57 %); 0 up to rounding here.
    pub drive_time_rel_error: f64,
    /// max_i |t_ci − 3600 q_i/c_i| / t_ci (the paper's 1.18 %); 0 up to rounding here.
    pub charge_time_rel_error: f64,
    /// Σ|w_i − S̄_i·X_i| / max(Σ|S̄_i·X_i|, Σ|w_i|) at the MILP solution (the paper's 1.04 %).
    pub product_rel_error: f64,
    /// |MILP objective − exact objective| / |exact objective|.
    pub objective_rel_error: f64,
    /// |MILP charge term − rainflow cycling fade| / rainflow cycling fade, both at the
    /// MILP's own decisions: how far the MILP's surrogate (each charge event priced on its
    /// own, with coefficients at a reference plan's swings, docs/model.md §4.6) is from the
    /// cycles a cell lives, counted by rainflow (§3.1). 0 in paper mode, where each charge
    /// refills what its group used and the surrogate is exact.
    #[serde(default)]
    pub charge_rel_error: f64,
}

/// Nonlinear degradation estimate of a schedule (docs/model.md §3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, Default)]
pub struct Estimate {
    /// Cycling fade in Ah: the cycles of the SOC path counted by rainflow for a repeating
    /// horizon, each priced by Lam & Bauer at its own swing and mean, times the
    /// charge-weighted C-rate factor (docs/model.md §3.1).
    pub cycle_fade_ah: f64,
    /// Calendar fade over the whole horizon (closed form of eq. 2a), in Ah.
    pub calendar_fade_ah: f64,
    /// Sum of the two, in Ah.
    pub total_fade_ah: f64,
    /// total_fade_ah as a percentage of C_nom.
    pub total_fade_pct: f64,
    /// Σ Δt_i over i = 2..N+1, including the overrun past the horizon, in s.
    pub total_delay_s: f64,
    /// Days until the total fade reaches end of life when the horizon repeats back to back
    /// (capped at 30 years).
    pub projected_life_days: f64,
}

/// The rule-based baseline, evaluated like the plan (docs/model.md §6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct BaselineResult {
    /// Target SOC the baseline used.
    pub target_soc: f64,
    /// Speed the baseline used (v^U), m/s.
    pub speed_mps: f64,
    /// C-rate the baseline used (c^U), 1/h.
    pub c_rate: f64,
    /// True when the requested target was raised to S_min + max ΔS_i (or lowered to S_max) to be feasible.
    pub adjusted: bool,
    /// Simulated schedule.
    pub schedule: Vec<ScheduleEntry>,
    /// Exact objective on that schedule.
    pub objective: ObjectiveBreakdown,
    /// Nonlinear estimate on that schedule.
    pub estimate: Estimate,
}

/// What the plan saves against the baseline: under the aim, over this horizon and over
/// the battery's life. A negative figure is a loss (a plan that fades a little more this
/// horizon to live longer has a negative `fade_pct` and a positive `life_pct`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Savings {
    /// (baseline − plan)/baseline of the exact objective under the aim, in %.
    pub objective_pct: f64,
    /// (baseline − plan)/baseline of this horizon's estimated total fade, in %.
    pub fade_pct: f64,
    /// Projected life of the plan minus that of the baseline, in days.
    pub life_days: f64,
    /// (plan − baseline)/baseline of the projected life, in % (0 when the baseline's is 0).
    #[serde(default)]
    pub life_pct: f64,
}

impl Savings {
    /// (plan − baseline)/baseline of projected lives in days, in %; 0 when the
    /// baseline's is 0.
    pub fn life_pct_of(plan_days: f64, baseline_days: f64) -> f64 {
        if baseline_days > 0.0 {
            100.0 * (plan_days - baseline_days) / baseline_days
        } else {
            0.0
        }
    }
}

/// The linear coefficients the MILP used, so that a client can check the plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Coefficients {
    /// a_s: calendar rate at SOC 0 in Ah/h.
    pub calendar_ah_per_h: f64,
    /// b_s: calendar rate per unit SOC in Ah/h.
    pub calendar_ah_per_soc_h: f64,
    /// K_i: charge coefficient of each group's charge event in Ah per unit SOC charged at
    /// 1 C, C_nom·A_cyc·B(μ_i, σ_i) at the event's actual swing and level (the limit q → 0
    /// when the group charges nothing): the MILP's per-event surrogate of the charge term,
    /// Σ K_i·q_i·e^{β(c_i−1)}. It equals `objective.charge_ah` where each charge refills
    /// what its group used at one C-rate (paper mode); elsewhere the charge term is the
    /// rainflow count of the SOC path (docs/model.md §3.1).
    pub charge_ah_per_soc: Vec<f64>,
    /// β: C-rate stress per C (η scales with e^{β(c−1)}).
    pub c_rate_stress_per_c: f64,
    /// λ: delay weight in Ah/h.
    pub delay_ah_per_h: f64,
}

/// The projected life of the plan and the baseline under one built-in degradation
/// model (docs/model.md §3.4), so that a person sees how much the answer depends on it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ModelLife {
    /// The model.
    pub model: super::CellModel,
    /// The plan's projected life in days (capped at 30 years).
    pub plan_life_days: f64,
    /// The baseline's projected life in days (capped at 30 years).
    pub baseline_life_days: f64,
    /// plan_life_days − baseline_life_days.
    pub life_days: f64,
    /// (plan − baseline)/baseline life, in %.
    pub life_pct: f64,
    /// Where the plan leaves the range the model was fitted in (temperature, DOD, SOC,
    /// charging and driving C-rates), one phrase each; empty inside it and for `paper`.
    pub plan_outside_tested_range: Vec<String>,
    /// The same for the baseline.
    pub baseline_outside_tested_range: Vec<String>,
    /// Set when the robot's `capacity_fade_ah` is more than the model fades the battery
    /// in 30 years of the baseline's duty: both lives are then counted from the state at
    /// 30 years.
    pub note: Option<String>,
}

/// Result of a successful solve (docs/api.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PlanResult {
    /// Solver statistics.
    pub solver: SolverStats,
    /// Plan-wide decisions (paper mode) or nulls (per-group mode).
    pub decisions: Decisions,
    /// The plan's simulated schedule.
    pub schedule: Vec<ScheduleEntry>,
    /// Exact objective on the schedule.
    pub objective: ObjectiveBreakdown,
    /// Approximation errors of the MILP.
    pub approximation: Approximation,
    /// Nonlinear degradation estimate and projected life.
    pub estimate: Estimate,
    /// The baseline evaluated the same way.
    pub baseline: BaselineResult,
    /// Savings of the plan against the baseline.
    pub savings: Savings,
    /// Coefficients the MILP used.
    pub coefficients: Coefficients,
    /// Plan and baseline life under `paper` and each fitted cell (docs/model.md §3.4);
    /// empty in results stored before the models existed.
    #[serde(default)]
    pub life_by_model: Vec<ModelLife>,
}

/// Why a solve produced no plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SolveErrorCode {
    /// No plan satisfies the constraints; the detail names the group or bound.
    Infeasible,
    /// The time limit passed before any feasible plan was found.
    NoSolutionInTimeLimit,
    /// HiGHS failed for another reason.
    SolverError,
}

/// A solve that produced no plan: a result, not a crash.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[error("{code:?}: {detail}")]
pub struct SolveError {
    /// Machine-readable reason.
    pub code: SolveErrorCode,
    /// Human-readable reason.
    pub detail: String,
}
