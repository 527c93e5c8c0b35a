//! The warm start (docs/fleet.md §6, "Warm start"): an earlier plan's serving orders and
//! time lines as the place the search starts. Each plan passes the independent checker
//! (`fleet_check.rs`, through `solve_checked`); a robot whose groups and battery did
//! not change is not solved again; a time line that no longer fits is not used; bad
//! warm starts get their field paths.

use amr_planner::model::fleet::FleetRequest;
use amr_planner::model::validate::parse_body;
use serde_json::{json, Value};

use crate::common::fleet::{sized_fleet, warm_start_of as warm_of, without_group};
use crate::fleet::solve_checked;

fn with_warm(req: &Value, warm: Value) -> Value {
    let mut r = req.clone();
    r["warm_start"] = warm;
    r
}

fn solves(out: &Value) -> u64 {
    out["solver"]["robot_solves"].as_u64().unwrap()
}

fn total(out: &Value) -> f64 {
    out["objective"]["total_ah"].as_f64().unwrap()
}

/// The robots whose groups differ between two results.
fn changed_robots(a: &Value, b: &Value) -> usize {
    let groups = |o: &Value| -> Vec<Value> {
        o["robots"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["groups"].clone())
            .collect()
    };
    groups(a)
        .iter()
        .zip(groups(b))
        .filter(|(x, y)| **x != *y)
        .count()
}

#[test]
fn a_plan_one_group_away_solves_only_the_robot_that_takes_the_group() {
    for seed in 1..=4 {
        let full = sized_fleet(6, 36, 2, seed);
        let small = without_group(&full, 17);
        let (_, before) = solve_checked(&small);
        let (_, after) = solve_checked(&with_warm(&full, warm_of(&before)));
        assert_eq!(after["solver"]["method"], "local_search", "seed {seed}");
        // One robot takes the new group and is solved; every other robot keeps its
        // time line (the moves at the final fidelity may change one or two more, but
        // step 1 solves none of them).
        assert_eq!(solves(&after), 1, "seed {seed}");
        assert!(
            changed_robots(&before, &after) >= 1,
            "seed {seed}: some robot serves the new group"
        );
        // From scratch, every robot with a group is solved.
        let (_, scratch) = solve_checked(&full);
        assert!(solves(&scratch) >= 5, "seed {seed}: {}", solves(&scratch));
    }
}

#[test]
fn a_plan_warm_started_from_its_own_result_is_no_worse_and_solves_no_robot() {
    for seed in 5..=8 {
        let req = sized_fleet(6, 36, 2, seed);
        let (_, first) = solve_checked(&req);
        let (_, again) = solve_checked(&with_warm(&req, warm_of(&first)));
        assert_eq!(solves(&again), 0, "seed {seed}");
        assert!(
            total(&again) <= total(&first) * (1.0 + 1e-9),
            "seed {seed}: {} above {}",
            total(&again),
            total(&first)
        );
    }
}

#[test]
fn a_time_line_from_another_battery_state_is_not_used() {
    let req = sized_fleet(6, 36, 2, 9);
    let (_, first) = solve_checked(&req);
    let mut moved = req.clone();
    // Robot 0's battery is not where its time line starts: it is solved again.
    let soc = moved["robots"][0]["vehicle"]["initial_soc"]
        .as_f64()
        .unwrap();
    moved["robots"][0]["vehicle"]["initial_soc"] = json!(soc - 0.01);
    let (_, again) = solve_checked(&with_warm(&moved, warm_of(&first)));
    assert_eq!(solves(&again), 1);
}

#[test]
fn ids_the_request_does_not_have_are_left_out() {
    let full = sized_fleet(4, 20, 2, 3);
    let (_, before) = solve_checked(&full);
    let mut warm = warm_of(&before);
    warm["robots"]
        .as_array_mut()
        .unwrap()
        .push(json!({"id": "amr-left", "groups": ["g-old"]}));
    // A group robot 0 drove is done since: its time line is not used, it is solved
    // again; a robot that left is left out.
    let done = before["robots"][0]["groups"][0]
        .as_str()
        .unwrap()
        .to_string();
    let mut smaller = full.clone();
    smaller["task_groups"]
        .as_array_mut()
        .unwrap()
        .retain(|g| g["id"] != done.as_str());
    let (_, after) = solve_checked(&with_warm(&smaller, warm));
    assert_eq!(solves(&after), 1);
}

fn rejected(v: &Value) -> Vec<String> {
    match parse_body::<FleetRequest>(v.to_string().as_bytes()) {
        Err(e) => vec![format!("parse: {e:?}")],
        Ok(req) => match req.normalized() {
            Ok(_) => Vec::new(),
            Err(errors) => errors.into_iter().map(|e| e.field).collect(),
        },
    }
}

#[test]
fn bad_warm_starts_get_their_field_paths() {
    let req = sized_fleet(3, 9, 1, 2);
    let (_, out) = solve_checked(&req);
    let warm = warm_of(&out);
    assert!(rejected(&with_warm(&req, warm.clone())).is_empty());
    // A robot listed twice.
    let mut w = warm.clone();
    let first = w["robots"][0].clone();
    w["robots"].as_array_mut().unwrap().push(first);
    assert!(rejected(&with_warm(&req, w)).contains(&"warm_start.robots[3].id".to_string()));
    // A group listed twice (on another robot), without time lines.
    let g = warm["robots"][0]["groups"][0].clone();
    let w = json!({"robots": [
        {"id": warm["robots"][0]["id"], "groups": [g]},
        {"id": warm["robots"][1]["id"], "groups": [g]},
    ]});
    assert_eq!(
        rejected(&with_warm(&req, w)),
        vec!["warm_start.robots[1].groups[0]".to_string()]
    );
    // A drive with no speed, and a time line that drives other groups.
    let mut w = warm.clone();
    let segs = w["robots"][0]["segments"].as_array_mut().unwrap();
    let d = segs.iter().position(|s| s["kind"] == "drive").unwrap();
    segs[d].as_object_mut().unwrap().remove("speed_mps");
    assert_eq!(
        rejected(&with_warm(&req, w)),
        vec![format!("warm_start.robots[0].segments[{d}].speed_mps")]
    );
    let mut w = warm;
    w["robots"][0]["groups"] = json!([]);
    assert_eq!(
        rejected(&with_warm(&req, w)),
        vec!["warm_start.robots[0].segments".to_string()]
    );
}
