//! Webhooks (docs/api.md "Webhooks"): which targets may be called, the Standard
//! Webhooks signature, and the loop that delivers the outbox at least once.
//!
//! - **Targets.** `--webhook-allow-hosts` lists them: `host` or `host:port` allows https
//!   (port 443 when none is given), `http://host:port` opts that one target into plain
//!   http. Hosts are compared after the URL parser's normalisation (lower case, IDNA to
//!   ASCII, IP literals in canonical form) without a trailing dot. A `notify.url` no
//!   entry allows, with another scheme, or with credentials, is a 422 at `notify.url`,
//!   and so is one no secret applies to. The check runs again at every delivery.
//! - **Signature.** `webhook-signature` = `v1,` + base64(HMAC-SHA256(key,
//!   "{webhook-id}.{webhook-timestamp}.{body}")), once per key that applies, space-separated.
//! - **Delivery.** Events wait in the `deliveries` table, written with their plan's
//!   final status. The loop claims due ones with a lease, POSTs them (10 s timeout, no
//!   redirects), and on anything but a 2xx retries after 5 s, 30 s, 2 min, 10 min, 1 h,
//!   then hourly, for 24 h from the event; then the delivery is failed.

// A client's bytes reach this layer: no index or slice that could panic on them.
#![warn(clippy::indexing_slicing)]

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use base64::engine::general_purpose::STANDARD;
use base64::Engine;
use hmac::{Hmac, Mac};
use sha2::Sha256;
use tokio::sync::{broadcast, watch};
use tracing::{info, warn};
use url::{Host, Url};

use crate::store::{Delivery, DeliveryOutcome, Store};

/// How long the target has to answer an attempt.
pub const ATTEMPT_TIMEOUT: Duration = Duration::from_secs(10);
/// How long a delivery is retried, from when its event was written.
pub const RETRY_FOR: Duration = Duration::from_secs(24 * 3600);
/// Pauses after the 1st, 2nd, … failed attempt; hourly after the last.
pub const BACKOFF_S: [u64; 5] = [5, 30, 120, 600, 3600];
/// Deliveries claimed at once.
const BATCH: u32 = 16;
/// A claimed attempt is due again after this if the process dies during it.
const CLAIM_LEASE: Duration = Duration::from_secs(30);
/// Longest pause between looks at the outbox (new events wake the loop sooner).
const POLL: Duration = Duration::from_millis(500);

/// Which targets may be called, and the keys that sign for them.
#[derive(Debug, Clone, Default)]
pub struct WebhookConfig {
    allowed: Vec<Target>,
    secrets: Vec<Secret>,
}

/// A scheme, host and port, normalised.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Target {
    http: bool,
    host: String,
    port: u16,
}

#[derive(Debug, Clone)]
struct Secret {
    /// The target it signs for (host, and port when given); none: every target.
    only: Option<(String, Option<u16>)>,
    key: Vec<u8>,
}

/// The normalised host of a parsed URL.
fn host_of(url: &Url) -> Option<String> {
    match url.host()? {
        Host::Domain(d) => Some(d.trim_end_matches('.').to_ascii_lowercase()),
        Host::Ipv4(ip) => Some(ip.to_string()),
        Host::Ipv6(ip) => Some(format!("[{ip}]")),
    }
}

/// Parses `host`, `host:port` (https) or `http://host:port` (http).
fn parse_entry(entry: &str) -> Result<Target, String> {
    let entry = entry.trim();
    let http = entry.starts_with("http://");
    let text = if http {
        entry.to_string()
    } else {
        format!("https://{entry}")
    };
    let url = Url::parse(&text).map_err(|e| format!("{entry:?}: {e}"))?;
    if url.path() != "/" || url.query().is_some() || !url.username().is_empty() {
        return Err(format!("{entry:?}: only a host and a port"));
    }
    let host = host_of(&url).ok_or_else(|| format!("{entry:?}: no host"))?;
    let port = url.port_or_known_default().unwrap_or(443);
    Ok(Target { http, host, port })
}

impl WebhookConfig {
    /// The configuration of `--webhook-allow-hosts` and `--webhook-secret-file`.
    pub fn load(allow_hosts: &[String], secret_file: Option<&Path>) -> anyhow::Result<Self> {
        let allowed = allow_hosts
            .iter()
            .filter(|e| !e.trim().is_empty())
            .map(|e| parse_entry(e))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| anyhow::anyhow!("--webhook-allow-hosts: {e}"))?;
        let secrets = match secret_file {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
                parse_secrets(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
            }
            None => Vec::new(),
        };
        Ok(WebhookConfig { allowed, secrets })
    }

    /// Checks a `notify.url`; the message is the 422's.
    pub fn check(&self, url: &str) -> Result<(), String> {
        self.target(url).map(|_| ())
    }

    fn target(&self, text: &str) -> Result<(Url, Vec<&[u8]>), String> {
        let url = Url::parse(text).map_err(|e| format!("not a URL: {e}"))?;
        let http = match url.scheme() {
            "https" => false,
            "http" => true,
            other => {
                return Err(format!(
                "scheme {other:?}: only https (or http for a target allowed as http://host:port)"
            ))
            }
        };
        if !url.username().is_empty() || url.password().is_some() {
            return Err("must not carry credentials".into());
        }
        let host = host_of(&url).ok_or("has no host")?;
        let port = url.port_or_known_default().ok_or("has no port")?;
        let target = Target { http, host, port };
        if !self.allowed.contains(&target) {
            let scheme = if http { "http" } else { "https" };
            return Err(format!(
                "{scheme} to {}:{} is not allowed by --webhook-allow-hosts",
                target.host, target.port
            ));
        }
        let keys = self.keys_for(&target);
        if keys.is_empty() {
            return Err(format!(
                "no webhook secret applies to {}:{} (--webhook-secret-file)",
                target.host, target.port
            ));
        }
        Ok((url, keys))
    }

    /// The keys that sign for a target: those written for it, else the default ones.
    fn keys_for(&self, target: &Target) -> Vec<&[u8]> {
        let own: Vec<&[u8]> = self
            .secrets
            .iter()
            .filter(|s| {
                s.only.as_ref().is_some_and(|(host, port)| {
                    *host == target.host && port.is_none_or(|p| p == target.port)
                })
            })
            .map(|s| s.key.as_slice())
            .collect();
        if !own.is_empty() {
            return own;
        }
        self.secrets
            .iter()
            .filter(|s| s.only.is_none())
            .map(|s| s.key.as_slice())
            .collect()
    }
}

/// Lines `whsec_…` (for every target) or `HOST[:PORT] whsec_…`; `#` comments and blank
/// lines allowed. A key is 24 to 64 bytes, base64 after `whsec_`.
fn parse_secrets(text: &str) -> Result<Vec<Secret>, String> {
    let mut secrets = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let (only, secret) = match line.split_once(char::is_whitespace) {
            Some((target, secret)) => {
                let t = parse_entry(target).map_err(|e| format!("line {}: {e}", n + 1))?;
                let port = target.contains(':').then_some(t.port);
                (Some((t.host, port)), secret.trim())
            }
            None => (None, line),
        };
        let key = secret
            .strip_prefix("whsec_")
            .and_then(|b| STANDARD.decode(b).ok())
            .ok_or_else(|| format!("line {}: not a whsec_ secret", n + 1))?;
        if !(24..=64).contains(&key.len()) {
            return Err(format!(
                "line {}: a key of {} bytes; 24 to 64 are allowed",
                n + 1,
                key.len()
            ));
        }
        secrets.push(Secret { only, key });
    }
    Ok(secrets)
}

/// The `webhook-signature` value: `v1,SIG` for every key, space-separated.
pub fn signature(keys: &[&[u8]], id: &str, timestamp: i64, body: &str) -> String {
    keys.iter()
        .map(|key| {
            let mut mac = Hmac::<Sha256>::new_from_slice(key).expect("HMAC takes any key");
            mac.update(format!("{id}.{timestamp}.{body}").as_bytes());
            format!("v1,{}", STANDARD.encode(mac.finalize().into_bytes()))
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// When to try again after `attempts` failed attempts, or `None` once 24 h from the
/// event have passed.
pub fn next_attempt_ms(created_ms: i64, now_ms: i64, attempts: u32) -> Option<i64> {
    let pause = BACKOFF_S
        .get(attempts.saturating_sub(1) as usize)
        .copied()
        .unwrap_or(3600);
    let next = now_ms + 1000 * pause as i64;
    (next <= created_ms + RETRY_FOR.as_millis() as i64).then_some(next)
}

/// One attempt of one delivery.
async fn attempt(
    client: &reqwest::Client,
    config: &WebhookConfig,
    d: &Delivery,
) -> DeliveryOutcome {
    let now_ms = chrono::Utc::now().timestamp_millis();
    let (url, keys) = match config.target(&d.url) {
        Ok(target) => target,
        Err(e) => return DeliveryOutcome::Failed(format!("the target is no longer allowed: {e}")),
    };
    let timestamp = now_ms / 1000;
    let sent = client
        .post(url)
        .header("content-type", "application/json")
        .header("webhook-id", &d.event_id)
        .header("webhook-timestamp", timestamp.to_string())
        .header(
            "webhook-signature",
            signature(&keys, &d.event_id, timestamp, &d.body),
        )
        .body(d.body.clone())
        .send()
        .await;
    let error = match sent {
        Ok(r) if r.status().is_success() => return DeliveryOutcome::Delivered,
        Ok(r) => format!("the target answered {}", r.status()),
        Err(e) if e.is_timeout() => format!("no answer within {} s", ATTEMPT_TIMEOUT.as_secs()),
        Err(e) => format!("the request failed: {e}"),
    };
    match next_attempt_ms(d.created_ms, now_ms, d.attempts + 1) {
        Some(at) => DeliveryOutcome::RetryAt(at, error),
        None => DeliveryOutcome::Failed(format!("{error}; gave up after 24 h")),
    }
}

/// Delivers the outbox until `shutdown`: looks every [`POLL`], and at once when a plan
/// ends (`finished`). Attempts of one batch run concurrently.
pub async fn delivery_loop(
    store: Store,
    config: Arc<WebhookConfig>,
    finished: broadcast::Sender<String>,
    mut shutdown: watch::Receiver<bool>,
) {
    let client = match reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .timeout(ATTEMPT_TIMEOUT)
        .build()
    {
        Ok(client) => client,
        Err(e) => {
            warn!(error = %e, "no HTTP client: webhooks will not be delivered");
            return;
        }
    };
    let mut woken = finished.subscribe();
    let mut failing = false;
    loop {
        let due = match store.due_deliveries(BATCH, CLAIM_LEASE).await {
            Ok(due) => {
                if failing {
                    info!("webhook delivery works again");
                    failing = false;
                }
                due
            }
            Err(e) => {
                if !failing {
                    warn!(error = %e, "reading the webhook outbox failed; retrying quietly");
                    failing = true;
                }
                Vec::new()
            }
        };
        let mut attempts = tokio::task::JoinSet::new();
        for d in due.iter().cloned() {
            let (client, config, store) = (client.clone(), config.clone(), store.clone());
            attempts.spawn(async move {
                let outcome = attempt(&client, &config, &d).await;
                match &outcome {
                    DeliveryOutcome::Delivered => info!(kind = %d.kind, subject_id = %d.subject_id, event = %d.event_id, "webhook delivered"),
                    DeliveryOutcome::RetryAt(_, e) | DeliveryOutcome::Failed(e) => {
                        warn!(kind = %d.kind, subject_id = %d.subject_id, event = %d.event_id, error = %e, "webhook attempt failed")
                    }
                }
                metrics::counter!("amr_planner_webhook_attempts_total",
                    "outcome" => match outcome {
                        DeliveryOutcome::Delivered => "delivered",
                        DeliveryOutcome::RetryAt(..) => "retry",
                        DeliveryOutcome::Failed(_) => "failed",
                    })
                .increment(1);
                // A lost write leaves the claim to expire: the event is sent again.
                if let Err(e) = store.delivery_attempted(&d.event_id, &outcome).await {
                    warn!(error = %e, "recording a webhook attempt failed; it will be retried");
                }
            });
        }
        while attempts.join_next().await.is_some() {}
        if due.len() == BATCH as usize {
            continue;
        }
        tokio::select! {
            _ = tokio::time::sleep(POLL) => {}
            _ = woken.recv() => {}
            _ = shutdown.changed() => return,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(allow: &[&str], secrets: &str) -> WebhookConfig {
        WebhookConfig {
            allowed: allow.iter().map(|e| parse_entry(e).unwrap()).collect(),
            secrets: parse_secrets(secrets).unwrap(),
        }
    }

    const KEY: &str = "whsec_MfKQ9r8GKYqrTwjUPD8ILPZIo2LaLaSw"; // 24 bytes

    #[test]
    fn only_allowed_targets_with_a_secret_pass() {
        let c = config(&["WMS.Example.", "http://127.0.0.1:9000"], KEY);
        assert!(c.check("https://wms.example/hooks").is_ok());
        assert!(c.check("https://wms.example:443/hooks").is_ok());
        assert!(c.check("http://127.0.0.1:9000/x").is_ok());
        for bad in [
            "https://wms.example:8443/hooks", // another port
            "http://wms.example/hooks",       // http not opted in
            "https://127.0.0.1:9000/x",       // https to the http target
            "http://127.0.0.1:9001/x",        // another port
            "https://user:pw@wms.example/x",  // credentials
            "ftp://wms.example/x",            // scheme
            "https://evil.example/x",         // host
            "not a url",
        ] {
            assert!(c.check(bad).is_err(), "{bad}");
        }
        // No secret: refused too.
        assert!(config(&["wms.example"], "")
            .check("https://wms.example/")
            .is_err());
    }

    #[test]
    fn a_target_secret_wins_over_the_default() {
        let other = "whsec_AAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAA";
        let c = config(
            &["a.example", "b.example"],
            &format!("{KEY}\n# b has its own\nb.example {other}\nb.example {KEY}\n"),
        );
        let (_, a) = c.target("https://a.example/").unwrap();
        let (_, b) = c.target("https://b.example/").unwrap();
        assert_eq!(a.len(), 1);
        assert_eq!(b.len(), 2);
        assert!(parse_secrets("whsec_c2hvcnQ=").is_err(), "5 bytes");
    }

    #[test]
    fn back_off_then_give_up_after_a_day() {
        let t0 = 1_000_000;
        assert_eq!(next_attempt_ms(t0, t0, 1), Some(t0 + 5_000));
        assert_eq!(next_attempt_ms(t0, t0, 2), Some(t0 + 30_000));
        assert_eq!(next_attempt_ms(t0, t0, 6), Some(t0 + 3_600_000));
        let late = t0 + 23 * 3_600_000 + 1;
        assert_eq!(next_attempt_ms(t0, late, 9), None);
    }
}
