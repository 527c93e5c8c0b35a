//! A revision's fleet solve (docs/fleet.md §9): the request of [`super::revise`], warm-
//! started from the current plan, and the same request solved cold beside it; the
//! cheaper plan is kept (ties: the warm one, which moves least). A warm-started search
//! inserts the new groups into the current serving orders and re-plans only the robots
//! they touch, so revision after revision its plans drift from what a full search
//! finds: on the 20 benchmark shifts of docs/performance.md ("Shifts") the warm start
//! alone cost 30–40 % more than the cold search.

use crate::model::fleet::engine::EngineOptions;
use crate::model::fleet::{solve_fleet_with, FleetRequest, FleetResult};

/// Solves a revision's normalised request under `opts`: warm-started as it comes, and,
/// when it has a warm start, cold too; the cheaper result, and the moves both tried.
pub fn plan_revision(req: &FleetRequest, opts: &EngineOptions) -> (FleetResult, u64) {
    let (warm, moves) = solve_fleet_with(req, opts);
    if req.warm_start.is_none() {
        return (warm, moves);
    }
    let mut cold_req = req.clone();
    cold_req.warm_start = None;
    let (cold, cold_moves) = solve_fleet_with(&cold_req, opts);
    let best = if cold.solver.objective_ah < warm.solver.objective_ah {
        cold
    } else {
        warm
    };
    (best, moves + cold_moves)
}
