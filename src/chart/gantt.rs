//! The Gantt chart of a fleet plan (`GET /fleet-plans/{id}/gantt.svg`): a row per robot
//! and per charger against time. A robot's row shows its drives (with the group's id),
//! charges (with the C-rate) and idle time as bars, its SOC as a line across the row,
//! each of its groups' releases as a tick and each delay as a red bar from the release
//! to the start. A charger's row shows its sessions, each with the robot's id. Written
//! out as SVG elements (rectangles, lines, text) so that every element is plain to test.

use std::fmt::Write;

use super::{c_rate_label, tick_step_h, truncate, xml_escape};
use crate::model::fleet::{FleetRequest, FleetResult, SegmentKind};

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
const FONT: &str = "font-family=\"sans-serif\"";

/// Roughly the width of `text` at `size` px (an average sans-serif glyph).
fn width_px(text: &str, size: f64) -> f64 {
    0.56 * size * text.chars().count() as f64
}

/// The chart as an SVG document, titled `title` (escaped, like every text in it).
pub fn gantt(request: &FleetRequest, result: &FleetResult, title: &str) -> String {
    let plan = &result.plan;
    let end_s = plan
        .robots
        .iter()
        .filter_map(|r| r.segments.last().map(|s| s.end_s))
        .fold(request.horizon_s, f64::max)
        .max(1.0);
    let rows = plan.robots.len() + plan.chargers.len();
    let height = TOP + ROW * rows as f64 + AXIS;
    let x = |t: f64| LEFT + (WIDTH - LEFT - RIGHT) * t / end_s;
    let mut svg = String::new();
    let label = xml_escape(&format!(
        "Fleet plan over time, robots and chargers: {title}"
    ));
    let _ = write!(
        svg,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{WIDTH}\" height=\"{height}\" \
         viewBox=\"0 0 {WIDTH} {height}\" role=\"img\" aria-label=\"{label}\">\
         <title>{label}</title><rect width=\"100%\" height=\"100%\" fill=\"white\"/>\
         <text x=\"{LEFT}\" y=\"24\" {FONT} font-size=\"18\">{}</text>",
        xml_escape(&truncate(title, 90))
    );
    legend(&mut svg);
    for (row, robot) in plan.robots.iter().enumerate() {
        let top = TOP + ROW * row as f64;
        row_label(&mut svg, top, &robot.id);
        for s in &robot.segments {
            let (fill, text) = match s.kind {
                SegmentKind::Idle => (IDLE, None),
                SegmentKind::Drive => (DRIVE, s.group.clone()),
                SegmentKind::Charge => (CHARGE, s.c_rate.map(c_rate_label)),
            };
            bar(
                &mut svg,
                x(s.start_s),
                x(s.end_s),
                top,
                fill,
                text.as_deref(),
            );
        }
        soc_line(&mut svg, robot, top, &x);
        for g in result.plan.groups.iter().filter(|g| g.robot == robot.id) {
            let release = g.start_s - g.delay_s;
            let (rx, sx) = (x(release), x(g.start_s));
            let _ = write!(
                svg,
                "<line x1=\"{rx:.1}\" y1=\"{:.1}\" x2=\"{rx:.1}\" y2=\"{:.1}\" stroke=\"{SOC}\" \
                 stroke-width=\"1.5\"><title>{} released at {:.0} s</title></line>",
                top + 2.0,
                top + ROW - 2.0,
                xml_escape(&g.id),
                release
            );
            if g.delay_s > 0.5 {
                let _ = write!(
                    svg,
                    "<rect class=\"delay\" x=\"{rx:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"4\" \
                     fill=\"{DELAY}\"><title>{} {:.0} s late</title></rect>",
                    top + ROW - 6.0,
                    (sx - rx).max(1.0),
                    xml_escape(&g.id),
                    g.delay_s
                );
            }
        }
    }
    for (i, charger) in plan.chargers.iter().enumerate() {
        let top = TOP + ROW * (plan.robots.len() + i) as f64;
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
    svg.push_str("</svg>");
    svg
}

fn legend(svg: &mut String) {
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
fn soc_line(
    svg: &mut String,
    robot: &crate::model::fleet::RobotPlan,
    top: f64,
    x: &dyn Fn(f64) -> f64,
) {
    let y = |soc: f64| top + ROW - 2.0 - (ROW - 4.0) * soc.clamp(0.0, 1.0);
    let mut points = String::new();
    if let Some(first) = robot.segments.first() {
        let _ = write!(points, "{:.1},{:.1}", x(first.start_s), y(first.soc_start));
    }
    for s in &robot.segments {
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
    }
}
