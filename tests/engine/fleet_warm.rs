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

fn accepted(v: &Value) -> bool {
    parse_body::<FleetRequest>(v.to_string().as_bytes())
        .expect("parses")
        .normalized()
        .is_ok()
}

#[test]
fn a_warm_start_that_cannot_be_used_is_left_out_not_refused() {
    let req = sized_fleet(6, 36, 2, 2);
    let (_, out) = solve_checked(&req);
    let warm = warm_of(&out);
    assert!(accepted(&with_warm(&req, warm.clone())));
    // Robot 0 listed again after the others, with another robot's groups: the second
    // entry is left out, and every robot keeps its time line.
    let mut w = warm.clone();
    let mut again = w["robots"][1].clone();
    again["id"] = w["robots"][0]["id"].clone();
    w["robots"].as_array_mut().unwrap().push(again);
    let (_, after) = solve_checked(&with_warm(&req, w));
    assert_eq!(solves(&after), 0);
    // Robot 1 lists robot 0's first group too: robot 0 keeps it, robot 1's time line
    // (which would drive it) is not used, and robot 1 is solved again.
    let mut w = warm.clone();
    let g = w["robots"][0]["groups"][0].clone();
    w["robots"][1]["groups"]
        .as_array_mut()
        .unwrap()
        .insert(0, g);
    let (_, after) = solve_checked(&with_warm(&req, w));
    assert_eq!(solves(&after), 1);
    // A drive with no speed, and a time line whose drives are not its groups: not used.
    let mut w = warm.clone();
    let segs = w["robots"][0]["segments"].as_array_mut().unwrap();
    let d = segs.iter().position(|s| s["kind"] == "drive").unwrap();
    segs[d].as_object_mut().unwrap().remove("speed_mps");
    let groups = w["robots"][1]["groups"].as_array_mut().unwrap();
    groups.reverse();
    let (_, after) = solve_checked(&with_warm(&req, w));
    let reordered = groups_len(&warm, 1) > 1;
    assert_eq!(solves(&after), 1 + u64::from(reordered));
}

fn groups_len(warm: &Value, k: usize) -> usize {
    warm["robots"][k]["groups"].as_array().unwrap().len()
}

/// A small hand-built fleet: two robots that may charge at 0.25–1.0 C, two chargers,
/// eight groups spread over the shift with time to charge slowly (the fewest groups
/// of two robots that the local search, not the exhaustive one, plans).
fn two_robot_fleet() -> Value {
    let vehicle = |soc: f64| json!({"initial_soc": soc, "c_rate": {"min": 0.25, "max": 1.0}});
    let groups: Vec<Value> = [
        (7000, 0),
        (8000, 600),
        (9000, 3600),
        (7500, 5400),
        (8500, 9000),
        (9000, 12600),
        (8000, 18000),
        (9500, 21600),
    ]
    .iter()
    .enumerate()
    .map(|(g, (d, r))| json!({"id": format!("g{g}"), "distance_m": d, "release_s": r}))
    .collect();
    json!({
        "horizon_s": 28800,
        "robots": [{"id": "a", "vehicle": vehicle(0.55)}, {"id": "b", "vehicle": vehicle(0.5)}],
        "chargers": [{"id": "dock-1"}, {"id": "dock-2"}],
        "task_groups": groups,
        "solver": {"time_limit_s": 10}
    })
}

/// `warm` with every charge of its time lines at C-rate `c`.
fn charging_at(warm: &Value, c: f64) -> Value {
    let mut w = warm.clone();
    for r in w["robots"].as_array_mut().unwrap() {
        for s in r["segments"].as_array_mut().unwrap() {
            if s["kind"] == "charge" {
                s["c_rate"] = json!(c);
            }
        }
    }
    w
}

/// The C-rates of robot `id`'s charges in a result.
fn rates_of(out: &Value, id: &str) -> Vec<f64> {
    let robot = out["robots"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["id"] == id)
        .unwrap();
    robot["segments"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["kind"] == "charge")
        .map(|s| s["c_rate"].as_f64().unwrap())
        .collect()
}

#[test]
fn a_warm_start_from_a_fast_plan_re_plans_its_robot_fast_and_one_from_a_slow_plan_does_not() {
    let full = two_robot_fleet();
    let (_, before) = solve_checked(&without_group(&full, 7));
    let warm = warm_of(&before);
    for (c, fast) in [(1.0, true), (0.5, false)] {
        let (_, after) = solve_checked(&with_warm(&full, charging_at(&warm, c)));
        assert_eq!(after["solver"]["method"], "local_search", "c = {c}");
        // One search either way: the robot that takes g7 is solved, the other keeps its
        // time line.
        assert_eq!(solves(&after), 1, "c = {c}");
        let taker = after["robots"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["groups"].as_array().unwrap().contains(&json!("g7")))
            .unwrap();
        let id = taker["id"].as_str().unwrap();
        let rates = rates_of(&after, id);
        assert!(!rates.is_empty(), "c = {c}: {id} charges");
        // From a plan that charged only at c_max (1 C here), its re-plan does too; from
        // a slower plan it is planned at the robot's own rates, and charges slower.
        let at_max = rates.iter().all(|&r| r == 1.0);
        assert_eq!(at_max, fast, "c = {c}: robot {id} charges at {rates:?}");
    }
}

/// `warm` with its serving orders alone, no time line: as a shift's revision starts.
fn orders_alone(warm: &Value) -> Value {
    let mut w = warm.clone();
    for r in w["robots"].as_array_mut().unwrap() {
        r.as_object_mut().unwrap().remove("segments");
    }
    w
}

#[test]
fn a_warm_start_of_orders_alone_is_searched_in_both_variants() {
    for seed in 1..=4 {
        let full = sized_fleet(6, 36, 2, seed);
        let (_, before) = solve_checked(&without_group(&full, 17));
        let warm = orders_alone(&warm_of(&before));
        let (_, both) = solve_checked(&with_warm(&full, warm.clone()));
        // Every robot the warm start gives a group is solved again, in each variant.
        let serving = (0..6).filter(|&k| groups_len(&warm, k) > 0).count() as u64;
        assert!(
            solves(&both) >= 2 * serving,
            "seed {seed}: {}",
            solves(&both)
        );
        // The fast-charging variant on its own: the same robots with c^L = c_max (2 C,
        // the default chargers' and vehicles' fastest), which searches in that variant
        // alone. Not a theorem (the fast variant inside starts its step 3 from the first
        // search's charger-unaware plan), but on these four fleets the plan of both
        // variants is that plan: the robots' own C-rates alone give one 12–23 % dearer.
        let mut fast = with_warm(&full, warm);
        for r in fast["robots"].as_array_mut().unwrap() {
            r["vehicle"]["c_rate"] = json!({"min": 2.0, "max": 2.0});
        }
        let (_, fast) = solve_checked(&fast);
        assert!(
            total(&both) <= total(&fast) * (1.0 + 1e-9),
            "seed {seed}: {} above the fast variant's {}",
            total(&both),
            total(&fast)
        );
    }
}
