//! Shifts (docs/fleet.md §9, `model::shift`): a revision keeps the committed part of the time
//! line, carries the live SOC through it, plans the rest with the fleet engine, and
//! loses no group nor serves one twice; the triggers fold and space revisions. The
//! figures are worked by hand here (SOC shifts, charge times), and the merged time lines
//! are checked by this file's own rules (continuity, chargers never shared), the
//! revisions' plans by the independent fleet checker.

use std::collections::HashMap;

use amr_planner::model::fleet::{solve_fleet, FleetRequest, FleetSchedule, Segment, SegmentKind};
use amr_planner::model::shift::{
    revise, Event, GroupState, LiveRobot, Reason, ReplanSettings, RobotLine, ShiftTimeline,
    Triggers,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

use crate::common::fleet::random_fleet;
use crate::fleet::fleet;
use crate::fleet_check::check_result;

const TOL: f64 = 1e-9;

fn seg(kind: SegmentKind, start: f64, end: f64, soc: (f64, f64)) -> Segment {
    Segment {
        kind,
        start_s: start,
        end_s: end,
        soc_start: soc.0,
        soc_end: soc.1,
        group: None,
        speed_mps: None,
        charger: None,
        c_rate: None,
    }
}

fn drive(group: &str, start: f64, end: f64, soc: (f64, f64)) -> Segment {
    Segment {
        group: Some(group.into()),
        speed_mps: Some(2.0),
        ..seg(SegmentKind::Drive, start, end, soc)
    }
}

fn charge(charger: &str, start: f64, end: f64, soc: (f64, f64)) -> Segment {
    Segment {
        charger: Some(charger.into()),
        c_rate: Some(3600.0 * (soc.1 - soc.0) / (end - start)),
        ..seg(SegmentKind::Charge, start, end, soc)
    }
}

fn live(id: &str, soc: f64, observed_s: f64) -> LiveRobot {
    LiveRobot {
        id: id.into(),
        usable: true,
        soc,
        observed_s,
    }
}

fn line(id: &str, segments: Vec<Segment>) -> RobotLine {
    RobotLine {
        id: id.into(),
        segments,
    }
}

/// One robot, one charger: idle to 100 s, g1 from 100 to 1 000 s (0.8 → 0.5), a charge
/// at c0 from 1 000 to 2 000 s (0.5 → 0.7), idle to the end; g2 released at 3 000 s.
fn one_robot() -> (FleetRequest, ShiftTimeline) {
    let shift = fleet(&json!({
        "horizon_s": 10_000, "robots": [{"id": "a", "vehicle": {"initial_soc": 0.8}}],
        "chargers": [{"id": "c0"}],
        "task_groups": [{"id": "g1", "distance_m": 1800, "release_s": 100},
                        {"id": "g2", "distance_m": 3000, "release_s": 3000}]}));
    let timeline = ShiftTimeline {
        robots: vec![line(
            "a",
            vec![
                seg(SegmentKind::Idle, 0.0, 100.0, (0.8, 0.8)),
                drive("g1", 100.0, 1000.0, (0.8, 0.5)),
                charge("c0", 1000.0, 2000.0, (0.5, 0.7)),
                seg(SegmentKind::Idle, 2000.0, 3000.0, (0.7, 0.7)),
                drive("g2", 3000.0, 4500.0, (0.7, 0.45)),
                seg(SegmentKind::Idle, 4500.0, 10_000.0, (0.45, 0.45)),
            ],
        )],
    };
    (shift, timeline)
}

#[test]
fn a_drift_moves_the_committed_socs_and_a_committed_charge_stops_at_its_target() {
    let (shift, timeline) = one_robot();
    // At 500 s the line gives 0.8 − 0.3·400/900; the robot says 0.1 less.
    let planned = 0.8 - 0.3 * 400.0 / 900.0;
    assert!((timeline.soc_at("a", 500.0).unwrap() - planned).abs() < TOL);
    // t = 500, t′ = 1 100: the idle, g1 and the charge (it starts at 1 000) are committed.
    let rev = revise(
        &shift,
        &timeline,
        &[live("a", planned - 0.1, 500.0)],
        500.0,
        600.0,
    );
    let segs = &rev.committed.robots[0].segments;
    assert_eq!(segs.len(), 3, "{segs:?}");
    assert_eq!(
        (segs[0].soc_start, segs[0].soc_end),
        (0.8, 0.8),
        "history keeps its SOC"
    );
    assert!((segs[1].soc_start - 0.7).abs() < TOL && (segs[1].soc_end - 0.4).abs() < TOL);
    assert!((segs[2].soc_start - 0.4).abs() < TOL && (segs[2].soc_end - 0.6).abs() < TOL);
    assert_eq!(
        (segs[2].start_s, segs[2].end_s),
        (1000.0, 2000.0),
        "times as planned"
    );
    let req = rev.request.as_ref().expect("g2 is left to plan");
    assert_eq!(req.horizon_s, 10_000.0 - 1100.0);
    assert!((req.robots[0].vehicle.initial_soc - 0.6).abs() < TOL);
    assert_eq!(
        req.robots[0].available_from_s, 900.0,
        "free at the charge's end"
    );
    assert_eq!(
        req.chargers[0].available_from_s, 900.0,
        "busy to the charge's end"
    );
    assert_eq!(req.task_groups.len(), 1);
    assert_eq!(req.task_groups[0].release_s, 3000.0 - 1100.0);
    let warm = &req.warm_start.as_ref().unwrap().robots[0];
    assert_eq!(warm.groups, vec!["g2".to_string()]);
    let states: HashMap<_, _> = rev
        .groups
        .iter()
        .map(|g| (g.id.as_str(), g.state))
        .collect();
    assert_eq!(
        states["g1"],
        GroupState::Committed,
        "its drive ends after t"
    );
    assert_eq!(states["g2"], GroupState::Planned);
    assert!(
        req.clone().normalized().is_ok(),
        "the revision's request validates"
    );

    // 0.1 more than planned: g1 ends at 0.6, the charge stops at its 0.7.
    let rev = revise(
        &shift,
        &timeline,
        &[live("a", planned + 0.1, 500.0)],
        500.0,
        600.0,
    );
    let segs = &rev.committed.robots[0].segments;
    assert!((segs[1].soc_end - 0.6).abs() < TOL && (segs[2].soc_start - 0.6).abs() < TOL);
    assert!((segs[2].soc_end - 0.7).abs() < TOL);
    // 0.25 more: g1 ends at 0.75, above the charge's target, and the charge adds nothing.
    let rev = revise(
        &shift,
        &timeline,
        &[live("a", planned + 0.25, 500.0)],
        500.0,
        600.0,
    );
    let segs = &rev.committed.robots[0].segments;
    assert!((segs[2].soc_start - 0.75).abs() < TOL && (segs[2].soc_end - 0.75).abs() < TOL);
    assert!((rev.request.unwrap().robots[0].vehicle.initial_soc - 0.75).abs() < TOL);
}

#[test]
fn a_done_group_is_done_and_an_idle_robot_is_free_at_t_prime() {
    let (shift, timeline) = one_robot();
    // t = 2 500: g1 ended before t, the charge too; the idle from 2 000 is cut at t′.
    let rev = revise(&shift, &timeline, &[live("a", 0.7, 2400.0)], 2500.0, 30.0);
    let segs = &rev.committed.robots[0].segments;
    assert_eq!(segs.last().unwrap().end_s, 2530.0);
    let states: HashMap<_, _> = rev
        .groups
        .iter()
        .map(|g| (g.id.as_str(), g.state))
        .collect();
    assert_eq!(states["g1"], GroupState::Done);
    let req = rev.request.as_ref().unwrap();
    assert_eq!(req.robots[0].available_from_s, 0.0);
    assert_eq!(
        req.chargers[0].available_from_s, 0.0,
        "its session ended before t′"
    );
    assert_eq!(
        req.solver.time_limit_s, 10.0,
        "the default, below lead_s / 2"
    );
    let short = revise(&shift, &timeline, &[live("a", 0.7, 2400.0)], 2500.0, 8.0);
    assert_eq!(
        short.request.unwrap().solver.time_limit_s,
        4.0,
        "at most lead_s / 2"
    );
    // Merged with the engine's plan: the line runs on from t′ without a gap, g2 once.
    let plan = solve_fleet(&req.clone().normalized().unwrap());
    let (merged, groups) = rev.merged(Some(&plan.plan));
    check_lines(&merged, &shift);
    assert!(groups.iter().all(|g| g.robot.as_deref() == Some("a")));
}

#[test]
fn an_unusable_robot_is_left_out_its_committed_group_at_risk_and_its_others_go_to_the_rest() {
    let shift = fleet(&json!({
        "horizon_s": 10_000,
        "robots": [{"id": "a"}, {"id": "b"}], "chargers": [{"id": "c0"}],
        "task_groups": [{"id": "g1", "distance_m": 1800, "release_s": 0},
                        {"id": "g2", "distance_m": 1800, "release_s": 5000},
                        {"id": "g3", "distance_m": 1800, "release_s": 6000, "robots": ["a"]}]}));
    let timeline = ShiftTimeline {
        robots: vec![
            line(
                "a",
                vec![
                    drive("g1", 0.0, 900.0, (0.8, 0.5)),
                    seg(SegmentKind::Idle, 900.0, 5000.0, (0.5, 0.5)),
                    drive("g2", 5000.0, 5900.0, (0.5, 0.2)),
                    seg(SegmentKind::Idle, 5900.0, 10_000.0, (0.2, 0.2)),
                ],
            ),
            line("b", vec![seg(SegmentKind::Idle, 0.0, 10_000.0, (0.8, 0.8))]),
        ],
    };
    let lost_a = LiveRobot {
        usable: false,
        ..live("a", 0.6, 400.0)
    };
    let rev = revise(
        &shift,
        &timeline,
        &[lost_a, live("b", 0.8, 400.0)],
        500.0,
        30.0,
    );
    let states: HashMap<_, _> = rev
        .groups
        .iter()
        .map(|g| (g.id.as_str(), g.state))
        .collect();
    assert_eq!(
        states["g1"],
        GroupState::AtRisk,
        "committed to a robot now unusable"
    );
    assert_eq!(states["g2"], GroupState::Planned, "goes to b");
    assert_eq!(states["g3"], GroupState::AtRisk, "only a may serve it");
    let req = rev.request.unwrap();
    assert_eq!(req.robots.len(), 1);
    assert_eq!(req.robots[0].id, "b");
    assert_eq!(req.task_groups.len(), 1);
    assert_eq!(req.task_groups[0].id.as_deref(), Some("g2"));
}

#[test]
fn a_robot_carried_below_its_reserve_charges_first_at_the_soonest_charger() {
    let shift = fleet(&json!({
        "horizon_s": 20_000, "robots": [{"id": "a"}],
        "chargers": [{"id": "slow", "max_c_rate": 0.5}, {"id": "fast"}],
        "task_groups": [{"id": "g1", "distance_m": 9000, "release_s": 5000}]}));
    let timeline = ShiftTimeline {
        robots: vec![line(
            "a",
            vec![seg(SegmentKind::Idle, 0.0, 20_000.0, (0.3, 0.3))],
        )],
    };
    // Live 0.1, under the reserve 0.2. The level: the reserve; the engine plans the rest.
    let rev = revise(&shift, &timeline, &[live("a", 0.1, 900.0)], 1000.0, 30.0);
    let segs = &rev.committed.robots[0].segments;
    let first = segs.last().unwrap();
    assert_eq!(first.kind, SegmentKind::Charge);
    assert_eq!(
        first.charger.as_deref(),
        Some("fast"),
        "ends sooner at 1 C than at 0.5 C"
    );
    // The default vehicle: C-rates up to 2.
    let level = 0.2;
    let end = 1030.0 + 3600.0 * (level - 0.1) / 2.0;
    assert_eq!(first.start_s, 1030.0);
    assert!((first.end_s - end).abs() < 1e-6 && (first.soc_end - level).abs() < TOL);
    let req = rev.request.unwrap();
    assert!((req.robots[0].vehicle.initial_soc - level).abs() < TOL);
    assert!((req.robots[0].available_from_s - (end - 1030.0)).abs() < 1e-6);
    let fast = req.chargers.iter().find(|c| c.id == "fast").unwrap();
    assert!((fast.available_from_s - (end - 1030.0)).abs() < 1e-6);
    assert!(req.normalized().is_ok());
    // Below the reserve by rounding only: no charge (it would hold a charger for
    // nothing), and the robot enters at the reserve.
    let rounding = 0.2 - 1e-15;
    let rev = revise(
        &shift,
        &timeline,
        &[live("a", rounding, 900.0)],
        1000.0,
        30.0,
    );
    assert!(rev.committed.robots[0]
        .segments
        .iter()
        .all(|s| s.kind != SegmentKind::Charge));
    let req = rev.request.unwrap();
    assert_eq!(req.robots[0].vehicle.initial_soc, 0.2);
    assert_eq!(req.robots[0].available_from_s, 0.0);
}

/// Every robot's line runs end to end; no charger holds two robots at once; no group
/// is driven twice; every SOC is a fraction.
fn check_lines(timeline: &ShiftTimeline, shift: &FleetRequest) {
    let mut sessions: HashMap<&str, Vec<(f64, f64, &str)>> = HashMap::new();
    let mut driven: HashMap<&str, &str> = HashMap::new();
    for r in &timeline.robots {
        for w in r.segments.windows(2) {
            assert!(
                (w[0].end_s - w[1].start_s).abs() < 1e-6,
                "{}: gap {w:?}",
                r.id
            );
        }
        if let Some(last) = r.segments.last() {
            assert!(
                last.end_s >= shift.horizon_s - 1e-6,
                "{} ends before H",
                r.id
            );
        }
        for s in &r.segments {
            assert!((0.0..=1.0).contains(&s.soc_start) && (0.0..=1.0).contains(&s.soc_end));
            if let Some(c) = &s.charger {
                sessions
                    .entry(c)
                    .or_default()
                    .push((s.start_s, s.end_s, &r.id));
            }
            if let Some(g) = &s.group {
                assert!(driven.insert(g, &r.id).is_none(), "{g} driven twice");
            }
        }
    }
    for (c, mut list) in sessions {
        list.sort_by(|a, b| a.0.total_cmp(&b.0));
        for w in list.windows(2) {
            assert!(w[0].1 <= w[1].0 + 1e-6, "charger {c} shared: {w:?}");
        }
    }
}

/// Revisions of the seeded random fleets at a random moment, from live states off the
/// plan by up to ±0.08 (and the first robot lost on odd seeds): each keeps the committed part's times and kinds, plans every
/// open group once, passes the independent checker, and merges into lines that run end
/// to end on chargers never shared.
#[test]
fn revisions_of_random_fleets_lose_no_group_serve_none_twice_and_keep_the_committed_part() {
    for seed in [3u64, 8, 21, 34, 55, 60] {
        let mut v = random_fleet(seed);
        v["solver"] = json!({"time_limit_s": 1.0});
        let shift = fleet(&v);
        let first = solve_fleet(&shift);
        let timeline = ShiftTimeline::of_plan(&first.plan, 0.0);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let t = rng.random_range(0.1..0.6) * shift.horizon_s;
        // On odd seeds the first robot is lost at t.
        let lost = if seed % 2 == 1 {
            shift.robots[0].id.clone()
        } else {
            String::new()
        };
        let states: Vec<LiveRobot> = shift
            .robots
            .iter()
            .map(|r| {
                let observed = t - rng.random_range(0.0..30.0);
                let planned = timeline.soc_at(&r.id, observed).unwrap();
                let soc = (planned + rng.random_range(-0.08..0.08)).clamp(0.0, 1.0);
                LiveRobot {
                    usable: r.id != lost,
                    ..live(&r.id, soc, observed)
                }
            })
            .collect();
        let rev = revise(&shift, &timeline, &states, t, 30.0);
        let start = t + 30.0;
        assert_eq!(rev.groups.len(), shift.task_groups.len(), "seed {seed}");
        for (old, new) in timeline.robots.iter().zip(&rev.committed.robots) {
            let kept: Vec<_> = old.segments.iter().filter(|s| s.start_s < start).collect();
            let tail = &new.segments[..kept.len()];
            for (a, b) in kept.iter().zip(tail) {
                assert_eq!((a.kind, a.start_s, &a.group), (b.kind, b.start_s, &b.group));
                if a.kind != SegmentKind::Idle {
                    assert_eq!(a.end_s, b.end_s, "seed {seed}: a committed end moved");
                }
            }
        }
        let plan: Option<FleetSchedule> = rev.request.as_ref().map(|req| {
            let req = req
                .clone()
                .normalized()
                .expect("the revision's request validates");
            let out = solve_fleet(&req);
            let (rv, ov) = (
                serde_json::to_value(&req).unwrap(),
                serde_json::to_value(&out).unwrap(),
            );
            if let Err(e) = check_result(&rv, &ov) {
                panic!("seed {seed}: infeasible revision plan {e:#?}");
            }
            out.plan
        });
        let (merged, groups) = rev.merged(plan.as_ref());
        check_lines(&merged, &shift);
        for g in &groups {
            let drives: Vec<&str> = merged
                .robots
                .iter()
                .filter(|r| {
                    r.segments
                        .iter()
                        .any(|s| s.group.as_deref() == Some(g.id.as_str()))
                })
                .map(|r| r.id.as_str())
                .collect();
            // Driven once, by its robot; a group at risk that no robot holds, by none.
            let expected: Vec<&str> = g.robot.as_deref().into_iter().collect();
            assert_eq!(drives, expected, "seed {seed}: {g:?}");
            let drive = merged
                .robots
                .iter()
                .flat_map(|r| &r.segments)
                .find(|s| s.group.as_deref() == Some(g.id.as_str()));
            match (g.state, drive) {
                (GroupState::Done, Some(d)) => assert!(d.end_s <= t, "seed {seed}: {g:?}"),
                (GroupState::Committed, Some(d)) => {
                    assert!(d.start_s < start && d.end_s > t, "seed {seed}: {g:?}")
                }
                (GroupState::Planned, Some(d)) => assert!(d.start_s >= start - 1e-6),
                (GroupState::AtRisk, _) => {
                    assert!(g.robot.is_none() || g.robot.as_deref() == Some(lost.as_str()))
                }
                (_, None) => panic!("seed {seed}: {g:?} is not driven"),
            }
        }
    }
}

fn triggers() -> (Triggers, ShiftTimeline) {
    let (_, timeline) = one_robot();
    let settings = ReplanSettings::default();
    let mut t = Triggers::new(settings, 10_000.0, 0.0);
    t.finished();
    (t, timeline)
}

fn state(soc: f64, observed_s: f64) -> Event {
    Event::State {
        robot: "a".into(),
        observed_s,
        soc,
    }
}

#[test]
fn drift_needs_two_states_in_a_row_and_causes_one_revision() {
    let (mut t, line) = triggers();
    // The line is at 0.7 from 2 000 to 3 000 s.
    t.hear(&line, state(0.6, 2100.0));
    t.hear(&line, state(0.68, 2130.0));
    t.hear(&line, state(0.6, 2160.0));
    assert!(
        t.due(2170.0).is_none(),
        "one drifting state, then one within 0.05"
    );
    for i in 0..10 {
        t.hear(&line, state(0.6, 2190.0 + 30.0 * i as f64));
    }
    let start = t.due(2500.0).expect("two in a row");
    assert_eq!(start.reason, Reason::Drift);
    assert_eq!(start.triggers.len(), 1, "one trigger however many states");
    assert_eq!(start.triggers[0].expected_soc, Some(0.7));
    // While it runs, nothing starts and drift is not counted; after, the count restarts.
    t.hear(&line, state(0.6, 2530.0));
    t.hear(&line, state(0.6, 2560.0));
    assert!(t.due(2600.0).is_none());
    t.finished();
    assert!(t.due(2600.0).is_none(), "nothing pending");
    t.hear(&line, state(0.6, 2590.0));
    assert!(t.due(2600.0).is_none(), "one state after the revision");
}

#[test]
fn triggers_fold_into_one_revision_spaced_by_the_interval_and_none_near_the_end() {
    let (mut t, line) = triggers();
    let started = t.due(100.0);
    assert!(started.is_none(), "nothing pending");
    t.hear(
        &line,
        Event::GroupsAdded {
            groups: vec!["g9".into()],
        },
    );
    t.hear(
        &line,
        Event::Usable {
            robot: "a".into(),
            usable: false,
        },
    );
    assert!(t.due(59.0).is_none(), "60 s after revision 0 at 0");
    let start = t.due(60.0).unwrap();
    assert_eq!(start.reason, Reason::GroupsAdded);
    assert_eq!(start.triggers.len(), 2);
    assert_eq!(start.triggers[1].reason, Reason::RobotUnusable);
    t.finished();
    t.hear(&line, Event::Manual);
    assert!(
        t.due(119.0).is_none(),
        "within min_interval_s of the last start"
    );
    assert!(t.due(120.0).is_some());
    t.finished();
    t.hear(&line, Event::Manual);
    assert!(t.due(10_000.0 - 29.0).is_none(), "past H − lead_s");
    assert_eq!(t.pending().len(), 1);
}
