//! The VDA 5050 listener (docs/service.md#vda-5050-listener): one MQTT
//! client per replica that subscribes to every robot's `state`, `connection` and
//! `factsheet`, reads each message ([`super::read`]) and hands the reports to the
//! store in batches.
//!
//! Two tasks share a [`Pending`] buffer. The MQTT loop never waits on the database: it
//! reads a message, counts a rejection, and leaves a report in the buffer, where a newer
//! one of the same robot and topic replaces it. The writer takes everything waiting and
//! writes it in one transaction ([`Store::ingest_batch`]), then takes what arrived
//! meanwhile. So a burst is absorbed into one write per robot, memory holds one report
//! per robot and topic, and the loop keeps answering the broker's keep-alives.
//!
//! Nothing here stops on a bad message. When the broker goes away the loop reconnects
//! with a back-off of 1 s doubling to 30 s, and subscribes again (clean sessions: the
//! broker keeps nothing for a listener that is gone, so a replica that restarts starts
//! from the retained connections and factsheets).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{bail, Context};
use chrono::{DateTime, Utc};
use rumqttc::{AsyncClient, ConnectionError, Event, MqttOptions, Packet, QoS, StateError};
use tokio::sync::{watch, Notify};
use tracing::{debug, info, warn};

use super::pending::{Pending, Pushed, Slot};
use super::read::{self, Topic};
use super::report::{Ingested, Report, RobotKey};
use crate::config::Config;
use crate::store::Store;

/// `amr_planner_vda5050_messages_total{topic, outcome}`: every message heard, by its
/// topic level (`other` for a topic that is not VDA 5050's) and what became of it.
pub const MESSAGES_METRIC: &str = "amr_planner_vda5050_messages_total";

/// `amr_planner_mqtt_connected`: 1 while the listener is connected to the broker.
pub const CONNECTED_METRIC: &str = "amr_planner_mqtt_connected";

/// The first wait before reconnecting; it doubles up to [`MAX_BACKOFF`].
const FIRST_BACKOFF: Duration = Duration::from_secs(1);

/// The longest wait between two attempts to reach the broker.
const MAX_BACKOFF: Duration = Duration::from_secs(30);

/// MQTT keep-alive. VDA 5050 §6.14 suggests about 15 s for the robots; the listener's
/// own only decides how soon it notices a silent broker (a broker that goes away is
/// noticed at once, by its closed connection). Not shorter: the client counts a
/// PINGRESP missing at the next tick as a dead connection, and under a burst the
/// broker's PINGRESP waits behind every message queued for the listener.
const KEEP_ALIVE: Duration = Duration::from_secs(30);

/// The largest MQTT packet taken from the broker. Larger than
/// [`read::MAX_PAYLOAD_BYTES`], so that an oversized message up to this size is read
/// off the wire and dropped with its topic, robot and reason; a packet over this size
/// breaks the connection (the client cannot skip it), is counted `invalid` under the
/// topic `other`, and the listener reconnects.
const MAX_PACKET_BYTES: usize = 4 * 1024 * 1024;

/// Most reports one transaction writes.
const MAX_BATCH: usize = 1_000;

/// How long the writer waits after a failed write before it tries again.
const RETRY_WRITE: Duration = Duration::from_secs(1);

/// Where the listener connects, and as whom.
#[derive(Debug, Clone)]
pub struct ListenerConfig {
    /// The broker's host.
    pub host: String,
    /// The broker's port (1883 when the URL gives none).
    pub port: u16,
    /// VDA 5050's `interfaceName`: the topics' first level.
    pub interface: String,
    /// This replica's MQTT client id: each replica has its own, or the broker would
    /// disconnect one for the other.
    pub client_id: String,
}

impl ListenerConfig {
    /// The listener of `config` (`--mqtt-url`, `--vda5050-interface`), if it has a
    /// broker; `instance` tells this replica from the others.
    pub fn from_config(config: &Config, instance: &str) -> anyhow::Result<Option<ListenerConfig>> {
        let Some(url) = config.mqtt_url.as_deref() else {
            return Ok(None);
        };
        ListenerConfig::new(url, &config.vda5050_interface, instance).map(Some)
    }

    /// Reads `mqtt://HOST[:PORT]`; `instance` tells this replica from the others.
    pub fn new(url: &str, interface: &str, instance: &str) -> anyhow::Result<ListenerConfig> {
        let parsed = url::Url::parse(url).with_context(|| format!("--mqtt-url {url}"))?;
        if parsed.scheme() != "mqtt" && parsed.scheme() != "tcp" {
            bail!("--mqtt-url {url}: the scheme must be mqtt:// (TLS is not supported)");
        }
        let Some(host) = parsed.host_str().filter(|h| !h.is_empty()) else {
            bail!("--mqtt-url {url}: no host");
        };
        if interface.is_empty() || interface.contains(['/', '+', '#']) {
            bail!("--vda5050-interface {interface:?}: one topic level, without / + #");
        }
        Ok(ListenerConfig {
            host: host.trim_matches(['[', ']']).to_string(),
            port: parsed.port().unwrap_or(1883),
            interface: interface.to_string(),
            client_id: format!("amr-planner-{instance}"),
        })
    }

    /// The topic filters subscribed, with their QoS: `state` and `factsheet` at QoS 0
    /// and `connection` at QoS 1, as VDA 5050 §6.2 has the robots publish them (a state
    /// lost is replaced within 30 s; a connection change is not repeated).
    pub fn subscriptions(&self) -> Vec<(String, QoS)> {
        Topic::ALL
            .into_iter()
            .map(|topic| {
                let qos = match topic {
                    Topic::Connection => QoS::AtLeastOnce,
                    Topic::State | Topic::Factsheet => QoS::AtMostOnce,
                };
                (format!("{}/v2/+/+/{}", self.interface, topic.as_str()), qos)
            })
            .collect()
    }
}

/// The buffer between the MQTT loop and the writer.
struct Shared {
    pending: Mutex<Pending>,
    /// Woken when something is left in `pending`.
    filled: Notify,
}

impl Shared {
    fn lock(&self) -> std::sync::MutexGuard<'_, Pending> {
        // A panic while holding the lock leaves a buffer that is still consistent
        // (each operation is one map update): keep using it.
        self.pending
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

/// Runs the listener until `stop` turns true: the MQTT loop and the writer, which
/// writes what is left before it returns.
pub async fn run(config: ListenerConfig, store: Store, stop: watch::Receiver<bool>) {
    // The process's recorder, installed now if the HTTP layer has not yet: a count or
    // a gauge set before it is installed goes nowhere, and a connection made at once
    // would never show in `amr_planner_mqtt_connected`.
    let _ = crate::http::ops::metrics_handle();
    for topic in Topic::ALL.iter().map(|t| t.as_str()).chain(["other"]) {
        for outcome in ["accepted", "invalid", "out_of_order", "unregistered"] {
            metrics::counter!(MESSAGES_METRIC, "topic" => topic, "outcome" => outcome).increment(0);
        }
    }
    metrics::gauge!(CONNECTED_METRIC).set(0.0);
    let shared = Arc::new(Shared {
        pending: Mutex::new(Pending::default()),
        filled: Notify::new(),
    });
    let writer = tokio::spawn(write_loop(store, shared.clone(), stop.clone()));
    mqtt_loop(config, shared, stop).await;
    metrics::gauge!(CONNECTED_METRIC).set(0.0);
    if let Err(e) = writer.await {
        warn!(error = %e, "the VDA 5050 writer ended abnormally");
    }
}

/// Polls the MQTT client: reads what arrives, subscribes at each connection, and waits
/// with back-off when the broker cannot be reached.
async fn mqtt_loop(config: ListenerConfig, shared: Arc<Shared>, mut stop: watch::Receiver<bool>) {
    let mut options = MqttOptions::new(&config.client_id, &config.host, config.port);
    options
        .set_keep_alive(KEEP_ALIVE)
        .set_clean_session(true)
        .set_max_packet_size(MAX_PACKET_BYTES, 64 * 1024);
    let (client, mut events) = AsyncClient::new(options, 16);
    let mut backoff = FIRST_BACKOFF;
    let mut outage_logged = false;
    let mut warnings = RateLimit::default();
    info!(host = %config.host, port = config.port, interface = %config.interface,
          client_id = %config.client_id, "VDA 5050 listener starting");
    loop {
        let event = tokio::select! {
            event = events.poll() => event,
            _ = stop.wait_for(|s| *s) => break,
        };
        match event {
            Ok(Event::Incoming(Packet::ConnAck(_))) => {
                if let Err(e) = client.try_subscribe_many(
                    config
                        .subscriptions()
                        .into_iter()
                        .map(|(topic, qos)| rumqttc::SubscribeFilter::new(topic, qos)),
                ) {
                    warn!(error = %e, "subscribing to the VDA 5050 topics failed");
                }
                metrics::gauge!(CONNECTED_METRIC).set(1.0);
                backoff = FIRST_BACKOFF;
                outage_logged = false;
                info!(host = %config.host, port = config.port, "MQTT broker connected");
            }
            Ok(Event::Incoming(Packet::Publish(publish))) => {
                heard(
                    &config.interface,
                    &publish.topic,
                    &publish.payload,
                    &shared,
                    &mut warnings,
                )
                .await;
            }
            Ok(_) => {}
            Err(e) => {
                metrics::gauge!(CONNECTED_METRIC).set(0.0);
                if is_oversized(&e) {
                    metrics::counter!(MESSAGES_METRIC, "topic" => "other", "outcome" => "invalid")
                        .increment(1);
                }
                if outage_logged {
                    debug!(error = %e, retry_s = backoff.as_secs(), "MQTT broker still unreachable");
                } else {
                    warn!(error = %e, retry_s = backoff.as_secs(), "MQTT connection lost; reconnecting with back-off");
                    outage_logged = true;
                }
                tokio::select! {
                    () = tokio::time::sleep(backoff) => {}
                    _ = stop.wait_for(|s| *s) => break,
                }
                backoff = (backoff * 2).min(MAX_BACKOFF);
            }
        }
    }
    // An orderly goodbye; the broker drops the session either way.
    let _ = client.try_disconnect();
    let _ = tokio::time::timeout(Duration::from_millis(200), events.poll()).await;
    info!("VDA 5050 listener stopped");
}

/// Whether the connection broke on a packet over [`MAX_PACKET_BYTES`].
fn is_oversized(e: &ConnectionError) -> bool {
    matches!(
        e,
        ConnectionError::MqttState(StateError::Deserialization(
            rumqttc::Error::PayloadSizeLimitExceeded(_)
        ))
    )
}

/// One message heard: read it, count a rejection, leave a report for the writer.
async fn heard(
    interface: &str,
    topic: &str,
    payload: &[u8],
    shared: &Shared,
    warnings: &mut RateLimit,
) {
    let received_at = Utc::now();
    match read::read(interface, topic, payload) {
        Ok(report) => leave(report, received_at, shared).await,
        Err(rejection) => {
            metrics::counter!(MESSAGES_METRIC, "topic" => rejection.topic_label(), "outcome" => "invalid")
                .increment(1);
            if warnings.allow() {
                warn!(topic, reason = %rejection.reason, "VDA 5050 message dropped");
            } else {
                debug!(topic, reason = %rejection.reason, "VDA 5050 message dropped");
            }
            if let Some(robot) = rejection.robot {
                shared.lock().reject(robot, rejection.reason, received_at);
                shared.filled.notify_one();
            }
        }
    }
}

/// Leaves a report in the buffer; when the buffer is full of other robots, waits for
/// the writer to drain it (the one place the loop waits, and only past
/// [`super::pending::MAX_PENDING`] robots).
async fn leave(report: Report, received_at: DateTime<Utc>, shared: &Shared) {
    let topic = Topic::of(&report).as_str();
    loop {
        let pushed = shared.lock().push(report.clone(), received_at);
        match pushed {
            Pushed::Queued => break,
            Pushed::OutOfOrder => {
                metrics::counter!(MESSAGES_METRIC, "topic" => topic, "outcome" => "out_of_order")
                    .increment(1);
                return;
            }
            Pushed::Full => {
                shared.filled.notify_one();
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        }
    }
    shared.filled.notify_one();
}

/// Writes what is waiting, batch after batch, until `stop`; then writes what is left
/// once more and returns.
async fn write_loop(store: Store, shared: Arc<Shared>, mut stop: watch::Receiver<bool>) {
    loop {
        let stopping = tokio::select! {
            () = shared.filled.notified() => false,
            _ = stop.wait_for(|s| *s) => true,
        };
        let taken = {
            let mut pending = shared.lock();
            (!pending.is_empty()).then(|| pending.take())
        };
        let failed = match taken {
            Some((slots, invalid)) => write(&store, slots, invalid).await,
            None => Vec::new(),
        };
        if stopping {
            return;
        }
        if !failed.is_empty() {
            shared.lock().put_back(failed);
            tokio::select! {
                () = tokio::time::sleep(RETRY_WRITE) => {}
                _ = stop.wait_for(|s| *s) => return,
            }
            shared.filled.notify_one();
        }
    }
}

/// Writes reports in batches of [`MAX_BATCH`] and counts their outcomes; records the
/// rejections. Returns the reports whose write failed.
async fn write(
    store: &Store,
    slots: Vec<Slot>,
    invalid: Vec<(RobotKey, super::pending::Invalid)>,
) -> Vec<Slot> {
    let mut failed = Vec::new();
    let mut slots = slots.into_iter().peekable();
    while slots.peek().is_some() {
        let batch: Vec<Slot> = slots.by_ref().take(MAX_BATCH).collect();
        let reports: Vec<(Report, DateTime<Utc>)> = batch
            .iter()
            .map(|s| (s.report.clone(), s.received_at))
            .collect();
        match store.ingest_batch(&reports).await {
            Ok(outcomes) => {
                for (slot, outcome) in batch.iter().zip(outcomes) {
                    count(slot, outcome);
                }
            }
            Err(e) => {
                warn!(error = %e, reports = batch.len(), "storing VDA 5050 reports failed; retrying");
                failed.extend(batch);
            }
        }
    }
    for (robot, bad) in invalid {
        if let Err(e) = store
            .record_invalid(&robot, &bad.reason, bad.received_at)
            .await
        {
            warn!(error = %e, "recording a robot's last error failed");
        }
    }
    failed
}

/// Counts every message a written slot stands for with the store's outcome.
fn count(slot: &Slot, outcome: Ingested) {
    let topic = Topic::of(&slot.report).as_str();
    metrics::counter!(MESSAGES_METRIC, "topic" => topic, "outcome" => outcome.label())
        .increment(slot.messages);
}

/// At most one warning a second for dropped messages (a hostile publisher must not
/// flood the log); the others go to debug.
#[derive(Default)]
struct RateLimit {
    last: Option<std::time::Instant>,
}

impl RateLimit {
    fn allow(&mut self) -> bool {
        let now = std::time::Instant::now();
        if self
            .last
            .is_some_and(|t| now.duration_since(t) < Duration::from_secs(1))
        {
            return false;
        }
        self.last = Some(now);
        true
    }
}
