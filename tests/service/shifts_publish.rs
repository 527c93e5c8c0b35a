//! Shifts that tell their robots (docs/fleet.md §10), end to end over a real mosquitto
//! and simulated robots, on SQLite and on PostgreSQL with two publishing replicas: a
//! shift with `dispatch.vda5050` on a server started with `--vda5050-publish` sends each
//! charge's `startCharging` and `stopCharging` to the robot's `instantActions` topic at
//! the times its rendering (`GET /shifts/{id}/vda5050`) gives, ± 1 s, once each
//! (whichever replica claims it), at QoS 0 and not retained, each message valid
//! against VDA 5050 2.1.0's `instantActions` schema with `headerId` counting up per
//! topic; a robot that reports its charge's target SOC gets its `stopCharging` early;
//! and the robots' reported `actionStates` show on the shift's rendering.

use std::collections::BTreeMap;
use std::time::Duration;

use amr_planner::model::robot::RobotRegistration;
use amr_planner::store::Store;
use chrono::{DateTime, Utc};
use serde_json::{json, Value};

use super::vda5050::INTERFACE;
use crate::common::mosquitto::{Heard, Mosquitto, Subscriber};
use crate::common::robot::SimRobot;
use crate::common::vda5050_schema::{load, violations};
use crate::common::{Backend, Invocation, Server, TestDb, DEADLINE};

/// The fleet robots and their serial numbers. `amr-02` reports its target SOC as soon
/// as its charge starts.
pub(super) const ROBOTS: [(&str, &str); 2] = [("amr-01", "pub-01"), ("amr-02", "pub-02")];

/// How far the arrival of a message may be from its `send_at`.
pub(super) const TOLERANCE_MS: i64 = 1000;

/// A server on `database_url` listening to `broker`, publishing when `publish`.
pub(super) fn publishing_server(database_url: &str, broker: &Mosquitto, publish: bool) -> Server {
    let url = broker.url();
    Server::spawn_on(
        database_url,
        Invocation::Flags,
        &[
            ("workers", "1"),
            ("mqtt-url", &url),
            ("vda5050-interface", INTERFACE),
            ("vda5050-stale-after-s", "3600"),
            ("vda5050-publish", if publish { "true" } else { "false" }),
        ],
    )
}

/// Robots whose one short drive takes back a little energy, so that each plan has one
/// short charge (a few seconds at C-rates of 0.4 to 0.5).
pub(super) async fn register(store: &Store) {
    for (id, serial) in ROBOTS {
        let registration: RobotRegistration = serde_json::from_value(json!({
            "vda5050": {"manufacturer": "acme", "serial_number": serial},
            "vehicle": {"capacity_ah": 100, "nominal_voltage_v": 48, "reserve_soc": 0.2,
                        "c_rate": {"min": 0.4, "max": 0.5},
                        "speed_mps": {"min": 1.0, "max": 2.0}}
        }))
        .unwrap();
        store.register_robot(id, &registration).await.unwrap();
    }
}

/// A 45 s shift from `starts_at` of both robots, one group each, told to the robots.
pub(super) fn shift_body(starts_at: DateTime<Utc>) -> Value {
    json!({
        "label": "publishing shift",
        "starts_at": starts_at.to_rfc3339(),
        "horizon_s": 45,
        "robots": ROBOTS.iter().map(|(id, _)| json!({"id": id, "live": true})).collect::<Vec<_>>(),
        "chargers": [{"id": "c0"}, {"id": "c1"}],
        "task_groups": [
            {"id": "g1", "distance_m": 50, "release_s": 0, "robots": ["amr-01"]},
            {"id": "g2", "distance_m": 50, "release_s": 0, "robots": ["amr-02"]}
        ],
        "solver": {"time_limit_s": 2},
        "replan": {"soc_tolerance": 0.2, "min_interval_s": 600, "lead_s": 2},
        "dispatch": {"vda5050": true},
    })
}

pub(super) async fn get(server: &Server, path: &str) -> Value {
    let r = server.get(path).await;
    assert_eq!(r.status().as_u16(), 200, "GET {path}");
    r.json().await.unwrap()
}

pub(super) fn time(v: &Value) -> DateTime<Utc> {
    DateTime::parse_from_rfc3339(v.as_str().unwrap())
        .unwrap()
        .with_timezone(&Utc)
}

/// A message the rendering says is to be sent.
#[derive(Debug, Clone)]
pub(super) struct Expected {
    pub robot: String,
    pub serial: String,
    pub action_id: String,
    pub action_type: String,
    pub send_at: DateTime<Utc>,
    pub stop_at_battery_charge: f64,
}

pub(super) fn expected(rendering: &Value) -> Vec<Expected> {
    let mut out = Vec::new();
    for robot in rendering["robots"].as_array().unwrap() {
        assert_eq!(robot["status"], "rendered", "{robot:#}");
        let charges = robot["charges"].as_array().unwrap();
        for m in robot["messages"].as_array().unwrap() {
            let action = &m["instantActions"]["actions"][0];
            let id = action["actionId"].as_str().unwrap().to_string();
            let charge = charges
                .iter()
                .find(|c| c["start_action_id"] == id || c["stop_action_id"] == id)
                .unwrap();
            out.push(Expected {
                robot: robot["id"].as_str().unwrap().to_string(),
                serial: robot["vda5050"]["serial_number"]
                    .as_str()
                    .unwrap()
                    .to_string(),
                action_id: id,
                action_type: action["actionType"].as_str().unwrap().to_string(),
                send_at: time(&m["send_at"]),
                stop_at_battery_charge: charge["stop_at_battery_charge"].as_f64().unwrap(),
            });
        }
    }
    out.sort_by_key(|e| e.send_at);
    out
}

/// Checks one heard message against the schema and the topic, and returns it as JSON.
pub(super) fn check_heard(heard: &Heard, schema: &Value) -> Value {
    let message: Value = serde_json::from_slice(&heard.payload).unwrap();
    let broken = violations(schema, &message);
    assert!(broken.is_empty(), "{broken:#?} in {message:#}");
    assert!(!heard.retain, "an instant action is never retained");
    assert_eq!(heard.qos, rumqttc::QoS::AtMostOnce);
    let serial = message["serialNumber"].as_str().unwrap();
    assert_eq!(
        heard.topic,
        format!("{INTERFACE}/v2/acme/{serial}/instantActions")
    );
    assert_eq!(message["version"], "2.1.0");
    message
}

/// A broker, a database, servers on it, the robots registered and heard, and a test
/// client subscribed to every `instantActions` topic.
pub(super) struct Rig {
    /// The broker, kept for the rig's life.
    _broker: Mosquitto,
    /// The database, kept for the rig's life.
    _db: TestDb,
    pub servers: Vec<Server>,
    pub store: Store,
    pub subscriber: Subscriber,
    pub robots: Vec<SimRobot>,
}

impl Rig {
    /// `replicas` servers on `backend`, each publishing when `publish`; the robots
    /// report 50 % and the store has their states.
    pub async fn start(backend: Backend, replicas: usize, publish: bool) -> Rig {
        let broker = Mosquitto::start();
        let db = TestDb::new(backend).await;
        let servers: Vec<Server> = (0..replicas)
            .map(|_| publishing_server(&db.url, &broker, publish))
            .collect();
        let store = Store::connect(&db.url).await.unwrap();
        register(&store).await;
        for s in &servers {
            super::vda5050::wait_connected(s, 1.0).await;
        }
        let subscriber = Subscriber::connect(
            &broker,
            "test-instant-actions",
            &format!("{INTERFACE}/v2/+/+/instantActions"),
        )
        .await;
        let mut robots: Vec<SimRobot> = ROBOTS
            .iter()
            .map(|(_, serial)| SimRobot::start(broker.port(), INTERFACE, "acme", serial))
            .collect();
        for robot in robots.iter_mut() {
            robot.send_state(json!({"batteryCharge": 50.0, "batteryHealth": 95.0}));
        }
        let rig = Rig {
            _broker: broker,
            _db: db,
            servers,
            store,
            subscriber,
            robots,
        };
        for (id, _) in ROBOTS {
            rig.wait_state(id, |_| true).await;
        }
        rig
    }

    /// The server the test talks HTTP to.
    pub fn http(&self) -> &Server {
        self.servers.last().unwrap()
    }

    /// Waits until the store's live state of `robot` passes `ok` (its SOC).
    pub async fn wait_state(&self, robot: &str, ok: impl Fn(f64) -> bool) {
        let start = std::time::Instant::now();
        loop {
            let record = self.store.get_robot(robot).await.unwrap().unwrap();
            if record.state.as_ref().is_some_and(|s| ok(s.reading.soc)) {
                return;
            }
            assert!(start.elapsed() < DEADLINE, "{robot}'s state never came");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    /// Creates a shift of `body`; its id.
    pub async fn create(&self, body: &Value) -> String {
        let (status, shift) = self.http().post_json("/shifts", body).await;
        assert_eq!(status, 201, "{shift:#}");
        shift["id"].as_str().unwrap().to_string()
    }

    /// Waits until revision `revision` of shift `id` is current and has succeeded;
    /// the shift's rendering then.
    pub async fn rendering_at(&self, id: &str, revision: u64) -> Value {
        let http = self.http();
        let start = std::time::Instant::now();
        loop {
            let shift = get(http, &format!("/shifts/{id}")).await;
            let current = &shift["current"];
            if current["status"] == "succeeded" && current["revision"] == revision {
                return get(http, &format!("/shifts/{id}/vda5050")).await;
            }
            assert!(start.elapsed() < DEADLINE, "not planned: {shift:#}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
}

async fn a_shift_publishes_its_charges(backend: Backend) {
    let n = match backend {
        Backend::Sqlite => 1,
        Backend::Postgres => 2,
    };
    let mut rig = Rig::start(backend, n, true).await;
    // A few seconds ahead, so that revision 0 is planned before its first message.
    let starts_at = Utc::now() + chrono::TimeDelta::seconds(6);
    let id = rig.create(&shift_body(starts_at)).await;
    let rendering = rig.rendering_at(&id, 0).await;
    assert!(Utc::now() < starts_at, "planned too late for the test");
    let expected = expected(&rendering);
    let kinds: Vec<(&str, &str)> = expected
        .iter()
        .map(|e| (e.robot.as_str(), e.action_type.as_str()))
        .collect();
    for (robot, _) in ROBOTS {
        for action in ["startCharging", "stopCharging"] {
            assert!(
                kinds.contains(&(robot, action)),
                "{robot} has a {action}: {rendering:#}"
            );
        }
    }
    let schema = load("instantActions");
    let mut heard: BTreeMap<String, (Value, DateTime<Utc>)> = BTreeMap::new();
    let last = expected.iter().map(|e| e.send_at).max().unwrap();
    while heard.len() < expected.len() {
        let wait = (last - Utc::now()).to_std().unwrap_or_default() + Duration::from_secs(5);
        let Some(m) = rig.subscriber.next(wait).await else {
            panic!("heard only {heard:#?} of {expected:#?}");
        };
        let message = check_heard(&m, &schema);
        let action_id = message["actions"][0]["actionId"]
            .as_str()
            .unwrap()
            .to_string();
        let e = expected
            .iter()
            .find(|e| e.action_id == action_id)
            .unwrap_or_else(|| panic!("not rendered: {message:#}"));
        assert_eq!(message["serialNumber"], e.serial.as_str(), "{message:#}");
        assert!(
            heard
                .insert(action_id.clone(), (message.clone(), m.at))
                .is_none(),
            "sent twice: {message:#}"
        );
        let early = e.robot == "amr-02" && e.action_type == "stopCharging";
        let off = (m.at - e.send_at).num_milliseconds();
        if early {
            assert!(off < -TOLERANCE_MS, "early by {off} ms: {message:#}");
        } else {
            assert!(
                off.abs() <= TOLERANCE_MS,
                "{off} ms from its send_at: {message:#}"
            );
        }
        // amr-02 reports its target SOC (and its charge running) once it starts.
        if e.robot == "amr-02" && e.action_type == "startCharging" {
            rig.robots[1].send_state(json!({
                "batteryCharge": e.stop_at_battery_charge, "batteryHealth": 95.0,
                "charging": true,
                "actionStates": [{"actionId": action_id, "actionType": "startCharging",
                                  "actionStatus": "RUNNING"}]
            }));
        }
    }
    // headerId counts up per topic, from 0.
    for (_, serial) in ROBOTS {
        let mut ids: Vec<(DateTime<Utc>, u64)> = heard
            .values()
            .filter(|(m, _)| m["serialNumber"] == serial)
            .map(|(m, at)| (*at, m["headerId"].as_u64().unwrap()))
            .collect();
        ids.sort();
        let ids: Vec<u64> = ids.into_iter().map(|(_, h)| h).collect();
        assert_eq!(ids, (0..ids.len() as u64).collect::<Vec<_>>(), "{serial}");
    }
    // Nothing more is sent (each message once, whichever replica claimed it).
    assert!(rig
        .subscriber
        .next(Duration::from_millis(1500))
        .await
        .is_none());
    // The robots' actionStates show with the messages.
    let start_02 = expected
        .iter()
        .find(|e| e.robot == "amr-02" && e.action_type == "startCharging")
        .unwrap();
    let http = rig.http();
    let start = std::time::Instant::now();
    let rendering = loop {
        let rendering = get(http, &format!("/shifts/{id}/vda5050")).await;
        let reported = rendering["outgoing"].as_array().unwrap().iter().any(|o| {
            o["action_id"] == start_02.action_id.as_str() && o["action_status"] == "RUNNING"
        });
        if reported {
            break rendering;
        }
        assert!(start.elapsed() < DEADLINE, "no actionStatus: {rendering:#}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    let outgoing = rendering["outgoing"].as_array().unwrap();
    assert_eq!(outgoing.len(), expected.len(), "{rendering:#}");
    for o in outgoing {
        assert_eq!(o["status"], "sent", "{o:#}");
        let early = o["robot"] == "amr-02" && o["action_type"] == "stopCharging";
        assert_eq!(o["early"], early, "{o:#}");
    }
}

on_both_backends! {
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_shift_publishes_its_charges,
}
