//! What the fleet engine takes besides its request: inputs of the shift simulator
//! (docs/fleet.md §9), not of the API. A request planned with [`EngineOptions::default`]
//! is planned exactly as [`super::solve_fleet_within`] plans it.

use std::cell::Cell;

/// Internal inputs of a fleet solve.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EngineOptions {
    /// The energy factor of each (group, robot) pair, `[g][k]` in the request's order:
    /// the engine plans a drive of g by k with the model's ΔS_g,k times it, everywhere it
    /// reckons a drive's energy (the robots' `ds`, so the lean plans, the rules, the time
    /// lines and their costs, the moves, the one-robot sub-plans and the bound). `None`:
    /// every factor 1, the plans of today bit for bit.
    pub energy_factors: Option<Vec<Vec<f64>>>,
    /// At most this many moves (lean trials of the assignment search, laid-out trials of
    /// the search on the chargers) instead of the clock: the solve then has no wall-time
    /// deadline, so its plan is the same on every machine (docs/fleet.md §9, "Work
    /// limits"). `None`: the request's `solver.time_limit_s`, as for every API solve.
    pub max_moves: Option<u64>,
}

/// The moves a solve has tried, against its limit (none: never exhausted).
#[derive(Debug, Default)]
pub struct Work {
    limit: Option<u64>,
    done: Cell<u64>,
}

impl Work {
    /// A counter with at most `limit` moves.
    pub fn new(limit: Option<u64>) -> Work {
        Work {
            limit,
            done: Cell::new(0),
        }
    }

    /// Counts one move.
    pub fn spend(&self) {
        self.done.set(self.done.get().saturating_add(1));
    }

    /// Moves tried so far.
    pub fn done(&self) -> u64 {
        self.done.get()
    }

    /// The count at which `share` of the moves left is used (as
    /// `Budget::share_from_now` is a point in time); `u64::MAX` without a limit.
    pub fn share_from_now(&self, share: f64) -> u64 {
        match self.limit {
            None => u64::MAX,
            Some(l) => {
                let left = l.saturating_sub(self.done());
                self.done() + (left as f64 * share.clamp(0.0, 1.0)) as u64
            }
        }
    }

    /// Whether the count reached `mark` (or the limit).
    pub fn passed(&self, mark: u64) -> bool {
        self.done() >= mark || self.exhausted()
    }

    /// Whether every move of the limit is spent.
    pub fn exhausted(&self) -> bool {
        self.limit.is_some_and(|l| self.done() >= l)
    }
}
