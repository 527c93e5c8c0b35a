//! A fitted cell at the end of its life (docs/model.md §3.4–3.5): the state where a
//! duty repeated from the battery's state crosses end of life, whose marginal rates are
//! the life aim's linear costs.

use super::sim::{Cell, Stop};
use super::{with_cell, HorizonFade, Judge};
use crate::model::types::ScheduleEntry;

/// How far past the reported 30 years the uncapped life runs on the model's clock.
const FAR_DAYS: f64 = 1000.0 * 365.25;

impl Judge {
    /// This judge with its state moved to where `schedule`'s horizon, repeated from the
    /// battery's state, crosses end of life (or to where the run gave up, a thousand
    /// years on, when it does not): the clocks restart there.
    pub fn at_end_of_life(&self, schedule: &[ScheduleEntry]) -> Judge {
        let stop = Stop {
            days: FAR_DAYS,
            capacity: self.end_capacity,
        };
        let mut out = self.clone();
        if let Some(o) = with_cell(self.fit, self.temperature_c, schedule, |cell| {
            cell.project(self.state, stop)
        }) {
            let mut state = o.crossed.unwrap_or(o.state);
            state.days = 0.0;
            state.efc = 0.0;
            out.state = state;
        }
        out
    }

    /// Days until the capacity falls below end of life when `schedule`'s horizon repeats
    /// from the battery's state, on the model's clock, linear within the window that
    /// crosses it; not capped at 30 years (what the life aim divides by the horizon).
    /// Infinite when the cell does not reach end of life: a schedule with no duration, one
    /// on which no loss can grow (the LTO cell parked, its gain outgrowing its falling
    /// calendar loss: [`Cell::never_fades`](super::sim::Cell::never_fades)), or one that has
    /// not within a thousand years.
    pub fn life_days_uncapped(&self, schedule: &[ScheduleEntry]) -> f64 {
        if self.state.capacity(self.fit) < self.end_capacity {
            return 0.0;
        }
        with_cell(self.fit, self.temperature_c, schedule, |cell| {
            self.life_days_uncapped_of(cell)
        })
        .unwrap_or(f64::INFINITY)
    }

    /// [`Self::life_days_uncapped`] and [`Judge::horizon_fade`] of `schedule` from one
    /// cell fed its block (the life aim's J and its parts: the block is built once).
    pub fn life_and_horizon_fade(&self, schedule: &[ScheduleEntry]) -> (f64, HorizonFade) {
        with_cell(self.fit, self.temperature_c, schedule, |cell| {
            let split = self.horizon_fade_of(cell);
            (self.life_days_uncapped_of(cell), split)
        })
        .unwrap_or_else(|| (self.life_days_uncapped(&[]), HorizonFade::default()))
    }

    /// [`Self::life_days_uncapped`] on a cell already fed the schedule's block.
    fn life_days_uncapped_of(&self, cell: &mut Cell) -> f64 {
        if self.state.capacity(self.fit) < self.end_capacity {
            return 0.0;
        }
        let stop = Stop {
            days: FAR_DAYS,
            capacity: self.end_capacity,
        };
        if cell.never_fades() {
            return f64::INFINITY;
        }
        cell.project(self.state, stop)
            .crossed
            .map_or(f64::INFINITY, |s| s.days)
    }
}
