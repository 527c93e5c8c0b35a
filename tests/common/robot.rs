//! A simulated VDA 5050 2.1 robot in a process of its own, so that a test can SIGKILL
//! it and the broker publishes its last will. The process is this test binary run
//! again on one ignored test (`vda5050::simulated_robot`, which calls [`robot_main`]
//! when `SIM_ROBOT_PORT` is set), so nothing needs building besides the suite.
//!
//! Like a robot (VDA 5050 §6.14–6.15), it connects with the last will `connection`
//! CONNECTIONBROKEN (QoS 1, retained), publishes `connection` ONLINE (QoS 1, retained)
//! and its `factsheet` (retained), then a `state` (QoS 0) for each line the test writes
//! to its stdin: a JSON object of `batteryState` and top-level fields that override its
//! defaults. For each state it prints `robot: sent HEADER_ID TIMESTAMP`. The line
//! `offline` publishes OFFLINE and disconnects in order (no last will).

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use rumqttc::{AsyncClient, Event, LastWill, MqttOptions, Outgoing, Packet, QoS};
use serde_json::{json, Value};

use super::DEADLINE;

/// The robot's side: runs until its stdin closes or it is killed. Configured by
/// `SIM_ROBOT_{PORT,INTERFACE,MANUFACTURER,SERIAL}`.
pub async fn robot_main() {
    let var = |name: &str| std::env::var(format!("SIM_ROBOT_{name}")).expect(name);
    let port: u16 = var("PORT").parse().unwrap();
    let (interface, manufacturer, serial) = (var("INTERFACE"), var("MANUFACTURER"), var("SERIAL"));
    let topic = |kind: &str| format!("{interface}/v2/{manufacturer}/{serial}/{kind}");
    let header = |id: u64| {
        json!({"headerId": id, "timestamp": now(), "version": "2.1.0",
               "manufacturer": manufacturer, "serialNumber": serial})
    };
    let connection = |id: u64, state: &str| {
        let mut m = header(id);
        m["connectionState"] = json!(state);
        m.to_string()
    };
    let mut options = MqttOptions::new(
        format!("sim-{serial}-{}", std::process::id()),
        "127.0.0.1",
        port,
    );
    options.set_keep_alive(Duration::from_secs(5));
    options.set_last_will(LastWill::new(
        topic("connection"),
        connection(0, "CONNECTIONBROKEN"),
        QoS::AtLeastOnce,
        true,
    ));
    let (client, mut events) = AsyncClient::new(options, 100);
    // The test's commands, read on a thread of their own.
    let (lines_tx, mut lines) = tokio::sync::mpsc::unbounded_channel();
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines().map_while(Result::ok) {
            if lines_tx.send(line).is_err() {
                return;
            }
        }
    });
    let mut state_header = 0u64;
    let mut acks = 0;
    let mut sent: Vec<(u64, String)> = Vec::new();
    loop {
        tokio::select! {
            event = events.poll() => match event {
                Ok(Event::Incoming(Packet::ConnAck(_))) => {
                    acks = 0;
                    client.publish(topic("connection"), QoS::AtLeastOnce, true, connection(1, "ONLINE")).await.unwrap();
                    let mut factsheet = header(1);
                    factsheet["physicalParameters"] = json!({"speedMin": 0.1, "speedMax": 1.6,
                        "accelerationMax": 1.0, "decelerationMax": 1.0, "heightMax": 0.4,
                        "width": 0.6, "length": 0.9});
                    factsheet["protocolFeatures"] = json!({"optionalParameters": [], "agvActions": [
                        {"actionType": "startCharging", "actionScopes": ["INSTANT", "NODE"], "blockingTypes": ["SOFT", "HARD"]},
                        {"actionType": "stopCharging", "actionScopes": ["INSTANT", "NODE"], "blockingTypes": ["SOFT", "HARD"]}]});
                    client.publish(topic("factsheet"), QoS::AtLeastOnce, true, factsheet.to_string()).await.unwrap();
                }
                Ok(Event::Incoming(Packet::PubAck(_))) => {
                    // ONLINE and the factsheet are with the broker.
                    acks += 1;
                    if acks == 2 {
                        say("online");
                    }
                }
                Ok(Event::Outgoing(Outgoing::Publish(_))) => {
                    // A state (QoS 0) is on the wire once the client has written it.
                    if let Some((id, at)) = sent.pop() {
                        say(&format!("sent {id} {at}"));
                    }
                }
                Ok(_) => {}
                Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
            },
            line = lines.recv() => match line.as_deref() {
                None => return,
                Some("offline") => {
                    client.publish(topic("connection"), QoS::AtLeastOnce, true, connection(2, "OFFLINE")).await.unwrap();
                    let _ = client.disconnect().await;
                }
                Some(line) => {
                    let overrides: Value = serde_json::from_str(line).expect("a JSON command");
                    state_header += 1;
                    let state = robot_state(header(state_header), &overrides);
                    sent.insert(0, (state_header, state["timestamp"].as_str().unwrap().to_string()));
                    client.publish(topic("state"), QoS::AtMostOnce, false, state.to_string()).await.unwrap();
                }
            },
        }
    }
}

/// A full 2.1 state with `header`, `overrides` put over its defaults (those of
/// `batteryState` into it, the others at the top level).
fn robot_state(header: Value, overrides: &Value) -> Value {
    let mut state = header;
    let defaults = json!({
        "orderId": "", "orderUpdateId": 0, "lastNodeId": "", "lastNodeSequenceId": 0,
        "nodeStates": [], "edgeStates": [], "driving": false, "actionStates": [],
        "batteryState": {"batteryCharge": 80.0, "batteryHealth": 97.0, "charging": false},
        "operatingMode": "AUTOMATIC", "errors": [],
        "safetyState": {"eStop": "NONE", "fieldViolation": false}
    });
    for (k, v) in defaults.as_object().unwrap() {
        state[k] = v.clone();
    }
    for (k, v) in overrides.as_object().expect("an object") {
        if matches!(k.as_str(), "batteryCharge" | "batteryHealth" | "charging") {
            state["batteryState"][k] = v.clone();
        } else {
            state[k] = v.clone();
        }
    }
    state
}

/// Now as VDA 5050 writes it (ISO 8601, UTC, milliseconds).
fn now() -> String {
    chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Millis, true)
}

fn say(what: &str) {
    println!("robot: {what}");
    let _ = std::io::stdout().flush();
}

/// The test's side: the robot's process, its stdin and what it printed.
pub struct SimRobot {
    child: Child,
    stdin: ChildStdin,
    said: mpsc::Receiver<String>,
}

impl SimRobot {
    /// Starts a robot `manufacturer`/`serial` on `interface` of the broker on `port`;
    /// returns once its ONLINE and factsheet are with the broker.
    pub fn start(port: u16, interface: &str, manufacturer: &str, serial: &str) -> SimRobot {
        let mut child = Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "vda5050::simulated_robot",
                "--ignored",
                "--nocapture",
            ])
            .args(["--test-threads", "1"])
            .env("SIM_ROBOT_PORT", port.to_string())
            .env("SIM_ROBOT_INTERFACE", interface)
            .env("SIM_ROBOT_MANUFACTURER", manufacturer)
            .env("SIM_ROBOT_SERIAL", serial)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("the simulated robot starts");
        let stdin = child.stdin.take().unwrap();
        let stdout = child.stdout.take().unwrap();
        let (tx, said) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                // libtest may print its "test … " before the robot's first line.
                if let Some((_, what)) = line.split_once("robot: ") {
                    if tx.send(what.to_string()).is_err() {
                        return;
                    }
                }
            }
        });
        let mut robot = SimRobot { child, stdin, said };
        assert_eq!(robot.next_said(), "online");
        robot
    }

    fn next_said(&mut self) -> String {
        self.said
            .recv_timeout(DEADLINE)
            .expect("the simulated robot answers")
    }

    /// Publishes one state with `overrides` (e.g. `{"batteryCharge": 62.5}`); returns
    /// its `headerId` and `timestamp` once it is on the wire.
    pub fn send_state(&mut self, overrides: Value) -> (u64, String) {
        writeln!(self.stdin, "{overrides}").expect("write to the robot");
        self.stdin.flush().unwrap();
        let said = self.next_said();
        let mut words = said.split(' ');
        assert_eq!(words.next(), Some("sent"), "{said}");
        let id = words.next().unwrap().parse().unwrap();
        (id, words.next().unwrap().to_string())
    }

    /// SIGKILLs the robot's process: its connection drops without a DISCONNECT, so
    /// the broker publishes its last will.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for SimRobot {
    fn drop(&mut self) {
        self.kill();
    }
}
