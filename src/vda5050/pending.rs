//! What the listener has read and not yet written: the newest report per robot and
//! topic, and the newest rejection per robot, between two batched writes.
//!
//! A burst (10 000 states of one robot in a second) thus costs one row write, not
//! 10 000, and memory holds one report per robot and topic whatever the rate. A report
//! that is replaced before it is written is not lost to the counts: the slot counts
//! every message it stands for, and all of them take the outcome the store gives the
//! one written (`accepted`, or `unregistered`). A state older than the pending one of
//! its robot (by `timestamp`, then `headerId`) is `out_of_order` at once, as the store
//! would have said.

use std::collections::HashMap;

use chrono::{DateTime, Utc};

use super::read::Topic;
use super::report::{Report, RobotKey};

/// Most robots with a report (or a rejection) waiting: past it, the MQTT loop waits for
/// the writer to drain (backpressure onto the broker) instead of growing. 1 000 robots
/// with three topics each fill 3 000.
pub const MAX_PENDING: usize = 50_000;

/// A report waiting to be written.
#[derive(Debug, Clone)]
pub struct Slot {
    /// The newest report of its robot and topic.
    pub report: Report,
    /// When it was received (the server's clock).
    pub received_at: DateTime<Utc>,
    /// How many messages it stands for: itself and those it replaced.
    pub messages: u64,
}

/// A rejection waiting to be recorded as the robot's `last_error`.
#[derive(Debug, Clone, PartialEq)]
pub struct Invalid {
    /// Why the newest rejected message of the robot was dropped.
    pub reason: String,
    /// When it was received.
    pub received_at: DateTime<Utc>,
}

/// What [`Pending::push`] did with a report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pushed {
    /// Waiting to be written (alone or in place of an older one).
    Queued,
    /// A state older than the one waiting for its robot: dropped, out of order.
    OutOfOrder,
    /// [`MAX_PENDING`] robots wait already: try again once the writer has drained.
    Full,
}

/// The reports and rejections waiting, keyed so that each robot and topic holds one.
#[derive(Debug, Default)]
pub struct Pending {
    reports: HashMap<(RobotKey, Topic), Slot>,
    invalid: HashMap<RobotKey, Invalid>,
}

impl Pending {
    /// Adds a report received at `received_at`: it replaces the one waiting for its
    /// robot and topic when newer (a state by `timestamp` then `headerId`; a connection
    /// or a factsheet always, since they apply in arrival order).
    pub fn push(&mut self, report: Report, received_at: DateTime<Utc>) -> Pushed {
        let key = (report.robot().clone(), Topic::of(&report));
        let full = self.reports.len() >= MAX_PENDING;
        match self.reports.get_mut(&key) {
            Some(slot) => {
                if let (Report::State(waiting), Report::State(new)) = (&slot.report, &report) {
                    let (new, waiting) = (&new.reading, &waiting.reading);
                    if (new.observed_at, new.header_id) <= (waiting.observed_at, waiting.header_id)
                    {
                        return Pushed::OutOfOrder;
                    }
                }
                slot.report = report;
                slot.received_at = received_at;
                slot.messages += 1;
                Pushed::Queued
            }
            None if full => Pushed::Full,
            None => {
                self.reports.insert(
                    key,
                    Slot {
                        report,
                        received_at,
                        messages: 1,
                    },
                );
                Pushed::Queued
            }
        }
    }

    /// Records that a message of `robot` was rejected; the newest reason wins. Returns
    /// false when [`MAX_PENDING`] robots wait already (the reason is then not kept; the
    /// message is still counted `invalid`).
    pub fn reject(&mut self, robot: RobotKey, reason: String, received_at: DateTime<Utc>) -> bool {
        if self.invalid.len() >= MAX_PENDING && !self.invalid.contains_key(&robot) {
            return false;
        }
        self.invalid.insert(
            robot,
            Invalid {
                reason,
                received_at,
            },
        );
        true
    }

    /// Whether nothing waits.
    pub fn is_empty(&self) -> bool {
        self.reports.is_empty() && self.invalid.is_empty()
    }

    /// Takes everything waiting, leaving nothing.
    pub fn take(&mut self) -> (Vec<Slot>, Vec<(RobotKey, Invalid)>) {
        (
            self.reports.drain().map(|(_, slot)| slot).collect(),
            self.invalid.drain().collect(),
        )
    }

    /// Puts back reports whose write failed, unless a newer one of the same robot and
    /// topic has arrived meanwhile (which then stands for them too).
    pub fn put_back(&mut self, slots: Vec<Slot>) {
        for slot in slots {
            let key = (slot.report.robot().clone(), Topic::of(&slot.report));
            match self.reports.get_mut(&key) {
                Some(newer) => newer.messages += slot.messages,
                None => {
                    self.reports.insert(key, slot);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use chrono::TimeZone;

    use super::*;
    use crate::vda5050::{ConnectionReport, ConnectionState, StateReading, StateReport};

    fn robot(serial: &str) -> RobotKey {
        RobotKey {
            manufacturer: "acme".into(),
            serial_number: serial.into(),
        }
    }

    fn state(serial: &str, second: u32, header_id: u64) -> Report {
        Report::State(StateReport {
            robot: robot(serial),
            reading: StateReading {
                header_id,
                observed_at: Utc.with_ymd_and_hms(2026, 12, 24, 10, 0, second).unwrap(),
                soc: f64::from(second) / 100.0,
                state_of_health_pct: None,
                charging: false,
                driving: false,
                operating_mode: "AUTOMATIC".into(),
                fatal_errors: vec![],
            },
            action_states: vec![],
        })
    }

    fn connection(state: ConnectionState, header_id: u64) -> Report {
        Report::Connection(ConnectionReport {
            robot: robot("a"),
            header_id,
            observed_at: Utc.with_ymd_and_hms(2026, 12, 24, 9, 0, 0).unwrap(),
            state,
        })
    }

    #[test]
    fn the_newest_state_is_kept_and_stands_for_those_it_replaced() {
        let mut p = Pending::default();
        let now = Utc::now();
        assert_eq!(p.push(state("a", 1, 1), now), Pushed::Queued);
        assert_eq!(p.push(state("a", 2, 2), now), Pushed::Queued);
        // Same timestamp, a later headerId: newer.
        assert_eq!(p.push(state("a", 2, 3), now), Pushed::Queued);
        // Older by timestamp, and the same message again: out of order.
        assert_eq!(p.push(state("a", 1, 9), now), Pushed::OutOfOrder);
        assert_eq!(p.push(state("a", 2, 3), now), Pushed::OutOfOrder);
        assert_eq!(p.push(state("b", 0, 1), now), Pushed::Queued);
        let (mut slots, invalid) = p.take();
        slots.sort_by_key(|s| s.report.robot().serial_number.clone());
        assert!(invalid.is_empty() && p.is_empty());
        assert_eq!(slots.len(), 2);
        assert_eq!(slots[0].report, state("a", 2, 3));
        assert_eq!((slots[0].messages, slots[1].messages), (3, 1));
    }

    #[test]
    fn connections_apply_in_arrival_order() {
        let mut p = Pending::default();
        let now = Utc::now();
        p.push(connection(ConnectionState::Online, 5), now);
        // The last will's header is older than the ONLINE's: it still wins.
        p.push(connection(ConnectionState::ConnectionBroken, 1), now);
        let (slots, _) = p.take();
        assert_eq!(slots.len(), 1);
        assert_eq!(
            slots[0].report,
            connection(ConnectionState::ConnectionBroken, 1)
        );
        assert_eq!(slots[0].messages, 2);
    }

    #[test]
    fn a_failed_write_is_put_back_behind_newer_reports() {
        let mut p = Pending::default();
        let now = Utc::now();
        p.push(state("a", 1, 1), now);
        let (slots, _) = p.take();
        p.push(state("a", 5, 2), now);
        p.put_back(slots);
        p.put_back(vec![Slot {
            report: state("b", 3, 1),
            received_at: now,
            messages: 4,
        }]);
        let (mut slots, _) = p.take();
        slots.sort_by_key(|s| s.report.robot().serial_number.clone());
        assert_eq!(slots[0].report, state("a", 5, 2));
        assert_eq!((slots[0].messages, slots[1].messages), (2, 4));
    }

    #[test]
    fn memory_is_bounded_by_robots_not_messages() {
        let mut p = Pending::default();
        let now = Utc::now();
        for i in 0..MAX_PENDING {
            assert_eq!(p.push(state(&i.to_string(), 1, 1), now), Pushed::Queued);
        }
        assert_eq!(p.push(state("one more", 1, 1), now), Pushed::Full);
        // A robot already waiting still takes its newer states.
        assert_eq!(p.push(state("0", 2, 2), now), Pushed::Queued);
        for i in 0..MAX_PENDING {
            assert!(p.reject(robot(&i.to_string()), "bad".into(), now));
        }
        assert!(!p.reject(robot("one more"), "bad".into(), now));
        assert!(p.reject(robot("0"), "worse".into(), now));
        let (slots, invalid) = p.take();
        assert_eq!((slots.len(), invalid.len()), (MAX_PENDING, MAX_PENDING));
    }
}
