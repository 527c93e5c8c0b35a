//! The Gantt chart of a fleet plan (`GET /fleet-plans/{id}/gantt.svg`) and of a shift's
//! time line (`GET /shifts/{id}/gantt.svg`), one drawing for both ([`draw`] of
//! [`Lines`]): a row per robot and per charger against time. A robot's row shows its
//! drives (with the group's id), charges (with the C-rate) and idle time as bars, its SOC
//! as a line across the row, each of its groups' releases as a tick and each delay as a
//! red bar from the release to the start. A charger's row shows its sessions, each with
//! the robot's id (a shift's derived from its robots' charge segments). A shift's chart
//! has a dashed vertical line at now. Written out as SVG elements (rectangles, lines,
//! text) so that every element is plain to test.

use std::fmt::Write;

use super::{c_rate_label, tick_step_h, truncate, xml_escape};
use crate::model::fleet::{
    ChargerSession, ChargerUse, FleetRequest, FleetResult, Segment, SegmentKind,
};
use crate::model::shift::{ShiftGroup, ShiftTimeline};

const WIDTH: f64 = 1200.0;
const LEFT: f64 = 110.0;
const RIGHT: f64 = 20.0;
const TOP: f64 = 70.0;
const ROW: f64 = 30.0;
const BAR: f64 = 18.0;
const AXIS: f64 = 40.0;
const DRIVE: &str = "#1f77b4";
const CHARGE: &str = "#2ca02c";
const IDLE: &str = "#e6e6e6";
const DELAY: &str = "#d62728";
const SOC: &str = "#111111";
const NOW: &str = "#ff7f0e";
const FONT: &str = "font-family=\"sans-serif\"";

/// Roughly the width of `text` at `size` px (an average sans-serif glyph).
fn width_px(text: &str, size: f64) -> f64 {
    0.56 * size * text.chars().count() as f64
}

/// A robot's row: its id and its segments, end to end.
#[derive(Debug, Clone, Copy)]
pub struct RobotRow<'a> {
    /// The robot's id.
    pub id: &'a str,
    /// Its segments, in time order.
    pub segments: &'a [Segment],
}

/// A group's release on its robot's row: a tick at the release, and a red bar to the
/// drive's start when it starts late.
#[derive(Debug, Clone, Copy)]
pub struct Release<'a> {
    /// The group's id.
    pub group: &'a str,
    /// The robot that drives it.
    pub robot: &'a str,
    /// Its release, in s.
    pub release_s: f64,
    /// Its drive's start, in s.
    pub start_s: f64,
    /// start − release, in s.
    pub delay_s: f64,
}

/// What a Gantt chart draws: a fleet plan's ([`Lines::of_plan`]) or a shift's time line
/// ([`Lines::of_shift`]) alike.
#[derive(Debug, Clone)]
pub struct Lines<'a> {
    /// A row per robot, in order.
    pub robots: Vec<RobotRow<'a>>,
    /// A row per charger, in order, with its sessions.
    pub chargers: Vec<ChargerUse>,
    /// The groups' releases.
    pub releases: Vec<Release<'a>>,
    /// The time axis runs to the later of this and the last segment's end, in s.
    pub horizon_s: f64,
    /// Where the vertical line at now stands, in s; none drawn when `None` or off the
    /// axis.
    pub now_s: Option<f64>,
}

impl<'a> Lines<'a> {
    /// A fleet plan's lines: its robots' segments, its chargers' sessions and its
    /// groups' releases.
    pub fn of_plan(request: &FleetRequest, result: &'a FleetResult) -> Lines<'a> {
        let plan = &result.plan;
        Lines {
            robots: plan
                .robots
                .iter()
                .map(|r| RobotRow {
                    id: &r.id,
                    segments: &r.segments,
                })
                .collect(),
            chargers: plan.chargers.clone(),
            releases: plan
                .groups
                .iter()
                .map(|g| Release {
                    group: &g.id,
                    robot: &g.robot,
                    release_s: g.start_s - g.delay_s,
                    start_s: g.start_s,
                    delay_s: g.delay_s,
                })
                .collect(),
            horizon_s: request.horizon_s,
            now_s: None,
        }
    }

    /// A shift's lines at shift second `now_s`: a row per robot of `robots` (its time
    /// line's segments, none when it has no line yet), a row per charger of `chargers`
    /// with the sessions of the charge segments that name it, and the release of each
    /// group whose drive is on its robot's row.
    pub fn of_shift(
        robots: &[&'a str],
        chargers: &[&str],
        timeline: &'a ShiftTimeline,
        groups: &'a [ShiftGroup],
        horizon_s: f64,
        now_s: f64,
    ) -> Lines<'a> {
        let robots: Vec<RobotRow<'a>> = robots
            .iter()
            .map(|id| RobotRow {
                id,
                segments: timeline.robot(id).map_or(&[][..], |l| &l.segments),
            })
            .collect();
        let releases = groups
            .iter()
            .filter_map(|g| {
                let robot = robots.iter().find(|r| Some(r.id) == g.robot.as_deref())?;
                let drive = robot.segments.iter().find(|s| {
                    s.kind == SegmentKind::Drive && s.group.as_deref() == Some(g.id.as_str())
                })?;
                Some(Release {
                    group: &g.id,
                    robot: robot.id,
                    release_s: g.release_s,
                    start_s: drive.start_s,
                    delay_s: drive.start_s - g.release_s,
                })
            })
            .collect();
        Lines {
            chargers: sessions(chargers, &robots),
            robots,
            releases,
            horizon_s,
            now_s: Some(now_s),
        }
    }
}

/// Each charger of `chargers` with the sessions of the robots' charge segments at it, in
/// time order; a charger the segments name but `chargers` does not comes after them.
pub fn sessions(chargers: &[&str], robots: &[RobotRow]) -> Vec<ChargerUse> {
    let mut uses: Vec<ChargerUse> = chargers
        .iter()
        .map(|id| ChargerUse {
            id: id.to_string(),
            sessions: Vec::new(),
        })
        .collect();
    for robot in robots {
        for s in robot
            .segments
            .iter()
            .filter(|s| s.kind == SegmentKind::Charge)
        {
            let Some(charger) = s.charger.as_deref() else {
                continue;
            };
            let at = match uses.iter().position(|u| u.id == charger) {
                Some(at) => at,
                None => {
                    uses.push(ChargerUse {
                        id: charger.to_string(),
                        sessions: Vec::new(),
                    });
                    uses.len() - 1
                }
            };
            if let Some(u) = uses.get_mut(at) {
                u.sessions.push(ChargerSession {
                    robot: robot.id.to_string(),
                    start_s: s.start_s,
                    end_s: s.end_s,
                });
            }
        }
    }
    for u in &mut uses {
        u.sessions.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
    }
    uses
}

/// A fleet plan's chart as an SVG document, titled `title` (escaped, like every text in
/// it).
pub fn gantt(request: &FleetRequest, result: &FleetResult, title: &str) -> String {
    draw(
        &Lines::of_plan(request, result),
        "Fleet plan over time, robots and chargers",
        title,
    )
}

/// `lines` as an SVG document, described for screen readers as `what: title` and
/// titled `title` (both escaped, like every text in it).
pub fn draw(lines: &Lines, what: &str, title: &str) -> String {
    let end_s = lines
        .robots
        .iter()
        .filter_map(|r| r.segments.last().map(|s| s.end_s))
        .fold(lines.horizon_s, f64::max)
        .max(1.0);
    let rows = lines.robots.len() + lines.chargers.len();
    let height = TOP + ROW * rows as f64 + AXIS;
    let x = |t: f64| LEFT + (WIDTH - LEFT - RIGHT) * t / end_s;
    let mut svg = String::new();
    let label = xml_escape(&format!("{what}: {title}"));
    let _ = write!(
        svg,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{WIDTH}\" height=\"{height}\" \
         viewBox=\"0 0 {WIDTH} {height}\" role=\"img\" aria-label=\"{label}\">\
         <title>{label}</title><rect width=\"100%\" height=\"100%\" fill=\"white\"/>\
         <text x=\"{LEFT}\" y=\"24\" {FONT} font-size=\"18\">{}</text>",
        xml_escape(&truncate(title, 90))
    );
    let now_s = lines.now_s.filter(|t| (0.0..=end_s).contains(t));
    legend(&mut svg, now_s.is_some());
    for (row, robot) in lines.robots.iter().enumerate() {
        let top = TOP + ROW * row as f64;
        robot_row(&mut svg, robot, &lines.releases, top, &x);
    }
    for (i, charger) in lines.chargers.iter().enumerate() {
        let top = TOP + ROW * (lines.robots.len() + i) as f64;
        row_label(&mut svg, top, &charger.id);
        for s in &charger.sessions {
            bar(
                &mut svg,
                x(s.start_s),
                x(s.end_s),
                top,
                CHARGE,
                Some(&s.robot),
            );
        }
    }
    axis(&mut svg, height - AXIS, end_s, &x);
    if let Some(t) = now_s {
        now_line(&mut svg, x(t), height - AXIS, t);
    }
    svg.push_str("</svg>");
    svg
}

/// A robot's row at `top`: its segments as bars, its SOC line, its groups' releases
/// and delays.
fn robot_row(
    svg: &mut String,
    robot: &RobotRow,
    releases: &[Release],
    top: f64,
    x: &dyn Fn(f64) -> f64,
) {
    row_label(svg, top, robot.id);
    for s in robot.segments {
        let (fill, text) = match s.kind {
            SegmentKind::Idle => (IDLE, None),
            SegmentKind::Drive => (DRIVE, s.group.clone()),
            SegmentKind::Charge => (CHARGE, s.c_rate.map(c_rate_label)),
        };
        bar(svg, x(s.start_s), x(s.end_s), top, fill, text.as_deref());
    }
    soc_line(svg, robot.segments, top, x);
    for g in releases.iter().filter(|g| g.robot == robot.id) {
        let (rx, sx) = (x(g.release_s), x(g.start_s));
        let _ = write!(
            svg,
            "<line x1=\"{rx:.1}\" y1=\"{:.1}\" x2=\"{rx:.1}\" y2=\"{:.1}\" stroke=\"{SOC}\" \
             stroke-width=\"1.5\"><title>{} released at {:.0} s</title></line>",
            top + 2.0,
            top + ROW - 2.0,
            xml_escape(g.group),
            g.release_s
        );
        if g.delay_s > 0.5 {
            let _ = write!(
                svg,
                "<rect class=\"delay\" x=\"{rx:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"4\" \
                 fill=\"{DELAY}\"><title>{} {:.0} s late</title></rect>",
                top + ROW - 6.0,
                (sx - rx).max(1.0),
                xml_escape(g.group),
                g.delay_s
            );
        }
    }
}

/// The vertical line at now, at `px` from the plot's top to `bottom`, with its time.
fn now_line(svg: &mut String, px: f64, bottom: f64, t: f64) {
    let _ = write!(
        svg,
        "<line class=\"now\" x1=\"{px:.1}\" y1=\"{:.1}\" x2=\"{px:.1}\" y2=\"{bottom:.1}\" \
         stroke=\"{NOW}\" stroke-width=\"2\" stroke-dasharray=\"5 3\">\
         <title>now: {:.0} s ({:.2} h) into the shift</title></line>\
         <text class=\"now\" x=\"{px:.1}\" y=\"{:.1}\" text-anchor=\"middle\" {FONT} \
         font-size=\"11\" fill=\"{NOW}\">now</text>",
        TOP - 4.0,
        t,
        t / 3600.0,
        TOP - 6.0
    );
}

fn legend(svg: &mut String, now: bool) {
    let items = [
        (DRIVE, "drive (group)"),
        (CHARGE, "charge (C-rate; on a charger: robot)"),
        (IDLE, "idle"),
        (DELAY, "delay after release"),
    ];
    let mut at = LEFT;
    for (fill, text) in items {
        let _ = write!(
            svg,
            "<rect x=\"{at:.1}\" y=\"38\" width=\"14\" height=\"12\" fill=\"{fill}\"/>\
             <text x=\"{:.1}\" y=\"49\" {FONT} font-size=\"12\">{text}</text>",
            at + 18.0
        );
        at += 30.0 + width_px(text, 12.0);
    }
    let _ = write!(
        svg,
        "<line x1=\"{at:.1}\" y1=\"44\" x2=\"{:.1}\" y2=\"44\" stroke=\"{SOC}\"/>\
         <text x=\"{:.1}\" y=\"49\" {FONT} font-size=\"12\">SOC (row bottom 0, top 1); tick: release</text>",
        at + 16.0,
        at + 20.0
    );
    if now {
        let at = at + 30.0 + width_px("SOC (row bottom 0, top 1); tick: release", 12.0);
        let _ = write!(
            svg,
            "<line x1=\"{at:.1}\" y1=\"44\" x2=\"{:.1}\" y2=\"44\" stroke=\"{NOW}\" \
             stroke-width=\"2\" stroke-dasharray=\"5 3\"/>\
             <text x=\"{:.1}\" y=\"49\" {FONT} font-size=\"12\">now</text>",
            at + 16.0,
            at + 20.0
        );
    }
}

fn row_label(svg: &mut String, top: f64, id: &str) {
    let _ = write!(
        svg,
        "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\" {FONT} font-size=\"12\">{}</text>\
         <line x1=\"{LEFT}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"#cccccc\"/>",
        LEFT - 6.0,
        top + ROW / 2.0 + 4.0,
        xml_escape(&truncate(id, 14)),
        top + ROW,
        WIDTH - RIGHT,
        top + ROW
    );
}

/// A bar from `x0` to `x1` in the row at `top`, with `text` inside when it fits.
fn bar(svg: &mut String, x0: f64, x1: f64, top: f64, fill: &str, text: Option<&str>) {
    let y = top + (ROW - BAR) / 2.0;
    let w = (x1 - x0).max(0.5);
    let tip = text.map(xml_escape).unwrap_or_default();
    let _ = write!(
        svg,
        "<rect x=\"{x0:.1}\" y=\"{y:.1}\" width=\"{w:.1}\" height=\"{BAR}\" fill=\"{fill}\">\
         <title>{tip}</title></rect>"
    );
    if let Some(t) = text {
        if width_px(t, 10.0) + 4.0 <= w {
            let _ = write!(
                svg,
                "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\" {FONT} font-size=\"10\" \
                 fill=\"white\">{}</text>",
                x0 + w / 2.0,
                y + BAR - 5.0,
                xml_escape(t)
            );
        }
    }
}

/// The robot's SOC across its row: 0 at the row's bottom, 1 at its top.
fn soc_line(svg: &mut String, segments: &[Segment], top: f64, x: &dyn Fn(f64) -> f64) {
    let y = |soc: f64| top + ROW - 2.0 - (ROW - 4.0) * soc.clamp(0.0, 1.0);
    let mut points = String::new();
    if let Some(first) = segments.first() {
        let _ = write!(points, "{:.1},{:.1}", x(first.start_s), y(first.soc_start));
    }
    for s in segments {
        let _ = write!(points, " {:.1},{:.1}", x(s.end_s), y(s.soc_end));
    }
    let _ = write!(
        svg,
        "<polyline class=\"soc\" points=\"{points}\" fill=\"none\" stroke=\"{SOC}\" \
         stroke-width=\"1\"/>"
    );
}

/// The time axis in hours, with a tick every hour (every few hours on long plans).
fn axis(svg: &mut String, at: f64, end_s: f64, x: &dyn Fn(f64) -> f64) {
    let hours = end_s / 3600.0;
    let step = tick_step_h(hours);
    let _ = write!(
        svg,
        "<line x1=\"{LEFT}\" y1=\"{at:.1}\" x2=\"{:.1}\" y2=\"{at:.1}\" stroke=\"#333333\"/>\
         <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\" {FONT} font-size=\"12\">time (h)</text>",
        WIDTH - RIGHT,
        WIDTH - RIGHT,
        at + 34.0
    );
    let mut h: f64 = 0.0;
    while h <= hours * (1.0 + 1e-12) {
        let px = x(h * 3600.0);
        let _ = write!(
            svg,
            "<line x1=\"{px:.1}\" y1=\"{at:.1}\" x2=\"{px:.1}\" y2=\"{:.1}\" stroke=\"#333333\"/>\
             <text x=\"{px:.1}\" y=\"{:.1}\" text-anchor=\"middle\" {FONT} font-size=\"11\">{h}</text>",
            at + 5.0,
            at + 18.0
        );
        h += step;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example() -> (FleetRequest, FleetResult) {
        // The example as the API serves it, read as plain JSON: a chart knows no HTTP.
        let plan: serde_json::Value =
            serde_json::from_str(include_str!("../../examples/fleet-plan-night-shift.json"))
                .unwrap();
        let request = serde_json::from_value(plan["request"].clone()).unwrap();
        (
            request,
            serde_json::from_value(plan["result"].clone()).unwrap(),
        )
    }

    #[test]
    fn every_segment_session_release_and_delay_is_drawn() {
        let (req, result) = example();
        let svg = gantt(&req, &result, "night <shift>");
        let segments: usize = result.plan.robots.iter().map(|r| r.segments.len()).sum();
        let sessions: usize = result.plan.chargers.iter().map(|c| c.sessions.len()).sum();
        let legend = 4;
        let delays = result
            .plan
            .groups
            .iter()
            .filter(|g| g.delay_s > 0.5)
            .count();
        assert_eq!(
            svg.matches("<rect x=").count(),
            segments + sessions + legend
        );
        assert_eq!(svg.matches("class=\"delay\"").count(), delays);
        assert_eq!(svg.matches("released at").count(), req.task_groups.len());
        assert_eq!(
            svg.matches("class=\"soc\"").count(),
            result.plan.robots.len()
        );
        assert!(svg.contains("night &lt;shift&gt;") && !svg.contains("<shift>"));
        for r in &result.plan.robots {
            assert!(svg.contains(&format!(">{}</text>", r.id)), "{}", r.id);
        }
        assert!(!svg.contains("class=\"now\""), "a fleet plan has no now");
    }

    #[test]
    fn sessions_derived_from_charge_segments_are_the_plans_own() {
        let (req, result) = example();
        let lines = Lines::of_plan(&req, &result);
        let ids: Vec<&str> = req.chargers.iter().map(|c| c.id.as_str()).collect();
        assert_eq!(sessions(&ids, &lines.robots), result.plan.chargers);
    }

    #[test]
    fn a_shift_is_drawn_as_a_fleet_plan_with_a_line_at_now() {
        use crate::model::shift::{GroupState, RobotLine};
        let (req, result) = example();
        let timeline = ShiftTimeline::of_plan(&result.plan, 0.0);
        let groups: Vec<ShiftGroup> = result
            .plan
            .groups
            .iter()
            .map(|g| ShiftGroup {
                id: g.id.clone(),
                release_s: g.start_s - g.delay_s,
                state: GroupState::Planned,
                robot: Some(g.robot.clone()),
                revision: Some(0),
            })
            .collect();
        let robots: Vec<&str> = timeline.robots.iter().map(|r| r.id.as_str()).collect();
        let chargers: Vec<&str> = req.chargers.iter().map(|c| c.id.as_str()).collect();
        let lines = Lines::of_shift(
            &robots,
            &chargers,
            &timeline,
            &groups,
            req.horizon_s,
            3600.0,
        );
        let shift = draw(&lines, "Shift over time", "night <shift>");
        let plan = gantt(&req, &result, "night <shift>");
        // The same rows, bars, releases and delays; a line at now besides.
        for element in [
            "<rect x=",
            "class=\"delay\"",
            "released at",
            "class=\"soc\"",
        ] {
            assert_eq!(
                shift.matches(element).count(),
                plan.matches(element).count(),
                "{element}"
            );
        }
        assert_eq!(shift.matches("<line class=\"now\"").count(), 1);
        assert!(shift.contains("now: 3600 s (1.00 h) into the shift"));
        // A robot with no line yet has an empty row; off the axis there is no now.
        let empty = ShiftTimeline {
            robots: vec![RobotLine {
                id: "amr-01".into(),
                segments: Vec::new(),
            }],
        };
        let lines = Lines::of_shift(&["amr-01", "amr-02"], &["c0"], &empty, &[], 600.0, 900.0);
        let svg = draw(&lines, "Shift over time", "t");
        assert!(!svg.contains("class=\"now\""), "now is past the axis");
        assert!(svg.contains(">amr-02</text>") && svg.contains(">c0</text>"));
    }
}
