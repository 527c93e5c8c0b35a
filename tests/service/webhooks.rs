//! Webhooks through a real server and a real receiver on 127.0.0.1 (docs/api.md
//! "Webhooks"). The receiver checks the Standard Webhooks signature with its own HMAC
//! (SHA-256 from `sha2`, the HMAC construction of RFC 2104 written out here), not with
//! the service's code.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use amr_planner::config::Config;

use crate::common::{
    assert_problem, Backend, Invocation, Options, Server, TestDb, TestServer, DEADLINE, PAPER_5,
};
use axum::http::{HeaderMap, StatusCode};
use base64::engine::general_purpose::STANDARD;
use base64::Engine;
use serde_json::{json, Value};
use sha2::{Digest, Sha256};

/// 32 bytes of key, as a Standard Webhooks secret.
const KEY_B64: &str = "3q2+796tvu/erb7v3q2+796tvu/erb7v3q2+796tvu8=";

/// HMAC-SHA256 (RFC 2104) from the hash alone.
fn hmac_sha256(key: &[u8], message: &[u8]) -> Vec<u8> {
    let mut block = [0u8; 64];
    if key.len() > 64 {
        block[..32].copy_from_slice(&Sha256::digest(key));
    } else {
        block[..key.len()].copy_from_slice(key);
    }
    let pad = |byte: u8| block.iter().map(|b| b ^ byte).collect::<Vec<u8>>();
    let inner = Sha256::digest([pad(0x36), message.to_vec()].concat());
    Sha256::digest([pad(0x5c), inner.to_vec()].concat()).to_vec()
}

/// One request the receiver got.
#[derive(Debug, Clone)]
pub(crate) struct Received {
    id: String,
    timestamp: i64,
    pub(crate) signature: String,
    body: String,
}

impl Received {
    /// Standard Webhooks verification: one of the space-separated `v1,` signatures is
    /// base64(HMAC-SHA256(key, "id.timestamp.body")).
    pub(crate) fn verifies(&self, key: &[u8]) -> bool {
        let signed = format!("{}.{}.{}", self.id, self.timestamp, self.body);
        let expected = format!(
            "v1,{}",
            STANDARD.encode(hmac_sha256(key, signed.as_bytes()))
        );
        self.signature.split(' ').any(|s| s == expected)
    }

    pub(crate) fn event(&self) -> Value {
        serde_json::from_str(&self.body).unwrap()
    }
}

/// A webhook receiver on 127.0.0.1 that answers 500 to its first `fail_first`
/// requests and 204 afterwards, and records them all.
pub(crate) struct Receiver {
    port: u16,
    got: Arc<Mutex<Vec<Received>>>,
    task: tokio::task::JoinHandle<()>,
}

impl Receiver {
    async fn start(listener: tokio::net::TcpListener, fail_first: usize) -> Receiver {
        let port = listener.local_addr().unwrap().port();
        let got: Arc<Mutex<Vec<Received>>> = Arc::default();
        let record = got.clone();
        let app = axum::Router::new().route(
            "/hooks",
            axum::routing::post(move |headers: HeaderMap, body: String| {
                let record = record.clone();
                async move {
                    let header = |name: &str| {
                        headers
                            .get(name)
                            .map(|v| v.to_str().unwrap().to_string())
                            .unwrap_or_default()
                    };
                    let mut got = record.lock().unwrap();
                    got.push(Received {
                        id: header("webhook-id"),
                        timestamp: header("webhook-timestamp").parse().unwrap_or(0),
                        signature: header("webhook-signature"),
                        body,
                    });
                    if got.len() <= fail_first {
                        StatusCode::INTERNAL_SERVER_ERROR
                    } else {
                        StatusCode::NO_CONTENT
                    }
                }
            }),
        );
        let task = tokio::spawn(async move {
            axum::serve(listener, app).await.unwrap();
        });
        Receiver { port, got, task }
    }

    pub(crate) fn got(&self) -> Vec<Received> {
        self.got.lock().unwrap().clone()
    }

    /// Waits until `n` requests came.
    pub(crate) async fn wait_for(&self, n: usize) -> Vec<Received> {
        let start = Instant::now();
        loop {
            let got = self.got();
            if got.len() >= n {
                return got;
            }
            assert!(start.elapsed() < DEADLINE, "{} of {n} requests", got.len());
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
}

/// The name of a test's webhook secret file in its folder.
const SECRET_FILE: &str = "webhook-secrets";

fn secret_file(dir: &std::path::Path) -> std::path::PathBuf {
    let path = dir.join(SECRET_FILE);
    std::fs::write(&path, format!("# the test's key\nwhsec_{KEY_B64}\n")).unwrap();
    path
}

/// A receiver on 127.0.0.1 with the key its events are signed with, and the folder of
/// the secret file that a server signs them with (kept as long as the server runs).
pub(crate) struct Signed {
    pub(crate) receiver: Receiver,
    pub(crate) key: Vec<u8>,
    secrets: tempfile::TempDir,
}

impl Signed {
    /// A receiver that answers 500 to its first `fail_first` requests.
    pub(crate) async fn start(fail_first: usize) -> Signed {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let receiver = Receiver::start(listener, fail_first).await;
        let secrets = tempfile::tempdir().unwrap();
        secret_file(secrets.path());
        let key = STANDARD.decode(KEY_B64).unwrap();
        Signed {
            receiver,
            key,
            secrets,
        }
    }

    /// Where its events go: a `notify.url`.
    pub(crate) fn url(&self) -> String {
        format!("http://127.0.0.1:{}/hooks", self.receiver.port)
    }

    /// Configures a server that may call the receiver and signs with the key.
    pub(crate) fn allow(&self) -> impl FnOnce(&mut Config) + 'static {
        let host = format!("http://127.0.0.1:{}", self.receiver.port);
        let secret = self.secrets.path().join(SECRET_FILE);
        move |c| {
            c.webhook_allow_hosts = vec![host];
            c.webhook_secret_file = Some(secret);
        }
    }
}

fn with_notify(body: &str, url: &str) -> String {
    let mut v: Value = serde_json::from_str(body).unwrap();
    v["notify"] = json!({ "url": url });
    v.to_string()
}

async fn events_are_signed_and_a_failed_attempt_is_retried_with_the_same_id(backend: Backend) {
    let signed = Signed::start(1).await;
    let (receiver, key, allow) = (&signed.receiver, &signed.key, signed.allow());
    let server = TestServer::start(Options {
        backend,
        workers: 1,
        configure: Box::new(allow),
        ..Options::default()
    })
    .await;
    let url = signed.url();
    let id = server.accept(&with_notify(PAPER_5, &url)).await;
    let plan = server.wait_final(&id).await;
    assert_eq!(plan["status"], "succeeded");
    assert_eq!(plan["request"]["notify"]["url"], url.as_str());

    // The first attempt gets a 500; the retry (5 s later) carries the same id.
    let got = receiver.wait_for(2).await;
    assert_eq!(got[0].id, got[1].id);
    assert!(got[0].id.starts_with("evt_"));
    assert!(got[1].timestamp >= got[0].timestamp);
    for r in &got {
        assert!(r.verifies(key), "signature {} does not verify", r.signature);
        assert!(!r.verifies(b"another key of twenty-four b"));
        let event = r.event();
        assert_eq!(event["type"], "plan.succeeded");
        assert_eq!(event["plan_id"], id.as_str());
        assert_eq!(event["status"], "succeeded");
        assert_eq!(event["links"]["plan"], format!("/plans/{id}"));
        let target = event["summary"]["target_soc"].as_f64().unwrap();
        assert!((target - 0.59).abs() < 1e-3, "{event}");
        assert_eq!(event["summary"]["savings"], plan["result"]["savings"]);
    }
    // The timestamp is the attempt's, within a minute of now.
    let now = chrono::Utc::now().timestamp();
    assert!((now - got[1].timestamp).abs() < 60);
    let start = Instant::now();
    let notify = loop {
        let notify = server.get_plan(&id).await["notify"].clone();
        if notify["status"] == "delivered" {
            break notify;
        }
        assert!(start.elapsed() < DEADLINE, "{notify}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    assert_eq!(notify["attempts"], 2);
    assert_eq!(notify["url"], url.as_str());
    assert!(notify["delivered_at"].is_string());
    assert!(notify["last_error"].as_str().unwrap().contains("500"));

    // A cancelled plan sends plan.cancelled; a deleted one sends nothing.
    let gate_free = with_notify(&crate::common::long_per_group_request(60.0), &url);
    let running = server.accept(&gate_free).await;
    server.wait_for(&running, |s| s == "running").await;
    let queued = server.accept(&with_notify(PAPER_5, &url)).await;
    assert_eq!(
        server.delete(&format!("/plans/{queued}")).await.status(),
        204
    );
    let r = server.post_empty(&format!("/plans/{running}/cancel")).await;
    assert_eq!(r.status(), 200);
    let got = receiver.wait_for(3).await;
    let event = got[2].event();
    assert_eq!(event["type"], "plan.cancelled");
    assert_eq!(event["plan_id"], running.as_str());
    assert!(event["summary"].is_null());
    // Give a stray event for the deleted plan time to show (none may come).
    let last = server.accept(&with_notify(PAPER_5, &url)).await;
    let got = receiver.wait_for(4).await;
    assert_eq!(got[3].event()["plan_id"], last.as_str());
    assert!(got.iter().all(|r| r.event()["plan_id"] != queued.as_str()));
    server.stop().await;
    receiver.task.abort();
}

async fn a_notify_url_that_is_not_allowed_is_a_422_and_stores_nothing(backend: Backend) {
    let secrets = tempfile::tempdir().unwrap();
    let secret_path = secret_file(secrets.path());
    let server = TestServer::start(Options {
        backend,
        configure: Box::new(move |c| {
            c.webhook_allow_hosts = vec!["wms.example".into(), "http://127.0.0.1:9".into()];
            c.webhook_secret_file = Some(secret_path);
        }),
        ..Options::default()
    })
    .await;
    for url in [
        "https://evil.example/hooks",
        "http://wms.example/hooks",
        "https://wms.example:8443/hooks",
        "https://user:secret@wms.example/hooks",
        "ftp://wms.example/hooks",
        "http://127.0.0.1:10/hooks",
        "http://localhost:9/hooks",
        "not a url",
    ] {
        let r = server.post_plan(&with_notify(PAPER_5, url)).await;
        let body = assert_problem(r, 422).await;
        assert_eq!(body["errors"][0]["field"], "notify.url", "{url}: {body}");
    }
    let db = server.db().await;
    assert_eq!(
        crate::common::count(&db, "SELECT COUNT(*) FROM plans").await,
        0
    );
    // The allowed ones are accepted.
    for url in ["https://WMS.example./hooks", "http://127.0.0.1:9/hooks"] {
        let r = server.post_plan(&with_notify(PAPER_5, url)).await;
        assert_eq!(r.status(), 202, "{url}");
    }
    server.stop().await;

    // With the default empty allow list, every notify is refused.
    let server = TestServer::start(Options::on(backend)).await;
    let r = server
        .post_plan(&with_notify(PAPER_5, "https://wms.example/hooks"))
        .await;
    let body = assert_problem(r, 422).await;
    assert_eq!(body["errors"][0]["field"], "notify.url");
    server.stop().await;
}

async fn a_receiver_down_across_a_kill_and_a_restart_still_gets_every_event(backend: Backend) {
    let db = TestDb::new(backend).await;
    let secret_path = secret_file(db.dir.path());
    // A port for the receiver, free now; nothing listens on it until after the kill.
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let allow = format!("http://127.0.0.1:{port}");
    let secret = secret_path.display().to_string();
    let settings = [
        ("workers", "2"),
        ("lease-s", "2"),
        ("webhook-allow-hosts", allow.as_str()),
        ("webhook-secret-file", secret.as_str()),
    ];
    let url = format!("http://127.0.0.1:{port}/hooks");
    let mut server = Server::spawn_on(&db.url, Invocation::Flags, &settings);
    let mut ids = Vec::new();
    for _ in 0..3 {
        ids.push(server.accept(&with_notify(PAPER_5, &url)).await);
    }
    // Every plan ends, and its first attempt fails: nothing listens.
    for id in &ids {
        assert_eq!(server.wait_final(id).await["status"], "succeeded");
    }
    let start = Instant::now();
    for id in &ids {
        loop {
            let notify = server.get_plan(id).await["notify"].clone();
            if notify["attempts"].as_u64().unwrap_or(0) >= 1 {
                assert_eq!(notify["status"], "pending", "{notify}");
                break;
            }
            assert!(start.elapsed() < DEADLINE, "{notify}");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
    server.kill();
    let listener = tokio::net::TcpListener::bind(("127.0.0.1", port))
        .await
        .unwrap();
    let receiver = Receiver::start(listener, 0).await;
    let server = Server::spawn_on(&db.url, Invocation::Flags, &settings);
    let got = receiver.wait_for(3).await;
    let key = STANDARD.decode(KEY_B64).unwrap();
    let mut delivered: Vec<String> = got
        .iter()
        .inspect(|r| assert!(r.verifies(&key)))
        .map(|r| r.event()["plan_id"].as_str().unwrap().to_string())
        .collect();
    delivered.sort();
    delivered.dedup();
    let mut expected = ids.clone();
    expected.sort();
    assert_eq!(delivered, expected);
    for id in &ids {
        let start = Instant::now();
        loop {
            let notify = server.get_plan(id).await["notify"].clone();
            if notify["status"] == "delivered" {
                break;
            }
            assert!(start.elapsed() < DEADLINE, "{notify}");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
    receiver.task.abort();
}

/// A fleet plan with `notify` sends `fleet_plan.succeeded`, signed, with its link and
/// summary (docs/api.md "Fleet plans").
async fn a_fleet_plan_sends_its_own_event(backend: Backend) {
    let signed = Signed::start(0).await;
    let (receiver, key, allow) = (&signed.receiver, &signed.key, signed.allow());
    let server = TestServer::start(Options {
        backend,
        workers: 1,
        configure: Box::new(allow),
        ..Options::default()
    })
    .await;
    let url = signed.url();
    let body = with_notify(include_str!("../../examples/fleet-night-shift.json"), &url);
    let r = reqwest::Client::new()
        .post(server.http.url("/fleet-plans"))
        .header("content-type", "application/json")
        .body(body)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let got = receiver.wait_for(1).await;
    assert!(got[0].verifies(key));
    let event = got[0].event();
    assert_eq!(event["type"], "fleet_plan.succeeded");
    assert_eq!(event["fleet_plan_id"], id.as_str());
    assert_eq!(event["links"]["fleet_plan"], format!("/fleet-plans/{id}"));
    let plan: Value = server
        .http
        .get(&format!("/fleet-plans/{id}"))
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(
        event["summary"]["objective_ah"],
        plan["result"]["objective"]["total_ah"]
    );
    assert_eq!(event["summary"]["savings"], plan["result"]["savings"]);
    server.stop().await;
    receiver.task.abort();
}

on_both_backends! {
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_fleet_plan_sends_its_own_event,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    events_are_signed_and_a_failed_attempt_is_retried_with_the_same_id,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_notify_url_that_is_not_allowed_is_a_422_and_stores_nothing,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_receiver_down_across_a_kill_and_a_restart_still_gets_every_event,
}
