//! The robots page (`/ui/robots`): the registered robots with their live state (SOC,
//! health, connection, age, usable or why not), and the identities heard but not
//! registered. It reads the store's [`RobotRecord`]s through the one usable rule
//! ([`why_not`]) that `GET /robots` and live requests use; it only formats them.

use askama::Template;
use chrono::{DateTime, Utc};

use super::format::{sig, time, words};
use crate::model::robot::{age_s, why_not, WhyNot};
use crate::model::DegradationParams;
use crate::store::{RobotRecord, Sighting};

/// Robots per page.
pub const ROBOTS_PAGE: u32 = 50;
/// Unregistered identities shown.
pub const SIGHTINGS_SHOWN: u32 = 20;
/// Seconds between refreshes of the page: live states age while it is read.
pub const ROBOTS_REFRESH_S: u32 = 10;

/// One row of the robots table.
#[derive(Debug, Clone)]
pub struct RobotRow {
    /// The robot's id.
    pub id: String,
    /// The id, percent-encoded for its `/robots/{id}` link.
    pub id_path: String,
    /// `manufacturer / serialNumber`.
    pub identity: String,
    /// `usable` or `not usable: connection broken`, …
    pub usable: String,
    /// The badge's CSS class.
    pub usable_class: &'static str,
    /// What the failing rule means, when one fails.
    pub why_not_detail: Option<String>,
    /// SOC in %, or `—` before the first state.
    pub soc: String,
    /// State of health in %, as reported (or `—`).
    pub health: String,
    /// `ONLINE`, `OFFLINE`, `CONNECTIONBROKEN`, or `—` before the first.
    pub connection: String,
    /// `operatingMode` as sent.
    pub mode: String,
    /// `charging`, `driving`, both, or `standing`; empty before the first state.
    pub doing: String,
    /// How long ago the newest state was received.
    pub age: String,
    /// Why the last dropped message was dropped, or `—`.
    pub last_error: String,
}

/// What a failing rule means, for a person.
pub(super) fn explain(why: WhyNot, stale_after_s: f64) -> String {
    match why {
        WhyNot::NotSeen => "no state has been received from it yet".into(),
        WhyNot::Offline => "it said it went offline".into(),
        WhyNot::ConnectionBroken => {
            "its connection broke: the broker published its last will".into()
        }
        WhyNot::Stale => {
            format!("its newest state was received more than {stale_after_s} s ago")
        }
        WhyNot::Mode => "it is not in AUTOMATIC or SEMIAUTOMATIC mode".into(),
        WhyNot::FatalError => "it reports a FATAL error".into(),
        WhyNot::EndOfLife => "its battery's state of health is at its end of life".into(),
    }
}

/// A path segment, percent-encoded (RFC 3986 unreserved characters kept).
pub(super) fn path_segment(text: &str) -> String {
    text.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'.' | b'_' | b'~' => {
                (b as char).to_string()
            }
            _ => format!("%{b:02X}"),
        })
        .collect()
}

impl RobotRow {
    /// The row of `record`, read at `now`.
    pub fn new(record: &RobotRecord, now: DateTime<Utc>, stale_after_s: f64) -> RobotRow {
        let why = why_not(
            &record.condition(&DegradationParams::default()),
            now,
            stale_after_s,
        );
        let state = record.state.as_ref();
        let reading = state.map(|s| &s.reading);
        let key = record.key();
        let doing = reading.map_or("", |s| match (s.charging, s.driving) {
            (true, true) => "charging and driving",
            (true, false) => "charging",
            (false, true) => "driving",
            (false, false) => "standing",
        });
        RobotRow {
            id: record.id.clone(),
            id_path: path_segment(&record.id),
            identity: format!("{} / {}", key.manufacturer, key.serial_number),
            usable: why.map_or_else(
                || "usable".to_string(),
                |w| format!("not usable: {}", words(w)),
            ),
            usable_class: if why.is_none() {
                "badge succeeded"
            } else {
                "badge failed"
            },
            why_not_detail: why.map(|w| explain(w, stale_after_s)),
            soc: reading.map_or_else(|| "—".into(), |s| format!("{} %", sig(s.soc * 100.0, 3))),
            health: reading
                .and_then(|s| s.state_of_health_pct)
                .map_or_else(|| "—".into(), |h| format!("{} %", sig(h, 3))),
            connection: record.connection.map_or_else(
                || "—".into(),
                |c| crate::model::wire_name(&c.state).unwrap_or_default(),
            ),
            mode: reading.map_or_else(|| "—".into(), |s| s.operating_mode.clone()),
            doing: doing.to_string(),
            age: state.map_or_else(
                || "—".into(),
                |s| super::format::duration_s(age_s(s.received_at, now).max(0.0)),
            ),
            last_error: record.last_error.clone().unwrap_or_else(|| "—".into()),
        }
    }
}

/// One identity heard but not registered.
#[derive(Debug, Clone)]
pub struct SightingRow {
    /// VDA 5050's `manufacturer`.
    pub manufacturer: String,
    /// VDA 5050's `serialNumber`.
    pub serial_number: String,
    /// When its latest message was received.
    pub last_seen: String,
    /// How many of its messages were received.
    pub messages: u64,
}

impl SightingRow {
    /// The row of `sighting`.
    pub fn new(sighting: &Sighting) -> SightingRow {
        SightingRow {
            manufacturer: sighting.manufacturer.clone(),
            serial_number: sighting.serial_number.clone(),
            last_seen: time(Some(sighting.last_seen_at)),
            messages: sighting.messages,
        }
    }
}

/// `GET /ui/robots`.
#[derive(Template)]
#[template(path = "ui/robots.html")]
pub struct RobotsPage {
    /// The robots of this page.
    pub rows: Vec<RobotRow>,
    /// Identities heard but not registered (first page only).
    pub sightings: Vec<SightingRow>,
    /// When the states were read.
    pub read_at: String,
    /// The staleness rule's limit, s.
    pub stale_after_s: f64,
    /// Seconds between refreshes.
    pub refresh_s: u32,
    /// The next page, when there is one.
    pub next: Option<String>,
    /// True past the first page.
    pub paged: bool,
}

impl RobotsPage {
    /// The page of `records` read at `now`, with `sightings`, and `next_after_id` the id
    /// the next page starts after.
    pub fn new(
        records: &[RobotRecord],
        sightings: &[Sighting],
        now: DateTime<Utc>,
        stale_after_s: f64,
        next_after_id: Option<&str>,
        paged: bool,
    ) -> RobotsPage {
        RobotsPage {
            rows: records
                .iter()
                .map(|r| RobotRow::new(r, now, stale_after_s))
                .collect(),
            sightings: sightings.iter().map(SightingRow::new).collect(),
            read_at: time(Some(now)),
            stale_after_s,
            refresh_s: ROBOTS_REFRESH_S,
            next: next_after_id.map(|id| format!("/ui/robots?after={}", path_segment(id))),
            paged,
        }
    }
}
