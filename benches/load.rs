//! Service load: starts the real `amr-planner serve` on 127.0.0.1 with a fresh SQLite
//! file, POSTs N = 10 paper-mode plans, and prints a Markdown table for
//! docs/performance.md.
//!
//! `cargo bench --bench load -- [--rate 100] [--rate-seconds 10] [--plans 10000]`
//!
//! 1. Fixed rate: `--rate` POSTs per second for `--rate-seconds`; POST latency p50/p99.
//! 2. Highest rate: `--plans` POSTs from 32 concurrent clients, then waits until every
//!    plan has left the queue; end-to-end plans/s (first POST → last plan succeeded),
//!    POST latency, the server's RSS (current and peak) and the SQLite size per plan.
//!
//! Every loop is bounded in count and time, and only loopback is used.

mod common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use tokio::sync::Semaphore;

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

fn arg(name: &str, default: f64) -> f64 {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free loopback port")
}

async fn start(db: &Path) -> Server {
    let port = free_port();
    let child = Command::new(env!("CARGO_BIN_EXE_amr-planner"))
        .args([
            "serve",
            "--bind",
            &format!("127.0.0.1:{port}"),
            "--database-url",
            &format!("sqlite://{}", db.display()),
            "--queue-capacity",
            "1000000",
        ])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("the server starts");
    let server = Server {
        child,
        base: format!("http://127.0.0.1:{port}"),
    };
    let client = reqwest::Client::new();
    for _ in 0..300 {
        if let Ok(r) = client.get(format!("{}/readyz", server.base)).send().await {
            if r.status().is_success() {
                return server;
            }
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("the server did not become ready within 15 s");
}

fn plan(seed: u64) -> Value {
    json!({"label": format!("load {seed}"), "decisions": "paper",
           "task_groups": common::task_groups(10, seed)})
}

async fn post(client: &reqwest::Client, base: &str, body: &Value) -> f64 {
    let t = Instant::now();
    let r = client
        .post(format!("{base}/plans"))
        .json(body)
        .send()
        .await
        .expect("POST answers");
    assert_eq!(r.status().as_u16(), 202, "POST /plans");
    t.elapsed().as_secs_f64() * 1e3
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i]
}

async fn count(client: &reqwest::Client, base: &str, status: &str) -> usize {
    let page: Value = client
        .get(format!("{base}/plans?status={status}&limit=1"))
        .send()
        .await
        .expect("GET /plans answers")
        .json()
        .await
        .expect("a plan list");
    page["plans"].as_array().map_or(0, |p| p.len())
}

fn proc_status_kb(pid: u32, key: &str) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with(key))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or(0)
}

fn db_bytes(db: &Path) -> u64 {
    ["", "-wal", "-shm"]
        .iter()
        .filter_map(|s| std::fs::metadata(format!("{}{s}", db.display())).ok())
        .map(|m| m.len())
        .sum()
}

#[tokio::main]
async fn main() {
    let rate = arg("--rate", 100.0);
    let rate_seconds = arg("--rate-seconds", 10.0);
    let plans = arg("--plans", 10_000.0) as usize;
    let dir = tempfile::tempdir().expect("a temp dir");
    let db = dir.path().join("load.db");
    let server = start(&db).await;
    let base = server.base.clone();
    let pid = server.child.id();
    let client = reqwest::Client::new();

    // 1. Fixed rate.
    let n_fixed = (rate * rate_seconds) as usize;
    let mut ticker = tokio::time::interval(Duration::from_secs_f64(1.0 / rate));
    let mut tasks = Vec::with_capacity(n_fixed);
    for i in 0..n_fixed {
        ticker.tick().await;
        let (client, base, body) = (client.clone(), base.clone(), plan(i as u64));
        tasks.push(tokio::spawn(
            async move { post(&client, &base, &body).await },
        ));
    }
    let mut fixed = Vec::with_capacity(n_fixed);
    for t in tasks {
        fixed.push(t.await.expect("POST task"));
    }
    fixed.sort_by(f64::total_cmp);

    // Let the fixed-rate plans drain so that phase 2 starts from an empty queue.
    let deadline = Instant::now() + Duration::from_secs(600);
    while Instant::now() < deadline
        && count(&client, &base, "queued").await + count(&client, &base, "running").await > 0
    {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }

    // 2. Highest rate, end to end.
    let gate = Arc::new(Semaphore::new(32));
    let started = Instant::now();
    let mut tasks = Vec::with_capacity(plans);
    for i in 0..plans {
        let permit = gate.clone().acquire_owned().await.expect("semaphore");
        let (client, base, body) = (client.clone(), base.clone(), plan(1_000_000 + i as u64));
        tasks.push(tokio::spawn(async move {
            let ms = post(&client, &base, &body).await;
            drop(permit);
            ms
        }));
    }
    let mut burst = Vec::with_capacity(plans);
    for t in tasks {
        burst.push(t.await.expect("POST task"));
    }
    let posted = started.elapsed().as_secs_f64();
    let deadline = Instant::now() + Duration::from_secs(1800);
    while Instant::now() < deadline
        && count(&client, &base, "queued").await + count(&client, &base, "running").await > 0
    {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let done = started.elapsed().as_secs_f64();
    burst.sort_by(f64::total_cmp);
    let failed = count(&client, &base, "failed").await;
    let rss_mb = proc_status_kb(pid, "VmRSS:") as f64 / 1024.0;
    let hwm_mb = proc_status_kb(pid, "VmHWM:") as f64 / 1024.0;
    let total = n_fixed + plans;
    let bytes = db_bytes(&db);

    println!("| measure | value |");
    println!("|---|---|");
    println!(
        "| POST p50 / p99 at {rate} req/s ({n_fixed} plans) | {:.2} / {:.2} ms |",
        percentile(&fixed, 0.5),
        percentile(&fixed, 0.99)
    );
    println!(
        "| POST p50 / p99, 32 concurrent clients ({plans} plans) | {:.2} / {:.2} ms |",
        percentile(&burst, 0.5),
        percentile(&burst, 0.99)
    );
    println!(
        "| POST rate, 32 clients | {:.0} req/s |",
        plans as f64 / posted
    );
    println!(
        "| end to end, first POST → last plan done | {:.0} plans/s |",
        plans as f64 / done
    );
    println!("| plans failed | {failed} |");
    println!("| server RSS after {total} plans (peak) | {rss_mb:.0} MB ({hwm_mb:.0} MB) |");
    println!(
        "| SQLite file, incl. WAL | {:.1} MB, {:.1} kB per plan |",
        bytes as f64 / 1e6,
        bytes as f64 / 1e3 / total as f64
    );
}
