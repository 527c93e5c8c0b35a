//! Optional API-key authentication (issue 5, item 5), against a real server on
//! 127.0.0.1 and the real binary: with `--api-keys-file`, every `/plans` route needs
//! `Authorization: Bearer KEY` (401 problem with a `WWW-Authenticate: Bearer`
//! challenge otherwise), the operations routes, the spec and the docs stay open, a
//! malformed file stops the start, and no key reaches the log.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;

use serde_json::{json, Value};

use tokio::io::AsyncWriteExt;

use crate::common::{
    assert_problem, raw_problem, read_response, Options, TestServer, DEADLINE, PAPER_5,
};

const KEY: &str = "wms-prod-3f9c2a7d41b8e6f0";
const OTHER_KEY: &str = "wms-test-0000000000000000";
const WRONG_KEY: &str = "wms-prod-3f9c2a7d41b8e6f1";

/// `amr-planner hash-key` of `key`, as an operator makes a keys-file line.
fn hash_key_with_the_binary(key: &str) -> String {
    let mut child = Command::new(env!("CARGO_BIN_EXE_amr-planner"))
        .arg("hash-key")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    writeln!(child.stdin.take().unwrap(), "{key}").unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    String::from_utf8(out.stdout).unwrap().trim().to_string()
}

/// A keys file admitting [`KEY`] and [`OTHER_KEY`], with a comment and a blank line.
fn keys_file(dir: &Path) -> PathBuf {
    let path = dir.join("api-keys");
    let text = format!(
        "# amr-planner API keys\n{}  # WMS production\n\n{}\n",
        hash_key_with_the_binary(KEY),
        amr_planner::http::auth::hash_key(OTHER_KEY).unwrap()
    );
    std::fs::write(&path, text).unwrap();
    path
}

async fn server_with_keys(keys: PathBuf) -> TestServer {
    TestServer::start(Options {
        configure: Box::new(move |c| c.api_keys_file = Some(keys)),
        ..Options::default()
    })
    .await
}

/// Asserts a 401 problem with the challenge `challenge`; returns the problem.
async fn assert_unauthorized(r: reqwest::Response, challenge: &str) -> Value {
    let header = r.headers().get("www-authenticate").cloned();
    let body = assert_problem(r, 401).await;
    assert_eq!(header.unwrap().to_str().unwrap(), challenge);
    body
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plans_routes_need_a_valid_key_and_operations_routes_do_not() {
    let keys_dir = tempfile::tempdir().unwrap();
    let server = server_with_keys(keys_file(keys_dir.path())).await;
    let c = &server.client;
    let post = || {
        c.post(server.url("/plans"))
            .header("content-type", "application/json")
            .body(PAPER_5)
    };

    let body = assert_unauthorized(post().send().await.unwrap(), "Bearer").await;
    assert_eq!(
        body["detail"],
        "this route needs an API key: send Authorization: Bearer KEY"
    );
    let r = post().bearer_auth(WRONG_KEY).send().await.unwrap();
    let body = assert_unauthorized(r, "Bearer error=\"invalid_token\"").await;
    assert_eq!(body["detail"], "the API key is not valid");
    let r = post().basic_auth("wms", Some(KEY)).send().await.unwrap();
    assert_unauthorized(r, "Bearer").await;
    // The hash in the file is not a key.
    let digest = amr_planner::http::auth::hash_key(KEY).unwrap();
    let r = post().bearer_auth(&digest).send().await.unwrap();
    assert_unauthorized(r, "Bearer error=\"invalid_token\"").await;

    let r = post().bearer_auth(KEY).send().await.unwrap();
    assert_eq!(r.status(), 202);
    let id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let r = post().bearer_auth(OTHER_KEY).send().await.unwrap();
    assert_eq!(r.status(), 202, "every key in the file is accepted");

    // Every /plans route, every method.
    let plan = format!("/plans/{id}");
    let chart = format!("/plans/{id}/soc.svg");
    for path in ["/plans", plan.as_str(), chart.as_str()] {
        assert_unauthorized(server.get(path).await, "Bearer").await;
    }
    assert_unauthorized(server.delete(&plan).await, "Bearer").await;
    for (path, key) in [(plan.as_str(), KEY), ("/plans", OTHER_KEY)] {
        let r = c
            .get(server.url(path))
            .bearer_auth(key)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200, "{path}");
    }
    // The key is checked before the body is read: a stranger announcing a body that
    // never comes gets 401 at once (not the 408 of waiting for the body), and an
    // invalid one gets 401, not 422. (A Content-Length over the limit is a 413 from the
    // headers alone, before the key check: `every_error_is_a_problem`.)
    let mut stream = server.connect().await;
    let head = "POST /plans HTTP/1.1\r\nHost: test\r\nContent-Type: application/json\r\n\
         Content-Length: 1000\r\n\r\n"
        .to_string();
    stream.write_all(head.as_bytes()).await.unwrap();
    let response = read_response(&mut stream).await;
    let challenge = response.1.iter().find(|(k, _)| k == "www-authenticate");
    assert_eq!(challenge.map(|(_, v)| v.as_str()), Some("Bearer"));
    raw_problem(response, 401);
    let r = c
        .post(server.url("/plans"))
        .header("content-type", "application/json")
        .body(r#"{"task_groups": []}"#)
        .send()
        .await
        .unwrap();
    assert_unauthorized(r, "Bearer").await;

    for open in ["/healthz", "/readyz", "/metrics", "/openapi.json", "/docs/"] {
        assert_eq!(server.get(open).await.status(), 200, "{open}");
    }
    for keyed in ["/fleet-plans", "/shifts"] {
        let r = c.get(server.url(keyed)).send().await.unwrap();
        assert_unauthorized(r, "Bearer").await;
    }
    // The served document says which operations take a key: exactly the /plans,
    // /fleet-plans, /robots, /vda5050 and /shifts ones,
    // optionally (the same document serves a server without keys), each with its 401.
    let spec: Value = server.get("/openapi.json").await.json().await.unwrap();
    for (path, item) in spec["paths"].as_object().unwrap() {
        for (method, operation) in item.as_object().unwrap() {
            let secured = operation["security"] == json!([{}, {"bearer": []}]);
            let keyed = ["/plans", "/fleet-plans", "/robots", "/vda5050/", "/shifts"]
                .iter()
                .any(|root| path.starts_with(root));
            assert_eq!(secured, keyed, "{method} {path}");
            assert_eq!(
                operation["responses"]["401"].is_object(),
                secured,
                "{method} {path}"
            );
        }
    }
    server.stop().await;
}

/// The real binary with `env` set, its stdout and stderr merged into one channel of lines.
fn spawn_binary(env: &[(&str, &str)]) -> (std::process::Child, mpsc::Receiver<String>) {
    let mut command = Command::new(env!("CARGO_BIN_EXE_amr-planner"));
    command
        .arg("serve")
        .args([
            "--bind",
            "127.0.0.1:0",
            "--log-format",
            "json",
            "--workers",
            "1",
        ])
        .envs(env.iter().copied())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut child = command.spawn().expect("the binary starts");
    let (tx, rx) = mpsc::channel();
    let stdout = child.stdout.take().unwrap();
    let stderr = child.stderr.take().unwrap();
    let pump = |stream: Box<dyn std::io::Read + Send>, tx: mpsc::Sender<String>| {
        std::thread::spawn(move || {
            for line in BufReader::new(stream).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        })
    };
    pump(Box::new(stdout), tx.clone());
    pump(Box::new(stderr), tx);
    (child, rx)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_binary_never_logs_a_key() {
    let dir = tempfile::tempdir().unwrap();
    let keys = keys_file(dir.path());
    let db = format!("sqlite://{}", dir.path().join("plans.db").display());
    let (mut child, lines) = spawn_binary(&[
        ("AMR_PLANNER_DATABASE_URL", &db),
        ("AMR_PLANNER_API_KEYS_FILE", keys.to_str().unwrap()),
        // Everything every crate logs, at every level.
        ("RUST_LOG", "trace"),
    ]);
    let mut log = Vec::new();
    let addr = loop {
        let line = lines
            .recv_timeout(DEADLINE)
            .expect("the server logs its address");
        log.push(line.clone());
        if let Ok(v) = serde_json::from_str::<Value>(&line) {
            if v["message"] == "listening" {
                assert_eq!(v["api_keys"], 2, "{line}");
                break v["addr"].as_str().unwrap().to_string();
            }
        }
    };
    let client = reqwest::Client::new();
    let url = format!("http://{addr}/plans");
    let send = |key: &str| {
        client
            .post(&url)
            .header("content-type", "application/json")
            .bearer_auth(key)
            .body(PAPER_5)
            .send()
    };
    assert_eq!(send(KEY).await.unwrap().status(), 202);
    assert_eq!(send(WRONG_KEY).await.unwrap().status(), 401);
    let r = client
        .get(format!("{url}?limit=1"))
        .bearer_auth(KEY)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    child.kill().unwrap();
    child.wait().unwrap();
    log.extend(lines.iter());

    let log = log.join("\n");
    assert!(
        log.contains("\"path\":\"/plans\"") && log.contains("401"),
        "the requests were logged: {log}"
    );
    for secret in [KEY, WRONG_KEY] {
        assert!(!log.contains(secret), "a key is in the log");
    }
    assert!(
        !log.to_ascii_lowercase().contains("bearer"),
        "an Authorization header is in the log"
    );
}

#[test]
fn a_malformed_keys_file_stops_the_start_naming_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("api-keys");
    let good = amr_planner::http::auth::hash_key(KEY).unwrap();
    // Line 3 is a key pasted where its hash belongs.
    std::fs::write(&path, format!("# keys\n{good}\n{KEY}\n")).unwrap();
    let db = format!("sqlite://{}", dir.path().join("plans.db").display());
    let (mut child, lines) = spawn_binary(&[
        ("AMR_PLANNER_DATABASE_URL", &db),
        ("AMR_PLANNER_API_KEYS_FILE", path.to_str().unwrap()),
    ]);
    let status = child.wait().unwrap();
    let log: Vec<String> = lines.iter().collect();
    let log = log.join("\n");
    assert_eq!(status.code(), Some(1), "{log}");
    assert!(
        log.contains(&format!(
            "API keys file {}: line 3: expected the 64 hex digits of a key's SHA-256",
            path.display()
        )),
        "{log}"
    );
    assert!(!log.contains(KEY), "the malformed line is not echoed");
    assert!(!log.contains("listening"), "{log}");
}
