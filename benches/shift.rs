//! A revision's latency (docs/performance.md, "Shifts"): a K = 10, N = 100, C = 3 shift
//! (benches/common/fleet.rs's sized fleets, 94 groups known at the start, the other 6
//! added two at a time), revision 0 planned, then a revision every 15 minutes of the
//! shift, each read with one robot's live SOC 0.06 below its time line (a drift) and
//! every fourth with two groups added; each timed as the service runs it: `revise` and
//! the fleet solve under the request's time limit (at most `lead_s`/2),
//! `fleet::solve_fleet_with` (warm-started from the current plan, as the service solves it).
//!
//! `cargo bench --bench shift [-- SEEDS]` prints p50, p95 and the maximum (default 3
//! seeds).

mod common;

use std::time::Instant;

use amr_planner::model::fleet::engine::EngineOptions;
use amr_planner::model::fleet::{solve_fleet_with, FleetRequest};
use amr_planner::model::shift::{revise, LiveRobot, ReplanSettings, RobotLine, ShiftTimeline};
use amr_planner::model::validate::parse_body;

const EVERY_S: f64 = 900.0;
const DRIFT_SOC: f64 = 0.06;

fn fleet(v: &serde_json::Value) -> FleetRequest {
    parse_body::<FleetRequest>(v.to_string().as_bytes())
        .expect("parses")
        .normalized()
        .expect("valid")
}

/// One timed revision at `t`: the time line after it, and its wall time in ms.
fn timed(
    shift: &FleetRequest,
    line: &ShiftTimeline,
    live: &[LiveRobot],
    t: f64,
) -> (ShiftTimeline, f64) {
    let lead = if t == 0.0 {
        0.0
    } else {
        ReplanSettings::default().lead_s
    };
    let started = Instant::now();
    let rev = revise(shift, line, live, t, lead);
    let plan = rev.request.as_ref().map(|r| {
        let r = r
            .clone()
            .normalized()
            .expect("a revision's request is valid");
        solve_fleet_with(&r, &EngineOptions::default()).0.plan
    });
    let ms = started.elapsed().as_secs_f64() * 1e3;
    (rev.merged(plan.as_ref()).0, ms)
}

fn one_shift(seed: u64, times: &mut Vec<f64>) {
    let full = fleet(&common::fleet::sized_fleet(10, 100, 3, seed));
    let h = full.horizon_s;
    let mut shift = full.clone();
    let mut extra: Vec<_> = shift.task_groups.split_off(94);
    let mut line = ShiftTimeline {
        robots: (full.robots.iter())
            .map(|r| RobotLine {
                id: r.id.clone(),
                segments: vec![amr_planner::model::fleet::Segment {
                    kind: amr_planner::model::fleet::SegmentKind::Idle,
                    start_s: 0.0,
                    end_s: h,
                    soc_start: r.vehicle.initial_soc,
                    soc_end: r.vehicle.initial_soc,
                    group: None,
                    speed_mps: None,
                    charger: None,
                    c_rate: None,
                }],
            })
            .collect(),
    };
    let live0: Vec<LiveRobot> = (full.robots.iter())
        .map(|r| LiveRobot {
            id: r.id.clone(),
            usable: true,
            soc: r.vehicle.initial_soc,
            observed_s: 0.0,
        })
        .collect();
    let (l, ms) = timed(&shift, &line, &live0, 0.0);
    line = l;
    eprintln!("seed {seed} revision 0: {ms:.0} ms");
    let mut i = 0;
    let mut t = EVERY_S;
    while t < h - ReplanSettings::default().lead_s {
        i += 1;
        if i % 4 == 0 && !extra.is_empty() {
            let mut two: Vec<_> = extra.drain(..2.min(extra.len())).collect();
            for g in &mut two {
                g.release_s = g.release_s.max(t);
            }
            shift.task_groups.extend(two);
        }
        let drifting = i % full.robots.len();
        let live: Vec<LiveRobot> = (full.robots.iter().enumerate())
            .map(|(k, r)| {
                let planned = line.soc_at(&r.id, t).unwrap_or(r.vehicle.initial_soc);
                let drift = if k == drifting { DRIFT_SOC } else { 0.0 };
                LiveRobot {
                    id: r.id.clone(),
                    usable: true,
                    soc: (planned - drift).max(0.0),
                    observed_s: t,
                }
            })
            .collect();
        let (l, ms) = timed(&shift, &line, &live, t);
        line = l;
        times.push(ms);
        t += EVERY_S;
    }
}

fn main() {
    let seeds: u64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(3);
    let mut times = Vec::new();
    for seed in 1..=seeds {
        one_shift(seed, &mut times);
    }
    times.sort_by(f64::total_cmp);
    let at = |q: f64| times[((q * times.len() as f64).ceil() as usize).clamp(1, times.len()) - 1];
    println!(
        "revisions {}: p50 {:.0} ms, p95 {:.0} ms, max {:.0} ms",
        times.len(),
        at(0.5),
        at(0.95),
        times[times.len() - 1]
    );
}
