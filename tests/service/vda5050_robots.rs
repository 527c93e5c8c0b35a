//! The listener's effect on registered robots, end to end over a real broker: a
//! simulated robot's states reach every replica's view of it within 1 s, its last will
//! (on SIGKILL) makes it unusable, a burst keeps the newest state, and old or hostile
//! messages leave the stored state alone and show as `last_error`; a live fleet request
//! starts from the heard state, and is a 422 once the last will is in. The robots are
//! registered and read back through the store on the servers' own database.

use std::time::{Duration, Instant};

use amr_planner::model::robot::{why_not, RobotRegistration, WhyNot};
use amr_planner::model::types::DegradationParams;
use amr_planner::store::{RobotRecord, Store};
use amr_planner::vda5050::ConnectionState;
use serde_json::json;

use super::vda5050::{at_ms, listening_server, messages, state, topic, INTERFACE};
use crate::common::mosquitto::{Mosquitto, Publisher};
use crate::common::robot::SimRobot;
use crate::common::{Backend, Server, TestDb, DEADLINE};

/// The robots of a test's database, seen through the store.
struct Robots {
    store: Store,
}

impl Robots {
    async fn open(database_url: &str) -> Robots {
        Robots {
            store: Store::connect(database_url).await.expect("the store opens"),
        }
    }

    /// Registers robot `id` as acme/`serial` (the example of docs/service.md#robots vehicle).
    async fn register(&self, id: &str, serial: &str) {
        let registration: RobotRegistration = serde_json::from_value(json!({
            "vda5050": {"manufacturer": "acme", "serial_number": serial},
            "vehicle": {"capacity_ah": 100, "nominal_voltage_v": 48, "reserve_soc": 0.2}
        }))
        .unwrap();
        self.store.register_robot(id, &registration).await.unwrap();
    }

    async fn get(&self, id: &str) -> RobotRecord {
        self.store.get_robot(id).await.unwrap().expect("registered")
    }

    /// Polls robot `id` until `done` holds; returns it and how long that took.
    async fn wait(
        &self,
        id: &str,
        what: &str,
        done: impl Fn(&RobotRecord) -> bool,
    ) -> (RobotRecord, Duration) {
        let start = Instant::now();
        loop {
            let robot = self.get(id).await;
            if done(&robot) {
                return (robot, start.elapsed());
            }
            assert!(
                start.elapsed() < DEADLINE,
                "{id}: not {what} after {DEADLINE:?}: {robot:?}"
            );
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }
}

/// Why robot `r` is not usable now (the rule of docs/service.md#vda-5050-listener, the service's default staleness).
fn why(r: &RobotRecord) -> Option<WhyNot> {
    why_not(
        &r.condition(&DegradationParams::default()),
        chrono::Utc::now(),
        90.0,
    )
}

fn parse(ts: &str) -> chrono::DateTime<chrono::Utc> {
    chrono::DateTime::parse_from_rfc3339(ts)
        .unwrap()
        .with_timezone(&chrono::Utc)
}

/// On SQLite one server; on PostgreSQL two replicas, each with its own listener.
async fn replicas(backend: Backend, broker: &Mosquitto) -> (TestDb, Vec<Server>) {
    let db = TestDb::new(backend).await;
    let n = match backend {
        Backend::Sqlite => 1,
        Backend::Postgres => 2,
    };
    let servers = (0..n).map(|_| listening_server(&db.url, broker)).collect();
    (db, servers)
}

/// A simulated robot's states reach the stored live state within 1 s of being on the
/// wire, heard by every replica; SIGKILL of its process makes the broker publish its
/// last will, and the robot turns unusable with `connection_broken`.
async fn a_robots_states_arrive_within_1_s_and_its_last_will_makes_it_unusable(backend: Backend) {
    let broker = Mosquitto::start();
    let (db, servers) = replicas(backend, &broker).await;
    let robots = Robots::open(&db.url).await;
    robots.register("amr-01", "sim-01").await;
    for s in &servers {
        super::vda5050::wait_connected(s, 1.0).await;
    }
    let mut robot = SimRobot::start(broker.port(), INTERFACE, "acme", "sim-01");
    robots
        .wait("amr-01", "online", |r| {
            r.connection.map(|c| c.state) == Some(ConnectionState::Online) && r.factsheet.is_some()
        })
        .await;
    for (charge, health) in [(62.5, 96.0), (61.75, 95.5)] {
        let (header_id, timestamp) =
            robot.send_state(json!({"batteryCharge": charge, "batteryHealth": health}));
        let (r, took) = robots
            .wait("amr-01", "at the new state", |r| {
                r.state
                    .as_ref()
                    .is_some_and(|s| s.reading.header_id == header_id)
            })
            .await;
        assert!(
            took < Duration::from_secs(1),
            "stored {took:?} after it was sent"
        );
        let s = &r.state.as_ref().unwrap().reading;
        assert_eq!(s.observed_at, parse(&timestamp));
        assert_eq!(
            (s.soc, s.state_of_health_pct),
            (charge / 100.0, Some(health))
        );
        assert_eq!(why(&r), None, "{r:?}");
        // Every replica's GET /robots/{id} says the same.
        for server in &servers {
            let got: serde_json::Value = server.get("/robots/amr-01").await.json().await.unwrap();
            let live = &got["live"];
            assert_eq!(live["soc"], json!(charge / 100.0), "{got}");
            assert_eq!(live["state_of_health_pct"], json!(health), "{got}");
            assert_eq!(
                parse(live["observed_at"].as_str().unwrap()),
                parse(&timestamp)
            );
            assert_eq!(
                (live["usable"].clone(), live["connection"].clone()),
                (json!(true), json!("ONLINE"))
            );
        }
    }
    // The factsheet's charging actions and speeds (the simulated robot lists SOFT and HARD).
    let r = robots.get("amr-01").await;
    let f = r.factsheet.unwrap();
    assert_eq!((f.speed_min_mps, f.speed_max_mps), (Some(0.1), Some(1.6)));
    assert!(f.charging.start && f.charging.stop);
    // Every replica heard both states; each state was stored by one of them, and
    // skipped as not newer by the other.
    let mut accepted = 0.0;
    for s in &servers {
        let stored = messages(s, "state", "accepted").await;
        let heard = stored + messages(s, "state", "out_of_order").await;
        assert_eq!(heard, 2.0);
        accepted += stored;
    }
    assert_eq!(accepted, 2.0);
    // A fleet plan with the robot `live` starts at its reported SOC and health, and its
    // stored request says when that state was observed.
    let last = robots.get("amr-01").await.state.unwrap().reading;
    let http = &servers[servers.len() - 1];
    let (status, plan) = post_live_fleet(http).await;
    assert_eq!(status, 202, "{plan}");
    let id = plan["id"].as_str().unwrap();
    let stored = http.get(&format!("/fleet-plans/{id}")).await;
    let stored: serde_json::Value = stored.json().await.unwrap();
    let robot_req = &stored["request"]["robots"][0];
    assert_eq!(robot_req["vehicle"]["initial_soc"], json!(0.6175));
    let fade = robot_req["vehicle"]["capacity_fade_ah"].as_f64().unwrap();
    assert!((fade - (1.0 - 0.955) * 100.0).abs() < 1e-9, "{robot_req}");
    let source = &robot_req["live_source"];
    assert_eq!(
        parse(source["observed_at"].as_str().unwrap()),
        last.observed_at
    );
    assert_eq!(source["state_of_health_pct"], json!(95.5));
    robot.kill();
    let (r, _) = robots
        .wait("amr-01", "connection broken", |r| {
            r.connection.map(|c| c.state) == Some(ConnectionState::ConnectionBroken)
        })
        .await;
    assert_eq!(why(&r), Some(WhyNot::ConnectionBroken));
    // Its newest state is kept, and a live request for it is a 422 naming the rule.
    assert_eq!(r.state.unwrap().reading.soc, 0.6175);
    let (status, problem) = post_live_fleet(http).await;
    assert_eq!(status, 422, "{problem}");
    assert!(
        problem.to_string().contains("connection_broken"),
        "{problem}"
    );
}

/// POSTs a fleet request whose one robot is `amr-01`, live; the status and the body.
async fn post_live_fleet(http: &Server) -> (u16, serde_json::Value) {
    let body = json!({"horizon_s": 7200, "robots": [{"id": "amr-01", "live": true}],
                      "chargers": [{"id": "c0"}],
                      "task_groups": [{"id": "g1", "distance_m": 3000, "release_s": 600}]});
    http.post_json("/fleet-plans", &body).await
}

/// A burst of 10 000 states of a registered robot: every one is accepted (each was
/// newer than the last), and the stored state is the newest.
async fn a_burst_keeps_the_newest_state(backend: Backend) {
    let broker = Mosquitto::start();
    let (db, servers) = replicas(backend, &broker).await;
    let robots = Robots::open(&db.url).await;
    robots.register("amr-b", "burst-01").await;
    for s in &servers {
        super::vda5050::wait_connected(s, 1.0).await;
    }
    let mut publisher = Publisher::connect(&broker, "burst").await;
    let burst = (1..=10_000u64)
        .map(|i| {
            let s = state("burst-01", i, &at_ms(i as i64), (i % 97) as f64);
            (topic("burst-01", "state"), s.to_string().into_bytes())
        })
        .collect();
    publisher.publish_all(burst).await;
    // Each replica counts all 10 000: with one, every state is accepted (each is newer
    // than the last); with two, a state the other replica stored first is not newer.
    for s in &servers {
        let counted = || async {
            messages(s, "state", "accepted").await + messages(s, "state", "out_of_order").await
        };
        super::vda5050::wait_until("states counted", counted, 10_000.0).await;
    }
    if servers.len() == 1 {
        assert_eq!(messages(&servers[0], "state", "accepted").await, 10_000.0);
    }
    let r = robots.get("amr-b").await;
    let s = r.state.unwrap().reading;
    assert_eq!(
        (s.header_id, s.observed_at),
        (10_000, parse(&at_ms(10_000)))
    );
    assert_eq!(s.soc, (10_000 % 97) as f64 / 100.0);
}

/// An old timestamp is dropped as out of order and leaves the stored state; a hostile
/// message is counted and becomes the robot's `last_error`, the state untouched.
async fn old_and_hostile_states_leave_the_stored_one(backend: Backend) {
    let broker = Mosquitto::start();
    // One replica, so that its counts are all the counts.
    let db = TestDb::new(backend).await;
    let server = &listening_server(&db.url, &broker);
    let robots = Robots::open(&db.url).await;
    robots.register("amr-o", "old-01").await;
    super::vda5050::wait_connected(server, 1.0).await;
    let mut publisher = Publisher::connect(&broker, "old").await;
    let t = topic("old-01", "state");
    publisher
        .publish(
            &t,
            state("old-01", 5, &at_ms(60_000), 70.0).to_string(),
            false,
        )
        .await;
    robots.wait("amr-o", "stored", |r| r.state.is_some()).await;
    // An hour older, a later headerId: out of order by timestamp.
    publisher
        .publish(
            &t,
            state("old-01", 6, &at_ms(60_000 - 3_600_000), 10.0).to_string(),
            false,
        )
        .await;
    super::vda5050::wait_until(
        "out of order",
        || messages(server, "state", "out_of_order"),
        1.0,
    )
    .await;
    // Then a charge of 140.
    publisher
        .publish(
            &t,
            state("old-01", 7, &at_ms(70_000), 140.0).to_string(),
            false,
        )
        .await;
    let (r, _) = robots
        .wait("amr-o", "a last error", |r| r.last_error.is_some())
        .await;
    assert_eq!(
        r.last_error.as_deref(),
        Some("batteryState.batteryCharge: 140 is outside [0, 100]")
    );
    let s = r.state.unwrap().reading;
    assert_eq!((s.header_id, s.soc), (5, 0.7));
    assert_eq!(messages(server, "state", "invalid").await, 1.0);
    assert_eq!(messages(server, "state", "accepted").await, 1.0);
}

on_both_backends! {
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_robots_states_arrive_within_1_s_and_its_last_will_makes_it_unusable,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_burst_keeps_the_newest_state,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    old_and_hostile_states_leave_the_stored_one,
}
