//! The plan request (`docs/api.md`), with every default of docs/model.md §1 next to
//! the field that holds it. Every struct rejects unknown fields, so that a typo never
//! falls back to a default silently. The normalised request (see
//! [`PlanRequest::normalized`]) has every default filled in and is what the service
//! stores and echoes.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::objective::{CalendarForm, ChargeTiming, ObjectiveSettings};

/// Which decisions the MILP may take (docs/model.md §2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum DecisionMode {
    /// One target SOC, one speed and one C-rate for the whole plan, as in the paper.
    /// The robot starts the plan charged to the target SOC.
    #[default]
    Paper,
    /// A target SOC, speed and C-rate per task group. The robot starts at
    /// `vehicle.initial_soc` and must end at or above `vehicle.final_soc`.
    PerGroup,
}

/// Which degradation model judges the plan (docs/model.md §3.4): the paper's physics
/// (§3.1–3.3, the default) or one of NREL BLAST-Lite's fits to measured cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize, ToSchema)]
pub enum CellModel {
    /// The paper's physics: Lam & Bauer cycling by rainflow, calendar aging in the form
    /// of Grolleau et al. with the `cycle` and `calendar` parameters.
    #[default]
    #[serde(rename = "paper")]
    Paper,
    /// Large prismatic LFP/graphite, 250 Ah (Gasper et al. 2023): the usual AMR chemistry.
    #[serde(rename = "lfp_gr_250ah")]
    LfpGr250ah,
    /// NMC811/graphite-Si, LG MJ1 (EVERLASTING 2020; 3.5 Ah nominal).
    #[serde(rename = "nmc811_grsi_lgmj1")]
    Nmc811GrsiLgmj1,
    /// NMC/LTO, 10 Ah (Bank et al. 2020): the fast-charging chemistry of many AGVs.
    #[serde(rename = "nmc_lto_10ah")]
    NmcLto10ah,
}

impl CellModel {
    /// The name in `degradation.model`.
    pub fn name(self) -> &'static str {
        match self {
            CellModel::Paper => "paper",
            CellModel::LfpGr250ah => "lfp_gr_250ah",
            CellModel::Nmc811GrsiLgmj1 => "nmc811_grsi_lgmj1",
            CellModel::NmcLto10ah => "nmc_lto_10ah",
        }
    }
}

/// A closed interval `[min, max]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Range {
    /// Lower end of the interval.
    #[schema(exclusive_minimum = 0.0)]
    pub min: f64,
    /// Upper end of the interval.
    #[schema(exclusive_minimum = 0.0)]
    pub max: f64,
}

/// The robot and its battery (docs/model.md §1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
// Defaults are given field by field, each the function of `vehicle_default` that reads
// `Vehicle::default()`, for serde and for the schema alike: a container
// `#[serde(default)]` would make utoipa give the ranges an object-valued `default`, and
// openapi-python-client cannot make a model of such a property. The test
// `vehicle_defaults_are_written_once` (tests/service/openapi.rs) holds the doc comments
// and docs/model.md §1 to the same values.
#[serde(deny_unknown_fields)]
pub struct Vehicle {
    /// Nominal capacity C_nom in Ah. Default 100 (paper, Table I).
    #[schema(exclusive_minimum = 0.0, default = vehicle_default::capacity_ah)]
    #[serde(default = "vehicle_default::capacity_ah")]
    pub capacity_ah: f64,
    /// Nominal pack voltage V_nom in V, used to turn energy into SOC. Default 48 (assumed).
    #[schema(exclusive_minimum = 0.0, default = vehicle_default::nominal_voltage_v)]
    #[serde(default = "vehicle_default::nominal_voltage_v")]
    pub nominal_voltage_v: f64,
    /// Energy use e in kWh per km driven, independent of speed. Default 0.1 (paper, Table I).
    #[schema(exclusive_minimum = 0.0, default = vehicle_default::energy_kwh_per_km)]
    #[serde(default = "vehicle_default::energy_kwh_per_km")]
    pub energy_kwh_per_km: f64,
    /// Allowed driving speed [v^L, v^U] in m/s. Default [0.5, 2.0] (paper, Table I).
    #[serde(default = "vehicle_default::speed_mps")]
    #[serde(deserialize_with = "map_only::object")]
    pub speed_mps: Range,
    /// Allowed charging C-rate [c^L, c^U] in 1/h. Default [0.5, 2.0] (paper, Table I).
    #[serde(default = "vehicle_default::c_rate")]
    #[serde(deserialize_with = "map_only::object")]
    pub c_rate: Range,
    /// Reserve S_min: the SOC (fraction) never goes below it. Default 0.2.
    #[schema(minimum = 0.0, maximum = 1.0, default = vehicle_default::reserve_soc)]
    #[serde(default = "vehicle_default::reserve_soc")]
    pub reserve_soc: f64,
    /// S_max: the SOC (fraction) never goes above it. Default 1.0.
    #[schema(minimum = 0.0, maximum = 1.0, default = vehicle_default::max_soc)]
    #[serde(default = "vehicle_default::max_soc")]
    pub max_soc: f64,
    /// S_0: SOC (fraction) at the start of the plan, per-group mode only. Default 0.8.
    #[schema(minimum = 0.0, maximum = 1.0, default = vehicle_default::initial_soc)]
    #[serde(default = "vehicle_default::initial_soc")]
    pub initial_soc: f64,
    /// S_end: lowest SOC (fraction) at the end of the plan, per-group mode only.
    /// Default: equal to `initial_soc`.
    #[schema(minimum = 0.0, maximum = 1.0)]
    #[serde(default = "vehicle_default::final_soc")]
    pub final_soc: Option<f64>,
    /// Q_0: capacity already lost in Ah; state of health is 1 − Q_0/C_nom. Default 0.
    #[schema(minimum = 0.0, default = vehicle_default::capacity_fade_ah)]
    #[serde(default = "vehicle_default::capacity_fade_ah")]
    pub capacity_fade_ah: f64,
    /// Battery temperature in °C, held constant over the plan. Default 25.
    #[schema(minimum = -40.0, maximum = 80.0, default = vehicle_default::temperature_c)]
    #[serde(default = "vehicle_default::temperature_c")]
    pub temperature_c: f64,
}

impl Default for Vehicle {
    fn default() -> Self {
        Self {
            capacity_ah: 100.0,
            nominal_voltage_v: 48.0,
            energy_kwh_per_km: 0.1,
            speed_mps: Range { min: 0.5, max: 2.0 },
            c_rate: Range { min: 0.5, max: 2.0 },
            reserve_soc: 0.2,
            max_soc: 1.0,
            initial_soc: 0.8,
            final_soc: None,
            capacity_fade_ah: 0.0,
            temperature_c: 25.0,
        }
    }
}

/// Field defaults of [`Vehicle`], each taken from `Vehicle::default()`.
pub(crate) mod vehicle_default {
    use super::{Range, Vehicle};

    pub fn capacity_ah() -> f64 {
        Vehicle::default().capacity_ah
    }
    pub fn nominal_voltage_v() -> f64 {
        Vehicle::default().nominal_voltage_v
    }
    pub fn energy_kwh_per_km() -> f64 {
        Vehicle::default().energy_kwh_per_km
    }
    pub fn speed_mps() -> Range {
        Vehicle::default().speed_mps
    }
    pub fn c_rate() -> Range {
        Vehicle::default().c_rate
    }
    pub fn reserve_soc() -> f64 {
        Vehicle::default().reserve_soc
    }
    pub fn max_soc() -> f64 {
        Vehicle::default().max_soc
    }
    pub fn initial_soc() -> f64 {
        Vehicle::default().initial_soc
    }
    pub fn final_soc() -> Option<f64> {
        Vehicle::default().final_soc
    }
    pub fn capacity_fade_ah() -> f64 {
        Vehicle::default().capacity_fade_ah
    }
    pub fn temperature_c() -> f64 {
        Vehicle::default().temperature_c
    }
}

/// One group of tasks, released a fixed window after the previous one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TaskGroup {
    /// Identifier of the group, unique in the request. Default `g1`, `g2`, … by position.
    #[serde(default)]
    #[schema(min_length = 1, max_length = 64)]
    pub id: Option<String>,
    /// d_i: distance driven to do the group's tasks, in m. Required, > 0.
    #[schema(exclusive_minimum = 0.0)]
    pub distance_m: f64,
    /// ξ_i: seconds from this group's release to the next one's (for the last group,
    /// to the end of the horizon). Required, > 0.
    #[schema(exclusive_minimum = 0.0)]
    pub window_s: f64,
}

/// The rule-based baseline the plan is compared with (docs/model.md §6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
#[schema(default)]
pub struct BaselineSettings {
    /// SOC (fraction) the baseline charges to after every group. Default 0.8 (the paper's rule).
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub target_soc: f64,
}

impl Default for BaselineSettings {
    fn default() -> Self {
        Self { target_soc: 0.8 }
    }
}

/// Grid of the rectangle method for the bilinear products (docs/model.md §4). A count left
/// out (or null) takes the default of the request's calendar form, and the normalised
/// request carries the count used.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Linearization {
    /// Ns: intervals of the SOC axis, 1..=16. Default 1 with `whole_horizon` calendar
    /// aging and 2 with `idle_only` (the paper used 2; docs/model.md §10 says why).
    #[schema(minimum = 1, maximum = 16)]
    #[serde(default, deserialize_with = "integral_u32")]
    pub soc_intervals: Option<u32>,
    /// Nt: intervals of the time axis, 1..=16. Default 1 with `whole_horizon` calendar
    /// aging, and with `idle_only` 4 (the paper's) after the tasks and 2 just in time
    /// (docs/model.md §10 says why).
    #[schema(minimum = 1, maximum = 16)]
    #[serde(default, deserialize_with = "integral_u32")]
    pub time_intervals: Option<u32>,
}

impl Linearization {
    /// The default (Ns, Nt) for a calendar form. With polishing (docs/model.md), the
    /// grid only picks the basin the exact LPs improve: under `whole_horizon` the 1 × 1
    /// grid (no binaries) reaches the same plans as the paper's 2 × 4, an order of
    /// magnitude faster; `idle_only` needs the SOC × idle-time grid to find them, and
    /// just in time 2 × 2 finds the same plans as 2 × 4, faster.
    pub fn default_grid(calendar: CalendarForm, timing: ChargeTiming) -> (u32, u32) {
        match (calendar, timing) {
            (CalendarForm::WholeHorizon, _) => (1, 1),
            (CalendarForm::IdleOnly, ChargeTiming::AfterTasks) => (2, 4),
            (CalendarForm::IdleOnly, ChargeTiming::JustInTime) => (2, 2),
        }
    }

    /// The (Ns, Nt) the MILP uses: the request's counts, else the defaults of its
    /// calendar form and charge timing.
    pub fn grid(&self, calendar: CalendarForm, timing: ChargeTiming) -> (u32, u32) {
        let (ns, nt) = Self::default_grid(calendar, timing);
        (
            self.soc_intervals.unwrap_or(ns),
            self.time_intervals.unwrap_or(nt),
        )
    }
}

/// Reads a count the way JSON Schema's `integer` reads it: `10` and `10.0` are both
/// the integer 10; `10.5`, a negative number or one past `u32::MAX` is an error; null
/// is no count.
fn integral_u32<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<u32>, D::Error> {
    match Option::<f64>::deserialize(d)? {
        None => Ok(None),
        Some(v) if v.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&v) => {
            Ok(Some(v as u32))
        }
        Some(v) => Err(serde::de::Error::custom(format!(
            "invalid value: {v}, expected an integer in [0, {}]",
            u32::MAX
        ))),
    }
}

/// MILP solver limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
#[schema(default)]
pub struct SolverSettings {
    /// Wall-clock limit of the whole solve in s, in (0, 600]. Default 10. It bounds every
    /// phase (building, HiGHS, polishing, estimating), not only HiGHS: the solve ends
    /// with the best plan found by then. The service lowers a larger one to its maximum
    /// (`--max-solve-time-s`, default 60 s); the plan's `request` shows the limit the
    /// solve ran with.
    #[schema(exclusive_minimum = 0.0, maximum = 600.0)]
    pub time_limit_s: f64,
    /// Relative MIP gap at which the search stops, in [0, 1). Default 0.0001.
    #[schema(minimum = 0.0, exclusive_maximum = 1.0)]
    pub mip_rel_gap: f64,
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            time_limit_s: 10.0,
            mip_rel_gap: 1e-4,
        }
    }
}

/// Cycling-degradation parameters (Lam & Bauer 2013 with the C-rate term of Wang et al. 2011; docs/model.md §3.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
#[schema(default)]
pub struct CycleParams {
    /// k1 (dimensionless). Default −4.092e−4.
    pub k1: f64,
    /// k2 (dimensionless). Default −2.167.
    pub k2: f64,
    /// k3 (dimensionless). Default 1.408e−5.
    pub k3: f64,
    /// k4 (dimensionless). Default 6.130.
    pub k4: f64,
    /// Ea: activation energy of cycling fade in J/mol. Default 78 060.
    #[schema(minimum = 0.0)]
    pub activation_j_per_mol: f64,
    /// B_c: C-rate stress in J/mol per C; β = B_c/(R T). Default 370.3. Must be ≥ 0.
    #[schema(minimum = 0.0)]
    pub c_rate_j_per_mol: f64,
}

impl Default for CycleParams {
    fn default() -> Self {
        Self {
            k1: -4.092e-4,
            k2: -2.167,
            k3: 1.408e-5,
            k4: 6.130,
            activation_j_per_mol: 78_060.0,
            c_rate_j_per_mol: 370.3,
        }
    }
}

/// Calendar-aging parameters (Grolleau et al. 2014 form; docs/model.md §3.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
#[schema(default)]
pub struct CalendarParams {
    /// k_A: SOC-proportional rate at T_ref, in 1/s. Default 1.84e−9.
    #[schema(minimum = 0.0)]
    pub k_a_per_s: f64,
    /// k_B: SOC-independent rate at T_ref, in 1/s. Default 6.13e−10.
    #[schema(minimum = 0.0)]
    pub k_b_per_s: f64,
    /// E_A: activation energy of k_A in J/mol. Default 50 000.
    #[schema(minimum = 0.0)]
    pub activation_a_j_per_mol: f64,
    /// E_B: activation energy of k_B in J/mol. Default 50 000.
    #[schema(minimum = 0.0)]
    pub activation_b_j_per_mol: f64,
    /// α: self-limiting exponent of the fade (dimensionless). Default 30.
    #[schema(minimum = 0.0, maximum = 1000.0)]
    pub alpha: f64,
}

impl Default for CalendarParams {
    fn default() -> Self {
        Self {
            k_a_per_s: 1.84e-9,
            k_b_per_s: 6.13e-10,
            activation_a_j_per_mol: 50_000.0,
            activation_b_j_per_mol: 50_000.0,
            alpha: 30.0,
        }
    }
}

/// Degradation-model parameters (docs/model.md §3); every one can be overridden.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
// Field-level defaults, for the reason given at `Vehicle`: `cycle` and `calendar`
// carry their defaults in their own fields.
#[serde(deny_unknown_fields)]
pub struct DegradationParams {
    /// The model that judges and optimises the plan (docs/model.md §3.4): `paper` (the
    /// default: the `cycle` and `calendar` parameters below) or a fitted cell, which
    /// ignores them. Every result reports the life under each model (`life_by_model`).
    #[serde(default)]
    pub model: CellModel,
    /// Cycling model.
    #[serde(default)]
    #[serde(deserialize_with = "map_only::object")]
    pub cycle: CycleParams,
    /// Calendar model.
    #[serde(default)]
    #[serde(deserialize_with = "map_only::object")]
    pub calendar: CalendarParams,
    /// End of life as total capacity fade, a fraction of C_nom in (0, 1]. Default 0.2.
    #[schema(exclusive_minimum = 0.0, maximum = 1.0, default = end_of_life_fade_default)]
    #[serde(default = "end_of_life_fade_default")]
    pub end_of_life_fade: f64,
}

pub(crate) fn end_of_life_fade_default() -> f64 {
    DegradationParams::default().end_of_life_fade
}

impl Default for DegradationParams {
    fn default() -> Self {
        Self {
            model: CellModel::Paper,
            cycle: CycleParams::default(),
            calendar: CalendarParams::default(),
            end_of_life_fade: 0.2,
        }
    }
}

/// A batch of task groups and the robot's battery facts, to be planned.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanRequest {
    /// Free text for people, stored with the plan. Default none.
    #[serde(default)]
    #[schema(max_length = 200)]
    pub label: Option<String>,
    /// Decision mode. Default `paper`.
    #[serde(default)]
    pub decisions: DecisionMode,
    /// The robot and its battery.
    #[serde(default)]
    #[serde(deserialize_with = "map_only::object")]
    pub vehicle: Vehicle,
    /// The task groups in release order, 1 to 10 000 of them. Required.
    #[schema(min_items = 1, max_items = 10000)]
    #[serde(deserialize_with = "map_only::objects")]
    pub task_groups: Vec<TaskGroup>,
    /// Objective settings.
    #[serde(default)]
    #[serde(deserialize_with = "map_only::object")]
    pub objective: ObjectiveSettings,
    /// The rule-based baseline.
    #[serde(default)]
    #[serde(deserialize_with = "map_only::object")]
    pub baseline: BaselineSettings,
    /// Rectangle-method grid.
    #[serde(default)]
    #[serde(deserialize_with = "map_only::object")]
    pub linearization: Linearization,
    /// Solver limits.
    #[serde(default)]
    #[serde(deserialize_with = "map_only::object")]
    pub solver: SolverSettings,
    /// Degradation-model parameters.
    #[serde(default)]
    #[serde(deserialize_with = "map_only::object")]
    pub degradation: DegradationParams,
    /// Where to send the plan's final event (a signed webhook, docs/api.md "Webhooks").
    /// Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub notify: Option<NotifySettings>,
    /// A registered robot (`/robots/{id}`) in place of `vehicle` (docs/service.md#robots): when the
    /// request is accepted its registered vehicle, with `initial_soc` and
    /// `capacity_fade_ah` from its live state, becomes `vehicle`, and its own
    /// degradation (if it has one) `degradation`. A robot that is not registered, or
    /// not usable, is a 422 at `robot` naming the rule it fails. Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(min_length = 1, max_length = 64)]
    pub robot: Option<String>,
    /// Where the live values came from, written by the service when it reads `robot`'s
    /// live state, so that the plan can be reproduced from the stored request.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[serde(deserialize_with = "map_only::optional_object")]
    pub live_source: Option<LiveSource>,
}

/// The live state a request's robot was planned from (docs/service.md#robots), as the service read
/// it when it accepted the request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LiveSource {
    /// The state's header `timestamp` (the robot's clock).
    pub observed_at: chrono::DateTime<chrono::Utc>,
    /// When the service received the state.
    pub received_at: chrono::DateTime<chrono::Utc>,
    /// The SOC it reported (`batteryCharge / 100`): the plan's `initial_soc`.
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub soc: f64,
    /// The state of health it reported (`batteryHealth`, %), when it did: the plan's
    /// `capacity_fade_ah` is (1 − it/100) · `capacity_ah`.
    #[schema(minimum = 0.0, maximum = 100.0)]
    pub state_of_health_pct: Option<f64>,
}

/// The webhook target of a plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NotifySettings {
    /// An https URL (or http, for a target allowed as `http://host:port`) whose host
    /// `--webhook-allow-hosts` allows and a webhook secret applies to.
    #[schema(max_length = 2048)]
    pub url: String,
}

/// Struct-valued fields read from JSON objects only. serde's derived `Deserialize` also
/// reads a struct from an array of its fields in order (`"solver": [10, 0.0001]`), which
/// the schema, and so every client, says is not a request.
pub(crate) mod map_only {
    use serde::de::{value::MapAccessDeserializer, MapAccess, Visitor};
    use serde::{Deserialize, Deserializer};
    use std::fmt;
    use std::marker::PhantomData;

    /// A `T` that only a JSON object deserializes into.
    pub(crate) struct Object<T>(pub(crate) T);

    impl<'de, T: Deserialize<'de>> Deserialize<'de> for Object<T> {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            struct ObjectVisitor<T>(PhantomData<T>);
            impl<'de, T: Deserialize<'de>> Visitor<'de> for ObjectVisitor<T> {
                type Value = T;
                fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                    f.write_str("an object")
                }
                fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<T, A::Error> {
                    T::deserialize(MapAccessDeserializer::new(map))
                }
            }
            d.deserialize_map(ObjectVisitor(PhantomData)).map(Object)
        }
    }

    /// A field that must be a JSON object.
    pub(crate) fn object<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
        d: D,
    ) -> Result<T, D::Error> {
        Object::deserialize(d).map(|o| o.0)
    }

    /// An optional field that must be a JSON object when given (null is none).
    pub(crate) fn optional_object<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
        d: D,
    ) -> Result<Option<T>, D::Error> {
        Option::<Object<T>>::deserialize(d).map(|o| o.map(|o| o.0))
    }

    /// A field that must be an array of JSON objects.
    pub(crate) fn objects<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
        d: D,
    ) -> Result<Vec<T>, D::Error> {
        Vec::<Object<T>>::deserialize(d).map(|v| v.into_iter().map(|o| o.0).collect())
    }
}
