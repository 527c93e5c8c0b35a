//! The rule-based baseline the plan is compared with (docs/model.md §6): the paper's
//! benchmark, driven from the robot's own state in per-group mode so that it is always a
//! feasible plan, and one the baseline guard can always fall back to (§3.5).

use super::degradation::Physics;
use super::scoring::Scored;
use super::simulate::{simulate_timed, GroupDecision, Simulation};
use super::types::{BaselineResult, ChargeTiming, DecisionMode, PlanRequest};

/// The baseline's decision: S̄_b = min(S_max, max(`baseline.target_soc`, S_min + max ΔS_i,
/// S_end)) (S_end in per-group mode only), v = v^U, c = c^U; and whether S̄_b differs
/// from `target_soc`.
pub fn rule(req: &PlanRequest, phys: &Physics) -> (GroupDecision, bool) {
    let v = &req.vehicle;
    let max_ds = phys.delta_soc.iter().cloned().fold(0.0, f64::max);
    let asked = req.baseline.target_soc;
    let mut target = asked.max(v.reserve_soc + max_ds);
    if req.decisions == DecisionMode::PerGroup {
        target = target.max(v.final_soc.unwrap_or(v.initial_soc));
    }
    target = target.min(v.max_soc);
    let d = GroupDecision {
        target_soc: target,
        speed_mps: v.speed_mps.max,
        c_rate: v.c_rate.max,
    };
    (d, target != asked)
}

/// The SOC the baseline starts from: charged to S̄_b in paper mode (the paper's
/// baseline), the robot's own S_0 in per-group mode.
pub fn start_soc(req: &PlanRequest, d: GroupDecision) -> f64 {
    match req.decisions {
        DecisionMode::Paper => d.target_soc,
        DecisionMode::PerGroup => req.vehicle.initial_soc,
    }
}

/// The baseline as a plan: after each group it charges at c^U to max(L_i, S̄_b) (the
/// simulation charges nothing where L_i is above S̄_b), right after the tasks.
pub fn simulate(req: &PlanRequest, phys: &Physics, d: GroupDecision) -> Simulation {
    let plan = vec![d; req.task_groups.len()];
    simulate_timed(
        req,
        phys,
        start_soc(req, d),
        &plan,
        ChargeTiming::AfterTasks,
    )
}

/// The baseline's part of a result, from its simulation `sim` scored as `scored`.
pub fn result(
    d: GroupDecision,
    adjusted: bool,
    sim: &Simulation,
    scored: &Scored,
) -> BaselineResult {
    BaselineResult {
        target_soc: d.target_soc,
        speed_mps: d.speed_mps,
        c_rate: d.c_rate,
        adjusted,
        estimate: scored.estimate.clone(),
        objective: scored.objective.clone(),
        schedule: sim.schedule.clone(),
    }
}
