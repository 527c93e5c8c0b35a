//! Limits of the service (issue 5, item 4), against a real server on 127.0.0.1: the
//! request body size, the number of task groups, the per-request timeout, the HTTP/1
//! header read timeout (slow loris) and the server's maximum solver time limit. Each
//! refusal is a problem that names its limit.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use amr_planner::model::budget::Observer;
use amr_planner::model::{PlanRequest, PlanResult, SolveError};
use serde_json::{json, Value};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use crate::common::{
    assert_problem, count, raw_problem, read_response, Options, TestServer, DEADLINE, PAPER_5,
};

/// A server whose configuration `configure` adjusts.
async fn server_with(
    configure: impl FnOnce(&mut amr_planner::config::Config) + 'static,
) -> TestServer {
    TestServer::start(Options {
        configure: Box::new(configure),
        ..Options::default()
    })
    .await
}

/// How long a test with a 1 s header read timeout waits for the server to close a
/// connection: generous for a slow machine, and half of hyper's own 30 s default, so
/// that a close within it shows the configured limit is the one in force.
const CLOSE_WITHIN: Duration = Duration::from_secs(15);

/// Waits until the server closes `stream`: a read returns 0 bytes, or the
/// connection is reset. Fails if the server sends anything instead, or keeps the
/// connection open past [`CLOSE_WITHIN`].
async fn assert_closed_by_server(stream: &mut TcpStream) {
    let start = std::time::Instant::now();
    let mut buf = [0u8; 1024];
    match tokio::time::timeout(CLOSE_WITHIN, stream.read(&mut buf)).await {
        Err(_) => panic!("the server kept the connection open for {CLOSE_WITHIN:?}"),
        Ok(Ok(n)) => assert_eq!(
            n,
            0,
            "the server answered instead of closing: {}",
            String::from_utf8_lossy(&buf[..n])
        ),
        Ok(Err(e)) => assert_eq!(e.kind(), std::io::ErrorKind::ConnectionReset, "{e}"),
    }
    eprintln!(
        "connection closed by the server after {:?}",
        start.elapsed()
    );
}

/// paper-5 padded with trailing whitespace to exactly `len` bytes (still valid JSON).
fn paper5_of_len(len: usize) -> String {
    assert!(len >= PAPER_5.len());
    format!("{PAPER_5}{}", " ".repeat(len - PAPER_5.len()))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn body_over_the_configured_limit_is_413_naming_it() {
    const LIMIT: usize = 2048;
    let server = server_with(|c| c.max_body_bytes = LIMIT).await;

    server.accept(&paper5_of_len(LIMIT)).await;
    let body = assert_problem(server.post_plan(&paper5_of_len(LIMIT + 1)).await, 413).await;
    assert_eq!(body["title"], "Payload too large");
    assert_eq!(
        body["detail"], "the body is over the limit of 2048 bytes",
        "{body}"
    );

    // Without a Content-Length (chunked), the limit holds while the body streams in.
    let mut stream = server.connect().await;
    let chunk = "x".repeat(1000);
    let mut request = String::from(
        "POST /plans HTTP/1.1\r\nHost: test\r\nContent-Type: application/json\r\n\
         Transfer-Encoding: chunked\r\n\r\n",
    );
    for _ in 0..3 {
        request.push_str(&format!("{:x}\r\n{chunk}\r\n", chunk.len()));
    }
    request.push_str("0\r\n\r\n");
    stream.write_all(request.as_bytes()).await.unwrap();
    let body = raw_problem(read_response(&mut stream).await, 413);
    assert_eq!(body["detail"], "the body is over the limit of 2048 bytes");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn more_than_10000_task_groups_is_422_on_task_groups() {
    let server = TestServer::start(Options {
        workers: 1,
        ..Options::default()
    })
    .await;
    let request = |groups: usize| {
        let mut v: Value = serde_json::from_str(PAPER_5).unwrap();
        let mut group = v["task_groups"][0].clone();
        group.as_object_mut().unwrap().remove("id");
        v["task_groups"] = Value::Array(vec![group; groups]);
        v.to_string()
    };
    let body = assert_problem(server.post_plan(&request(10_001)).await, 422).await;
    assert_eq!(
        body["errors"],
        json!([{"field": "task_groups", "message": "must hold 1 to 10000 task groups, got 10001"}]),
    );
    server.accept(&request(10_000)).await;
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_request_slower_than_the_timeout_is_408_naming_it() {
    let server = server_with(|c| c.request_timeout_s = 1).await;
    let body = PAPER_5.as_bytes();
    let mut stream = server.connect().await;
    let head = format!(
        "POST /plans HTTP/1.1\r\nHost: test\r\nContent-Type: application/json\r\n\
         Content-Length: {}\r\n\r\n",
        body.len()
    );
    stream.write_all(head.as_bytes()).await.unwrap();
    let started = std::time::Instant::now();
    // Trickle the first bytes of the body, then stall: the handler's body read
    // outlasts the 1 s limit, and the server answers without the rest.
    for byte in &body[..5] {
        stream.write_all(&[*byte]).await.unwrap();
        tokio::time::sleep(Duration::from_millis(150)).await;
    }
    let problem = raw_problem(read_response(&mut stream).await, 408);
    eprintln!("408 after {:?}", started.elapsed());
    assert_eq!(problem["title"], "Request timeout");
    assert_eq!(
        problem["detail"],
        "the request took longer than the limit of 1 s (body upload included)"
    );
    let stored = count(&server.db().await, "SELECT COUNT(*) FROM plans").await;
    assert_eq!(stored, 0, "nothing was stored for the timed-out request");
    // A request sent at once is not affected.
    server.accept(PAPER_5).await;
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_loris_connections_are_closed_after_the_header_read_timeout() {
    let server = server_with(|c| c.header_read_timeout_s = 1).await;
    // One connection stops halfway through its headers, one never sends a byte.
    let mut partial = server.connect().await;
    partial
        .write_all(b"GET /healthz HTTP/1.1\r\nHost: test\r\nX-Slow: ")
        .await
        .unwrap();
    let mut silent = server.connect().await;
    // Meanwhile, a normal request on another connection is answered. Each on a new
    // connection: the header read timeout also closes a kept-alive connection that
    // waits longer than it for its next request, and a pooled client that reuses one
    // just then races the close (ECONNRESET, seen 1 run in 10).
    let fresh = reqwest::Client::builder()
        .pool_max_idle_per_host(0)
        .build()
        .unwrap();
    let healthz = || fresh.get(server.url("/healthz")).send();
    assert_eq!(healthz().await.unwrap().status(), 200);
    assert_closed_by_server(&mut partial).await;
    assert_closed_by_server(&mut silent).await;
    assert_eq!(healthz().await.unwrap().status(), 200);

    // A half-sent request does not hold up a graceful shutdown past the timeout.
    let mut stalled = server.connect().await;
    stalled
        .write_all(b"GET /healthz HTTP/1.1\r\n")
        .await
        .unwrap();
    let stopping = std::time::Instant::now();
    tokio::time::timeout(DEADLINE, server.stop())
        .await
        .expect("the server stops although a client is mid-header");
    eprintln!("stopped after {:?}", stopping.elapsed());
    assert_closed_by_server(&mut stalled).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_time_limit_over_the_server_maximum_is_lowered_to_it() {
    // The engine's solve, recording the time limit each job was given.
    let seen: Arc<Mutex<Vec<f64>>> = Arc::default();
    let record = seen.clone();
    let server = TestServer::start(Options {
        workers: 1,
        solve: Arc::new(
            move |req: &PlanRequest, observer: Observer| -> Result<PlanResult, SolveError> {
                record.lock().unwrap().push(req.solver.time_limit_s);
                amr_planner::model::solve_observed(req, observer)
            },
        ),
        configure: Box::new(|c| c.max_solve_time_s = 2),
        ..Options::default()
    })
    .await;
    let with_limit = |limit: f64| {
        let mut v: Value = serde_json::from_str(PAPER_5).unwrap();
        v["solver"] = json!({"time_limit_s": limit});
        v.to_string()
    };

    let r = server.post_plan(&with_limit(300.0)).await;
    assert_eq!(r.status(), 202);
    let accepted: Value = r.json().await.unwrap();
    assert_eq!(accepted["request"]["solver"]["time_limit_s"], 2.0);
    let id = accepted["id"].as_str().unwrap();
    let plan = server.wait_final(id).await;
    assert_eq!(plan["status"], "succeeded");
    assert_eq!(plan["request"]["solver"]["time_limit_s"], 2.0);

    let under = server.accept(&with_limit(0.5)).await;
    let plan = server.wait_final(&under).await;
    assert_eq!(plan["request"]["solver"]["time_limit_s"], 0.5);
    assert_eq!(*seen.lock().unwrap(), [2.0, 0.5]);

    // Past docs/model.md's 600 s the request is invalid, whatever the server's maximum.
    let body = assert_problem(server.post_plan(&with_limit(601.0)).await, 422).await;
    assert_eq!(
        body["errors"],
        json!([{"field": "solver.time_limit_s", "message": "must be in (0, 600], got 601"}])
    );
    server.stop().await;
}

/// Oversized request headers are refused with a 431 problem that names the limit, not
/// with hyper's bare 431: too many bytes, and too many fields.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn oversized_headers_get_a_431_problem() {
    use amr_planner::http::{MAX_HEADERS, MAX_HEADER_BYTES};
    let server = TestServer::start(Options::default()).await;
    let big = "a".repeat(MAX_HEADER_BYTES + 1);
    let r = server
        .client
        .get(server.url("/plans"))
        .header("x-big", big.as_str())
        .send()
        .await
        .unwrap();
    let body = assert_problem(r, 431).await;
    assert!(
        body["detail"]
            .as_str()
            .unwrap()
            .contains(&MAX_HEADER_BYTES.to_string()),
        "{body}"
    );
    let mut many = server.client.get(server.url("/healthz"));
    for i in 0..=MAX_HEADERS {
        many = many.header(format!("x-h{i}"), "1");
    }
    let body = assert_problem(many.send().await.unwrap(), 431).await;
    assert!(
        body["detail"]
            .as_str()
            .unwrap()
            .contains(&MAX_HEADERS.to_string()),
        "{body}"
    );
    // Just under the limits is fine.
    let r = server
        .client
        .get(server.url("/healthz"))
        .header("x-big", "a".repeat(MAX_HEADER_BYTES / 2))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    server.stop().await;
}
