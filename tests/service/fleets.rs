//! `/fleet-plans` end to end on both backends (docs/api.md "Fleet plans"): queued,
//! solved by the same workers as plans and read back (the plan passes the independent
//! checker), listed apart from plans, replayed by Idempotency-Key, refused with field
//! paths, cancelled while running and deleted.

use std::time::Duration;

use serde_json::{json, Value};

use crate::common::{assert_problem, Backend, Options, TestServer};
use crate::fleet_check::check_result;

const NIGHT_SHIFT: &str = include_str!("../../examples/fleet-night-shift.json");

async fn post(server: &TestServer, body: &str, key: Option<&str>) -> reqwest::Response {
    let mut r = reqwest::Client::new()
        .post(server.http.url("/fleet-plans"))
        .header("content-type", "application/json")
        .body(body.to_string());
    if let Some(key) = key {
        r = r.header("idempotency-key", key);
    }
    r.send().await.unwrap()
}

async fn wait_final(server: &TestServer, id: &str) -> Value {
    let r = reqwest::Client::new()
        .get(server.http.url(&format!("/fleet-plans/{id}")))
        .header("prefer", "wait=20")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["preference-applied"], "wait=20");
    r.json().await.unwrap()
}

async fn a_fleet_plan_is_queued_solved_and_read_back(backend: Backend) {
    let server = TestServer::start(Options::on(backend)).await;
    let r = post(&server, NIGHT_SHIFT, Some("night-1")).await;
    assert_eq!(r.status(), 202);
    let location = r.headers()["location"].to_str().unwrap().to_string();
    let queued: Value = r.json().await.unwrap();
    let id = queued["id"].as_str().unwrap().to_string();
    assert_eq!(location, format!("/fleet-plans/{id}"));
    assert_eq!(queued["request"]["robots"][0]["vehicle"]["final_soc"], 0.7);
    let done = wait_final(&server, &id).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let request: Value = serde_json::from_str(NIGHT_SHIFT).unwrap();
    check_result(&request, &done["result"]).unwrap();
    // The same result as the engine's, but for its wall time.
    let req = amr_planner::model::validate::parse_body::<amr_planner::model::fleet::FleetRequest>(
        NIGHT_SHIFT.as_bytes(),
    )
    .unwrap()
    .normalized()
    .unwrap();
    let engine = serde_json::to_value(amr_planner::model::fleet::solve_fleet(&req)).unwrap();
    assert_eq!(done["result"]["objective"], engine["objective"]);
    assert_eq!(done["result"]["robots"], engine["robots"]);

    // Its Gantt chart: a row per robot and per charger, nothing that runs.
    let r = server
        .http
        .get(&format!("/fleet-plans/{id}/gantt.svg"))
        .await;
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "image/svg+xml");
    assert!(r.headers()["content-security-policy"]
        .to_str()
        .unwrap()
        .starts_with("default-src 'none'"));
    let svg = r.text().await.unwrap();
    assert!(svg.starts_with("<svg") && !svg.contains("<script"));
    for robot in ["amr-01", "amr-02", "amr-03", "amr-04", "dock-1", "dock-2"] {
        assert!(svg.contains(&format!(">{robot}</text>")), "{robot}");
    }
    assert_problem(server.http.get("/fleet-plans/nope/gantt.svg").await, 404).await;

    // The metrics count it apart from plans.
    let metrics = server.http.get("/metrics").await.text().await.unwrap();
    assert!(
        metrics.contains("amr_planner_fleet_plans{status=\"succeeded\"} 1"),
        "{metrics}"
    );

    // A plan and a fleet plan never share an id, nor a list.
    assert_eq!(server.http.get(&format!("/plans/{id}")).await.status(), 404);
    let plan_id = server.http.accept(crate::common::PAPER_5).await;
    let r = server.http.get(&format!("/fleet-plans/{plan_id}")).await;
    assert_problem(r, 404).await;
    let fleets: Value = server.http.get("/fleet-plans").await.json().await.unwrap();
    let ids: Vec<&str> = fleets["fleet_plans"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["id"].as_str().unwrap())
        .collect();
    assert_eq!(ids, [id.as_str()]);
    let plans: Value = server.http.get("/plans").await.json().await.unwrap();
    assert!(plans["plans"]
        .as_array()
        .unwrap()
        .iter()
        .all(|p| p["id"] != id));

    // The key replays the same fleet plan; with another body it is refused.
    let again: Value = post(&server, NIGHT_SHIFT, Some("night-1"))
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(again["id"], id);
    let other = NIGHT_SHIFT.replace("\"horizon_s\": 28800", "\"horizon_s\": 28801");
    assert_problem(post(&server, &other, Some("night-1")).await, 422).await;
    server.stop().await;
}

async fn bad_fleet_input_is_a_422_with_its_field(backend: Backend) {
    let server = TestServer::start(Options::on(backend)).await;
    let body = json!({"horizon_s": 100, "robots": [], "chargers": [{"id": "d"}],
                      "task_groups": [{"distance_m": 10, "release_s": 0}]});
    let problem = assert_problem(post(&server, &body.to_string(), None).await, 422).await;
    let fields: Vec<&str> = problem["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["field"].as_str().unwrap())
        .collect();
    assert!(fields.contains(&"robots"), "{problem}");
    assert_problem(post(&server, "{not json", None).await, 400).await;
    let listed: Value = server.http.get("/fleet-plans").await.json().await.unwrap();
    assert!(listed["fleet_plans"].as_array().unwrap().is_empty());
    server.stop().await;
}

async fn a_running_fleet_plan_is_cancelled_then_deleted(backend: Backend) {
    let server = TestServer::start(Options::on(backend)).await;
    // 50 robots and 1 000 groups search for their whole 20 s.
    let mut big = crate::seeded_fleets::sized_fleet(50, 1000, 10, 3);
    big["solver"]["time_limit_s"] = json!(20);
    let r = post(&server, &big.to_string(), None).await;
    assert_eq!(r.status(), 202);
    let id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let path = format!("/fleet-plans/{id}");
    let started = std::time::Instant::now();
    loop {
        let plan: Value = server.http.get(&path).await.json().await.unwrap();
        if plan["status"] == "running" {
            break;
        }
        assert!(started.elapsed() < Duration::from_secs(60), "{plan}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let r = server.http.post_empty(&format!("{path}/cancel")).await;
    assert_eq!(r.status(), 200);
    let cancelled: Value = r.json().await.unwrap();
    assert_eq!(cancelled["status"], "cancelled");
    let r = server.http.post_empty(&format!("{path}/cancel")).await;
    assert_problem(r, 409).await;
    assert_problem(server.http.get(&format!("{path}/gantt.svg")).await, 409).await;
    assert_eq!(server.http.delete(&path).await.status(), 204);
    assert_problem(server.http.get(&path).await, 404).await;
    assert_problem(server.http.delete(&path).await, 404).await;
    server.stop().await;
}

async fn retention_sweeps_finished_fleet_plans(backend: Backend) {
    let server = TestServer::start(Options {
        backend,
        configure: Box::new(|c| {
            c.retain_finished_for = amr_planner::retention::Retention(Some(Duration::from_secs(1)));
        }),
        ..Options::on(backend)
    })
    .await;
    let r = post(&server, NIGHT_SHIFT, Some("swept")).await;
    let id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(wait_final(&server, &id).await["status"], "succeeded");
    let path = format!("/fleet-plans/{id}");
    let started = std::time::Instant::now();
    while server.http.get(&path).await.status() != 404 {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "{id} never swept"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    // Its key went with it: the same key queues a new fleet plan.
    let again: Value = post(&server, NIGHT_SHIFT, Some("swept"))
        .await
        .json()
        .await
        .unwrap();
    assert_ne!(again["id"], id.as_str());
    server.stop().await;
}

/// Posts a fleet request and waits for its final state.
async fn solved(server: &TestServer, body: &str) -> Value {
    let r = post(server, body, None).await;
    assert_eq!(r.status(), 202);
    let id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    wait_final(server, &id).await
}

/// A client re-plans from the plan it has: the earlier result's robots (id, groups,
/// segments) as the warm start of the same request solve no robot again, and the plan is
/// no worse (docs/fleet.md §6, "Warm start").
async fn a_fleet_plan_warm_started_from_an_earlier_result_solves_no_robot(backend: Backend) {
    let server = TestServer::start(Options::on(backend)).await;
    let first = solved(&server, NIGHT_SHIFT).await;
    assert_eq!(first["status"], "succeeded", "{first}");
    let mut request: Value = serde_json::from_str(NIGHT_SHIFT).unwrap();
    let robots: Vec<Value> = first["result"]["robots"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| json!({"id": r["id"], "groups": r["groups"], "segments": r["segments"]}))
        .collect();
    request["warm_start"] = json!({ "robots": robots });
    let again = solved(&server, &request.to_string()).await;
    assert_eq!(again["status"], "succeeded", "{again}");
    check_result(&request, &again["result"]).unwrap();
    let total = |v: &Value| v["result"]["objective"]["total_ah"].as_f64().unwrap();
    assert!(total(&again) <= total(&first) * (1.0 + 1e-9));
    // From scratch every robot is solved, once per search (docs/fleet.md §6).
    assert!(first["result"]["solver"]["robot_solves"].as_u64().unwrap() >= 4);
    assert_eq!(again["result"]["solver"]["robot_solves"], 0);
    server.stop().await;
}

on_both_backends! {
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_fleet_plan_warm_started_from_an_earlier_result_solves_no_robot,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    retention_sweeps_finished_fleet_plans,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_fleet_plan_is_queued_solved_and_read_back,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    bad_fleet_input_is_a_422_with_its_field,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_running_fleet_plan_is_cancelled_then_deleted,
}
