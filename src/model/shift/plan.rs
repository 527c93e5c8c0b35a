//! A revision's fleet solve (docs/fleet.md §9): the request of [`super::revise`],
//! warm-started from the current plan, solved as the service solves a shift's fleet plan
//! (`fleet::solve_fleet_observed`, the same engine under the same request), so that the
//! simulator's `replan` and `static` run the service's code.
//!
//! **Choice**: the warm start alone, as the service solves it. docs/performance.md
//! ("Shifts") measures the alternatives on the 20 benchmark shifts: a cold solve beside it
//! (the cheaper kept) and the fast-charging search, which a warm start skips.

use crate::model::fleet::engine::EngineOptions;
use crate::model::fleet::{solve_fleet_with, FleetRequest, FleetResult};

/// Solves a revision's normalised request under `opts`, warm-started as it comes: the
/// result, and the moves tried.
pub fn plan_revision(req: &FleetRequest, opts: &EngineOptions) -> (FleetResult, u64) {
    solve_fleet_with(req, opts)
}
