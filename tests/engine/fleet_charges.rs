//! Charging ahead (docs/fleet.md §6, step 3): SOC moved from a charge that queues at a
//! shared charger to an earlier one, in the charger's idle time. Each plan passes the
//! independent checker (`fleet_check.rs`, through `solve_checked`).

use serde_json::{json, Value};

use crate::fleet::solve_checked;

/// Two robots and one charger at 1 C (no rate to choose). Each robot, at 0.5, drives
/// 12 km (0.25 of SOC) at 0, 1.2 km (0.025) at 17 000 s and 12 km at 18 500 s, and may
/// end at its reserve 0.2. After its second drive (17 000–17 600 s) it is at 0.225 and
/// needs 0.45 for the third: 0.225 of charge, 810 s at 1 C. Both robots' own plans
/// charge just before the third drive, in [17 600, 18 500] s: 900 s of charger for
/// 1 620 s of charge, so one of them is 810 s late. A plan where one robot charges the
/// same 0.225 before its second drive (it idles from 6 000 s to 17 000 s, the charger
/// too) is late nowhere.
fn two_robots_one_charger() -> Value {
    let vehicle = json!({"initial_soc": 0.5, "final_soc": 0.2, "c_rate": {"min": 1.0, "max": 1.0}});
    let groups: Vec<Value> = ["a", "b"]
        .iter()
        .flat_map(|r| {
            [(1, 12000.0, 0.0), (2, 1200.0, 17000.0), (3, 12000.0, 18500.0)].map(|(i, d, t)| {
                json!({"id": format!("{r}{i}"), "distance_m": d, "release_s": t, "robots": [r]})
            })
        })
        .collect();
    json!({
        "horizon_s": 28800,
        "robots": [{"id": "a", "vehicle": vehicle}, {"id": "b", "vehicle": vehicle}],
        "chargers": [{"id": "dock"}],
        "task_groups": groups
    })
}

#[test]
fn a_charge_that_would_queue_is_made_ahead_in_the_chargers_idle_time() {
    let req = two_robots_one_charger();
    let (r, out) = solve_checked(&req);
    assert_eq!(r.plan.estimate.total_delay_s, 0.0, "{out}");
    // One robot charges before its second drive: a charge that ends by 17 000 s.
    let early = r
        .plan
        .robots
        .iter()
        .flat_map(|p| &p.segments)
        .filter(|s| s.c_rate.is_some() && s.end_s <= 17000.0 + 1e-9)
        .count();
    assert_eq!(early, 1, "{out}");
    // The charger-unaware plan (the robots' own plans on the one charger) is 810 s
    // late: λ = 0.1 Ah/h prices that 0.0225 Ah, which the plan saves but for its fade.
    let unaware = &r.comparisons.charger_unaware.schedule;
    assert!(
        (unaware.estimate.total_delay_s - 810.0).abs() < 1e-6,
        "{out}"
    );
    let saved = unaware.objective.total_ah - r.plan.objective.total_ah;
    assert!(saved > 0.0225 - 1e-3, "saved {saved} Ah");
}
