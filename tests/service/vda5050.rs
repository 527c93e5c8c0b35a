//! The VDA 5050 listener over a real broker (docs/service.md#vda-5050-listener; docs/service.md "VDA 5050
//! listener"): Debian's mosquitto on a free loopback port per test
//! ([`crate::common::mosquitto`]), the real binary with `--mqtt-url`, a simulated robot
//! in a process of its own ([`crate::common::robot`]) and the test's own MQTT client for
//! hostile messages and bursts. Counts are read from the server's `/metrics`.

use std::time::{Duration, Instant};

use serde_json::{json, Value};

use crate::common::mosquitto::{Mosquitto, Publisher};
use crate::common::{Backend, Client, Invocation, Server, TestDb, DEADLINE, PAPER_5};

/// The VDA 5050 interface name the tests use (not the default, so that the flag is
/// exercised).
pub const INTERFACE: &str = "plant7";

/// The simulated robot's process: this binary run again on this test alone, with
/// `SIM_ROBOT_PORT` set ([`crate::common::robot`]). Without it, does nothing.
#[tokio::test]
#[ignore = "the simulated robot's process, started by the tests that need one"]
async fn simulated_robot() {
    if std::env::var_os("SIM_ROBOT_PORT").is_some() {
        crate::common::robot::robot_main().await;
    }
}

/// A server of the real binary on `database_url` that listens to `broker`.
pub fn listening_server(database_url: &str, broker: &Mosquitto) -> Server {
    listening_server_with(database_url, broker, &[])
}

/// [`listening_server`] with more flags.
pub fn listening_server_with(
    database_url: &str,
    broker: &Mosquitto,
    more: &[(&str, &str)],
) -> Server {
    let url = broker.url();
    let mut settings = vec![
        ("workers", "1"),
        ("mqtt-url", url.as_str()),
        ("vda5050-interface", INTERFACE),
    ];
    settings.extend_from_slice(more);
    Server::spawn_on(database_url, Invocation::Flags, &settings)
}

/// The topic of `serial`'s messages of `kind` (manufacturer `acme`).
pub fn topic(serial: &str, kind: &str) -> String {
    format!("{INTERFACE}/v2/acme/{serial}/{kind}")
}

/// A valid 2.1 state of `serial` (manufacturer `acme`).
pub fn state(serial: &str, header_id: u64, timestamp: &str, charge: f64) -> Value {
    json!({"headerId": header_id, "timestamp": timestamp, "version": "2.1.0",
           "manufacturer": "acme", "serialNumber": serial,
           "orderId": "", "orderUpdateId": 0, "lastNodeId": "", "lastNodeSequenceId": 0,
           "nodeStates": [], "edgeStates": [], "driving": false, "actionStates": [],
           "batteryState": {"batteryCharge": charge, "batteryHealth": 95.0, "charging": false},
           "operatingMode": "AUTOMATIC", "errors": [],
           "safetyState": {"eStop": "NONE", "fieldViolation": false}})
}

/// A timestamp `ms` milliseconds after a fixed start, as VDA 5050 writes it.
pub fn at_ms(ms: i64) -> String {
    let start = chrono::DateTime::parse_from_rfc3339("2026-12-24T08:00:00Z").unwrap();
    (start + chrono::Duration::milliseconds(ms))
        .with_timezone(&chrono::Utc)
        .to_rfc3339_opts(chrono::SecondsFormat::Millis, true)
}

/// The value of a sample of `/metrics` whose name is `name` and whose labels include
/// each of `labels` (`key="value"`); 0 when absent.
pub async fn metric(client: &Client, name: &str, labels: &[&str]) -> f64 {
    let r = client.get("/metrics").await;
    assert_eq!(r.status(), 200);
    let text = r.text().await.unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| l.rsplit_once(' '))
        .filter(|(series, _)| {
            let (metric, rest) = series.split_once('{').unwrap_or((series, ""));
            metric == name && labels.iter().all(|label| rest.contains(label))
        })
        .map(|(_, v)| v.parse::<f64>().unwrap())
        .sum()
}

/// `amr_planner_vda5050_messages_total` of `topic` and `outcome`.
pub async fn messages(client: &Client, topic: &str, outcome: &str) -> f64 {
    metric(
        client,
        "amr_planner_vda5050_messages_total",
        &[
            &format!("topic=\"{topic}\""),
            &format!("outcome=\"{outcome}\""),
        ],
    )
    .await
}

/// Waits until `read` gives `wanted`; returns how long it took.
pub async fn wait_until<F, Fut>(what: &str, mut read: F, wanted: f64) -> Duration
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = f64>,
{
    let start = Instant::now();
    loop {
        let now = read().await;
        if now == wanted {
            return start.elapsed();
        }
        assert!(
            start.elapsed() < DEADLINE,
            "{what}: {now}, not {wanted}, after {DEADLINE:?}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

pub async fn wait_connected(client: &Client, wanted: f64) {
    wait_until(
        "amr_planner_mqtt_connected",
        || metric(client, "amr_planner_mqtt_connected", &[]),
        wanted,
    )
    .await;
}

/// Every hostile message of the issue, each on the topic of robot `serial`: the
/// reason each is dropped for, as [`amr_planner::vda5050::read`] words it.
fn hostile(serial: &str) -> Vec<(&'static str, Vec<u8>)> {
    let valid = state(serial, 1, &at_ms(0), 50.0);
    let with = |patch: &dyn Fn(&mut Value)| {
        let mut m = valid.clone();
        patch(&mut m);
        m.to_string().into_bytes()
    };
    let mut big = valid.clone();
    big["padding"] = json!("x".repeat(1024 * 1024));
    vec![
        ("not JSON", b"{\"headerId\": 1, oops".to_vec()),
        ("payload:", big.to_string().into_bytes()),
        (
            "batteryState.charging:",
            with(&|m| m["batteryState"]["charging"] = json!("yes")),
        ),
        (
            "batteryState.batteryCharge: 140",
            with(&|m| m["batteryState"]["batteryCharge"] = json!(140)),
        ),
        (
            "batteryState.batteryCharge: -3",
            with(&|m| m["batteryState"]["batteryCharge"] = json!(-3)),
        ),
        (
            "header:",
            with(&|m| m["serialNumber"] = json!("someone-else")),
        ),
    ]
}

/// Hostile messages are each dropped and counted `invalid`, and meanwhile the service
/// answers every request with no 5xx and solves a plan.
async fn hostile_messages_are_dropped_and_counted_and_the_service_keeps_serving(backend: Backend) {
    let broker = Mosquitto::start();
    let db = TestDb::new(backend).await;
    let server = listening_server(&db.url, &broker);
    wait_connected(&server, 1.0).await;
    let mut publisher = Publisher::connect(&broker, "hostile").await;
    let messages_sent = hostile("amr-h");
    let n = messages_sent.len() as f64;
    let before = messages(&server, "state", "invalid").await;
    for (_, payload) in messages_sent {
        publisher
            .publish(&topic("amr-h", "state"), payload, false)
            .await;
        let r = server.get("/healthz").await;
        assert_eq!(r.status(), 200);
    }
    // A topic under the subscription but not of VDA 5050's shape (an empty
    // manufacturer) is counted under `other`.
    let other = messages(&server, "other", "invalid").await;
    publisher
        .publish(
            &format!("{INTERFACE}/v2//amr-h/state"),
            b"{}".to_vec(),
            false,
        )
        .await;
    wait_until(
        "invalid others",
        || messages(&server, "other", "invalid"),
        other + 1.0,
    )
    .await;
    wait_until(
        "invalid states",
        || messages(&server, "state", "invalid"),
        before + n,
    )
    .await;
    // The service still plans, with no 5xx anywhere.
    let id = server.accept(PAPER_5).await;
    let plan = server.wait_final(&id).await;
    assert_eq!(plan["status"], "succeeded");
    for path in ["/healthz", "/readyz", "/metrics", "/plans"] {
        let r = server.get(path).await;
        assert_eq!(r.status(), 200, "{path}");
    }
    let five_xx = metric(&server, "amr_planner_http_requests_total", &["status=\"5"]).await;
    assert_eq!(five_xx, 0.0);
}

/// A burst of 10 000 valid states of one robot, published as fast as the broker takes
/// them, is absorbed: every one is counted, and the listener stays connected.
async fn a_burst_of_10000_states_is_absorbed(backend: Backend) {
    let broker = Mosquitto::start();
    let db = TestDb::new(backend).await;
    let server = listening_server(&db.url, &broker);
    wait_connected(&server, 1.0).await;
    let mut publisher = Publisher::connect(&broker, "burst").await;
    let burst: Vec<(String, Vec<u8>)> = (1..=10_000)
        .map(|i| {
            let s = state("amr-b", i, &at_ms(i as i64), (i % 100) as f64);
            (topic("amr-b", "state"), s.to_string().into_bytes())
        })
        .collect();
    let counted = || async {
        let mut total = 0.0;
        for outcome in ["accepted", "out_of_order", "unregistered"] {
            total += messages(&server, "state", outcome).await;
        }
        total
    };
    let before = counted().await;
    let start = Instant::now();
    publisher.publish_all(burst).await;
    let published = start.elapsed();
    let start = Instant::now();
    loop {
        let now = counted().await;
        if now == before + 10_000.0 {
            break;
        }
        assert!(
            start.elapsed() < DEADLINE,
            "{} of 10 000 states counted after {DEADLINE:?}; connections lost: {}",
            now - before,
            server.logged("MQTT connection lost; reconnecting with back-off")
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let absorbed = start.elapsed();
    eprintln!("10 000 states: published in {published:?}, all counted {absorbed:?} later");
    assert_eq!(messages(&server, "state", "invalid").await, 0.0);
    assert_eq!(
        metric(&server, "amr_planner_mqtt_connected", &[]).await,
        1.0
    );
    assert_eq!(server.get("/healthz").await.status(), 200);
}

/// The broker is killed and started again on the same port: the listener notices,
/// reconnects with back-off, subscribes again and hears the robots, without a restart
/// of the service; meanwhile the service serves.
async fn a_broker_restart_mid_run_reconnects_without_a_restart(backend: Backend) {
    let mut broker = Mosquitto::start();
    let db = TestDb::new(backend).await;
    let mut server = listening_server(&db.url, &broker);
    wait_connected(&server, 1.0).await;
    broker.kill();
    wait_connected(&server, 0.0).await;
    // The service does not depend on the broker to be ready.
    assert_eq!(server.get("/readyz").await.status(), 200);
    broker.restart();
    wait_connected(&server, 1.0).await;
    server.assert_alive();
    let before = messages(&server, "state", "invalid").await;
    let mut publisher = Publisher::connect(&broker, "after-restart").await;
    // Subscribed again: a message is heard (an invalid one, counted whether or not the
    // robot is registered).
    publisher
        .publish(&topic("amr-r", "state"), b"not json".to_vec(), false)
        .await;
    wait_until(
        "invalid states after the restart",
        || messages(&server, "state", "invalid"),
        before + 1.0,
    )
    .await;
}

on_both_backends! {
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    hostile_messages_are_dropped_and_counted_and_the_service_keeps_serving,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_burst_of_10000_states_is_absorbed,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_broker_restart_mid_run_reconnects_without_a_restart,
}
