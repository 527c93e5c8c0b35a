//! The objective settings of a request (docs/model.md §2.1, §3.5, §4): what the plan
//! minimises, how calendar aging enters it, when each group charges, and the guard.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// How calendar aging enters the MILP objective (docs/model.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum CalendarForm {
    /// Calendar aging runs all the time at the SOC of the moment (the default).
    #[default]
    WholeHorizon,
    /// Only idle time ages the battery (the paper's eqs. 4 and 14); kept to reproduce the paper.
    IdleOnly,
}

/// When a group charges (docs/model.md §2.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ChargeTiming {
    /// Drive, charge at once, then idle at the target SOC until the next release: the
    /// paper's timeline (the default).
    #[default]
    AfterTasks,
    /// Drive, idle at the low SOC, then charge so that the charge ends at the next
    /// release (for the last group, at the end of the horizon): calendar aging grows
    /// with the SOC, so the robot ages less for the same decisions.
    JustInTime,
}

/// What the plan minimises (docs/model.md §3.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Aim {
    /// The life-equivalent objective J = (F_EOL − Q_0)/n + λ·delay_h, n the horizons to
    /// end of life of the plan repeated from the robot's state (the default).
    #[default]
    Life,
    /// One horizon's objective at the robot's state: the paper's (docs/model.md §4).
    Horizon,
}

/// Objective settings (docs/model.md §4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
#[schema(default)]
pub struct ObjectiveSettings {
    /// Form of the calendar-aging term. Default `whole_horizon`.
    #[schema(schema_with = calendar_aging_schema)]
    pub calendar_aging: CalendarForm,
    /// λ: Ah of capacity fade one hour of task delay is worth. Default 0.1.
    #[schema(minimum = 0.0)]
    pub delay_weight_ah_per_h: f64,
    /// When each group charges. Default `after_tasks`.
    #[schema(schema_with = charge_timing_schema)]
    pub charge_timing: ChargeTiming,
    /// What the plan minimises: `life` (the default) or `horizon`.
    #[schema(schema_with = aim_schema)]
    pub aim: Aim,
    /// Never a plan with fewer horizons to end of life or more total delay (+ 1 s) than
    /// the baseline, under either aim and every model (docs/model.md §3.5). Default true.
    #[schema(default = true)]
    pub baseline_guard: bool,
}

/// The schema of `objective.calendar_aging`: the enum inline, with its default. Left to
/// itself, utoipa wraps a `$ref` that has a default in a `oneOf` of one schema, which
/// linters reject.
pub(crate) fn calendar_aging_schema() -> utoipa::openapi::Object {
    use utoipa::openapi::{RefOr, Schema};
    use utoipa::PartialSchema;
    let RefOr::T(Schema::Object(mut schema)) = CalendarForm::schema() else {
        unreachable!("a unit-variant enum is an object schema")
    };
    schema.description = Some("Form of the calendar-aging term. Default `whole_horizon`.".into());
    schema.default = serde_json::to_value(CalendarForm::default()).ok();
    schema
}

/// The schema of `objective.charge_timing`, inline with its default (see
/// [`calendar_aging_schema`]).
fn charge_timing_schema() -> utoipa::openapi::Object {
    use utoipa::openapi::{RefOr, Schema};
    use utoipa::PartialSchema;
    let RefOr::T(Schema::Object(mut schema)) = ChargeTiming::schema() else {
        unreachable!("a unit-variant enum is an object schema")
    };
    schema.description = Some(
        "When each group charges: `after_tasks` (at once, the paper's timeline) or \
         `just_in_time` (idle at the low SOC, charge so that the charge ends at the next \
         release). Default `after_tasks`."
            .into(),
    );
    schema.default = serde_json::to_value(ChargeTiming::default()).ok();
    schema
}

/// The schema of `objective.aim`, inline with its default (see [`calendar_aging_schema`]).
pub(crate) fn aim_schema() -> utoipa::openapi::Object {
    use utoipa::openapi::{RefOr, Schema};
    use utoipa::PartialSchema;
    let RefOr::T(Schema::Object(mut schema)) = Aim::schema() else {
        unreachable!("a unit-variant enum is an object schema")
    };
    schema.description = Some(
        "What the plan minimises: `life` (the life-equivalent objective J = (F_EOL − Q_0)/n \
         + λ·delay_h, n the horizons to end of life of the plan repeated) or `horizon` \
         (one horizon's objective at the robot's state, the paper's). Default `life`."
            .into(),
    );
    schema.default = serde_json::to_value(Aim::default()).ok();
    schema
}

impl ChargeTiming {
    /// The SOC a group idles at, given the SOC after its tasks (L_i) and after its
    /// charge (S̄_i): S̄_i after the tasks, L_i just in time (docs/model.md §2.1).
    pub fn idle_soc(self, after_tasks: f64, after_charge: f64) -> f64 {
        match self {
            ChargeTiming::AfterTasks => after_charge,
            ChargeTiming::JustInTime => after_tasks,
        }
    }
}

impl Default for ObjectiveSettings {
    fn default() -> Self {
        Self {
            calendar_aging: CalendarForm::WholeHorizon,
            delay_weight_ah_per_h: 0.1,
            charge_timing: ChargeTiming::AfterTasks,
            aim: Aim::Life,
            baseline_guard: true,
        }
    }
}
