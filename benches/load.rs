//! Service load: starts the real `amr-planner serve` on 127.0.0.1 with a fresh SQLite
//! file, POSTs N = 10 paper-mode plans, and prints a Markdown table.
//!
//! Load (docs/performance.md):
//! `cargo bench --bench load -- [--rate 100] [--rate-seconds 10] [--plans 10000]`
//!
//! 1. Fixed rate: `--rate` POSTs per second for `--rate-seconds`; POST latency p50/p99.
//! 2. Highest rate: `--plans` POSTs from 32 concurrent clients, then waits until every
//!    plan has left the queue; end-to-end plans/s (first POST → last plan succeeded),
//!    POST latency, the server's RSS (current and peak) and the SQLite size per plan.
//!
//! Soak (docs/reliability.md, issue 5 item 6):
//! `cargo bench --bench load -- --soak [--rate 50] [--seconds 600]`
//!
//! `--rate` POSTs per second for `--seconds`, each plan polled until it ends; the
//! server's RSS every 10 s. It prints the plans sent, accepted and succeeded, the error
//! responses by status, POST latency, RSS first / middle / last / max, the SQLite size
//! and a memory verdict, and exits 1 unless there was no error response, every plan
//! succeeded and memory was flat: RSS grew by at most 10 % over the second half.
//!
//! Every loop is bounded in count and time, and only loopback is used.

mod common;

use std::collections::BTreeMap;
use std::future::Future;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use tokio::sync::Semaphore;

/// How long a soak plan may take from its POST to its end before it counts as unfinished.
const PLAN_DEADLINE: Duration = Duration::from_secs(120);
/// The soak's RSS sampling period.
const SAMPLE_EVERY: Duration = Duration::from_secs(10);
/// The soak's flatness bound: RSS growth over the second half, relative to the middle.
const MAX_SECOND_HALF_GROWTH: f64 = 0.10;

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

fn flag(name: &str) -> bool {
    std::env::args().any(|a| a == name)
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

/// What one `POST /plans` answered.
struct Posted {
    /// The HTTP status, or `None` if the request failed without an answer.
    status: Option<u16>,
    /// Latency in ms.
    ms: f64,
    /// The plan's id, from a 202's body.
    id: Option<String>,
}

async fn post(client: &reqwest::Client, base: &str, body: &Value) -> Posted {
    let t = Instant::now();
    let Ok(r) = client.post(format!("{base}/plans")).json(body).send().await else {
        return Posted {
            status: None,
            ms: t.elapsed().as_secs_f64() * 1e3,
            id: None,
        };
    };
    let status = r.status().as_u16();
    let body: Option<Value> = r.json().await.ok();
    Posted {
        status: Some(status),
        ms: t.elapsed().as_secs_f64() * 1e3,
        id: (status == 202)
            .then(|| body?["id"].as_str().map(str::to_owned))
            .flatten(),
    }
}

/// The latency of a POST that must be accepted.
async fn post_accepted(client: &reqwest::Client, base: &str, body: &Value) -> f64 {
    let posted = post(client, base, body).await;
    assert_eq!(posted.status, Some(202), "POST /plans");
    posted.ms
}

/// Runs `task(i)` for `i` in `0..n`, starting one every `1 / rate` s, and awaits them all.
async fn at_rate<T, F>(rate: f64, n: usize, task: impl Fn(usize) -> F) -> Vec<T>
where
    F: Future<Output = T> + Send + 'static,
    T: Send + 'static,
{
    let mut ticker = tokio::time::interval(Duration::from_secs_f64(1.0 / rate));
    let mut tasks = Vec::with_capacity(n);
    for i in 0..n {
        ticker.tick().await;
        tasks.push(tokio::spawn(task(i)));
    }
    let mut out = Vec::with_capacity(n);
    for t in tasks {
        out.push(t.await.expect("a task"));
    }
    out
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

/// The load benchmark: a fixed rate, then the highest rate (module docs).
async fn load(server: &Server, db: &Path) {
    let rate = arg("--rate", 100.0);
    let rate_seconds = arg("--rate-seconds", 10.0);
    let plans = arg("--plans", 10_000.0) as usize;
    let base = server.base.clone();
    let pid = server.child.id();
    let client = reqwest::Client::new();

    // 1. Fixed rate.
    let n_fixed = (rate * rate_seconds) as usize;
    let mut fixed = at_rate(rate, n_fixed, |i| {
        let (client, base, body) = (client.clone(), base.clone(), plan(i as u64));
        async move { post_accepted(&client, &base, &body).await }
    })
    .await;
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
            let ms = post_accepted(&client, &base, &body).await;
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
    let bytes = db_bytes(db);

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

/// How one soak plan went.
struct Outcome {
    posted: Posted,
    /// The plan's last status read, `None` if it was not accepted or never read.
    status: Option<String>,
    /// The status of each error answer to its GETs (0: no answer).
    get_errors: Vec<u16>,
}

/// Polls `GET /plans/{id}` (20 ms, doubling to 1 s) until the plan ends or `deadline`:
/// the last status read, and the status of each error answer (0: no answer).
async fn poll(
    client: &reqwest::Client,
    base: &str,
    id: &str,
    deadline: Instant,
) -> (Option<String>, Vec<u16>) {
    let (mut status, mut errors) = (None, Vec::new());
    let mut wait = Duration::from_millis(20);
    while Instant::now() < deadline {
        tokio::time::sleep(wait).await;
        wait = (wait * 2).min(Duration::from_secs(1));
        match client.get(format!("{base}/plans/{id}")).send().await {
            Err(_) => errors.push(0),
            Ok(r) if !r.status().is_success() => errors.push(r.status().as_u16()),
            Ok(r) => {
                let plan: Value = r.json().await.unwrap_or_default();
                status = plan["status"].as_str().map(str::to_owned);
                if matches!(
                    status.as_deref(),
                    Some("succeeded" | "failed" | "cancelled")
                ) {
                    break;
                }
            }
        }
    }
    (status, errors)
}

/// POSTs one plan and, once accepted, polls it to its end.
async fn soak_one(client: reqwest::Client, base: String, body: Value) -> Outcome {
    let deadline = Instant::now() + PLAN_DEADLINE;
    let posted = post(&client, &base, &body).await;
    let (status, get_errors) = match &posted.id {
        Some(id) => poll(&client, &base, id, deadline).await,
        None => (None, Vec::new()),
    };
    Outcome {
        posted,
        status,
        get_errors,
    }
}

/// The server's own count of plans in `status`, from `GET /metrics`.
async fn metrics_plans(client: &reqwest::Client, base: &str, status: &str) -> Option<f64> {
    let text = client
        .get(format!("{base}/metrics"))
        .send()
        .await
        .ok()?
        .text()
        .await
        .ok()?;
    let key = format!("amr_planner_plans{{status=\"{status}\"}} ");
    text.lines()
        .find_map(|l| l.strip_prefix(&key))
        .and_then(|v| v.trim().parse().ok())
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

/// The soak (module docs). Prints its table and returns whether it passed.
async fn soak(server: &Server, db: &Path) -> bool {
    let rate = arg("--rate", 50.0);
    let seconds = arg("--seconds", 600.0);
    let n = (rate * seconds) as usize;
    let (base, pid) = (server.base.clone(), server.child.id());
    let client = reqwest::Client::new();
    let load_before = load_average();
    let started = Instant::now();

    // RSS every SAMPLE_EVERY from the start, and once more after the last plan ended.
    let stop = Arc::new(AtomicBool::new(false));
    let sampler = tokio::spawn({
        let stop = stop.clone();
        async move {
            let mut ticker = tokio::time::interval(SAMPLE_EVERY);
            let mut rss_kb = Vec::new();
            loop {
                ticker.tick().await;
                rss_kb.push(proc_status_kb(pid, "VmRSS:"));
                if stop.load(Ordering::Relaxed) {
                    return rss_kb;
                }
            }
        }
    });
    let outcomes = at_rate(rate, n, |i| {
        soak_one(client.clone(), base.clone(), plan(2_000_000 + i as u64))
    })
    .await;
    let wall = started.elapsed().as_secs_f64();
    stop.store(true, Ordering::Relaxed);
    let rss_kb = sampler.await.expect("the sampler");

    let accepted = outcomes.iter().filter(|o| o.posted.id.is_some()).count();
    let mut ended: BTreeMap<String, usize> = BTreeMap::new();
    let mut errors: BTreeMap<u16, usize> = BTreeMap::new();
    for o in &outcomes {
        if o.posted.id.is_some() {
            let status = o.status.as_deref().unwrap_or("not read");
            *ended.entry(status.to_owned()).or_default() += 1;
        }
        let post_error = (o.posted.status != Some(202)).then(|| o.posted.status.unwrap_or(0));
        for code in post_error.into_iter().chain(o.get_errors.iter().copied()) {
            *errors.entry(code).or_default() += 1;
        }
    }
    let succeeded = ended.get("succeeded").copied().unwrap_or(0);
    let server_succeeded = metrics_plans(&client, &base, "succeeded").await;
    let mut post_ms: Vec<f64> = outcomes.iter().map(|o| o.posted.ms).collect();
    post_ms.sort_by(f64::total_cmp);
    let mb = |kb: u64| kb as f64 / 1024.0;
    let (first, middle, last) = (
        rss_kb[0],
        rss_kb[rss_kb.len() / 2],
        rss_kb[rss_kb.len() - 1],
    );
    let max = rss_kb.iter().copied().max().unwrap_or(0);
    let growth = (last as f64 - middle as f64) / middle as f64;
    let flat = growth <= MAX_SECOND_HALF_GROWTH;
    let bytes = db_bytes(db);
    let passed = errors.is_empty() && succeeded == n && flat;

    println!("| measure | value |");
    println!("|---|---|");
    println!(
        "| load average (1, 5, 15 min) before / after | {load_before} / {} |",
        load_average()
    );
    println!("| plans sent, {rate} per s for {seconds} s | {n} |");
    println!("| accepted (202) | {accepted} |");
    println!(
        "| ended, by status (`GET /plans/{{id}}`) | {ended:?}; the server's `amr_planner_plans{{status=\"succeeded\"}}`: {} |",
        server_succeeded.map_or("?".to_owned(), |v| v.to_string())
    );
    println!("| error responses, by status (0: no answer) | {errors:?} |");
    println!(
        "| POST p50 / p99 / max | {:.2} / {:.2} / {:.2} ms |",
        percentile(&post_ms, 0.5),
        percentile(&post_ms, 0.99),
        post_ms[post_ms.len() - 1]
    );
    println!(
        "| server RSS first / middle / last / max ({} samples, every {} s) | {:.1} / {:.1} / {:.1} / {:.1} MB |",
        rss_kb.len(),
        SAMPLE_EVERY.as_secs(),
        mb(first),
        mb(middle),
        mb(last),
        mb(max)
    );
    println!(
        "| RSS growth over the second half (bound {:.0} %) | {:+.1} MB, {:+.1} %: {} |",
        MAX_SECOND_HALF_GROWTH * 100.0,
        mb(last) - mb(middle),
        growth * 100.0,
        if flat { "flat" } else { "NOT flat" }
    );
    println!(
        "| SQLite file, incl. WAL | {:.1} MB, {:.1} kB per plan |",
        bytes as f64 / 1e6,
        bytes as f64 / 1e3 / n.max(1) as f64
    );
    println!("| wall time, first POST → last plan ended | {wall:.0} s |");
    println!("| verdict | {} |", if passed { "passed" } else { "FAILED" });
    passed
}

#[tokio::main]
async fn main() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let db = dir.path().join("load.db");
    let server = start(&db).await;
    if !flag("--soak") {
        load(&server, &db).await;
    } else if !soak(&server, &db).await {
        drop(server);
        drop(dir);
        std::process::exit(1);
    }
}
