//! The VDA 5050 publisher (docs/fleet.md §10, docs/service.md "Telling the robots"):
//! with `--vda5050-publish`, one MQTT client per replica beside the listener that
//! sends the shifts' due `instantActions`. Every [`EVERY`] it claims the due messages
//! in the store ([`Store::claim_outgoing`]: each message is claimed once, by one
//! replica, numbered per topic and marked sent in that transaction) and publishes
//! them at QoS 0, not retained (a retained instant action would run again when the
//! robot reconnects). It claims only while connected, so that a broker outage does not
//! swallow claimed messages; a message that no replica could send within
//! [`crate::store::EXPIRE_AFTER_S`] of its time expires.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use rumqttc::{AsyncClient, Event, MqttOptions, Packet, QoS};
use tokio::sync::watch;
use tracing::{debug, info, warn};

use super::listener::ListenerConfig;
use crate::store::{topic, Store};

/// How often the publisher looks for due messages.
pub const EVERY: Duration = Duration::from_millis(100);

/// `amr_planner_vda5050_published_total`: the instant actions this replica published.
pub const PUBLISHED_METRIC: &str = "amr_planner_vda5050_published_total";

/// Most messages one claim takes.
const BATCH: u32 = 32;

/// Runs the publisher until `stop` turns true; `owner` names this replica in the
/// claims it makes.
pub async fn run(config: ListenerConfig, store: Store, owner: String, stop: watch::Receiver<bool>) {
    let mut options = MqttOptions::new(
        format!("{}-publisher", config.client_id),
        &config.host,
        config.port,
    );
    options
        .set_keep_alive(Duration::from_secs(30))
        .set_clean_session(true);
    let (client, events) = AsyncClient::new(options, 256);
    let connected = Arc::new(AtomicBool::new(false));
    info!(host = %config.host, port = config.port, interface = %config.interface,
          "VDA 5050 publisher starting");
    let poller = tokio::spawn(poll(events, connected.clone(), stop.clone()));
    send_loop(&config, &store, &owner, &client, &connected, stop).await;
    let _ = client.try_disconnect();
    if let Err(e) = poller.await {
        warn!(error = %e, "the VDA 5050 publisher's connection ended abnormally");
    }
    info!("VDA 5050 publisher stopped");
}

/// Drives the client's connection, reconnecting a second after each failure.
async fn poll(
    mut events: rumqttc::EventLoop,
    connected: Arc<AtomicBool>,
    mut stop: watch::Receiver<bool>,
) {
    loop {
        let event = tokio::select! {
            event = events.poll() => event,
            _ = stop.wait_for(|s| *s) => break,
        };
        match event {
            Ok(Event::Incoming(Packet::ConnAck(_))) => connected.store(true, Ordering::SeqCst),
            Ok(_) => {}
            Err(e) => {
                if connected.swap(false, Ordering::SeqCst) {
                    warn!(error = %e, "VDA 5050 publisher lost the broker; reconnecting");
                } else {
                    debug!(error = %e, "VDA 5050 publisher cannot reach the broker");
                }
                tokio::select! {
                    () = tokio::time::sleep(Duration::from_secs(1)) => {}
                    _ = stop.wait_for(|s| *s) => break,
                }
            }
        }
    }
    // Let the goodbye (and anything published just before) go out.
    let _ = tokio::time::timeout(Duration::from_millis(200), events.poll()).await;
}

/// Claims and publishes the due messages every [`EVERY`] while connected.
async fn send_loop(
    config: &ListenerConfig,
    store: &Store,
    owner: &str,
    client: &AsyncClient,
    connected: &AtomicBool,
    mut stop: watch::Receiver<bool>,
) {
    let mut every = tokio::time::interval(EVERY);
    every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut failing = false;
    loop {
        tokio::select! {
            _ = every.tick() => {}
            _ = stop.wait_for(|s| *s) => return,
        }
        if !connected.load(Ordering::SeqCst) {
            continue;
        }
        let claimed = match store.claim_outgoing(owner, &config.interface, BATCH).await {
            Ok(claimed) => {
                failing = false;
                claimed
            }
            Err(e) => {
                if !failing {
                    warn!(error = %e, "claiming VDA 5050 messages failed; retrying quietly");
                }
                failing = true;
                continue;
            }
        };
        for m in claimed {
            let Ok(payload) = serde_json::to_vec(&m.message) else {
                continue;
            };
            let topic = topic(&config.interface, &m.robot);
            if let Err(e) = client
                .publish(&topic, QoS::AtMostOnce, false, payload)
                .await
            {
                warn!(error = %e, topic = %topic, shift = %m.shift_id, "publishing an instant action failed");
                continue;
            }
            metrics::counter!(PUBLISHED_METRIC).increment(1);
            debug!(topic = %topic, shift = %m.shift_id, header_id = m.message.header_id,
                   early = m.early, "instant action published");
        }
    }
}
