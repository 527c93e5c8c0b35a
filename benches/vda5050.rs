//! VDA 5050 ingestion (docs/performance.md, "VDA 5050 listener"): how many robot
//! states one replica takes in a second, and the CPU it costs.
//!
//! `cargo bench --bench vda5050 -- [--robots 1000] [--states 100000] [--publishers 4]
//!  [--rate 5000 --seconds 10] [--postgres]`
//!
//! Starts a throwaway mosquitto on a free loopback port (`tests/common/mosquitto.rs`),
//! the real `amr-planner serve` with `--mqtt-url` on a fresh SQLite file (or, with
//! `--postgres`, a throwaway PostgreSQL server with its durable defaults), registers
//! `--robots` robots, then:
//!
//! 1. Highest rate: `--states` valid 2.1 states, round-robin over the robots, each
//!    newer than the last of its robot, from `--publishers` MQTT clients at QoS 1 (up
//!    to 1 000 in flight each: as fast as the broker takes them). The clock stops when
//!    the server has counted the last one (`amr_planner_vda5050_messages_total`); it
//!    prints states/s, the server's CPU seconds (user + system, from /proc) and the
//!    broker's, and checks that the newest state of a robot is the one stored.
//! 2. Fixed rate: `--rate` states a second for `--seconds`, at QoS 0 as robots send
//!    them; the server's CPU over that time, as a share of one core, and how far
//!    behind the last state was counted.
//!
//! Only loopback is used; every wait is bounded.

#[allow(dead_code)]
#[path = "../tests/common/mosquitto.rs"]
mod mosquitto;
#[allow(dead_code)]
#[path = "../tests/common/postgres.rs"]
mod pg;

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use mosquitto::{Mosquitto, Publisher};
use serde_json::{json, Value};

/// The longest any wait of the benchmark lasts.
const DEADLINE: Duration = Duration::from_secs(300);

const INTERFACE: &str = "uagv";

fn arg(name: &str, default: f64) -> f64 {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn flag(name: &str) -> bool {
    std::env::args().any(|a| a == name)
}

/// The server's process and base URL; killed when dropped.
struct Server {
    child: Child,
    base: String,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn spawn_server(database_url: &str, broker: &Mosquitto) -> Server {
    let mut child = Command::new(env!("CARGO_BIN_EXE_amr-planner"))
        .args([
            "serve",
            "--bind",
            "127.0.0.1:0",
            "--log-format",
            "json",
            "--workers",
            "1",
        ])
        .args(["--database-url", database_url, "--mqtt-url", &broker.url()])
        .args(["--vda5050-interface", INTERFACE])
        .env("RUST_LOG", "warn,amr_planner::service=info")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("the binary starts");
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if let Ok(v) = serde_json::from_str::<Value>(&line) {
                if v["message"] == "listening" {
                    let _ = tx.send(v["addr"].as_str().unwrap_or_default().to_string());
                }
            }
        }
    });
    let addr = rx
        .recv_timeout(DEADLINE)
        .expect("the server logs its address");
    Server {
        child,
        base: format!("http://{addr}"),
    }
}

/// The sum of the samples of `/metrics` named `name` whose labels include `labels`.
async fn metric(http: &reqwest::Client, base: &str, name: &str, labels: &[&str]) -> f64 {
    let text = http
        .get(format!("{base}/metrics"))
        .send()
        .await
        .expect("GET /metrics")
        .text()
        .await
        .unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| l.rsplit_once(' '))
        .filter(|(series, _)| {
            let (metric, rest) = series.split_once('{').unwrap_or((series, ""));
            metric == name && labels.iter().all(|label| rest.contains(label))
        })
        .map(|(_, v)| v.parse::<f64>().unwrap_or(0.0))
        .sum()
}

/// States counted by the server, whatever their outcome.
async fn states_counted(http: &reqwest::Client, base: &str) -> f64 {
    metric(
        http,
        base,
        "amr_planner_vda5050_messages_total",
        &["topic=\"state\""],
    )
    .await
}

/// CPU time (user + system) of `pid` in seconds, from /proc.
fn cpu_s(pid: u32) -> f64 {
    let ticks = std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            let rest = s.rsplit_once(')')?.1;
            let f: Vec<u64> = rest
                .split_whitespace()
                .skip(11)
                .take(2)
                .filter_map(|v| v.parse().ok())
                .collect();
            (f.len() == 2).then(|| f.iter().sum::<u64>())
        })
        .unwrap_or(0);
    // SAFETY: sysconf with a valid name has no memory effects.
    let per_s = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    ticks as f64 / per_s
}

/// The pid of the broker: the mosquitto whose config names its port.
fn broker_pid(broker: &Mosquitto) -> Option<u32> {
    let wanted = format!("{}", broker.log_path().parent()?.display());
    std::fs::read_dir("/proc").ok()?.find_map(|e| {
        let pid: u32 = e.ok()?.file_name().to_str()?.parse().ok()?;
        let cmdline = std::fs::read_to_string(format!("/proc/{pid}/cmdline")).ok()?;
        (cmdline.starts_with("/usr/sbin/mosquitto") && cmdline.contains(&wanted)).then_some(pid)
    })
}

fn robot_id(i: usize) -> String {
    format!("amr-{i:04}")
}

/// State `k` of the run: robot `k % robots`, its `k / robots + 1`-th state.
fn state_message(k: usize, robots: usize) -> (String, Vec<u8>) {
    let serial = robot_id(k % robots);
    let start = chrono::DateTime::parse_from_rfc3339("2026-12-24T08:00:00Z").unwrap();
    let at = (start + chrono::Duration::milliseconds(k as i64))
        .with_timezone(&chrono::Utc)
        .to_rfc3339_opts(chrono::SecondsFormat::Millis, true);
    let m = json!({"headerId": k / robots + 1, "timestamp": at, "version": "2.1.0",
        "manufacturer": "acme", "serialNumber": serial,
        "orderId": "", "orderUpdateId": 0, "lastNodeId": "", "lastNodeSequenceId": 0,
        "nodeStates": [], "edgeStates": [], "driving": k.is_multiple_of(3), "actionStates": [],
        "batteryState": {"batteryCharge": 20.0 + (k % 7000) as f64 / 100.0,
                         "batteryHealth": 96.5, "charging": false, "batteryVoltage": 48.1},
        "operatingMode": "AUTOMATIC", "errors": [],
        "agvPosition": {"x": 1.0, "y": 2.0, "theta": 0.5, "mapId": "hall-1", "positionInitialized": true},
        "velocity": {"vx": 0.5, "vy": 0.0, "omega": 0.0},
        "safetyState": {"eStop": "NONE", "fieldViolation": false}});
    (
        format!("{INTERFACE}/v2/acme/{serial}/state"),
        m.to_string().into_bytes(),
    )
}

/// Registers the robots through the store, on the server's own database (as
/// `PUT /robots/{id}` does); returns how many.
async fn register(database_url: &str, robots: usize) -> usize {
    let store = amr_planner::store::Store::connect(database_url)
        .await
        .expect("the store opens");
    for i in 0..robots {
        let registration: amr_planner::model::robot::RobotRegistration =
            serde_json::from_value(json!({
                "vda5050": {"manufacturer": "acme", "serial_number": robot_id(i)},
                "vehicle": {"capacity_ah": 100, "nominal_voltage_v": 48}
            }))
            .unwrap();
        store
            .register_robot(&robot_id(i), &registration)
            .await
            .expect("registered");
    }
    robots
}

async fn wait_counted(http: &reqwest::Client, base: &str, wanted: f64) -> Instant {
    let start = Instant::now();
    loop {
        if states_counted(http, base).await >= wanted {
            return Instant::now();
        }
        assert!(
            start.elapsed() < DEADLINE,
            "the server did not count every state"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::main]
async fn main() {
    let robots = arg("--robots", 1000.0) as usize;
    let states = arg("--states", 100_000.0) as usize;
    let publishers = arg("--publishers", 4.0).max(1.0) as usize;
    let rate = arg("--rate", 5000.0);
    let seconds = arg("--seconds", 10.0);
    let broker = Mosquitto::start();
    let dir = tempfile::tempdir().unwrap();
    let pg_server = flag("--postgres").then(|| pg::PgServer::start_durable(Vec::new()));
    let (database_url, backend) = match &pg_server {
        Some(pg) => (
            pg.fresh_database().await,
            "PostgreSQL 15 (durable defaults)",
        ),
        None => (
            format!("sqlite://{}", dir.path().join("bench.db").display()),
            "SQLite",
        ),
    };
    let server = spawn_server(&database_url, &broker);
    let http = reqwest::Client::new();
    let base = server.base.clone();
    while metric(&http, &base, "amr_planner_mqtt_connected", &[]).await != 1.0 {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let registered = register(&database_url, robots).await;
    let server_pid = server.child.id();
    let mosquitto_pid = broker_pid(&broker);
    println!(
        "| VDA 5050 ingestion, one replica on {backend}: {robots} robots ({registered} registered) | |"
    );
    println!("|---|---|");

    // 1. As fast as the broker takes them.
    let messages: Vec<(String, Vec<u8>)> = (0..states).map(|k| state_message(k, robots)).collect();
    let mut shares: Vec<Vec<(String, Vec<u8>)>> = vec![Vec::new(); publishers];
    for (k, m) in messages.into_iter().enumerate() {
        shares[k % publishers].push(m);
    }
    let mut clients = Vec::new();
    for p in 0..publishers {
        clients.push(Publisher::connect(&broker, &format!("bench-{p}")).await);
    }
    let before = states_counted(&http, &base).await;
    let (cpu0, broker0) = (cpu_s(server_pid), mosquitto_pid.map_or(0.0, cpu_s));
    let t0 = Instant::now();
    let tasks: Vec<_> = clients
        .into_iter()
        .zip(shares)
        .map(|(mut client, share)| {
            tokio::spawn(async move {
                client.publish_all(share).await;
                client
            })
        })
        .collect();
    let mut clients = Vec::new();
    for t in tasks {
        clients.push(t.await.unwrap());
    }
    let published = t0.elapsed();
    let done = wait_counted(&http, &base, before + states as f64).await;
    let elapsed = done.duration_since(t0).as_secs_f64();
    let (cpu1, broker1) = (cpu_s(server_pid), mosquitto_pid.map_or(0.0, cpu_s));
    let outcome = |o: &'static str| {
        let (http, base) = (http.clone(), base.clone());
        async move {
            metric(
                &http,
                &base,
                "amr_planner_vda5050_messages_total",
                &["topic=\"state\"", &format!("outcome=\"{o}\"")],
            )
            .await
        }
    };
    println!(
        "| states published (QoS 1, {publishers} clients) | {states} in {:.2} s |",
        published.as_secs_f64()
    );
    println!("| **states ingested per second** (first publish → last counted) | **{:.0} /s** ({elapsed:.2} s) |", states as f64 / elapsed);
    println!(
        "| server CPU (user + system) | {:.2} s, {:.1} ms per 1 000 states, {:.0} % of a core |",
        cpu1 - cpu0,
        (cpu1 - cpu0) / states as f64 * 1e6,
        (cpu1 - cpu0) / elapsed * 100.0
    );
    println!("| broker CPU | {:.2} s |", broker1 - broker0);
    println!(
        "| outcomes | accepted {}, out_of_order {}, unregistered {}, invalid {} |",
        outcome("accepted").await,
        outcome("out_of_order").await,
        outcome("unregistered").await,
        outcome("invalid").await
    );
    if registered > 0 {
        // The newest state of the last robot is the one stored.
        let last = (0..states)
            .rev()
            .find(|k| k % robots == robots - 1)
            .unwrap();
        let store = amr_planner::store::Store::connect(&database_url)
            .await
            .unwrap();
        let robot = store
            .get_robot(&robot_id(robots - 1))
            .await
            .unwrap()
            .unwrap();
        let wanted: Value = serde_json::from_slice(&state_message(last, robots).1).unwrap();
        let stored = robot.state.map(|s| {
            s.reading
                .observed_at
                .to_rfc3339_opts(chrono::SecondsFormat::Millis, true)
        });
        println!(
            "| newest state kept (robot {}) | stored {stored:?}, newest sent {} |",
            robot_id(robots - 1),
            wanted["timestamp"]
        );
    }

    // 2. A fixed rate, as a fleet sends it.
    let total = (rate * seconds) as usize;
    let before = states_counted(&http, &base).await;
    let cpu0 = cpu_s(server_pid);
    let t0 = Instant::now();
    let tick = Duration::from_millis(10);
    let per_tick = (rate / 100.0).max(1.0) as usize;
    let mut sent = 0;
    while sent < total {
        let due = t0 + tick * (sent / per_tick) as u32;
        tokio::time::sleep_until(due.into()).await;
        for k in sent..(sent + per_tick).min(total) {
            // After phase 1's states, so that each is newer than the stored one.
            let (topic, payload) = state_message(states + k, robots);
            clients[k % publishers].publish_fast(&topic, payload).await;
        }
        sent += per_tick;
    }
    let sending = t0.elapsed().as_secs_f64();
    let done = wait_counted(&http, &base, before + total as f64).await;
    let lag = done.duration_since(t0).as_secs_f64() - sending;
    let cpu1 = cpu_s(server_pid);
    let wall = done.duration_since(t0).as_secs_f64();
    println!("| fixed rate (QoS 0) | {total} states at {rate:.0} /s over {sending:.1} s; last counted {:.0} ms after the last sent |", lag * 1000.0);
    println!(
        "| server CPU at that rate | {:.2} s over {wall:.1} s: **{:.0} % of a core** |",
        cpu1 - cpu0,
        (cpu1 - cpu0) / wall * 100.0
    );
    drop(server);
    drop(pg_server);
}
