//! The one deadline of a solve (docs/model.md §10, "Time limit"): deterministic checks of
//! the deadline logic, with no timed assert. The wall-time figures against the limit
//! come from `examples/one_solve.rs` and are in docs/performance.md.

use crate::common;

use std::cell::RefCell;
use std::time::Instant;

use amr_planner::model::budget::Budget;
use amr_planner::model::degradation::Physics;
use amr_planner::model::scoring::Scoring;
use amr_planner::model::simulate::simulate;
use amr_planner::model::{
    solve_observed, solve_within, MilpOptions, PlanRequest, PlanResult, Progress, SolvePhase,
    StoppedBy,
};
use serde_json::json;

fn per_group(n: usize, calendar: &str, limit_s: f64) -> PlanRequest {
    common::request(
        n,
        7 + n as u64,
        json!({"decisions": "per_group", "objective": {"calendar_aging": calendar},
               "solver": {"time_limit_s": limit_s}}),
    )
}

/// The plan keeps every SOC within [reserve, max], ends at or above the final SOC, and
/// its reported objective is the exact objective of its own schedule.
fn assert_feasible(req: &PlanRequest, r: &PlanResult) {
    let v = &req.vehicle;
    for e in &r.schedule {
        assert!(e.soc_after_tasks >= v.reserve_soc - 1e-9, "{e:?}");
        assert!(e.soc_after_charge <= v.max_soc + 1e-9, "{e:?}");
    }
    let last = r.schedule.last().unwrap();
    assert!(last.soc_after_charge >= v.final_soc.unwrap() - 1e-9);
    let phys = Physics::new(req);
    let start = r.schedule[0].soc_start;
    let decisions: Vec<_> = r
        .schedule
        .iter()
        .map(|e| amr_planner::model::simulate::GroupDecision {
            target_soc: e.soc_after_charge,
            speed_mps: e.speed_mps,
            c_rate: e.c_rate.unwrap_or(v.c_rate.min),
        })
        .collect();
    // The exact objective under the request's aim (J under the default `life`).
    let scoring = Scoring::new(req, &r.baseline.schedule);
    let exact = scoring.objective(req, &simulate(req, &phys, start, &decisions));
    assert!(
        (exact.total_ah - r.objective.total_ah).abs() <= 1e-9 * exact.total_ah.abs(),
        "reported {} vs re-simulated {}",
        r.objective.total_ah,
        exact.total_ah
    );
}

#[test]
fn a_deadline_already_past_polishes_nothing_and_still_gives_a_feasible_plan() {
    for calendar in ["whole_horizon", "idle_only"] {
        let req = per_group(40, calendar, 10.0);
        let started = Instant::now();
        let budget = Budget::until(
            started,
            Some(started),
            req.task_groups.len(),
            &|_: &Progress| {},
        );
        let r = solve_within(&req, &MilpOptions::default(), &budget).expect("a plan");
        assert_eq!(r.solver.polish_rounds, 0, "{calendar}");
        assert_eq!(
            r.solver.stopped_by,
            StoppedBy::DeadlineInPolish,
            "{calendar}"
        );
        assert_feasible(&req, &r);
        // The same instance with time to spare polishes, and is at least as good.
        let free = amr_planner::model::solve(&req).expect("a plan");
        assert!(free.solver.polish_rounds > 0, "{calendar}");
        assert!(
            free.objective.total_ah <= r.objective.total_ah * (1.0 + 1e-12),
            "{calendar}: {} with time, {} without",
            free.objective.total_ah,
            r.objective.total_ah
        );
    }
}

#[test]
fn a_tiny_limit_on_a_large_instance_ends_with_stopped_by_set() {
    for calendar in ["whole_horizon", "idle_only"] {
        // 2000 groups take seconds to polish; 50 ms cannot finish it.
        let req = per_group(2000, calendar, 0.05);
        let r = amr_planner::model::solve(&req).expect("a plan");
        assert!(
            matches!(
                r.solver.stopped_by,
                StoppedBy::DeadlineInPolish | StoppedBy::TimeLimit
            ),
            "{calendar}: {:?}",
            r.solver.stopped_by
        );
        assert!(r.solver.total_ms > 0.0);
        assert!(r.solver.polish_ms <= r.solver.total_ms);
        assert_feasible(&req, &r);
    }
}

#[test]
fn progress_goes_through_the_phases_in_order_and_counts_down_the_limit() {
    let limit_s = 10.0;
    let req = per_group(30, "idle_only", limit_s);
    let seen: RefCell<Vec<Progress>> = RefCell::default();
    let r = solve_observed(&req, &|p: &Progress| seen.borrow_mut().push(p.clone())).unwrap();
    let seen = seen.into_inner();
    // The phases in their order, each entered once: the polishing after HiGHS is the
    // MILP plan's (the warm start's is part of building).
    let mut phases: Vec<SolvePhase> = seen.iter().map(|p| p.phase).collect();
    phases.dedup();
    assert_eq!(
        phases,
        [
            SolvePhase::Building,
            SolvePhase::Solving,
            SolvePhase::Polishing,
            SolvePhase::Estimating
        ]
    );
    let mut last_elapsed = 0.0;
    for p in &seen {
        // elapsed + remaining is the limit (both read within microseconds of each other).
        assert!(
            (p.elapsed_ms + p.remaining_ms - limit_s * 1e3).abs() < 1.0,
            "{p:?}"
        );
        assert!(p.elapsed_ms >= last_elapsed);
        last_elapsed = p.elapsed_ms;
        // HiGHS's figures only while it searches, and consistent when there.
        if p.phase != SolvePhase::Solving {
            assert!(p.incumbent_ah.is_none() && p.bound_ah.is_none() && p.gap.is_none());
        }
        if let (Some(incumbent), Some(bound)) = (p.incumbent_ah, p.bound_ah) {
            assert!(bound <= incumbent * (1.0 + 1e-9), "{p:?}");
        }
    }
    assert!(last_elapsed <= r.solver.total_ms);
}
