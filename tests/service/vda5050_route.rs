//! `GET /fleet-plans/{id}/vda5050` on both backends (docs/api.md "Telling the robots"):
//! a solved fleet plan rendered at a `starts_at`, every message valid against the
//! standard's schema; 404, 409 while it has no result, 422 at `starts_at`, 400 for a
//! malformed query; behind the API keys.

use serde_json::Value;

use crate::common::vda5050_schema::{load, violations};
use crate::common::{assert_problem, one_plan_held_running, Backend, Options, TestServer};

const NIGHT_SHIFT: &str = include_str!("../../examples/fleet-night-shift.json");

async fn post_fleet(server: &TestServer, body: &str) -> String {
    let r = reqwest::Client::new()
        .post(server.http.url("/fleet-plans"))
        .header("content-type", "application/json")
        .body(body.to_string())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string()
}

/// The field paths of a 422 problem.
fn fields(problem: &Value) -> Vec<String> {
    problem["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["field"].as_str().unwrap().to_string())
        .collect()
}

async fn a_solved_fleet_plan_is_rendered_for_its_robots(backend: Backend) {
    let server = TestServer::start(Options::on(backend)).await;
    let id = post_fleet(&server, NIGHT_SHIFT).await;
    let done = server
        .http
        .wait_for_at("/fleet-plans", &id, |s| s != "queued" && s != "running")
        .await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let path = format!("/fleet-plans/{id}/vda5050");
    // Any offset; the messages are in UTC.
    let r = server
        .http
        .get(&format!("{path}?starts_at=2026-12-16T23:00:00%2B01:00"))
        .await;
    assert_eq!(r.status(), 200);
    let rendering: Value = r.json().await.unwrap();
    assert_eq!(rendering["fleet_plan"], id.as_str());
    assert_eq!(rendering["starts_at"], "2026-12-16T22:00:00Z");
    assert_eq!(rendering["version"], "2.1.0");
    let robots = rendering["robots"].as_array().unwrap();
    let ids: Vec<&str> = robots.iter().map(|r| r["id"].as_str().unwrap()).collect();
    assert_eq!(ids, ["amr-01", "amr-02", "amr-03", "amr-04"]);
    let schema = load("instantActions");
    for (robot, planned) in robots
        .iter()
        .zip(done["result"]["robots"].as_array().unwrap())
    {
        let charges: Vec<&Value> = planned["segments"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|s| s["kind"] == "charge")
            .collect();
        assert_eq!(robot["charges"].as_array().unwrap().len(), charges.len());
        for (charge, planned) in robot["charges"].as_array().unwrap().iter().zip(&charges) {
            assert_eq!(charge["soc_end"], planned["soc_end"]);
            assert_eq!(charge["c_rate"], planned["c_rate"]);
        }
        for message in robot["messages"].as_array().unwrap() {
            let m = &message["instantActions"];
            assert_eq!(violations(&schema, m), Vec::<String>::new(), "{m}");
        }
        // None of these robots is registered: no identity, no message.
        assert_eq!(robot["status"], "unregistered", "{robot}");
        assert!(robot["messages"].as_array().unwrap().is_empty());
    }

    // Bad starts_at: a 422 at its field path; a repeated one, a 400; no such plan, 404.
    for query in [
        "",
        "?starts_at=tonight",
        "?starts_at=2026-12-16",
        "?starts_at=",
    ] {
        let problem = assert_problem(server.http.get(&format!("{path}{query}")).await, 422).await;
        assert_eq!(fields(&problem), ["starts_at"], "{query}: {problem}");
    }
    let twice = format!("{path}?starts_at=2026-12-16T22:00:00Z&starts_at=2026-12-17T22:00:00Z");
    assert_problem(server.http.get(&twice).await, 400).await;
    let missing = "/fleet-plans/nope/vda5050?starts_at=2026-12-16T22:00:00Z";
    assert_problem(server.http.get(missing).await, 404).await;
    // A start whose plan would end past year 9999.
    let late = format!("{path}?starts_at=9999-12-31T23:00:00Z");
    let problem = assert_problem(server.http.get(&late).await, 422).await;
    assert_eq!(fields(&problem), ["starts_at"], "{problem}");
    server.stop().await;
}

async fn a_fleet_plan_without_a_result_is_a_409(backend: Backend) {
    // The one worker is held by a plan: the fleet plan stays queued.
    let (gate, server, _plan) = one_plan_held_running(backend).await;
    let id = post_fleet(&server, NIGHT_SHIFT).await;
    let path = format!("/fleet-plans/{id}/vda5050?starts_at=2026-12-16T22:00:00Z");
    let problem = assert_problem(server.http.get(&path).await, 409).await;
    assert!(
        problem["detail"].as_str().unwrap().contains("queued"),
        "{problem}"
    );
    // Cancelled, it never has one.
    let r = server
        .http
        .post_empty(&format!("/fleet-plans/{id}/cancel"))
        .await;
    assert_eq!(r.status(), 200);
    assert_problem(server.http.get(&path).await, 409).await;
    gate.open();
    server.stop().await;
}

on_both_backends! {
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_solved_fleet_plan_is_rendered_for_its_robots,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_fleet_plan_without_a_result_is_a_409,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    registered_robots_are_addressed_by_their_identity,
}

/// With API keys on, the rendering needs one, as every `/fleet-plans` route does.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_rendering_needs_an_api_key_when_keys_are_on() {
    const KEY: &str = "wms-prod-vda5050-0123456789";
    let dir = tempfile::tempdir().unwrap();
    let keys = dir.path().join("api-keys");
    let line = amr_planner::http::auth::hash_key(KEY).unwrap();
    std::fs::write(&keys, format!("{line}\n")).unwrap();
    let server = TestServer::start(Options {
        configure: Box::new(move |c| c.api_keys_file = Some(keys)),
        ..Options::default()
    })
    .await;
    let path = "/fleet-plans/nope/vda5050?starts_at=2026-12-16T22:00:00Z";
    assert_problem(server.http.get(path).await, 401).await;
    let r = server
        .http
        .client
        .get(server.http.url(path))
        .bearer_auth(KEY)
        .send()
        .await
        .unwrap();
    assert_problem(r, 404).await;
    server.stop().await;
}

/// With robots registered (through the store the robots' routes and the listener use),
/// each registered robot of the plan is addressed by its VDA 5050 identity with its
/// factsheet's blocking type (HARD without a factsheet), and the one not registered gets
/// no message; every message is valid against the standard's schema.
async fn registered_robots_are_addressed_by_their_identity(backend: Backend) {
    use amr_planner::model::robot::RobotRegistration;
    use amr_planner::store::Store;
    use amr_planner::vda5050::{BlockingType, ChargingActions, FactsheetReport, Report, RobotKey};
    let server = TestServer::start(Options::on(backend)).await;
    let store = Store::connect(&server.database_url).await.unwrap();
    for (id, serial) in [
        ("amr-01", "SN-01"),
        ("amr-02", "SN-02"),
        ("amr-03", "SN-03"),
    ] {
        let registration: RobotRegistration = serde_json::from_value(serde_json::json!({
            "vda5050": {"manufacturer": "acme", "serial_number": serial},
        }))
        .unwrap();
        store.register_robot(id, &registration).await.unwrap();
    }
    let factsheet = Report::Factsheet(FactsheetReport {
        robot: RobotKey {
            manufacturer: "acme".into(),
            serial_number: "SN-02".into(),
        },
        speed_min_mps: None,
        speed_max_mps: None,
        charging: ChargingActions {
            start: true,
            stop: true,
            blocking_type: BlockingType::Soft,
        },
    });
    store.ingest(&factsheet, chrono::Utc::now()).await.unwrap();

    let id = post_fleet(&server, NIGHT_SHIFT).await;
    let done = server
        .http
        .wait_for_at("/fleet-plans", &id, |s| s != "queued" && s != "running")
        .await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let r = server
        .http
        .get(&format!(
            "/fleet-plans/{id}/vda5050?starts_at=2026-12-16T22:00:00Z"
        ))
        .await;
    assert_eq!(r.status(), 200);
    let rendering: Value = r.json().await.unwrap();
    let schema = load("instantActions");
    let expected = [
        ("amr-01", Some("SN-01"), "HARD"),
        ("amr-02", Some("SN-02"), "SOFT"),
        ("amr-03", Some("SN-03"), "HARD"),
        ("amr-04", None, ""),
    ];
    let robots = rendering["robots"].as_array().unwrap();
    let planned = done["result"]["robots"].as_array().unwrap();
    for (((id, serial, blocking), robot), plan) in expected.iter().zip(robots).zip(planned) {
        assert_eq!(robot["id"], *id);
        let charges = plan["segments"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|s| s["kind"] == "charge")
            .count();
        let messages = robot["messages"].as_array().unwrap();
        match serial {
            Some(serial) => {
                assert_eq!(robot["status"], "rendered", "{robot}");
                assert_eq!(robot["vda5050"]["serial_number"], *serial);
                assert_eq!(robot["blocking_type"], *blocking);
                assert_eq!(messages.len(), 2 * charges, "{id}");
                for message in messages {
                    let m = &message["instantActions"];
                    assert_eq!(violations(&schema, m), Vec::<String>::new(), "{m}");
                    assert_eq!(m["manufacturer"], "acme");
                    assert_eq!(m["serialNumber"], *serial);
                    assert_eq!(m["actions"][0]["blockingType"], *blocking);
                }
            }
            None => {
                assert_eq!(robot["status"], "unregistered", "{robot}");
                assert!(messages.is_empty());
                assert_eq!(robot["charges"].as_array().unwrap().len(), charges);
            }
        }
    }
    server.stop().await;
}
