//! Shifts end to end (docs/fleet.md §9, docs/api.md "Shifts"), over a real mosquitto and
//! simulated robots (each a process of its own), on SQLite and on PostgreSQL with two
//! replicas, one of them killed mid-shift: revision 0 is planned from the robots' live
//! SOC; a drifting robot causes one revision (not one per state); added groups cause one;
//! a robot's last will moves its open groups to the others; no group is lost or served
//! twice, every revision's plan passes the independent fleet checker, and the committed
//! segments keep their robot, kind and times across revisions.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use amr_planner::model::robot::RobotRegistration;
use amr_planner::store::Store;
use serde_json::{json, Value};

use super::vda5050::INTERFACE;
use crate::common::mosquitto::Mosquitto;
use crate::common::robot::SimRobot;
use crate::common::{Backend, Client, Options, Server, TestDb, TestServer, DEADLINE};
use crate::fleet_check::check_result;

const ROBOTS: [(&str, &str); 3] = [
    ("amr-01", "sh-01"),
    ("amr-02", "sh-02"),
    ("amr-03", "sh-03"),
];

/// A server listening to `broker` whose robots' states stay fresh for the whole test
/// (the simulated robots send a state only when told to).
fn listening_server(database_url: &str, broker: &Mosquitto) -> Server {
    super::vda5050::listening_server_with(
        database_url,
        broker,
        &[("vda5050-stale-after-s", "3600")],
    )
}

async fn register(store: &Store) {
    for (id, serial) in ROBOTS {
        let registration: RobotRegistration = serde_json::from_value(json!({
            "vda5050": {"manufacturer": "acme", "serial_number": serial},
            "vehicle": {"capacity_ah": 100, "nominal_voltage_v": 48, "reserve_soc": 0.2}
        }))
        .unwrap();
        store.register_robot(id, &registration).await.unwrap();
    }
}

async fn post(server: &Client, path: &str, body: &Value) -> (u16, Value) {
    server.post_json(path, body).await
}

async fn get(server: &Client, path: &str) -> Value {
    let r = server.get(path).await;
    assert_eq!(r.status().as_u16(), 200, "GET {path}");
    r.json().await.unwrap()
}

/// Polls shift `id` on `server` until `done` holds.
async fn wait_shift(server: &Client, id: &str, what: &str, done: impl Fn(&Value) -> bool) -> Value {
    let start = Instant::now();
    loop {
        let shift = get(server, &format!("/shifts/{id}")).await;
        if done(&shift) {
            return shift;
        }
        assert!(
            start.elapsed() < DEADLINE,
            "shift {id}: not {what} after {DEADLINE:?}: {shift:#}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// The revisions of `shift` that succeeded, oldest first.
fn succeeded(shift: &Value) -> Vec<Value> {
    let mut revs: Vec<Value> = shift["revisions"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["status"] == "succeeded")
        .cloned()
        .collect();
    revs.reverse();
    revs
}

fn revisions(shift: &Value) -> usize {
    shift["revisions"].as_array().unwrap().len()
}

fn all_final(shift: &Value) -> bool {
    shift["revisions"]
        .as_array()
        .unwrap()
        .iter()
        .all(|r| r["status"] == "succeeded" || r["status"] == "failed")
}

/// Every robot's segments of a time line, by robot id.
fn lines(timeline: &Value) -> BTreeMap<String, Vec<Value>> {
    timeline["robots"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let id = r["id"].as_str().unwrap().to_string();
            (id, r["segments"].as_array().unwrap().clone())
        })
        .collect()
}

/// The segments of `before` that start before `t′` are in `after`, with the same robot,
/// kind, group, charger and times (their SOC may follow the live state).
fn committed_kept(before: &Value, after: &Value, start_s: f64) {
    let (before, after) = (lines(before), lines(after));
    for (robot, segments) in &before {
        let kept = &after[robot];
        for s in segments
            .iter()
            .filter(|s| s["start_s"].as_f64().unwrap() < start_s && s["kind"] != "idle")
        {
            let same = kept.iter().any(|k| {
                ["kind", "group", "charger", "start_s", "end_s"]
                    .iter()
                    .all(|f| k[f] == s[f])
            });
            assert!(same, "{robot}'s committed {s} is not kept in {kept:#?}");
        }
    }
}

/// Each group is driven at most once in `timeline`, and every group of `shift` is driven
/// or at risk (none lost).
fn none_lost_or_twice(shift: &Value, timeline: &Value) {
    let mut driven: BTreeMap<String, usize> = BTreeMap::new();
    for segments in lines(timeline).values() {
        for s in segments.iter().filter(|s| s["kind"] == "drive") {
            *driven
                .entry(s["group"].as_str().unwrap().to_string())
                .or_default() += 1;
        }
    }
    for (g, n) in &driven {
        assert_eq!(*n, 1, "group {g} is driven {n} times: {timeline:#}");
    }
    for g in shift["groups"].as_array().unwrap() {
        let id = g["id"].as_str().unwrap();
        assert!(
            driven.contains_key(id) || g["state"] == "at_risk",
            "group {id} is neither driven nor at risk: {g}"
        );
    }
}

/// Every succeeded revision's fleet plan passes the independent checker against its own
/// stored request, and is owned by the shift: its own cancel and DELETE are 409s.
async fn plans_check(server: &Client, shift: &Value) {
    for rev in succeeded(shift) {
        let Some(plan) = rev["fleet_plan"].as_str() else {
            continue;
        };
        let stored = get(server, &format!("/fleet-plans/{plan}")).await;
        assert_eq!(stored["status"], "succeeded", "{stored}");
        check_result(&stored["request"], &stored["result"]).unwrap_or_else(|e| {
            panic!(
                "revision {}'s plan fails the checker: {e:#?}",
                rev["revision"]
            )
        });
        let (status, _) = post(server, &format!("/fleet-plans/{plan}/cancel"), &json!({})).await;
        assert_eq!(status, 409);
        let r = server.delete(&format!("/fleet-plans/{plan}")).await;
        assert_eq!(r.status().as_u16(), 409);
    }
}

fn shift_body(groups: &[(&str, f64, f64)]) -> Value {
    let groups: Vec<Value> = groups
        .iter()
        .map(|(id, d, r)| json!({"id": id, "distance_m": d, "release_s": r}))
        .collect();
    json!({
        "label": "test shift",
        "horizon_s": 14400,
        "robots": ROBOTS.iter().map(|(id, _)| json!({"id": id, "live": true})).collect::<Vec<_>>(),
        "chargers": [{"id": "c0"}, {"id": "c1"}],
        "task_groups": groups,
        "solver": {"time_limit_s": 5},
        "replan": {"soc_tolerance": 0.05, "min_interval_s": 1, "lead_s": 2},
    })
}

async fn a_shift_revises_on_drift_groups_and_a_last_will(backend: Backend) {
    let broker = Mosquitto::start();
    let db = TestDb::new(backend).await;
    let n = match backend {
        Backend::Sqlite => 1,
        Backend::Postgres => 2,
    };
    let mut servers: Vec<Server> = (0..n).map(|_| listening_server(&db.url, &broker)).collect();
    let store = Store::connect(&db.url).await.unwrap();
    register(&store).await;
    for s in &servers {
        super::vda5050::wait_connected(s, 1.0).await;
    }
    let mut robots: Vec<SimRobot> = ROBOTS
        .iter()
        .map(|(_, serial)| SimRobot::start(broker.port(), INTERFACE, "acme", serial))
        .collect();
    for (k, robot) in robots.iter_mut().enumerate() {
        robot.send_state(json!({"batteryCharge": 80.0 - 5.0 * k as f64, "batteryHealth": 95.0}));
    }
    // Every robot's state is stored before the shift reads it.
    for (id, _) in ROBOTS {
        let start = Instant::now();
        while store.get_robot(id).await.unwrap().unwrap().state.is_none() {
            assert!(start.elapsed() < DEADLINE);
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
    let groups = [
        ("g0", 3000.0, 0.0),
        ("g1", 3000.0, 600.0),
        ("g2", 2500.0, 1800.0),
        ("g3", 4000.0, 3600.0),
        ("g4", 3000.0, 5400.0),
        ("g5", 2000.0, 7200.0),
        ("g6", 3500.0, 9000.0),
    ];
    let http = servers.last().unwrap();
    let (status, shift) = post(http, "/shifts", &shift_body(&groups)).await;
    assert_eq!(status, 201, "{shift:#}");
    let id = shift["id"].as_str().unwrap().to_string();
    let shift = wait_shift(http, &id, "planned", |s| {
        s["current"]["status"] == "succeeded"
    })
    .await;
    assert_eq!(shift["current"]["revision"], 0);
    let rev0 = get(
        http,
        &format!(
            "/fleet-plans/{}",
            shift["current"]["fleet_plan"].as_str().unwrap()
        ),
    )
    .await;
    // Revision 0 starts from each robot's live SOC.
    for (k, r) in rev0["request"]["robots"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
    {
        let soc = r["vehicle"]["initial_soc"].as_f64().unwrap();
        assert!((soc - (0.80 - 0.05 * k as f64)).abs() < 1e-12, "{r}");
    }
    let mut timeline = get(http, &format!("/shifts/{id}/timeline")).await;
    none_lost_or_twice(&shift, &timeline);

    // PostgreSQL: one replica dies mid-shift; the other carries the shift on.
    if servers.len() == 2 {
        servers[0].kill();
    }
    let http = servers.last().unwrap();

    // Drift: amr-01 reports 20 points below its time line, three times in a row, a
    // state a second as robots send them (a tick reads the newest state every 0.5 s:
    // docs/fleet.md §9, "Choices").
    for _ in 0..3 {
        robots[0].send_state(json!({"batteryCharge": 55.0, "batteryHealth": 95.0}));
        tokio::time::sleep(Duration::from_millis(1000)).await;
    }
    let shift = wait_shift(http, &id, "revised on drift", |s| {
        revisions(s) >= 2 && all_final(s)
    })
    .await;
    // Longer than min_interval_s and a tick: no second revision from the same drift.
    tokio::time::sleep(Duration::from_secs(3)).await;
    let shift2 = get(http, &format!("/shifts/{id}")).await;
    assert_eq!(
        revisions(&shift2),
        2,
        "one revision for one drift: {shift2:#}"
    );
    let drift = &shift["revisions"][0];
    assert_eq!(drift["reason"], "drift", "{drift}");
    assert_eq!(drift["triggers"][0]["robot"], "amr-01");
    assert!((drift["triggers"][0]["observed_soc"].as_f64().unwrap() - 0.55).abs() < 1e-12);
    let after = get(http, &format!("/shifts/{id}/timeline")).await;
    committed_kept(&timeline, &after, drift["start_s"].as_f64().unwrap());
    timeline = after;

    // Added groups: one revision.
    let (status, body) = post(
        http,
        &format!("/shifts/{id}/groups"),
        &json!({"task_groups": [{"id": "g7", "distance_m": 2000, "release_s": 4000},
                                {"id": "g8", "distance_m": 2500, "release_s": 6000}]}),
    )
    .await;
    assert_eq!(status, 202, "{body:#}");
    let (status, taken) = post(
        http,
        &format!("/shifts/{id}/groups"),
        &json!({"task_groups": [{"id": "g1", "distance_m": 2000, "release_s": 4000}]}),
    )
    .await;
    assert_eq!(status, 422, "a taken id: {taken:#}");
    let shift = wait_shift(http, &id, "revised for groups", |s| {
        revisions(s) >= 3 && all_final(s)
    })
    .await;
    let added = &shift["revisions"][0];
    assert_eq!(added["reason"], "groups_added", "{added}");
    let after = get(http, &format!("/shifts/{id}/timeline")).await;
    committed_kept(&timeline, &after, added["start_s"].as_f64().unwrap());
    none_lost_or_twice(&shift, &after);
    timeline = after;

    // amr-03's last will: its open groups go to the others.
    robots[2].kill();
    let shift = wait_shift(http, &id, "revised for a last will", |s| {
        revisions(s) >= 4 && all_final(s)
    })
    .await;
    let lost = &shift["revisions"][0];
    assert_eq!(lost["reason"], "robot_unusable", "{lost}");
    assert_eq!(lost["triggers"][0]["robot"], "amr-03");
    let after = get(http, &format!("/shifts/{id}/timeline")).await;
    committed_kept(&timeline, &after, lost["start_s"].as_f64().unwrap());
    none_lost_or_twice(&shift, &after);
    let start_s = lost["start_s"].as_f64().unwrap();
    for s in &lines(&after)["amr-03"] {
        assert!(
            s["kind"] != "drive" || s["start_s"].as_f64().unwrap() < start_s,
            "amr-03 is planned after its last will: {s}"
        );
    }
    for g in shift["groups"].as_array().unwrap() {
        if g["state"] == "planned" {
            assert_ne!(g["robot"], "amr-03", "{g}");
        }
    }
    plans_check(http, &shift).await;

    // Ended by hand; then deleted with its plans.
    let (status, ended) = post(http, &format!("/shifts/{id}/end"), &json!({})).await;
    assert_eq!((status, ended["status"].clone()), (200, json!("ended")));
    let (status, _) = post(http, &format!("/shifts/{id}/replan"), &json!({})).await;
    assert_eq!(status, 409);
    let plan = shift["current"]["fleet_plan"].as_str().unwrap().to_string();
    assert_eq!(
        http.delete(&format!("/shifts/{id}"))
            .await
            .status()
            .as_u16(),
        204
    );
    assert_eq!(
        http.get(&format!("/fleet-plans/{plan}"))
            .await
            .status()
            .as_u16(),
        404
    );
    assert_eq!(
        http.get(&format!("/shifts/{id}")).await.status().as_u16(),
        404
    );
}

/// A shift's robots must be live and usable, and its `starts_at` not too far past.
async fn bad_shifts_are_422s_at_their_fields(backend: Backend) {
    let broker = Mosquitto::start();
    let db = TestDb::new(backend).await;
    let server = listening_server(&db.url, &broker);
    let store = Store::connect(&db.url).await.unwrap();
    register(&store).await;
    let mut body = shift_body(&[("g1", 3000.0, 600.0)]);
    body["robots"][1] = json!({"id": "amr-02"});
    body["starts_at"] = json!("2020-01-01T00:00:00Z");
    let (status, problem) = post(&server, "/shifts", &body).await;
    assert_eq!(status, 422, "{problem:#}");
    let fields: Vec<&str> = problem["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["field"].as_str().unwrap())
        .collect();
    assert!(
        fields.contains(&"starts_at") && fields.contains(&"robots[1].live"),
        "{problem:#}"
    );
    // Never heard: not_seen, at the robot's path.
    let (status, problem) = post(&server, "/shifts", &shift_body(&[("g1", 3000.0, 600.0)])).await;
    assert_eq!(status, 422, "{problem:#}");
    assert!(problem.to_string().contains("not_seen"), "{problem:#}");
    assert!(problem.to_string().contains("robots[0]"), "{problem:#}");
    assert_eq!(server.get("/shifts/nope").await.status().as_u16(), 404);
}

/// A shift with `notify` sends a signed `shift.replanned` when a revision becomes current
/// and a `shift.ended` when it ends; its fleet plans send none of their own.
async fn a_shift_sends_signed_replanned_and_ended_events(backend: Backend) {
    let signed = super::webhooks::Signed::start(0).await;
    let broker = Mosquitto::start();
    let (allow, mqtt) = (signed.allow(), broker.url());
    let server = TestServer::start(Options {
        backend,
        workers: 1,
        configure: Box::new(move |c| {
            allow(c);
            c.mqtt_url = Some(mqtt);
            c.vda5050_interface = INTERFACE.into();
            c.vda5050_stale_after_s = 3600;
        }),
        ..Options::default()
    })
    .await;
    let store = Store::connect(&server.database_url).await.unwrap();
    register(&store).await;
    super::vda5050::wait_connected(&server.http, 1.0).await;
    let mut robots: Vec<SimRobot> = ROBOTS
        .iter()
        .map(|(_, serial)| SimRobot::start(broker.port(), INTERFACE, "acme", serial))
        .collect();
    for robot in &mut robots {
        robot.send_state(json!({"batteryCharge": 80.0, "batteryHealth": 95.0}));
    }
    for (id, _) in ROBOTS {
        let start = Instant::now();
        while store.get_robot(id).await.unwrap().unwrap().state.is_none() {
            assert!(start.elapsed() < DEADLINE);
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
    let mut body = shift_body(&[("g1", 3000.0, 600.0), ("g2", 2000.0, 3000.0)]);
    body["notify"] = json!({"url": signed.url()});
    let (status, shift) = post(&server.http, "/shifts", &body).await;
    assert_eq!(status, 201, "{shift:#}");
    let id = shift["id"].as_str().unwrap().to_string();
    let got = signed.receiver.wait_for(1).await;
    assert!(got[0].verifies(&signed.key));
    let event = got[0].event();
    let shift = get(&server.http, &format!("/shifts/{id}")).await;
    let plan = shift["current"]["fleet_plan"].as_str().unwrap();
    assert_eq!(
        (
            event["type"].clone(),
            event["shift_id"].clone(),
            event["revision"].clone()
        ),
        (json!("shift.replanned"), json!(id), json!(0))
    );
    assert_eq!(event["reason"], "start");
    assert_eq!(event["links"]["shift"], format!("/shifts/{id}"));
    assert_eq!(event["links"]["fleet_plan"], format!("/fleet-plans/{plan}"));
    let (status, _) = post(&server.http, &format!("/shifts/{id}/end"), &json!({})).await;
    assert_eq!(status, 200);
    let got = signed.receiver.wait_for(2).await;
    assert!(got[1].verifies(&signed.key));
    let ended = got[1].event();
    assert_eq!(
        (ended["type"].clone(), ended["shift_id"].clone()),
        (json!("shift.ended"), json!(id))
    );
    assert_eq!(ended["summary"]["revisions"], 1);
    // The revision's fleet plan sent nothing of its own.
    tokio::time::sleep(Duration::from_secs(1)).await;
    assert_eq!(signed.receiver.got().len(), 2);
    server.stop().await;
}

on_both_backends! {
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_shift_revises_on_drift_groups_and_a_last_will,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    bad_shifts_are_422s_at_their_fields,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_shift_sends_signed_replanned_and_ended_events,
}
