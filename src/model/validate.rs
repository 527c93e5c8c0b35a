//! Parsing and validation of a plan request (docs/model.md §7).
//!
//! Validation returns *all* violations at once, each with the field path a
//! client can point at (`task_groups[2].distance_m`).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::types::{map_only, DecisionMode, DegradationParams, PlanRequest, Range, Vehicle};

/// Most task groups one request may hold (docs/model.md §7).
pub const MAX_TASK_GROUPS: usize = 10_000;
/// Most intervals per axis of the rectangle grid (docs/model.md §7).
pub const MAX_INTERVALS: u32 = 16;
/// Longest solver time limit a request may ask for, in s (docs/model.md §7).
pub const MAX_TIME_LIMIT_S: f64 = 600.0;
/// Most task groups × rectangle cells (soc_intervals × time_intervals) of a per-group
/// request: 10 000 groups at `idle_only`'s default 2 × 4 grid, whose model peaks at
/// 660 MB; 1000 groups at 16 × 16 took 990 MB.
pub const MAX_GROUP_CELLS: u64 = 80_000;
/// Longest label, in characters.
pub const MAX_LABEL_CHARS: usize = 200;

/// One violated rule, with the path of the field that breaks it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct FieldError {
    /// Path of the offending field, e.g. `task_groups[2].distance_m`.
    pub field: String,
    /// What is wrong and what is allowed.
    pub message: String,
}

impl FieldError {
    pub(crate) fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            message: message.into(),
        }
    }
}

/// Why a request body could not be turned into a [`PlanRequest`].
#[derive(Debug, Clone, PartialEq)]
pub enum ParseError {
    /// The body is not JSON at all (HTTP 400).
    Syntax(String),
    /// The body is JSON but does not fit the schema: unknown field, wrong type,
    /// missing field (HTTP 422).
    Invalid(Vec<FieldError>),
}

/// Parses a JSON body into a request, with the field path of a schema error.
pub fn parse_request(body: &[u8]) -> Result<PlanRequest, ParseError> {
    parse_body(body)
}

/// Parses a JSON object body into any request type (a plan's or a fleet's), with the
/// field path of a schema error.
pub fn parse_body<T: serde::de::DeserializeOwned>(body: &[u8]) -> Result<T, ParseError> {
    let mut de = serde_json::Deserializer::from_slice(body);
    let parsed: Result<T, _> =
        serde_path_to_error::deserialize(&mut de).map(|o: map_only::Object<T>| o.0);
    let req = match parsed {
        Ok(r) => r,
        Err(err) => {
            let path = err.path().to_string();
            let inner = err.into_inner();
            // A schema error can surface before the parser reaches broken syntax
            // further on; a body that is not JSON at all is a syntax error.
            if let Err(syntax) = serde_json::from_slice::<serde::de::IgnoredAny>(body) {
                return Err(ParseError::Syntax(syntax.to_string()));
            }
            return match inner.classify() {
                serde_json::error::Category::Data => {
                    let field = if path == "." { String::new() } else { path };
                    Err(ParseError::Invalid(vec![FieldError::new(
                        field,
                        strip_position(&inner.to_string()),
                    )]))
                }
                _ => Err(ParseError::Syntax(inner.to_string())),
            };
        }
    };
    de.end().map_err(|e| ParseError::Syntax(e.to_string()))?;
    Ok(req)
}

/// serde_json appends " at line L column C" to data errors; the field path says more.
fn strip_position(msg: &str) -> String {
    match msg.rfind(" at line ") {
        Some(i) => msg.get(..i).unwrap_or(msg).to_string(),
        None => msg.to_string(),
    }
}

/// Energy per metre in SOC: k_v = e / (C_nom · V_nom), with e in kWh/km = Wh/m (docs/model.md §1).
pub fn soc_per_metre(req: &PlanRequest) -> f64 {
    soc_per_metre_of(&req.vehicle)
}

/// [`soc_per_metre`] of a vehicle (a fleet's robot).
pub fn soc_per_metre_of(v: &Vehicle) -> f64 {
    v.energy_kwh_per_km / (v.capacity_ah * v.nominal_voltage_v)
}

/// Whether a vehicle can drive `distance_m` on one charge: ΔS = k_v·d ≤ S_max − S_min,
/// decided as S_min + ΔS ≤ S_max with ΔS as the engines compute it (k_v·d in f64), so
/// that the SOC a group must start from, S_min + ΔS, is one the battery may hold: the
/// lower bound the MILP puts on the SOC before the group, and the level the fleet's
/// lean plans and comparisons charge to, never pass S_max. The one rule of plans'
/// validation, fleets' validation and the fleet engine's `allowed` (docs/model.md §7,
/// docs/fleet.md §1): a request that validates is one the engines can plan.
pub fn drivable_on_one_charge(v: &Vehicle, distance_m: f64) -> bool {
    v.reserve_soc + soc_per_metre_of(v) * distance_m <= v.max_soc
}

/// The longest distance [`drivable_on_one_charge`] allows, in m: (S_max − S_min)/k_v
/// moved by the few ulps its rounding needs (38 399.999 999 999 99 m for the default
/// vehicle, whose 38 400 m need ΔS = 0.800 000 000 000 000 2 > 0.8). 0 where the
/// vehicle's fields leave no finite reach.
pub fn reach_m(v: &Vehicle) -> f64 {
    let mut d = (v.max_soc - v.reserve_soc) / soc_per_metre_of(v);
    if !(d.is_finite() && d > 0.0) {
        return 0.0;
    }
    // Rounding moves the answer by a few ulps at most; the loops are bounded anyway.
    for _ in 0..64 {
        if drivable_on_one_charge(v, d) {
            break;
        }
        d = d.next_down();
    }
    for _ in 0..64 {
        if !drivable_on_one_charge(v, d.next_up()) {
            break;
        }
        d = d.next_up();
    }
    d
}

/// S_end: `final_soc`, by default `initial_soc` (docs/model.md §1); the one default of
/// plans' and fleets' validation and of the fleet engine.
pub fn final_soc_of(v: &Vehicle) -> f64 {
    v.final_soc.unwrap_or(v.initial_soc)
}

/// Collects every violated rule of a request (shared with the fleet request's checks).
pub(crate) struct Checker {
    pub(crate) errors: Vec<FieldError>,
}

impl Checker {
    pub(crate) fn finite(&mut self, field: &str, v: f64) -> bool {
        if v.is_finite() {
            true
        } else {
            self.errors
                .push(FieldError::new(field, "must be a finite number"));
            false
        }
    }

    pub(crate) fn positive(&mut self, field: &str, v: f64) {
        if self.finite(field, v) && v <= 0.0 {
            self.errors
                .push(FieldError::new(field, format!("must be > 0, got {v}")));
        }
    }

    pub(crate) fn non_negative(&mut self, field: &str, v: f64) {
        if self.finite(field, v) && v < 0.0 {
            self.errors
                .push(FieldError::new(field, format!("must be ≥ 0, got {v}")));
        }
    }

    pub(crate) fn within(&mut self, field: &str, v: f64, lo: f64, hi: f64) {
        if self.finite(field, v) && !(lo..=hi).contains(&v) {
            self.errors.push(FieldError::new(
                field,
                format!("must be in [{lo}, {hi}], got {v}"),
            ));
        }
    }

    fn any(&mut self, field: &str, v: f64) {
        self.finite(field, v);
    }

    fn positive_range(&mut self, field: &str, r: Range) {
        self.positive(&format!("{field}.min"), r.min);
        self.positive(&format!("{field}.max"), r.max);
        if r.min.is_finite() && r.max.is_finite() && r.min > r.max {
            self.errors.push(FieldError::new(
                field,
                format!("min {} is greater than max {}", r.min, r.max),
            ));
        }
    }
}

/// One checker per section of the request, in the order the errors are reported.
impl Checker {
    /// The label: at most `MAX_LABEL_CHARS` characters.
    pub(crate) fn label(&mut self, r: &PlanRequest) {
        if let Some(label) = &r.label {
            if label.chars().count() > MAX_LABEL_CHARS {
                self.errors.push(FieldError::new(
                    "label",
                    format!("must be at most {MAX_LABEL_CHARS} characters"),
                ));
            }
        }
    }

    /// The vehicle: positive sizes and ranges, SOCs in [0, 1], the reserve below the
    /// top, the fade below the capacity, a temperature the models cover.
    fn vehicle(&mut self, r: &PlanRequest) {
        self.vehicle_at("vehicle", &r.vehicle);
    }

    /// [`Self::vehicle`] for a vehicle at `at` (`robots[2].vehicle` in a fleet).
    pub(crate) fn vehicle_at(&mut self, at: &str, v: &Vehicle) {
        self.positive(&format!("{at}.capacity_ah"), v.capacity_ah);
        self.positive(&format!("{at}.nominal_voltage_v"), v.nominal_voltage_v);
        self.positive(&format!("{at}.energy_kwh_per_km"), v.energy_kwh_per_km);
        self.positive_range(&format!("{at}.speed_mps"), v.speed_mps);
        self.positive_range(&format!("{at}.c_rate"), v.c_rate);
        self.within(&format!("{at}.reserve_soc"), v.reserve_soc, 0.0, 1.0);
        self.within(&format!("{at}.max_soc"), v.max_soc, 0.0, 1.0);
        self.within(&format!("{at}.initial_soc"), v.initial_soc, 0.0, 1.0);
        if let Some(f) = v.final_soc {
            self.within(&format!("{at}.final_soc"), f, 0.0, 1.0);
        }
        if v.reserve_soc.is_finite() && v.max_soc.is_finite() && v.reserve_soc >= v.max_soc {
            self.errors.push(FieldError::new(
                format!("{at}.reserve_soc"),
                format!(
                    "reserve_soc {} must be below max_soc {}",
                    v.reserve_soc, v.max_soc
                ),
            ));
        }
        self.non_negative(&format!("{at}.capacity_fade_ah"), v.capacity_fade_ah);
        if v.capacity_fade_ah.is_finite()
            && v.capacity_ah.is_finite()
            && v.capacity_fade_ah >= v.capacity_ah
        {
            self.errors.push(FieldError::new(
                format!("{at}.capacity_fade_ah"),
                "must be below capacity_ah",
            ));
        }
        self.within(&format!("{at}.temperature_c"), v.temperature_c, -40.0, 80.0);
    }

    /// An SOC of the vehicle at `at` (`name` is `initial_soc` or `final_soc`) that
    /// must lie in [S_min, S_max]: plans check S_end so, fleets S_0,k and S_end,k.
    pub(crate) fn soc_in_band(&mut self, at: &str, name: &str, s: f64, v: &Vehicle) {
        if s.is_finite() && !(v.reserve_soc..=v.max_soc).contains(&s) {
            self.errors.push(FieldError::new(
                format!("{at}.{name}"),
                format!(
                    "{name} {s} must be in [reserve_soc, max_soc] = [{}, {}]",
                    v.reserve_soc, v.max_soc
                ),
            ));
        }
    }

    /// The objective, baseline, linearization and solver settings.
    fn settings(&mut self, r: &PlanRequest) {
        self.non_negative(
            "objective.delay_weight_ah_per_h",
            r.objective.delay_weight_ah_per_h,
        );
        self.within("baseline.target_soc", r.baseline.target_soc, 0.0, 1.0);
        for (name, count) in [
            ("linearization.soc_intervals", r.linearization.soc_intervals),
            (
                "linearization.time_intervals",
                r.linearization.time_intervals,
            ),
        ] {
            let Some(n) = count else { continue };
            if !(1..=MAX_INTERVALS).contains(&n) {
                self.errors.push(FieldError::new(
                    name,
                    format!("must be in [1, {MAX_INTERVALS}], got {n}"),
                ));
            }
        }
        let tl = r.solver.time_limit_s;
        if self.finite("solver.time_limit_s", tl) && !(tl > 0.0 && tl <= MAX_TIME_LIMIT_S) {
            self.errors.push(FieldError::new(
                "solver.time_limit_s",
                format!("must be in (0, {MAX_TIME_LIMIT_S}], got {tl}"),
            ));
        }
        let gap = r.solver.mip_rel_gap;
        if self.finite("solver.mip_rel_gap", gap) && !(0.0..1.0).contains(&gap) {
            self.errors.push(FieldError::new(
                "solver.mip_rel_gap",
                format!("must be in [0, 1), got {gap}"),
            ));
        }
    }

    /// The degradation parameters: finite, and non-negative where a sign would make
    /// the model wrong.
    fn degradation(&mut self, r: &PlanRequest) {
        self.degradation_of(&r.degradation);
        self.life_left("vehicle", &r.vehicle, r.degradation.end_of_life_fade);
    }

    /// A battery at or past its end of life (`capacity_fade_ah` ≥ `end_of_life_fade` ·
    /// `capacity_ah`) has no life left to plan (docs/model.md §3.5): an error at
    /// `{at}.capacity_fade_ah`.
    pub(crate) fn life_left(&mut self, at: &str, v: &Vehicle, end_of_life_fade: f64) {
        let eol_ah = end_of_life_fade * v.capacity_ah;
        let (fade, finite) = (v.capacity_fade_ah, eol_ah.is_finite());
        if finite && fade.is_finite() && fade >= eol_ah && fade < v.capacity_ah {
            self.errors.push(FieldError::new(
                format!("{at}.capacity_fade_ah"),
                format!(
                    "{fade} Ah is at or past the end of life ({eol_ah} Ah: \
                     degradation.end_of_life_fade {end_of_life_fade} of capacity_ah {}): \
                     the battery has no life left to plan",
                    v.capacity_ah
                ),
            ));
        }
    }

    /// [`Self::degradation`] of a parameter set (a fleet's, shared by its robots).
    pub(crate) fn degradation_of(&mut self, d: &DegradationParams) {
        self.degradation_at("degradation", d);
    }

    /// [`Self::degradation_of`] with the errors' paths under `at` (`robots[k].degradation`
    /// for a fleet robot's own).
    pub(crate) fn degradation_at(&mut self, at: &str, d: &DegradationParams) {
        for (name, x) in [
            (format!("{at}.cycle.k1"), d.cycle.k1),
            (format!("{at}.cycle.k2"), d.cycle.k2),
            (format!("{at}.cycle.k3"), d.cycle.k3),
            (format!("{at}.cycle.k4"), d.cycle.k4),
        ] {
            self.any(&name, x);
        }
        self.non_negative(
            &format!("{at}.cycle.activation_j_per_mol"),
            d.cycle.activation_j_per_mol,
        );
        // A negative C-rate stress would make fast charging gentler, and the
        // charge term non-convex (docs/model.md §4, perspective cuts).
        self.non_negative(
            &format!("{at}.cycle.c_rate_j_per_mol"),
            d.cycle.c_rate_j_per_mol,
        );
        self.non_negative(&format!("{at}.calendar.k_a_per_s"), d.calendar.k_a_per_s);
        self.non_negative(&format!("{at}.calendar.k_b_per_s"), d.calendar.k_b_per_s);
        self.non_negative(
            &format!("{at}.calendar.activation_a_j_per_mol"),
            d.calendar.activation_a_j_per_mol,
        );
        self.non_negative(
            &format!("{at}.calendar.activation_b_j_per_mol"),
            d.calendar.activation_b_j_per_mol,
        );
        self.within(
            &format!("{at}.calendar.alpha"),
            d.calendar.alpha,
            0.0,
            1000.0,
        );
        let eol = d.end_of_life_fade;
        if self.finite(&format!("{at}.end_of_life_fade"), eol) && !(eol > 0.0 && eol <= 1.0) {
            self.errors.push(FieldError::new(
                format!("{at}.end_of_life_fade"),
                format!("must be in (0, 1], got {eol}"),
            ));
        }
    }

    /// The task groups: how many, the per-group model's size, unique ids, positive
    /// distances and windows, each group possible on one charge, and (per group) a
    /// first group and a final SOC the vehicle can reach.
    fn groups(&mut self, r: &PlanRequest) {
        let v = &r.vehicle;
        let n = r.task_groups.len();
        if n == 0 || n > MAX_TASK_GROUPS {
            self.errors.push(FieldError::new(
                "task_groups",
                format!("must hold 1 to {MAX_TASK_GROUPS} task groups, got {n}"),
            ));
        }
        // Per-group models grow with groups × grid cells, about 4 kB per group·cell
        // (docs/model.md §10, "Time limit"); the cap bounds a worker's memory near 1 GB.
        // Paper mode fixes S̄, has no products, and needs no cap.
        let (ns, nt) = r
            .linearization
            .grid(r.objective.calendar_aging, r.objective.charge_timing);
        let size = n as u64 * u64::from(ns) * u64::from(nt);
        if r.decisions == DecisionMode::PerGroup && self.errors.is_empty() && size > MAX_GROUP_CELLS
        {
            self.errors.push(FieldError::new(
                "linearization",
                format!(
                    "per-group mode: task groups × soc_intervals × time_intervals = {n} × {ns} × {nt} = {size} is over the limit of {MAX_GROUP_CELLS}; use fewer intervals or split the batch"
                ),
            ));
        }
        let k_v = soc_per_metre(r);
        let physics_ok = self.errors.is_empty();
        let mut seen = std::collections::HashSet::new();
        for (i, g) in r.task_groups.iter().enumerate() {
            if let Some(id) = &g.id {
                if id.is_empty() || id.chars().count() > 64 {
                    self.errors.push(FieldError::new(
                        format!("task_groups[{i}].id"),
                        "must be 1 to 64 characters",
                    ));
                } else if !seen.insert(id.clone()) {
                    self.errors.push(FieldError::new(
                        format!("task_groups[{i}].id"),
                        format!("id {id:?} is used by an earlier group; ids must be unique"),
                    ));
                }
            }
            self.positive(&format!("task_groups[{i}].distance_m"), g.distance_m);
            self.positive(&format!("task_groups[{i}].window_s"), g.window_s);
            if physics_ok
                && g.distance_m.is_finite()
                && g.distance_m > 0.0
                && !drivable_on_one_charge(v, g.distance_m)
            {
                let name = g.id.clone().unwrap_or_else(|| format!("g{}", i + 1));
                let ds = k_v * g.distance_m;
                self.errors.push(FieldError::new(
                    format!("task_groups[{i}].distance_m"),
                    format!(
                        "group {name} needs ΔS = {ds:.4} of SOC, more than max_soc − reserve_soc = {:.4} allows (reserve_soc + ΔS = {} is above max_soc {}): it cannot be done on one charge; the vehicle drives at most {} m on one charge",
                        v.max_soc - v.reserve_soc,
                        v.reserve_soc + ds,
                        v.max_soc,
                        reach_m(v)
                    ),
                ));
            }
        }
        if physics_ok && r.decisions == DecisionMode::PerGroup {
            if let Some(g) = r.task_groups.first() {
                let left = v.initial_soc - k_v * g.distance_m;
                if g.distance_m.is_finite() && left < v.reserve_soc {
                    self.errors.push(FieldError::new(
                        "vehicle.initial_soc",
                        format!(
                            "initial_soc {} minus the first group's ΔS {:.4} leaves {left:.4}, below reserve_soc {}",
                            v.initial_soc,
                            k_v * g.distance_m,
                            v.reserve_soc
                        ),
                    ));
                }
            }
            self.soc_in_band("vehicle", "final_soc", final_soc_of(v), v);
        }
    }
}

impl PlanRequest {
    /// Validates the request (docs/model.md §7) and returns it with every default
    /// filled in: group ids `g1`, `g2`, …, `final_soc` = `initial_soc` and the
    /// rectangle grid of the calendar form (`Linearization::grid`).
    /// On failure, every violation is returned at once.
    pub fn normalized(mut self) -> Result<PlanRequest, Vec<FieldError>> {
        let mut c = Checker { errors: Vec::new() };
        c.label(&self);
        c.vehicle(&self);
        c.settings(&self);
        c.degradation(&self);
        c.groups(&self);
        if self.robot.is_some() && self.live_source.is_none() {
            c.errors.push(FieldError::new(
                "robot",
                "a live robot is read when the service accepts the request (POST /plans); \
                 here give `vehicle` instead",
            ));
        }
        if !c.errors.is_empty() {
            return Err(c.errors);
        }
        self.vehicle.final_soc = Some(final_soc_of(&self.vehicle));
        let (ns, nt) = self
            .linearization
            .grid(self.objective.calendar_aging, self.objective.charge_timing);
        self.linearization.soc_intervals = Some(ns);
        self.linearization.time_intervals = Some(nt);
        for (i, g) in self.task_groups.iter_mut().enumerate() {
            if g.id.is_none() {
                g.id = Some(format!("g{}", i + 1));
            }
        }
        Ok(self)
    }
}
