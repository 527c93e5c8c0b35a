//! The fleet request (docs/fleet.md, `POST /fleet-plans`): robots with their own
//! vehicles, shared chargers, task groups with releases, and the fleet's objective.
//! Every struct rejects unknown fields, as the plan request does.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::model::types::{
    map_only, Aim, CalendarForm, DegradationParams, LiveSource, NotifySettings, SolverSettings,
    Vehicle,
};
use crate::model::validate::drivable_on_one_charge;

/// A batch of task groups for a fleet of robots that share chargers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FleetRequest {
    /// Free text for people, stored with the fleet plan. Default none.
    #[serde(default)]
    #[schema(max_length = 200)]
    pub label: Option<String>,
    /// H: the plan covers [0, H] seconds, at most 10 000 000; every release is before
    /// it. Required.
    #[schema(exclusive_minimum = 0.0, maximum = 10000000.0)]
    pub horizon_s: f64,
    /// The robots, 1 to 1 000 of them. Required.
    #[schema(min_items = 1, max_items = 1000)]
    #[serde(deserialize_with = "map_only::objects")]
    pub robots: Vec<FleetRobot>,
    /// The chargers at the depot, 1 to 1 000 of them. Required.
    #[schema(min_items = 1, max_items = 1000)]
    #[serde(deserialize_with = "map_only::objects")]
    pub chargers: Vec<Charger>,
    /// The task groups, in any order, 1 to 10 000 of them (and groups × robots at most
    /// 100 000). Required.
    #[schema(min_items = 1, max_items = 10000)]
    #[serde(deserialize_with = "map_only::objects")]
    pub task_groups: Vec<FleetGroup>,
    /// Objective settings.
    #[serde(default)]
    #[serde(deserialize_with = "map_only::object")]
    pub objective: FleetObjective,
    /// The rules of the comparisons.
    #[serde(default)]
    #[serde(deserialize_with = "map_only::object")]
    pub baseline: FleetBaseline,
    /// Degradation model and parameters of every robot that has no `degradation` of its
    /// own (docs/fleet.md §1): any `model` of a plan, `paper` by default.
    #[serde(default)]
    #[serde(deserialize_with = "map_only::object")]
    pub degradation: DegradationParams,
    /// Solver limits: `time_limit_s` bounds the whole fleet solve.
    #[serde(default)]
    #[serde(deserialize_with = "map_only::object")]
    pub solver: SolverSettings,
    /// Where to send the fleet plan's final event (docs/api.md "Webhooks"). Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub notify: Option<NotifySettings>,
    /// Where the search starts (docs/fleet.md §6, "Warm start"): each robot's groups in
    /// its serving order, as an earlier plan of a nearly equal request gave them (a
    /// shift's current plan, say). Groups it leaves out are inserted as the search
    /// inserts any group. It changes where the search starts and how long it takes,
    /// never which plans are feasible. Default none: the search starts from scratch.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[serde(deserialize_with = "map_only::optional_object")]
    pub warm_start: Option<WarmStart>,
}

/// A fleet plan to start the search from: who serves what, in which order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct WarmStart {
    /// Robots by id, with the groups they serve. A robot it does not list starts with
    /// no group. Required.
    #[serde(deserialize_with = "map_only::objects")]
    pub robots: Vec<WarmRobot>,
}

/// One robot of a warm start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct WarmRobot {
    /// A robot, by id; an id `robots` does not have, or one listed before, is left out
    /// (the robot has left the fleet). Required.
    pub id: String,
    /// The task groups it serves, by id, in its serving order. A group `task_groups`
    /// does not have (done since), that the robot may not serve here, or that the warm
    /// start listed before, is left out. Required.
    pub groups: Vec<String>,
    /// Its time line in that plan (the plan's `robots[].segments`), optional: where the
    /// robot is planned to serve exactly `groups`, its drives and charges are tried as
    /// its plan as they are, laid out again on this request (so a robot whose groups did
    /// not change is not solved again). A time line that is not a feasible plan of the
    /// robot here (its SOC has moved, its drives are not `groups` in order, a drive has
    /// no speed, …) is not used. Where no robot's time line is given (serving orders
    /// alone, as a shift's revision starts), every robot with a group is solved again,
    /// and the search runs both of its variants, at the robots' own C-rates and at their
    /// chargers' fastest, as a solve from scratch does (unless every robot charges at one
    /// rate): about twice the work of one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub segments: Option<Vec<super::result::Segment>>,
}

/// One robot of the fleet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FleetRobot {
    /// Unique id, 1 to 64 characters. Required.
    #[schema(min_length = 1, max_length = 64)]
    pub id: String,
    /// The robot and its battery: every field and default of a plan's `vehicle`;
    /// `initial_soc` is S_0,k and `final_soc` S_end,k.
    #[serde(default)]
    #[serde(deserialize_with = "map_only::object")]
    pub vehicle: Vehicle,
    /// Before this time (s) the robot is elsewhere: it idles at its initial SOC and
    /// neither drives nor charges. In [0, horizon_s). Default 0.
    #[serde(default)]
    #[schema(minimum = 0.0)]
    pub available_from_s: f64,
    /// The robot's own degradation model and parameters, every field of the fleet's
    /// `degradation` (a fleet may mix chemistries): the robot is costed, planned and
    /// judged under it. Default none: the fleet's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[serde(deserialize_with = "map_only::optional_object")]
    pub degradation: Option<DegradationParams>,
    /// A registered robot (`/robots/{id}`, by this `id`) planned from its live state
    /// (docs/service.md#robots): when the request is accepted its registered vehicle, with
    /// `initial_soc` and `capacity_fade_ah` from its live state, becomes `vehicle`, and
    /// its own degradation `degradation`. A robot that is not registered, or not usable,
    /// is a 422 at `robots[k]` naming the rule it fails. Default false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub live: bool,
    /// Where a live robot's values came from, written by the service when it reads
    /// them, so that the plan can be reproduced from the stored request.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[serde(deserialize_with = "map_only::optional_object")]
    pub live_source: Option<LiveSource>,
}

/// A charger at the depot: it charges one robot at a time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Charger {
    /// Unique id, 1 to 64 characters. Required.
    #[schema(min_length = 1, max_length = 64)]
    pub id: String,
    /// The fastest C-rate it charges at (1/h). A robot whose lowest C-rate is above it
    /// cannot use it. Default none: as fast as the robot allows.
    #[serde(default)]
    #[schema(exclusive_minimum = 0.0)]
    pub max_c_rate: Option<f64>,
    /// Before this time (s) the charger is busy (a charge that runs when a re-plan
    /// starts, say): no charge of the plan or its comparisons uses it. In [0,
    /// horizon_s). Default 0.
    #[serde(default)]
    #[schema(minimum = 0.0)]
    pub available_from_s: f64,
}

/// A task group: one round trip from the depot and back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FleetGroup {
    /// Unique id, 1 to 64 characters. Default `g1`, `g2`, … by position.
    #[serde(default)]
    #[schema(min_length = 1, max_length = 64)]
    pub id: Option<String>,
    /// d_g: the distance of the whole round trip, in m. Required.
    #[schema(exclusive_minimum = 0.0)]
    pub distance_m: f64,
    /// r_g: the earliest start, in s from the plan's start, in [0, horizon_s). Required.
    #[schema(minimum = 0.0)]
    pub release_s: f64,
    /// The robots allowed to serve it, by id, at least one. Default: every robot.
    #[serde(default)]
    #[schema(min_items = 1)]
    pub robots: Option<Vec<String>>,
}

/// The fleet's objective (docs/fleet.md §3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
#[schema(default)]
pub struct FleetObjective {
    /// Form of the calendar-aging term, as for plans. Default `whole_horizon`.
    #[schema(schema_with = crate::model::types::calendar_aging_schema)]
    pub calendar_aging: CalendarForm,
    /// λ: Ah of capacity fade one hour of task delay (or of a robot's overrun past the
    /// horizon) is worth. Default 0.1.
    #[schema(minimum = 0.0)]
    pub delay_weight_ah_per_h: f64,
    /// μ: the weight of the rise of the fleet's worst relative fade, times the fleet's
    /// mean capacity (dimensionless). Default 0.
    #[schema(minimum = 0.0)]
    pub balance_weight: f64,
    /// What each robot's fade term is (docs/fleet.md §3): `life` (the default), its
    /// life-equivalent fade (F_EOL,k − Q_0,k)/n_k, or `horizon`, its fade over the horizon.
    #[schema(schema_with = crate::model::types::aim_schema)]
    pub aim: Aim,
}

impl Default for FleetObjective {
    fn default() -> Self {
        Self {
            calendar_aging: CalendarForm::WholeHorizon,
            delay_weight_ah_per_h: 0.1,
            balance_weight: 0.0,
            aim: Aim::Life,
        }
    }
}

/// The rules of the comparisons (docs/fleet.md §4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
#[schema(default)]
pub struct FleetBaseline {
    /// The dispatcher charges back to this SOC after every drive (raised where a
    /// robot's longest group needs more). Default 0.8.
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub target_soc: f64,
    /// The threshold manager charges to this SOC when a group would take a robot below
    /// its reserve. Default: each robot's `max_soc`.
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub recharge_soc: Option<f64>,
}

impl Default for FleetBaseline {
    fn default() -> Self {
        Self {
            target_soc: 0.8,
            recharge_soc: None,
        }
    }
}

/// The rules of docs/fleet.md §1 that validation (§5) and the engine both apply: one
/// function each, so that a request that validates is one the engine can plan.
impl FleetGroup {
    /// Whether the group lists robot `id` (a group with no `robots` lists every robot).
    pub fn lists(&self, id: &str) -> bool {
        self.robots
            .as_ref()
            .is_none_or(|l| l.iter().any(|r| r == id))
    }
}

impl FleetRequest {
    /// Robot `k`'s degradation model and parameters: its own, or the fleet's.
    pub fn degradation_of(&self, k: usize) -> &DegradationParams {
        self.robots[k]
            .degradation
            .as_ref()
            .unwrap_or(&self.degradation)
    }
}

impl FleetRobot {
    /// Whether the robot is *allowed* on group `g`: `g` lists it and it can drive `g` on
    /// one charge ([`drivable_on_one_charge`]). Validation refuses a group no robot may
    /// serve, and the engine assigns a group only to robots this allows.
    pub fn may_serve(&self, g: &FleetGroup) -> bool {
        g.lists(&self.id) && drivable_on_one_charge(&self.vehicle, g.distance_m)
    }
}

impl Charger {
    /// c̄_kj, the fastest C-rate this charger charges vehicle `v` at:
    /// min(c^U, `max_c_rate`); `None` when `v` may not use it (its c^L is above
    /// `max_c_rate`). Validation refuses a robot with no charger, and the engine books
    /// a robot only on chargers this gives a rate for.
    pub fn rate_for(&self, v: &Vehicle) -> Option<f64> {
        match self.max_c_rate {
            Some(m) if m < v.c_rate.min => None,
            Some(m) => Some(m.min(v.c_rate.max)),
            None => Some(v.c_rate.max),
        }
    }
}
