//! The shift pages: `/ui/shifts` (the shifts newest first, with their status, start,
//! horizon and current revision) and `/ui/shifts/{id}` (the time line as a Gantt chart
//! with a line at now, the revisions with their reasons, triggers and fleet plans, the
//! groups and where they are, and the robots' live state with why one is not usable).
//! Both are built from the [`Shift`] that `GET /shifts/{id}` returns and only format
//! it; the chart is the one `GET /shifts/{id}/gantt.svg` draws.

use askama::Template;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::response::Response;
use chrono::{DateTime, Utc};
use serde::Deserialize;

use super::format::{duration_s, sig, time, words};
use super::robots_view::{explain, path_segment};
use super::{api_error_page, error_page, page};
use crate::http::error::ApiError;
use crate::http::extract::QueryParams;
use crate::http::list::{decode_cursor, encode_cursor};
use crate::http::shift_gantt;
use crate::http::shift_view::{RevisionView, Shift, ShiftRobot, ShiftStatus};
use crate::http::AppState;
use crate::model::shift::{GroupState, Reason, RevisionStatus, ShiftGroup, Trigger};

/// Shifts per page of the list.
pub const SHIFTS_PAGE: u32 = 25;
/// Seconds between refreshes of an active shift's page: the line at now moves, and
/// live states age.
pub const SHIFT_REFRESH_S: u32 = 10;

/// A badge: its text and its CSS class.
#[derive(Debug, Clone)]
pub struct Badge {
    /// What it says.
    pub name: &'static str,
    /// Its CSS class.
    pub class: &'static str,
}

fn shift_badge(status: ShiftStatus) -> Badge {
    match status {
        ShiftStatus::Active => Badge {
            name: "active",
            class: "badge running",
        },
        ShiftStatus::Ended => Badge {
            name: "ended",
            class: "badge cancelled",
        },
    }
}

fn revision_badge(status: RevisionStatus) -> Badge {
    let (name, class) = match status {
        RevisionStatus::Queued => ("queued", "badge queued"),
        RevisionStatus::Running => ("running", "badge running"),
        RevisionStatus::Succeeded => ("succeeded", "badge succeeded"),
        RevisionStatus::Failed => ("failed", "badge failed"),
    };
    Badge { name, class }
}

fn group_badge(state: GroupState) -> Badge {
    let (name, class) = match state {
        GroupState::Planned => ("planned", "badge queued"),
        GroupState::Committed => ("committed", "badge running"),
        GroupState::Done => ("done", "badge succeeded"),
        GroupState::AtRisk => ("at risk", "badge failed"),
    };
    Badge { name, class }
}

/// A horizon or a shift time: `8 h`, `2.5 h`, `45 min`.
fn hours(s: f64) -> String {
    if s >= 3600.0 {
        let h = sig(s / 3600.0, 3);
        let h = if h.contains('.') {
            h.trim_end_matches('0').trim_end_matches('.')
        } else {
            &h
        };
        format!("{h} h")
    } else {
        duration_s(s)
    }
}

/// The current revision as a list or a page says it: `2 (succeeded)`.
fn current_text(shift: &Shift) -> String {
    format!(
        "{} ({})",
        shift.current.revision,
        revision_badge(shift.current.status).name
    )
}

/// One shift of the list.
#[derive(Debug, Clone)]
pub struct ShiftListRow {
    /// Active or ended.
    pub status: Badge,
    /// Its label, or its id.
    pub title: String,
    /// Whether the title is the id.
    pub untitled: bool,
    /// Its page.
    pub href: String,
    /// Shift second 0 (UTC).
    pub starts: String,
    /// Its horizon.
    pub horizon: String,
    /// Its current revision and that revision's status.
    pub current: String,
}

impl ShiftListRow {
    /// The row of `shift`.
    pub fn new(shift: &Shift) -> ShiftListRow {
        ShiftListRow {
            status: shift_badge(shift.status),
            title: shift_gantt::title(&shift.id, shift.label.as_deref()),
            untitled: shift.label.is_none(),
            href: format!("/ui/shifts/{}", path_segment(&shift.id)),
            starts: time(Some(shift.starts_at)),
            horizon: hours(shift.horizon_s),
            current: current_text(shift),
        }
    }
}

/// `GET /ui/shifts`.
#[derive(Template)]
#[template(path = "ui/shifts.html")]
pub struct ShiftsPage {
    /// The shifts of this page, newest first.
    pub rows: Vec<ShiftListRow>,
    /// The next page, when there is one.
    pub next: Option<String>,
    /// True past the first page.
    pub paged: bool,
}

/// One revision of the page.
#[derive(Debug, Clone)]
pub struct RevisionRow {
    /// 0, 1, 2, …
    pub revision: u32,
    /// Whether the robots follow it.
    pub current: bool,
    /// Where it is.
    pub status: Badge,
    /// When it read the live state (UTC), and the same in shift time.
    pub at: String,
    /// t, in shift time.
    pub t: String,
    /// Why it was made, in words.
    pub reason: String,
    /// Every trigger folded into it, in words.
    pub triggers: Vec<String>,
    /// Its fleet plan's page and id, when it planned.
    pub plan: Option<(String, String)>,
    /// Why it failed.
    pub error: Option<String>,
}

/// A trigger in words: `drift of amr-01: expected SOC 0.71, observed 0.58`.
fn trigger_text(t: &Trigger) -> String {
    let mut text = words(t.reason);
    if let Some(robot) = &t.robot {
        text.push_str(&format!(" of {robot}"));
    }
    if let (Some(e), Some(o)) = (t.expected_soc, t.observed_soc) {
        text.push_str(&format!(
            ": expected SOC {}, observed {}",
            sig(e, 2),
            sig(o, 2)
        ));
    }
    if !t.groups.is_empty() {
        text.push_str(&format!(": {}", t.groups.join(", ")));
    }
    text
}

impl RevisionRow {
    fn new(r: &RevisionView, current: u32) -> RevisionRow {
        RevisionRow {
            revision: r.revision,
            current: r.revision == current,
            status: revision_badge(r.status),
            at: time(Some(r.at)),
            t: hours(r.t_s),
            reason: match r.reason {
                Reason::Start => "start of the shift".to_string(),
                reason => words(reason),
            },
            triggers: r.triggers.iter().map(trigger_text).collect(),
            plan: r
                .fleet_plan
                .as_ref()
                .map(|p| (format!("/ui/fleet-plans/{}", path_segment(p)), p.clone())),
            error: r.error.clone(),
        }
    }
}

/// One group of the page.
#[derive(Debug, Clone)]
pub struct GroupRow {
    /// Its id.
    pub id: String,
    /// Its release, in shift time.
    pub release: String,
    /// Where it is.
    pub state: Badge,
    /// Its robot, or `—`.
    pub robot: String,
    /// The revision that last placed it, or `—`.
    pub revision: String,
}

impl GroupRow {
    fn new(g: &ShiftGroup) -> GroupRow {
        GroupRow {
            id: g.id.clone(),
            release: hours(g.release_s),
            state: group_badge(g.state),
            robot: g.robot.clone().unwrap_or_else(|| "—".into()),
            revision: g.revision.map_or_else(|| "—".into(), |r| r.to_string()),
        }
    }
}

/// One robot of the page, live.
#[derive(Debug, Clone)]
pub struct LiveRow {
    /// Its id.
    pub id: String,
    /// The id, percent-encoded for its `/robots/{id}` link.
    pub id_path: String,
    /// `usable` or `not usable: connection broken`, …
    pub usable: String,
    /// The badge's CSS class.
    pub usable_class: &'static str,
    /// What the failing rule means, when one fails.
    pub why_not_detail: Option<String>,
    /// SOC in %, or `—`.
    pub soc: String,
    /// State of health in %, or `—`.
    pub health: String,
    /// `connectionState` as sent, or `—`.
    pub connection: String,
    /// How long ago its newest state was received, or `—`.
    pub age: String,
}

impl LiveRow {
    fn new(robot: &ShiftRobot, stale_after_s: f64) -> LiveRow {
        let live = robot.live.as_ref();
        let why = live.and_then(|l| l.why_not);
        let usable = live.is_some_and(|l| l.usable);
        LiveRow {
            id: robot.id.clone(),
            id_path: path_segment(&robot.id),
            usable: match (live, why) {
                (None, _) => "not usable: not registered".into(),
                (Some(_), Some(w)) => format!("not usable: {}", words(w)),
                (Some(_), None) if usable => "usable".into(),
                (Some(_), None) => "not usable".into(),
            },
            usable_class: if usable {
                "badge succeeded"
            } else {
                "badge failed"
            },
            why_not_detail: match (live, why) {
                (None, _) => Some("it is no longer registered (DELETE /robots/{id})".into()),
                (Some(_), w) => w.map(|w| explain(w, stale_after_s)),
            },
            soc: live
                .and_then(|l| l.soc)
                .map_or_else(|| "—".into(), |s| format!("{} %", sig(s * 100.0, 3))),
            health: live
                .and_then(|l| l.state_of_health_pct)
                .map_or_else(|| "—".into(), |h| format!("{} %", sig(h, 3))),
            connection: live
                .and_then(|l| l.connection)
                .and_then(|c| crate::model::wire_name(&c))
                .unwrap_or_else(|| "—".into()),
            age: live
                .and_then(|l| l.age_s)
                .map_or_else(|| "—".into(), |a| duration_s(a.max(0.0))),
        }
    }
}

/// `GET /ui/shifts/{id}`.
#[derive(Template)]
#[template(path = "ui/shift.html")]
pub struct ShiftPage {
    /// The shift's id.
    pub id: String,
    /// Its id, percent-encoded for links.
    pub id_path: String,
    /// Its label, or `Shift {id}`.
    pub title: String,
    /// Active or ended.
    pub status: Badge,
    /// Shift second 0 (UTC).
    pub starts: String,
    /// Its horizon.
    pub horizon: String,
    /// When it was accepted.
    pub created: String,
    /// When it ended.
    pub ended: String,
    /// Now, in shift time (`—` before the start).
    pub now: String,
    /// Its current revision and that revision's status.
    pub current: String,
    /// `soc_tolerance`, `min_interval_s`, `lead_s` in words.
    pub replan: String,
    /// Whether it publishes its charges.
    pub dispatch: &'static str,
    /// The Gantt chart, SVG markup (every text in it escaped).
    pub chart: String,
    /// Its revisions, newest first.
    pub revisions: Vec<RevisionRow>,
    /// Its groups, in the order given.
    pub groups: Vec<GroupRow>,
    /// Its robots, live.
    pub robots: Vec<LiveRow>,
    /// The staleness rule's limit, s.
    pub stale_after_s: f64,
    /// Seconds between refreshes while it is active.
    pub refresh_s: Option<u32>,
}

impl ShiftPage {
    /// The page of `shift` at `now`, with `chart` its drawing.
    pub fn new(shift: &Shift, chart: String, now: DateTime<Utc>, stale_after_s: f64) -> Self {
        let now_s = crate::shifts::shift_seconds(shift.starts_at, now);
        let r = &shift.replan;
        ShiftPage {
            id: shift.id.clone(),
            id_path: path_segment(&shift.id),
            title: shift_gantt::title(&shift.id, shift.label.as_deref()),
            status: shift_badge(shift.status),
            starts: time(Some(shift.starts_at)),
            horizon: hours(shift.horizon_s),
            created: time(Some(shift.created_at)),
            ended: time(shift.ended_at),
            now: if now_s >= 0.0 {
                hours(now_s)
            } else {
                "—".into()
            },
            current: current_text(shift),
            replan: format!(
                "SOC tolerance {}, at most one revision per {} s, lead {} s",
                sig(r.soc_tolerance, 2),
                sig(r.min_interval_s, 3),
                sig(r.lead_s, 3)
            ),
            dispatch: if shift.dispatch.vda5050 {
                "VDA 5050 charging actions"
            } else {
                "none"
            },
            chart,
            revisions: shift
                .revisions
                .iter()
                .map(|r| RevisionRow::new(r, shift.current.revision))
                .collect(),
            groups: shift.groups.iter().map(GroupRow::new).collect(),
            robots: shift
                .robots
                .iter()
                .map(|r| LiveRow::new(r, stale_after_s))
                .collect(),
            stale_after_s,
            refresh_s: (shift.status == ShiftStatus::Active).then_some(SHIFT_REFRESH_S),
        }
    }
}

/// Query of the shifts page: the cursor.
#[derive(Debug, Deserialize)]
pub(super) struct ShiftsPageParams {
    cursor: Option<String>,
}

/// `GET /ui/shifts`: shifts newest first, with cursor paging.
pub(super) async fn shifts(
    State(state): State<AppState>,
    query: Result<QueryParams<ShiftsPageParams>, ApiError>,
) -> Response {
    let params = match query {
        Ok(QueryParams(params)) => params,
        Err(e) => return api_error_page(e),
    };
    let cursor = params.cursor.as_deref().filter(|c| !c.is_empty());
    let before = match cursor.map(decode_cursor).transpose() {
        Ok(before) => before,
        Err(e) => return api_error_page(e),
    };
    let (listed, more) = match state
        .store
        .list_shifts(SHIFTS_PAGE, before.as_deref())
        .await
    {
        Ok(listed) => listed,
        Err(e) => return api_error_page(e.into()),
    };
    let now = Utc::now();
    let mut rows = Vec::with_capacity(listed.len());
    for s in &listed {
        // The current revision is the shift's state's: read each listed shift.
        match state.store.get_shift(&s.id).await {
            Ok(Some(record)) => rows.push(ShiftListRow::new(&Shift::of(
                &record,
                Vec::new(),
                now,
                state.limits.vda5050_stale_after_s,
            ))),
            Ok(None) => {}
            Err(e) => return api_error_page(e.into()),
        }
    }
    let next = more
        .then(|| listed.last())
        .flatten()
        .map(|s| format!("/ui/shifts?cursor={}", encode_cursor(&s.id)));
    page(
        StatusCode::OK,
        &ShiftsPage {
            rows,
            next,
            paged: before.is_some(),
        },
    )
}

/// `GET /ui/shifts/{id}`: the shift page.
pub(super) async fn shift(State(state): State<AppState>, Path(id): Path<String>) -> Response {
    let record = match state.store.get_shift(&id).await {
        Ok(Some(record)) => record,
        Ok(None) => return error_page(
            StatusCode::NOT_FOUND,
            "There is no shift with this id. It may have been deleted, or swept after it ended.",
        ),
        Err(e) => return api_error_page(e.into()),
    };
    let shown = match crate::http::shifts::show(&state, &record).await {
        Ok(shown) => shown,
        Err(e) => return api_error_page(e),
    };
    let now = Utc::now();
    let chart = shift_gantt::chart(&record, now);
    page(
        StatusCode::OK,
        &ShiftPage::new(&shown, chart, now, state.limits.vda5050_stale_after_s),
    )
}
