//! What a robot's time line is made of: the items it means to do in its serving order
//! ([`Item`]), which `timeline.rs` books onto the chargers, and the segments that result
//! ([`Seg`]), which the robots' plans (`robots.rs`) and costs (`cost.rs`) read.

use super::result::SegmentKind;

/// One thing a robot means to do, in its serving order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Item {
    /// Drive a group at a speed, not before its release nor `planned_start_s`.
    Drive {
        /// The group's index.
        group: usize,
        /// m/s.
        speed_mps: f64,
        /// When the robot means to start it.
        planned_start_s: f64,
    },
    /// Charge up to an SOC at a C-rate.
    Charge {
        /// S̄, the SOC at the end.
        to_soc: f64,
        /// 1/h.
        c_rate: f64,
        /// When the robot means to start it.
        planned_start_s: f64,
    },
}

impl Item {
    pub(super) fn planned_start_s(&self) -> f64 {
        match *self {
            Item::Drive {
                planned_start_s, ..
            }
            | Item::Charge {
                planned_start_s, ..
            } => planned_start_s,
        }
    }
}

/// One segment of a robot's time line, with indices for its group and charger.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seg {
    /// Idle, drive or charge.
    pub kind: SegmentKind,
    /// Start in s.
    pub start: f64,
    /// End in s.
    pub end: f64,
    /// SOC at the start.
    pub soc0: f64,
    /// SOC at the end.
    pub soc1: f64,
    /// The group (drive) or charger (charge) index; 0 for idle.
    pub what: usize,
    /// Speed (drive) or C-rate (charge); 0 for idle.
    pub rate: f64,
}
