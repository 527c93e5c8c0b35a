//! Crash safety of the queue (issue 3, "must show" 4): the real binary is SIGKILLed
//! while it solves, restarted on the same SQLite file, and every accepted plan ends
//! `succeeded` exactly once. Also: SIGTERM shuts down cleanly and leaves queued jobs.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde_json::Value;
use service_common::{count, DEADLINE, PAPER_5};

mod service_common;

/// The case study in per-group mode: a real MILP (tens of ms, against about 1 ms in
/// paper mode, which is an LP), so that the queue is still busy when the server is killed.
fn per_group_request() -> String {
    let mut v: Value = serde_json::from_str(PAPER_5).unwrap();
    v["decisions"] = Value::from("per_group");
    v.to_string()
}
const PLANS: usize = 100;

/// The real binary, serving on 127.0.0.1:0 over `db`.
struct Server {
    child: Child,
    base: String,
}

/// How the server is configured: `serve` with flags, or a bare `amr-planner` with
/// the env fallbacks.
#[derive(Clone, Copy)]
enum Invocation {
    Flags,
    BareWithEnv,
}

impl Server {
    fn spawn(db: &Path, workers: usize, how: Invocation) -> Server {
        let mut command = Command::new(env!("CARGO_BIN_EXE_amr-planner"));
        let settings = [
            ("bind", "127.0.0.1:0".to_string()),
            ("log-format", "json".to_string()),
            ("workers", workers.to_string()),
            ("lease-s", "2".to_string()),
            ("database-url", format!("sqlite://{}", db.display())),
        ];
        match how {
            Invocation::Flags => {
                command.arg("serve");
                for (flag, value) in &settings {
                    command.arg(format!("--{flag}")).arg(value);
                }
            }
            Invocation::BareWithEnv => {
                for (flag, value) in &settings {
                    let var = format!("AMR_PLANNER_{}", flag.replace('-', "_").to_uppercase());
                    command.env(var, value);
                }
            }
        }
        let mut child = command
            .env("RUST_LOG", "info")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("the binary starts");
        // Read the bound address from the "listening" log line, then keep draining
        // stdout so that the server never blocks on a full pipe.
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if let Ok(v) = serde_json::from_str::<Value>(&line) {
                    if v["message"] == "listening" {
                        let _ = tx.send(v["addr"].as_str().unwrap_or_default().to_string());
                    }
                }
                if std::env::var_os("TEST_LOG").is_some() {
                    eprintln!("{line}");
                }
            }
        });
        let addr = rx
            .recv_timeout(DEADLINE)
            .expect("the server logs its address");
        Server {
            child,
            base: format!("http://{addr}"),
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

async fn statuses(pool: &sqlx::SqlitePool) -> Vec<(String, String, Option<String>, i64)> {
    sqlx::query_as(
        "SELECT p.id, p.status, p.finished_at, j.attempts FROM plans p JOIN jobs j ON j.plan_id = p.id ORDER BY p.id",
    )
    .fetch_all(pool)
    .await
    .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkill_while_solving_loses_no_plan_and_solves_none_twice() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("plans.db");
    let client = reqwest::Client::new();

    let body = per_group_request();
    let mut first = Server::spawn(&db, 1, Invocation::Flags);
    let mut ids = Vec::new();
    for _ in 0..PLANS {
        let r = client
            .post(format!("{}/plans", first.base))
            .header("content-type", "application/json")
            .body(body.clone())
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 202);
        let plan: Value = r.json().await.unwrap();
        ids.push(plan["id"].as_str().unwrap().to_string());
    }
    // Kill it mid-queue, once some plans are done and one is being solved.
    let start = Instant::now();
    loop {
        let page: Value = client
            .get(format!("{}/plans?limit=500", first.base))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        let plans = page["plans"].as_array().unwrap();
        let succeeded = plans.iter().filter(|p| p["status"] == "succeeded").count();
        let running = plans.iter().filter(|p| p["status"] == "running").count();
        if succeeded >= 3 && running == 1 {
            break;
        }
        assert!(start.elapsed() < DEADLINE, "no progress before the kill");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    first.child.kill().unwrap(); // SIGKILL
    first.child.wait().unwrap();

    let pool = sqlx::SqlitePool::connect(&format!("sqlite://{}", db.display()))
        .await
        .unwrap();
    let at_kill = statuses(&pool).await;
    assert_eq!(at_kill.len(), PLANS, "every accepted plan was stored");
    let done_at_kill: Vec<_> = at_kill
        .iter()
        .filter(|p| p.1 == "succeeded")
        .cloned()
        .collect();
    let running_at_kill: Vec<_> = at_kill
        .iter()
        .filter(|p| p.1 == "running")
        .map(|p| p.0.clone())
        .collect();
    assert!(
        done_at_kill.len() < PLANS,
        "the kill came before the queue was drained"
    );
    eprintln!(
        "at SIGKILL: {} succeeded, {} running, {} queued",
        done_at_kill.len(),
        running_at_kill.len(),
        PLANS - done_at_kill.len() - running_at_kill.len()
    );

    // Restart on the same file: the expired lease goes back to the queue and all finish.
    let second = Server::spawn(&db, 2, Invocation::Flags);
    let start = Instant::now();
    loop {
        let succeeded = count(
            &pool,
            "SELECT COUNT(*) FROM plans WHERE status = 'succeeded'",
        )
        .await;
        if succeeded == PLANS as i64 {
            break;
        }
        assert!(
            start.elapsed() < DEADLINE,
            "only {succeeded} succeeded after the restart"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let recovered = Instant::now().duration_since(start);
    eprintln!("all {PLANS} succeeded {recovered:?} after the restart");

    let after = statuses(&pool).await;
    let after_ids: Vec<_> = after.iter().map(|p| p.0.clone()).collect();
    let mut sorted_ids = ids.clone();
    sorted_ids.sort();
    assert_eq!(after_ids, sorted_ids, "no plan lost, none added");
    // One result per plan, and the plans done before the kill were not solved again.
    assert_eq!(
        count(&pool, "SELECT COUNT(*) FROM plan_results").await,
        PLANS as i64
    );
    assert_eq!(
        count(&pool, "SELECT COUNT(*) FROM estimates").await,
        2 * PLANS as i64
    );
    assert_eq!(
        count(&pool, "SELECT COUNT(*) FROM schedule_entries").await,
        10 * PLANS as i64
    );
    for before in &done_at_kill {
        let now = after.iter().find(|p| p.0 == before.0).unwrap();
        assert_eq!(
            now, before,
            "a plan finished before the kill was touched again"
        );
    }
    for p in &after {
        let expected = if running_at_kill.contains(&p.0) { 2 } else { 1 };
        assert_eq!(p.3, expected, "attempts of {}", p.0);
    }
    // Through the API too.
    for id in ids.iter().step_by(17) {
        let plan: Value = client
            .get(format!("{}/plans/{id}", second.base))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        assert_eq!(plan["status"], "succeeded");
        assert_eq!(plan["result"]["schedule"].as_array().unwrap().len(), 5);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bare_binary_with_env_config_shuts_down_on_sigterm_and_keeps_queued_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("plans.db");
    let client = reqwest::Client::new();
    let body = per_group_request();
    let mut server = Server::spawn(&db, 1, Invocation::BareWithEnv);
    for _ in 0..60 {
        let r = client
            .post(format!("{}/plans", server.base))
            .header("content-type", "application/json")
            .body(body.clone())
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 202);
    }
    let pid = i32::try_from(server.child.id()).unwrap();
    // SAFETY: kill(2) with a child's pid and a valid signal number has no memory effects.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGTERM) }, 0);
    let start = Instant::now();
    let status = loop {
        if let Some(status) = server.child.try_wait().unwrap() {
            break status;
        }
        assert!(
            start.elapsed() < DEADLINE,
            "the server did not stop after SIGTERM"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    assert!(status.success(), "exit status {status:?}");

    let pool = sqlx::SqlitePool::connect(&format!("sqlite://{}", db.display()))
        .await
        .unwrap();
    let running = count(&pool, "SELECT COUNT(*) FROM plans WHERE status = 'running'").await;
    let total = count(&pool, "SELECT COUNT(*) FROM plans").await;
    let finished = count(
        &pool,
        "SELECT COUNT(*) FROM plans WHERE status = 'succeeded'",
    )
    .await;
    let queued = count(&pool, "SELECT COUNT(*) FROM plans WHERE status = 'queued'").await;
    assert_eq!(
        running, 0,
        "the running solve finished within the grace period"
    );
    assert_eq!(total, 60);
    assert_eq!(finished + queued, 60);
    eprintln!("after SIGTERM: {finished} succeeded, {queued} still queued");
}
