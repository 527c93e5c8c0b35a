//! A real MQTT broker for the tests, started by the tests themselves: Debian's
//! mosquitto 2.0 (`scripts/install-deps.sh` installs it; its system service is never
//! started) with its own config file in a temp folder, on a free loopback port, killed
//! when dropped. One per test, so that no two tests hear each other's robots; it can
//! be stopped and started again on the same port (a broker restart mid-run). Also a
//! plain MQTT client for the tests to publish with ([`Publisher`]).

use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use rumqttc::{AsyncClient, Event, MqttOptions, Packet, QoS};
use tokio::sync::mpsc;

/// Debian's broker.
const MOSQUITTO: &str = "/usr/sbin/mosquitto";

/// How long a start may take before it is given up (and tried on another port).
const START_TIMEOUT: Duration = Duration::from_secs(20);

/// A throwaway broker on 127.0.0.1.
pub struct Mosquitto {
    dir: tempfile::TempDir,
    port: u16,
    child: Option<Child>,
}

impl Mosquitto {
    /// Starts a broker on a free port; retried on another port if the one picked was
    /// taken meanwhile.
    pub fn start() -> Mosquitto {
        let dir = tempfile::tempdir().expect("temp dir");
        for _ in 0..5 {
            let port = free_port();
            if let Some(child) = launch(dir.path(), port) {
                return Mosquitto {
                    dir,
                    port,
                    child: Some(child),
                };
            }
        }
        panic!(
            "could not start {MOSQUITTO} (is Debian's mosquitto installed? \
             scripts/install-deps.sh installs it)"
        );
    }

    /// The broker's log file (errors, warnings and notices).
    pub fn log_path(&self) -> PathBuf {
        self.dir.path().join("mosquitto.log")
    }

    /// The URL the service is given: `mqtt://127.0.0.1:PORT`.
    pub fn url(&self) -> String {
        format!("mqtt://127.0.0.1:{}", self.port)
    }

    /// The broker's port.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// Kills the broker (SIGKILL: clients see their connections drop) and reaps it.
    pub fn kill(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }

    /// Starts the broker again on the same port (after [`Mosquitto::kill`]); it
    /// forgets its retained messages (persistence is off).
    pub fn restart(&mut self) {
        self.kill();
        let start = Instant::now();
        // The port is free again as soon as the old process is gone; a few tries
        // cover a slow release.
        loop {
            if let Some(child) = launch(self.dir.path(), self.port) {
                self.child = Some(child);
                return;
            }
            assert!(
                start.elapsed() < START_TIMEOUT,
                "mosquitto did not start again on port {}",
                self.port
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

/// Writes the config into `dir` and starts mosquitto on `port`; the process once it
/// accepts connections, `None` if it exits or does not within [`START_TIMEOUT`].
fn launch(dir: &Path, port: u16) -> Option<Child> {
    let config = dir.join("mosquitto.conf");
    std::fs::write(
        &config,
        format!(
            "listener {port} 127.0.0.1\nallow_anonymous true\npersistence false\n\
             log_dest stderr\nlog_type error\nlog_type warning\nlog_type notice\n\
             max_queued_messages 0\nmax_inflight_messages 0\n"
        ),
    )
    .expect("write mosquitto.conf");
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join("mosquitto.log"))
        .expect("mosquitto log");
    let mut child = Command::new(MOSQUITTO)
        .arg("-c")
        .arg(&config)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap_or_else(|e| panic!("{MOSQUITTO}: {e}"));
    let start = Instant::now();
    while start.elapsed() < START_TIMEOUT {
        if let Ok(Some(_)) = child.try_wait() {
            // Exited: the port was taken, or the config refused.
            return None;
        }
        if TcpStream::connect(("127.0.0.1", port)).is_ok() {
            return Some(child);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
    None
}

impl Drop for Mosquitto {
    fn drop(&mut self) {
        self.kill();
    }
}

fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind a free port");
    listener.local_addr().unwrap().port()
}

/// An MQTT client of the test itself, to publish what no well-behaved robot would
/// (hostile messages, bursts). Publishes at QoS 1 wait for the broker's PUBACK, so that
/// a test knows the broker has each one.
pub struct Publisher {
    client: AsyncClient,
    acks: mpsc::UnboundedReceiver<()>,
    task: tokio::task::JoinHandle<()>,
}

impl Publisher {
    /// Connects to `broker` as `client_id`; returns once connected.
    pub async fn connect(broker: &Mosquitto, client_id: &str) -> Publisher {
        let mut options = MqttOptions::new(client_id, "127.0.0.1", broker.port());
        options
            .set_keep_alive(Duration::from_secs(30))
            .set_max_packet_size(4 * 1024 * 1024, 4 * 1024 * 1024)
            .set_inflight(1000);
        let (client, mut events) = AsyncClient::new(options, 1000);
        let (connected_tx, mut connected) = mpsc::unbounded_channel();
        let (ack_tx, acks) = mpsc::unbounded_channel();
        let task = tokio::spawn(async move {
            loop {
                match events.poll().await {
                    Ok(Event::Incoming(Packet::ConnAck(_))) => {
                        let _ = connected_tx.send(());
                    }
                    Ok(Event::Incoming(Packet::PubAck(_))) => {
                        let _ = ack_tx.send(());
                    }
                    Ok(_) => {}
                    Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
                }
            }
        });
        tokio::time::timeout(START_TIMEOUT, connected.recv())
            .await
            .expect("the publisher connects");
        Publisher { client, acks, task }
    }

    /// Publishes `payload` on `topic` at QoS 1 and waits for the broker's PUBACK.
    pub async fn publish(&mut self, topic: &str, payload: impl Into<Vec<u8>>, retain: bool) {
        self.client
            .publish(topic, QoS::AtLeastOnce, retain, payload.into())
            .await
            .expect("publish");
        tokio::time::timeout(START_TIMEOUT, self.acks.recv())
            .await
            .expect("a PUBACK");
    }

    /// Publishes at QoS 0, as robots publish states, without waiting for anything.
    pub async fn publish_fast(&self, topic: &str, payload: impl Into<Vec<u8>>) {
        self.client
            .publish(topic, QoS::AtMostOnce, false, payload.into())
            .await
            .expect("publish");
    }

    /// Publishes many messages at QoS 1 and waits until the broker has acked them
    /// all: as fast as the broker takes them, with up to 1 000 in flight.
    pub async fn publish_all(&mut self, messages: Vec<(String, Vec<u8>)>) {
        let n = messages.len();
        let client = self.client.clone();
        let sender = tokio::spawn(async move {
            for (topic, payload) in messages {
                client
                    .publish(topic, QoS::AtLeastOnce, false, payload)
                    .await
                    .expect("publish");
            }
        });
        for _ in 0..n {
            tokio::time::timeout(START_TIMEOUT, self.acks.recv())
                .await
                .expect("a PUBACK");
        }
        sender.await.unwrap();
    }
}

impl Drop for Publisher {
    fn drop(&mut self) {
        let _ = self.client.try_disconnect();
        self.task.abort();
    }
}

/// An MQTT client of the test that subscribes to a topic filter and hands over every
/// message it hears, with when it heard it (to check what the service publishes).
pub struct Subscriber {
    heard: mpsc::UnboundedReceiver<Heard>,
    client: AsyncClient,
    task: tokio::task::JoinHandle<()>,
}

/// One message a [`Subscriber`] heard.
#[derive(Debug, Clone)]
pub struct Heard {
    /// Its topic.
    pub topic: String,
    /// Its payload.
    pub payload: Vec<u8>,
    /// Whether the broker delivered it as retained.
    pub retain: bool,
    /// Its QoS.
    pub qos: QoS,
    /// When it arrived (wall clock).
    pub at: chrono::DateTime<chrono::Utc>,
}

impl Subscriber {
    /// Connects to `broker` as `client_id` and subscribes to `filter` (QoS 1: the
    /// delivery is at the publisher's QoS); returns once the broker has the subscription.
    pub async fn connect(broker: &Mosquitto, client_id: &str, filter: &str) -> Subscriber {
        let mut options = MqttOptions::new(client_id, "127.0.0.1", broker.port());
        options.set_keep_alive(Duration::from_secs(30));
        let (client, mut events) = AsyncClient::new(options, 100);
        let (subscribed_tx, mut subscribed) = mpsc::unbounded_channel();
        let (heard_tx, heard) = mpsc::unbounded_channel();
        let (filter_owned, sub_client) = (filter.to_string(), client.clone());
        let task = tokio::spawn(async move {
            loop {
                match events.poll().await {
                    Ok(Event::Incoming(Packet::ConnAck(_))) => {
                        let _ = sub_client.try_subscribe(&filter_owned, QoS::AtLeastOnce);
                    }
                    Ok(Event::Incoming(Packet::SubAck(_))) => {
                        let _ = subscribed_tx.send(());
                    }
                    Ok(Event::Incoming(Packet::Publish(p))) => {
                        let _ = heard_tx.send(Heard {
                            topic: p.topic.clone(),
                            payload: p.payload.to_vec(),
                            retain: p.retain,
                            qos: p.qos,
                            at: chrono::Utc::now(),
                        });
                    }
                    Ok(_) => {}
                    Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
                }
            }
        });
        tokio::time::timeout(START_TIMEOUT, subscribed.recv())
            .await
            .expect("the subscriber subscribes");
        Subscriber {
            heard,
            client,
            task,
        }
    }

    /// The next message heard within `within`, if any.
    pub async fn next(&mut self, within: Duration) -> Option<Heard> {
        tokio::time::timeout(within, self.heard.recv())
            .await
            .ok()
            .flatten()
    }
}

impl Drop for Subscriber {
    fn drop(&mut self) {
        let _ = self.client.try_disconnect();
        self.task.abort();
    }
}
