//! `/robots` and live robots in requests over HTTP, on both backends (docs/service.md#robots,
//! docs/api.md "Robots"): registration with field paths and a unique identity, the
//! live state read back with `usable`/`why_not`, cursor pages, the unregistered list;
//! and plan and fleet requests that name a live robot, planned from the state written
//! through `Store::ingest` (as the VDA 5050 listener writes it), or refused at the
//! robot's field path with the rule it fails.

use chrono::{DateTime, Duration, Utc};
use serde_json::{json, Value};

use crate::common::{assert_problem, Backend, Options, TestServer};
use amr_planner::store::Store;
use amr_planner::vda5050::{
    ConnectionReport, ConnectionState, Report, RobotKey, StateReading, StateReport,
};

async fn put(server: &TestServer, id: &str, body: &Value) -> reqwest::Response {
    reqwest::Client::new()
        .put(server.http.url(&format!("/robots/{id}")))
        .json(body)
        .send()
        .await
        .unwrap()
}

async fn post(server: &TestServer, root: &str, body: &Value) -> reqwest::Response {
    reqwest::Client::new()
        .post(server.http.url(root))
        .json(body)
        .send()
        .await
        .unwrap()
}

fn registration(serial: &str) -> Value {
    json!({"vda5050": {"manufacturer": "acme", "serial_number": serial},
           "vehicle": {"capacity_ah": 100, "nominal_voltage_v": 48, "reserve_soc": 0.2}})
}

/// Registers `id` as `acme`/`serial`; expects 201.
async fn register(server: &TestServer, id: &str, serial: &str) -> Value {
    let r = put(server, id, &registration(serial)).await;
    assert_eq!(r.status(), 201, "{}", r.text().await.unwrap());
    r.json().await.unwrap()
}

/// The time `s` seconds from now, at microseconds (as both backends keep it).
fn at(s: i64) -> DateTime<Utc> {
    let t = Utc::now() + Duration::seconds(s);
    DateTime::from_timestamp_micros(t.timestamp_micros()).unwrap()
}

struct Said {
    soc: f64,
    health: Option<f64>,
    mode: &'static str,
    fatal: Vec<String>,
}

impl Default for Said {
    fn default() -> Self {
        Said {
            soc: 0.62,
            health: Some(96.0),
            mode: "AUTOMATIC",
            fatal: vec![],
        }
    }
}

/// Writes a state of `acme`/`serial`, observed at `observed_at` and received at
/// `received_at`, as the listener does.
async fn ingest(
    store: &Store,
    serial: &str,
    said: Said,
    observed_at: DateTime<Utc>,
    received_at: DateTime<Utc>,
) {
    let report = Report::State(StateReport {
        robot: key(serial),
        reading: StateReading {
            header_id: 7,
            observed_at,
            soc: said.soc,
            state_of_health_pct: said.health,
            charging: false,
            driving: true,
            operating_mode: said.mode.into(),
            fatal_errors: said.fatal,
        },
        action_states: vec![],
    });
    store.ingest(&report, received_at).await.unwrap();
}

async fn connect(store: &Store, serial: &str, state: ConnectionState) {
    let report = Report::Connection(ConnectionReport {
        robot: key(serial),
        header_id: 1,
        observed_at: at(0),
        state,
    });
    store.ingest(&report, at(0)).await.unwrap();
}

fn key(serial: &str) -> RobotKey {
    RobotKey {
        manufacturer: "acme".into(),
        serial_number: serial.into(),
    }
}

/// The server and a store on its database, which plays the listener.
async fn server(backend: Backend) -> (TestServer, Store) {
    let server = TestServer::start(Options::on(backend)).await;
    let store = Store::connect(&server.database_url).await.unwrap();
    (server, store)
}

/// The field paths and messages of a 422 problem.
async fn invalid(r: reqwest::Response) -> Vec<(String, String)> {
    let problem = assert_problem(r, 422).await;
    problem["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e["field"].as_str().unwrap().to_string(),
                e["message"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

async fn robots_are_registered_read_listed_and_deleted(backend: Backend) {
    let (server, store) = server(backend).await;
    let mut body = registration("s1");
    body["degradation"] = json!({"model": "lfp_gr_250ah"});
    let r = put(&server, "amr-01", &body).await;
    assert_eq!(r.status(), 201);
    assert_eq!(r.headers()["location"], "/robots/amr-01");
    let robot: Value = r.json().await.unwrap();
    assert_eq!(
        robot["vda5050"],
        json!({"manufacturer": "acme", "serial_number": "s1"})
    );
    assert_eq!(
        robot["vehicle"]["energy_kwh_per_km"], 0.1,
        "defaults filled in"
    );
    assert_eq!(robot["degradation"]["model"], "lfp_gr_250ah");
    assert_eq!(robot["live"]["usable"], false);
    assert_eq!(robot["live"]["why_not"], "not_seen");
    assert_eq!(robot["live"]["soc"], Value::Null);

    body["vehicle"]["reserve_soc"] = json!(0.25);
    let r = put(&server, "amr-01", &body).await;
    assert_eq!(r.status(), 200, "a second PUT replaces");
    let replaced: Value = r.json().await.unwrap();
    assert_eq!(replaced["vehicle"]["reserve_soc"], 0.25);
    let taken = assert_problem(put(&server, "amr-02", &registration("s1")).await, 409).await;
    assert!(
        taken["detail"].as_str().unwrap().contains("amr-01"),
        "{taken}"
    );

    // Bad registrations, each at its path.
    let mut soc = registration("s2");
    soc["vehicle"]["initial_soc"] = json!(0.5);
    let errors = invalid(put(&server, "amr-02", &soc).await).await;
    assert_eq!(errors[0].0, "vehicle.initial_soc");
    assert!(errors[0].1.contains("live"), "{errors:?}");
    let mut bad = registration("a/b");
    bad["vehicle"]["reserve_soc"] = json!(1.2);
    let fields: Vec<String> = invalid(put(&server, "amr-02", &bad).await)
        .await
        .into_iter()
        .map(|e| e.0)
        .collect();
    assert!(
        fields.contains(&"vda5050.serial_number".to_string()),
        "{fields:?}"
    );
    assert!(
        fields.contains(&"vehicle.reserve_soc".to_string()),
        "{fields:?}"
    );
    let mut unknown = registration("s2");
    unknown["colour"] = json!("red");
    invalid(put(&server, "amr-02", &unknown).await).await;
    let missing = json!({"vehicle": {}});
    invalid(put(&server, "amr-02", &missing).await).await;
    let long = "x".repeat(65);
    let errors = invalid(put(&server, &long, &registration("s2")).await).await;
    assert_eq!(errors[0].0, "id");

    // The live state as the listener wrote it.
    register(&server, "amr-02", "s2").await;
    let observed = at(-2);
    let received = at(0);
    ingest(&store, "s1", Said::default(), observed, received).await;
    connect(&store, "s1", ConnectionState::Online).await;
    let robot = server.http.get_at("/robots", "amr-01").await;
    let live = &robot["live"];
    assert_eq!(live["soc"], 0.62);
    assert_eq!(live["state_of_health_pct"], 96.0);
    assert_eq!(
        (live["charging"].clone(), live["driving"].clone()),
        (json!(false), json!(true))
    );
    assert_eq!(live["connection"], "ONLINE");
    assert_eq!(live["operating_mode"], "AUTOMATIC");
    assert_eq!(live["fatal_errors"], json!([]));
    let read = |v: &Value| DateTime::parse_from_rfc3339(v.as_str().unwrap()).unwrap();
    assert_eq!(read(&live["observed_at"]), observed);
    assert_eq!(read(&live["received_at"]), received);
    assert!(live["age_s"].as_f64().unwrap() >= 0.0);
    assert_eq!(
        (live["usable"].clone(), live["why_not"].clone()),
        (json!(true), Value::Null)
    );

    // Pages in id order.
    let r = server.http.get("/robots?limit=1").await;
    assert_eq!(r.status(), 200);
    let link = r.headers()["link"].to_str().unwrap().to_string();
    let first: Value = r.json().await.unwrap();
    assert_eq!(first["robots"][0]["id"], "amr-01");
    let cursor = first["next_cursor"].as_str().unwrap();
    assert_eq!(
        link,
        format!("</robots?limit=1&cursor={cursor}>; rel=\"next\"")
    );
    let second: Value = server
        .http
        .get(&format!("/robots?limit=1&cursor={cursor}"))
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(second["robots"][0]["id"], "amr-02");
    assert_eq!(second["next_cursor"], Value::Null);
    assert_problem(server.http.get("/robots?limit=0").await, 422).await;
    assert_problem(server.http.get("/robots?cursor=%C3%A9").await, 400).await;

    // Messages of an identity no robot has are listed.
    ingest(&store, "ghost", Said::default(), at(0), at(0)).await;
    let listed: Value = server
        .http
        .get("/vda5050/unregistered")
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(listed["unregistered"][0]["serial_number"], "ghost");
    assert_eq!(listed["unregistered"][0]["messages"], 1);

    let r = server.http.delete("/robots/amr-01").await;
    assert_eq!(r.status(), 204);
    assert_problem(server.http.get("/robots/amr-01").await, 404).await;
    assert_problem(server.http.delete("/robots/amr-01").await, 404).await;
    server.stop().await;
}

async fn why(server: &TestServer, id: &str) -> Value {
    server.http.get_at("/robots", id).await["live"]["why_not"].clone()
}

/// Each rule of docs/service.md#vda-5050-listener read back as `why_not`, the first that fails.
async fn why_not_names_the_first_rule_that_fails(backend: Backend) {
    let (server, store) = server(backend).await;
    for (id, serial) in [
        ("r-stale", "st"),
        ("r-mode", "mo"),
        ("r-fatal", "fa"),
        ("r-eol", "eo"),
    ] {
        register(&server, id, serial).await;
    }
    // Received 91 s ago, with the default --vda5050-stale-after-s of 90.
    ingest(&store, "st", Said::default(), at(-91), at(-91)).await;
    let manual = Said {
        mode: "MANUAL",
        ..Said::default()
    };
    ingest(&store, "mo", manual, at(0), at(0)).await;
    let fatal = Said {
        fatal: vec!["batteryLow".into()],
        ..Said::default()
    };
    ingest(&store, "fa", fatal, at(0), at(0)).await;
    // (1 − 0.2) · 100 = 80 % with the default end_of_life_fade of 0.2.
    let worn = Said {
        health: Some(80.0),
        ..Said::default()
    };
    ingest(&store, "eo", worn, at(0), at(0)).await;
    assert_eq!(why(&server, "r-stale").await, "stale");
    assert_eq!(why(&server, "r-mode").await, "mode");
    assert_eq!(why(&server, "r-fatal").await, "fatal_error");
    assert_eq!(why(&server, "r-eol").await, "end_of_life");
    // A broken connection comes before staleness; an OFFLINE before it.
    connect(&store, "st", ConnectionState::ConnectionBroken).await;
    assert_eq!(why(&server, "r-stale").await, "connection_broken");
    connect(&store, "st", ConnectionState::Offline).await;
    assert_eq!(why(&server, "r-stale").await, "offline");
    server.stop().await;
}

fn fleet(robots: Value) -> Value {
    json!({
        "horizon_s": 14400,
        "robots": robots,
        "chargers": [{"id": "dock-1"}],
        "task_groups": [
            {"id": "g1", "distance_m": 6000, "release_s": 0},
            {"id": "g2", "distance_m": 8000, "release_s": 3600},
            {"id": "g3", "distance_m": 5000, "release_s": 7200}
        ],
        "solver": {"time_limit_s": 5}
    })
}

async fn a_live_fleet_robot_is_planned_from_its_reported_state(backend: Backend) {
    let (server, store) = server(backend).await;
    register(&server, "amr-01", "s1").await;
    let (observed, received) = (at(-2), at(0));
    ingest(&store, "s1", Said::default(), observed, received).await;
    connect(&store, "s1", ConnectionState::Online).await;

    let body = fleet(json!([
        {"id": "amr-01", "live": true},
        {"id": "amr-09", "vehicle": {"initial_soc": 0.9}}
    ]));
    let r = post(&server, "/fleet-plans", &body).await;
    assert_eq!(r.status(), 202, "{}", r.text().await.unwrap());
    let queued: Value = r.json().await.unwrap();
    let stored = &queued["request"]["robots"][0];
    // S_0 is the reported 62 %; Q_0 = (1 − 96/100) · 100 Ah = 4 Ah; S_end = S_0.
    assert_eq!(stored["vehicle"]["initial_soc"], 0.62);
    assert!((stored["vehicle"]["capacity_fade_ah"].as_f64().unwrap() - 4.0).abs() < 1e-9);
    assert_eq!(stored["vehicle"]["final_soc"], 0.62);
    assert_eq!(stored["vehicle"]["capacity_ah"], 100.0);
    assert_eq!(stored["live"], true);
    let source = &stored["live_source"];
    assert_eq!(
        (source["soc"].clone(), source["state_of_health_pct"].clone()),
        (json!(0.62), json!(96.0))
    );
    let read = |v: &Value| DateTime::parse_from_rfc3339(v.as_str().unwrap()).unwrap();
    assert_eq!(read(&source["observed_at"]), observed);
    assert_eq!(read(&source["received_at"]), received);
    assert!(
        queued["request"]["robots"][1].get("live").is_none(),
        "a typed robot is not live"
    );

    let id = queued["id"].as_str().unwrap();
    let done = server
        .http
        .wait_for_at("/fleet-plans", id, |s| s != "queued" && s != "running")
        .await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let robot = done["result"]["robots"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["id"] == "amr-01")
        .unwrap();
    assert_eq!(robot["segments"][0]["soc_start"], 0.62, "{robot}");
    // The stored request reads back with what it was planned from.
    let again = server.http.get_at("/fleet-plans", id).await;
    assert_eq!(again["request"]["robots"][0]["live_source"], *source);
    server.stop().await;
}

async fn a_plan_request_takes_a_live_robot_in_place_of_its_vehicle(backend: Backend) {
    let (server, store) = server(backend).await;
    let mut body = registration("s1");
    body["degradation"] = json!({"end_of_life_fade": 0.3});
    assert_eq!(put(&server, "amr-01", &body).await.status(), 201);
    ingest(&store, "s1", Said::default(), at(-1), at(0)).await;
    let request = json!({
        "decisions": "per_group", "robot": "amr-01",
        "task_groups": [{"distance_m": 3000, "window_s": 3600}, {"distance_m": 3000, "window_s": 3600}],
        "solver": {"time_limit_s": 5}
    });
    let r = post(&server, "/plans", &request).await;
    assert_eq!(r.status(), 202, "{}", r.text().await.unwrap());
    let plan: Value = r.json().await.unwrap();
    let stored = &plan["request"];
    assert_eq!(stored["robot"], "amr-01");
    assert_eq!(stored["vehicle"]["initial_soc"], 0.62);
    assert!((stored["vehicle"]["capacity_fade_ah"].as_f64().unwrap() - 4.0).abs() < 1e-9);
    assert_eq!(
        stored["degradation"]["end_of_life_fade"], 0.3,
        "the robot's own degradation"
    );
    assert_eq!(stored["live_source"]["soc"], 0.62);
    let id = plan["id"].as_str().unwrap();
    let done = server.http.wait_final(id).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["result"]["schedule"][0]["soc_start"], 0.62);

    // Not with a vehicle of its own, nor with a degradation when the robot has one.
    let mut both = request.clone();
    both["vehicle"] = json!({"initial_soc": 0.9});
    both["degradation"] = json!({"model": "paper"});
    let fields: Vec<String> = invalid(post(&server, "/plans", &both).await)
        .await
        .into_iter()
        .map(|e| e.0)
        .collect();
    assert_eq!(fields, ["vehicle", "degradation"]);
    server.stop().await;
}

async fn unknown_or_unusable_robots_are_a_422_naming_the_rule(backend: Backend) {
    let (server, store) = server(backend).await;
    register(&server, "seen", "s1").await;
    register(&server, "unseen", "s2").await;
    register(&server, "worn", "s3").await;
    register(&server, "broken", "s4").await;
    ingest(&store, "s1", Said::default(), at(0), at(0)).await;
    let worn = Said {
        health: Some(79.0),
        ..Said::default()
    };
    ingest(&store, "s3", worn, at(0), at(0)).await;
    ingest(&store, "s4", Said::default(), at(0), at(0)).await;
    connect(&store, "s4", ConnectionState::ConnectionBroken).await;
    let body = fleet(json!([
        {"id": "seen", "live": true},
        {"id": "unseen", "live": true},
        {"id": "nobody", "live": true},
        {"id": "worn", "live": true},
        {"id": "broken", "live": true, "available_from_s": 60}
    ]));
    let errors = invalid(post(&server, "/fleet-plans", &body).await).await;
    let fields: Vec<&str> = errors.iter().map(|e| e.0.as_str()).collect();
    assert_eq!(fields, ["robots[1]", "robots[2]", "robots[3]", "robots[4]"]);
    assert!(errors[0].1.contains("why_not not_seen"), "{errors:?}");
    assert!(errors[1].1.contains("not registered"), "{errors:?}");
    assert!(errors[2].1.contains("why_not end_of_life"), "{errors:?}");
    assert!(
        errors[3].1.contains("why_not connection_broken"),
        "{errors:?}"
    );
    // Nothing was stored.
    assert!(server
        .http
        .listed_ids("/fleet-plans", "fleet_plans")
        .await
        .is_empty());

    let plan = |robot: &str| json!({"robot": robot, "task_groups": [{"distance_m": 3000, "window_s": 3600}]});
    let errors = invalid(post(&server, "/plans", &plan("worn")).await).await;
    assert_eq!(errors[0].0, "robot");
    assert!(errors[0].1.contains("why_not end_of_life"), "{errors:?}");
    let errors = invalid(post(&server, "/plans", &plan("unseen")).await).await;
    assert_eq!(errors[0].0, "robot");
    assert!(errors[0].1.contains("why_not not_seen"), "{errors:?}");
    assert!(server.http.listed_ids("/plans", "plans").await.is_empty());
    server.stop().await;
}

on_both_backends! {
    #[tokio::test]
    robots_are_registered_read_listed_and_deleted,
    #[tokio::test]
    why_not_names_the_first_rule_that_fails,
    #[tokio::test]
    a_live_fleet_robot_is_planned_from_its_reported_state,
    #[tokio::test]
    a_plan_request_takes_a_live_robot_in_place_of_its_vehicle,
    #[tokio::test]
    unknown_or_unusable_robots_are_a_422_naming_the_rule,
}

/// With `--api-keys-file`, the robots' routes need a key as `/plans` does.
#[tokio::test]
async fn the_robots_routes_need_an_api_key() {
    const KEY: &str = "wms-robots-5b1e0c9a77d2";
    let dir = tempfile::tempdir().unwrap();
    let keys = dir.path().join("api-keys");
    std::fs::write(
        &keys,
        amr_planner::http::auth::hash_key(KEY).unwrap() + "\n",
    )
    .unwrap();
    let server = TestServer::start(Options {
        configure: Box::new(move |c| c.api_keys_file = Some(keys)),
        ..Options::default()
    })
    .await;
    for path in ["/robots", "/robots/amr-01", "/vda5050/unregistered"] {
        assert_problem(server.http.get(path).await, 401).await;
    }
    assert_problem(put(&server, "amr-01", &registration("s1")).await, 401).await;
    let r = reqwest::Client::new()
        .put(server.http.url("/robots/amr-01"))
        .bearer_auth(KEY)
        .json(&registration("s1"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let r = reqwest::Client::new()
        .get(server.http.url("/robots/amr-01"))
        .bearer_auth(KEY)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    server.stop().await;
}
