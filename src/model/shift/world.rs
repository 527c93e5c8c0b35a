//! The shift simulator's world (docs/fleet.md §9): a fleet request whose groups become known
//! over time, and the energy each (group, robot) pair really takes.
//!
//! The energy factors are drawn once from the seed, so that every policy meets the same
//! world and a run can be repeated: a SplitMix64 stream (Steele, Lea and Flood, 2014:
//! state += 0x9E3779B97F4A7C15; z = (z ^ z>>30)·0xBF58476D1CE4E5B9; z = (z ^
//! z>>27)·0x94D049BB133111EB; z ^ z>>31) seeded with the seed, two uniforms in (0, 1)
//! from the top 53 bits of two draws, one standard normal by Box–Muller (√(−2 ln u₁)·cos
//! 2πu₂), in the order group 0 robot 0, group 0 robot 1, …; the factor is 1 + σ·z with
//! σ·z clipped to ±3σ.

use serde_json::Value;

use super::ReplanSettings;
use crate::model::fleet::FleetRequest;
use crate::model::validate::{parse_body, ParseError};

/// A shift to simulate: a fleet request, when the WMS learns of each group, and how far
/// the energy of a drive strays from the model.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// The fleet request, normalised, with every group of the shift (the plan's time is
    /// the shift's: 0 is its start).
    pub request: FleetRequest,
    /// When each group (by index) becomes known, in s: its `known_at_s`, default its
    /// release.
    pub known_at_s: Vec<f64>,
    /// σ of the energy factors (`noise.energy_sigma`; 0 without `noise`).
    pub energy_sigma: f64,
    /// When the shift is planned again (`replan`, as `POST /shifts` takes it).
    pub replan: ReplanSettings,
}

impl Scenario {
    /// Reads a scenario: a fleet request plus, per group, `known_at_s`, and, at the top
    /// level, `noise: {"energy_sigma": σ}` (σ default 0.1 within `noise`) and `replan`
    /// (the settings of docs/fleet.md §9, their defaults when absent).
    pub fn parse(body: &[u8]) -> Result<Scenario, String> {
        let mut v: Value = serde_json::from_slice(body).map_err(|e| e.to_string())?;
        let obj = v.as_object_mut().ok_or("a scenario is a JSON object")?;
        let sigma = match obj.remove("noise") {
            None => 0.0,
            Some(n) => n
                .get("energy_sigma")
                .map_or(Some(0.1), Value::as_f64)
                .filter(|s| s.is_finite() && (0.0..=1.0).contains(s))
                .ok_or("noise.energy_sigma: a number in [0, 1]")?,
        };
        let replan = match obj.remove("replan") {
            None => ReplanSettings::default(),
            Some(r) => serde_json::from_value(r).map_err(|e| format!("replan: {e}"))?,
        };
        let mut known = Vec::new();
        if let Some(groups) = obj.get_mut("task_groups").and_then(Value::as_array_mut) {
            for (i, g) in groups.iter_mut().enumerate() {
                let k = g.as_object_mut().and_then(|g| g.remove("known_at_s"));
                known.push(match k {
                    None => None,
                    Some(k) => Some(
                        k.as_f64()
                            .filter(|k| k.is_finite())
                            .ok_or(format!("task_groups[{i}].known_at_s: a number"))?,
                    ),
                });
            }
        }
        let request = match parse_body::<FleetRequest>(v.to_string().as_bytes()) {
            Ok(r) => r.normalized().map_err(|errors| {
                let lines: Vec<String> = errors
                    .iter()
                    .map(|e| format!("{}: {}", e.field, e.message))
                    .collect();
                lines.join("; ")
            })?,
            Err(ParseError::Syntax(d)) => return Err(d),
            Err(ParseError::Invalid(errors)) => {
                let lines: Vec<String> = errors
                    .iter()
                    .map(|e| format!("{}: {}", e.field, e.message))
                    .collect();
                return Err(lines.join("; "));
            }
        };
        let known_at_s = request
            .task_groups
            .iter()
            .zip(known)
            .map(|(g, k)| k.unwrap_or(g.release_s))
            .collect();
        Ok(Scenario {
            request,
            known_at_s,
            energy_sigma: sigma,
            replan,
        })
    }
}

/// SplitMix64.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform in (0, 1).
    fn uniform(&mut self) -> f64 {
        ((self.next() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
}

/// The energy factor 1 + ε of every (group, robot) pair, `[g][k]`, as the module says.
pub fn energy_factors(seed: u64, groups: usize, robots: usize, sigma: f64) -> Vec<Vec<f64>> {
    let mut rng = SplitMix64(seed);
    (0..groups)
        .map(|_| {
            (0..robots)
                .map(|_| {
                    let (u1, u2) = (rng.uniform(), rng.uniform());
                    let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                    1.0 + (sigma * z).clamp(-3.0 * sigma, 3.0 * sigma)
                })
                .collect()
        })
        .collect()
}
