//! A registered robot (docs/service.md#robots): what it is (its VDA 5050 identity,
//! the battery facts VDA 5050 does not carry, its own degradation model), what it last
//! said (its live state, connection and factsheet), and the one rule of whether it is
//! usable now ([`why_not`]), which the robots' routes and the live requests both apply.
//! No I/O: the store keeps these, the HTTP layer shows them.

use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::types::{map_only, vehicle_default, DegradationParams, Range, Vehicle};
use super::validate::{Checker, FieldError};
use crate::vda5050::{ChargingActions, ConnectionState, RobotKey, StateReading};

/// Longest `manufacturer` or `serial_number`, in characters.
pub const MAX_IDENTITY_CHARS: usize = 128;

/// The body of `PUT /robots/{id}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RobotRegistration {
    /// The robot's VDA 5050 identity, unique among the robots. Required.
    #[serde(deserialize_with = "map_only::object")]
    pub vda5050: Vda5050Identity,
    /// The robot and its battery: every field and default of a plan's `vehicle` except
    /// `initial_soc` (always the live SOC). `capacity_fade_ah` is used only while the
    /// robot reports no `batteryHealth`.
    #[serde(default)]
    #[serde(deserialize_with = "map_only::object")]
    pub vehicle: RobotVehicle,
    /// The robot's own degradation model and parameters, any `degradation` a fleet
    /// robot takes. Default none: the request's (or the fleet's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[serde(deserialize_with = "map_only::optional_object")]
    pub degradation: Option<DegradationParams>,
}

/// A robot's VDA 5050 identity: the `manufacturer` and `serialNumber` levels of its
/// topics (`NAME/v2/{manufacturer}/{serial_number}/state`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Vda5050Identity {
    /// VDA 5050's `manufacturer`: 1 to 128 characters, no `/`, `+` or `#` (an MQTT
    /// topic level). Required.
    #[schema(min_length = 1, max_length = 128, pattern = "^[^/+#]+$")]
    pub manufacturer: String,
    /// VDA 5050's `serialNumber`: 1 to 128 characters, no `/`, `+` or `#`. Required.
    #[schema(min_length = 1, max_length = 128, pattern = "^[^/+#]+$")]
    pub serial_number: String,
}

impl Vda5050Identity {
    /// The key the listener's reports carry.
    pub fn key(&self) -> RobotKey {
        RobotKey {
            manufacturer: self.manufacturer.clone(),
            serial_number: self.serial_number.clone(),
        }
    }
}

/// A registered robot's vehicle: a plan's [`Vehicle`] without `initial_soc`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RobotVehicle {
    /// Nominal capacity C_nom in Ah. Default 100.
    #[schema(exclusive_minimum = 0.0, default = vehicle_default::capacity_ah)]
    #[serde(default = "vehicle_default::capacity_ah")]
    pub capacity_ah: f64,
    /// Nominal pack voltage V_nom in V. Default 48.
    #[schema(exclusive_minimum = 0.0, default = vehicle_default::nominal_voltage_v)]
    #[serde(default = "vehicle_default::nominal_voltage_v")]
    pub nominal_voltage_v: f64,
    /// Energy use e in kWh per km driven. Default 0.1.
    #[schema(exclusive_minimum = 0.0, default = vehicle_default::energy_kwh_per_km)]
    #[serde(default = "vehicle_default::energy_kwh_per_km")]
    pub energy_kwh_per_km: f64,
    /// Allowed driving speed [v^L, v^U] in m/s. Default none: the factsheet's
    /// `physicalParameters.speedMin/speedMax` when it gives them, else [0.5, 2.0].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[serde(deserialize_with = "map_only::optional_object")]
    pub speed_mps: Option<Range>,
    /// Allowed charging C-rate [c^L, c^U] in 1/h. Default [0.5, 2.0].
    #[serde(default = "vehicle_default::c_rate")]
    #[serde(deserialize_with = "map_only::object")]
    pub c_rate: Range,
    /// Reserve S_min (fraction). Default 0.2.
    #[schema(minimum = 0.0, maximum = 1.0, default = vehicle_default::reserve_soc)]
    #[serde(default = "vehicle_default::reserve_soc")]
    pub reserve_soc: f64,
    /// S_max (fraction). Default 1.0.
    #[schema(minimum = 0.0, maximum = 1.0, default = vehicle_default::max_soc)]
    #[serde(default = "vehicle_default::max_soc")]
    pub max_soc: f64,
    /// S_end: lowest SOC (fraction) at the end of a plan. Default: the live SOC.
    #[schema(minimum = 0.0, maximum = 1.0)]
    #[serde(default)]
    pub final_soc: Option<f64>,
    /// Q_0: capacity already lost in Ah, used only while the robot reports no
    /// `batteryHealth` (else (1 − batteryHealth/100) · capacity_ah). Default 0.
    #[schema(minimum = 0.0, default = vehicle_default::capacity_fade_ah)]
    #[serde(default = "vehicle_default::capacity_fade_ah")]
    pub capacity_fade_ah: f64,
    /// Battery temperature in °C (VDA 5050 carries none). Default 25.
    #[schema(minimum = -40.0, maximum = 80.0, default = vehicle_default::temperature_c)]
    #[serde(default = "vehicle_default::temperature_c")]
    pub temperature_c: f64,
}

impl Default for RobotVehicle {
    fn default() -> Self {
        let v = Vehicle::default();
        Self {
            capacity_ah: v.capacity_ah,
            nominal_voltage_v: v.nominal_voltage_v,
            energy_kwh_per_km: v.energy_kwh_per_km,
            speed_mps: None,
            c_rate: v.c_rate,
            reserve_soc: v.reserve_soc,
            max_soc: v.max_soc,
            final_soc: v.final_soc,
            capacity_fade_ah: v.capacity_fade_ah,
            temperature_c: v.temperature_c,
        }
    }
}

impl RobotVehicle {
    /// The plan's vehicle at live SOC `soc`, with `capacity_fade_ah` from the live
    /// state of health when the robot reports one (docs/service.md#vda-5050-listener), and the factsheet's
    /// speeds where the registration gives none.
    pub fn vehicle(
        &self,
        soc: f64,
        state_of_health_pct: Option<f64>,
        factsheet: Option<&Factsheet>,
    ) -> Vehicle {
        let speed = self
            .speed_mps
            .or_else(|| factsheet.and_then(Factsheet::speed_mps))
            .unwrap_or(Vehicle::default().speed_mps);
        Vehicle {
            capacity_ah: self.capacity_ah,
            nominal_voltage_v: self.nominal_voltage_v,
            energy_kwh_per_km: self.energy_kwh_per_km,
            speed_mps: speed,
            c_rate: self.c_rate,
            reserve_soc: self.reserve_soc,
            max_soc: self.max_soc,
            initial_soc: soc,
            final_soc: self.final_soc,
            capacity_fade_ah: self.capacity_fade_ah_at(state_of_health_pct),
            temperature_c: self.temperature_c,
        }
    }

    /// Q_0: (1 − batteryHealth/100) · capacity_ah when reported, else the registered
    /// `capacity_fade_ah`.
    pub fn capacity_fade_ah_at(&self, state_of_health_pct: Option<f64>) -> f64 {
        match state_of_health_pct {
            Some(h) => ((1.0 - h / 100.0) * self.capacity_ah).max(0.0),
            None => self.capacity_fade_ah,
        }
    }

    /// The state of health in percent the robot is judged by: the reported one, else
    /// the one the registered `capacity_fade_ah` gives.
    pub fn health_pct(&self, state_of_health_pct: Option<f64>) -> f64 {
        state_of_health_pct.unwrap_or((1.0 - self.capacity_fade_ah / self.capacity_ah) * 100.0)
    }
}

impl RobotRegistration {
    /// Every rule the registration breaks, each at its field path: an identity that
    /// can be a topic level, and the vehicle and degradation rules of a plan.
    pub fn check(&self) -> Vec<FieldError> {
        let mut c = Checker { errors: Vec::new() };
        for (field, value) in [
            ("vda5050.manufacturer", &self.vda5050.manufacturer),
            ("vda5050.serial_number", &self.vda5050.serial_number),
        ] {
            let n = value.chars().count();
            if n == 0 || n > MAX_IDENTITY_CHARS {
                c.errors.push(FieldError::new(
                    field,
                    format!("must be 1 to {MAX_IDENTITY_CHARS} characters, got {n}"),
                ));
            } else if value.contains(['/', '+', '#']) {
                c.errors.push(FieldError::new(
                    field,
                    "must not contain '/', '+' or '#' (it is an MQTT topic level)",
                ));
            }
        }
        // A valid SOC stands in for the live one, which the check cannot know.
        let v = self
            .vehicle
            .vehicle(self.vehicle.reserve_soc.clamp(0.0, 1.0), None, None);
        c.vehicle_at("vehicle", &v);
        if let Some(f) = self.vehicle.final_soc {
            c.soc_in_band("vehicle", "final_soc", f, &v);
        }
        if let Some(d) = &self.degradation {
            c.degradation_at("degradation", d);
        }
        c.errors
    }

    /// The end of life as a fraction of fade: the robot's degradation's, else
    /// `fallback`'s (the request's or the fleet's).
    pub fn end_of_life_fade(&self, fallback: &DegradationParams) -> f64 {
        self.degradation
            .as_ref()
            .unwrap_or(fallback)
            .end_of_life_fade
    }
}

/// A robot's newest state as stored: what its newest VDA 5050 `state` said, and when the
/// service received it.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveState {
    /// What the state said.
    pub reading: StateReading,
    /// When the service received it (its own clock: staleness is measured on it).
    pub received_at: DateTime<Utc>,
}

/// A robot's connection as stored: VDA 5050's `connectionState`, as sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveConnection {
    /// `connectionState`.
    pub state: ConnectionState,
    /// When the service received it.
    pub received_at: DateTime<Utc>,
}

/// What a robot's factsheet said, as stored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Factsheet {
    /// `physicalParameters.speedMin` in m/s, when above 0.
    pub speed_min_mps: Option<f64>,
    /// `physicalParameters.speedMax` in m/s, with `speedMin`.
    pub speed_max_mps: Option<f64>,
    /// Which charging actions it takes, and with which blocking type.
    pub charging: ChargingActions,
    /// When the service received it.
    pub received_at: DateTime<Utc>,
}

impl Factsheet {
    /// The speed bounds it gives, when it gives both and they make a range.
    pub fn speed_mps(&self) -> Option<Range> {
        match (self.speed_min_mps, self.speed_max_mps) {
            (Some(min), Some(max)) if min > 0.0 && min <= max => Some(Range { min, max }),
            _ => None,
        }
    }
}

/// Why a robot is not usable now: the first of the rules of docs/service.md#robots it fails, in this
/// order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum WhyNot {
    /// No state has been received from it.
    NotSeen,
    /// Its `connectionState` is OFFLINE.
    Offline,
    /// Its `connectionState` is CONNECTIONBROKEN (its last will).
    ConnectionBroken,
    /// Its newest state was received longer ago than `--vda5050-stale-after-s`.
    Stale,
    /// Its `operatingMode` is neither AUTOMATIC nor SEMIAUTOMATIC.
    Mode,
    /// It reports an error of `errorLevel` FATAL.
    FatalError,
    /// Its state of health is at or below (1 − `end_of_life_fade`) · 100.
    EndOfLife,
}

impl WhyNot {
    /// The name in JSON (`not_seen`, …).
    pub fn as_str(self) -> &'static str {
        match self {
            WhyNot::NotSeen => "not_seen",
            WhyNot::Offline => "offline",
            WhyNot::ConnectionBroken => "connection_broken",
            WhyNot::Stale => "stale",
            WhyNot::Mode => "mode",
            WhyNot::FatalError => "fatal_error",
            WhyNot::EndOfLife => "end_of_life",
        }
    }
}

/// What the usable rule reads of a robot.
#[derive(Debug, Clone, Copy)]
pub struct Condition<'a> {
    /// Its newest state, if any.
    pub state: Option<&'a LiveState>,
    /// Its connection, if any was received.
    pub connection: Option<ConnectionState>,
    /// The registered vehicle (for the state of health when none is reported).
    pub vehicle: &'a RobotVehicle,
    /// The end of life its degradation model sets, a fraction of fade.
    pub end_of_life_fade: f64,
}

/// The one usable rule (docs/service.md#robots): `None` when the robot is usable at `now`, else
/// the first rule it fails, in the order not_seen, offline, connection_broken, stale
/// (on `received_at`, more than `stale_after_s` ago), mode, fatal_error, end_of_life. A
/// robot that sent no connection message is not held to one.
pub fn why_not(robot: &Condition<'_>, now: DateTime<Utc>, stale_after_s: f64) -> Option<WhyNot> {
    let Some(state) = robot.state else {
        return Some(WhyNot::NotSeen);
    };
    match robot.connection {
        Some(ConnectionState::Offline) => return Some(WhyNot::Offline),
        Some(ConnectionState::ConnectionBroken) => return Some(WhyNot::ConnectionBroken),
        Some(ConnectionState::Online) | None => {}
    }
    if age_s(state.received_at, now) > stale_after_s {
        return Some(WhyNot::Stale);
    }
    let reading = &state.reading;
    if !matches!(
        reading.operating_mode.as_str(),
        "AUTOMATIC" | "SEMIAUTOMATIC"
    ) {
        return Some(WhyNot::Mode);
    }
    if !reading.fatal_errors.is_empty() {
        return Some(WhyNot::FatalError);
    }
    let health = robot.vehicle.health_pct(reading.state_of_health_pct);
    if health <= (1.0 - robot.end_of_life_fade) * 100.0 {
        return Some(WhyNot::EndOfLife);
    }
    None
}

/// Seconds from `then` to `now` (negative if `then` is ahead of the clock).
pub fn age_s(then: DateTime<Utc>, now: DateTime<Utc>) -> f64 {
    (now - then)
        .num_microseconds()
        .map_or(f64::MAX, |us| us as f64 / 1e6)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(received_at: DateTime<Utc>) -> LiveState {
        LiveState {
            reading: StateReading {
                header_id: 1,
                observed_at: received_at,
                soc: 0.6,
                state_of_health_pct: Some(95.0),
                charging: false,
                driving: false,
                operating_mode: "AUTOMATIC".into(),
                fatal_errors: vec![],
            },
            received_at,
        }
    }

    /// `state` with its reading changed by `change`.
    fn changed(state: &LiveState, change: impl FnOnce(&mut StateReading)) -> LiveState {
        let mut changed = state.clone();
        change(&mut changed.reading);
        changed
    }

    /// Each rule fails on its own, and an earlier rule wins over a later one.
    #[test]
    fn the_rules_apply_in_order() {
        let now = Utc::now();
        let vehicle = RobotVehicle::default();
        let fresh = state(now);
        fn condition<'a>(
            state: Option<&'a LiveState>,
            connection: Option<ConnectionState>,
            vehicle: &'a RobotVehicle,
        ) -> Condition<'a> {
            Condition {
                state,
                connection,
                vehicle,
                end_of_life_fade: 0.2,
            }
        }
        let at = |state, connection| condition(state, connection, &vehicle);
        assert_eq!(why_not(&at(Some(&fresh), None), now, 90.0), None);
        let online = Some(ConnectionState::Online);
        assert_eq!(why_not(&at(Some(&fresh), online), now, 90.0), None);
        assert_eq!(why_not(&at(None, online), now, 90.0), Some(WhyNot::NotSeen));
        let broken = Some(ConnectionState::ConnectionBroken);
        assert_eq!(
            why_not(&at(Some(&fresh), broken), now, 90.0),
            Some(WhyNot::ConnectionBroken)
        );
        let old = state(now - chrono::Duration::seconds(91));
        assert_eq!(
            why_not(&at(Some(&old), online), now, 90.0),
            Some(WhyNot::Stale)
        );
        let offline = Some(ConnectionState::Offline);
        assert_eq!(
            why_not(&at(Some(&old), offline), now, 90.0),
            Some(WhyNot::Offline)
        );
        let manual = changed(&fresh, |r| {
            r.operating_mode = "MANUAL".into();
            r.fatal_errors = vec!["x".into()];
        });
        assert_eq!(
            why_not(&at(Some(&manual), online), now, 90.0),
            Some(WhyNot::Mode)
        );
        let fatal = changed(&manual, |r| {
            r.operating_mode = "SEMIAUTOMATIC".into();
            r.state_of_health_pct = Some(10.0);
        });
        assert_eq!(
            why_not(&at(Some(&fatal), online), now, 90.0),
            Some(WhyNot::FatalError)
        );
        // 80 % is (1 − 0.2) · 100 exactly: at the end of life.
        let worn = changed(&fresh, |r| r.state_of_health_pct = Some(80.0));
        assert_eq!(
            why_not(&at(Some(&worn), online), now, 90.0),
            Some(WhyNot::EndOfLife)
        );
        let worn_unreported = changed(&fresh, |r| r.state_of_health_pct = None);
        let faded = RobotVehicle {
            capacity_fade_ah: 20.0,
            ..RobotVehicle::default()
        };
        let c = Condition {
            vehicle: &faded,
            ..at(Some(&worn_unreported), online)
        };
        assert_eq!(why_not(&c, now, 90.0), Some(WhyNot::EndOfLife));
    }

    /// Q_0 comes from batteryHealth when reported: 96 % of 100 Ah is 4 Ah lost.
    #[test]
    fn fade_comes_from_the_reported_health() {
        let v = RobotVehicle {
            capacity_fade_ah: 7.0,
            ..RobotVehicle::default()
        };
        assert!((v.capacity_fade_ah_at(Some(96.0)) - 4.0).abs() < 1e-12);
        assert_eq!(v.capacity_fade_ah_at(None), 7.0);
        let built = v.vehicle(0.62, Some(96.0), None);
        assert_eq!(built.initial_soc, 0.62);
        assert_eq!(built.speed_mps, Vehicle::default().speed_mps);
    }
}
