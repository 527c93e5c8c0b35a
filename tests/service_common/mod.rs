//! Helpers of the service tests: a real server on 127.0.0.1 port 0 with a real
//! SQLite file in a temporary folder, and polling with generous deadlines.
#![allow(dead_code)]

use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use amr_planner::config::Config;
use amr_planner::model::{PlanRequest, PlanResult, SolveError};
use amr_planner::service::Service;
use amr_planner::worker::{self, SolveFn};
use serde_json::Value;

/// The paper's case study, as a client would send it.
pub const PAPER_5: &str = include_str!("../../examples/paper-5.json");

/// Deadline for anything a test waits on; generous so that a slow machine does not fail.
pub const DEADLINE: Duration = Duration::from_secs(120);

/// Logs go to the test output only when TEST_LOG is set.
pub fn init_log() {
    if std::env::var_os("TEST_LOG").is_some() {
        amr_planner::service::init_tracing(amr_planner::config::LogFormat::Text);
    }
}

/// A server with its database folder; dropped, the folder goes away.
pub struct TestServer {
    pub base: String,
    pub client: reqwest::Client,
    pub service: Option<Service>,
    pub dir: tempfile::TempDir,
    pub database_url: String,
}

/// Knobs of a test server.
pub struct Options {
    pub workers: usize,
    pub queue_capacity: u64,
    pub solve: SolveFn,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            workers: 2,
            queue_capacity: 10_000,
            solve: worker::engine(),
        }
    }
}

impl TestServer {
    pub async fn start(options: Options) -> TestServer {
        init_log();
        let dir = tempfile::tempdir().expect("temp dir");
        let database_url = format!("sqlite://{}", dir.path().join("plans.db").display());
        let mut config = Config::from_env();
        config.bind = "127.0.0.1:0".parse().unwrap();
        config.database_url = database_url.clone();
        config.workers = std::num::NonZeroUsize::new(options.workers);
        config.queue_capacity = options.queue_capacity;
        let service = Service::start(&config, options.solve)
            .await
            .expect("service starts");
        TestServer {
            base: format!("http://{}", service.addr()),
            client: reqwest::Client::new(),
            service: Some(service),
            dir,
            database_url,
        }
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.base, path)
    }

    /// GET of a path of this server.
    pub async fn get(&self, path: &str) -> reqwest::Response {
        self.client.get(self.url(path)).send().await.expect("GET")
    }

    /// DELETE of a path of this server.
    pub async fn delete(&self, path: &str) -> reqwest::Response {
        self.client
            .delete(self.url(path))
            .send()
            .await
            .expect("DELETE")
    }

    /// POSTs a JSON body to /plans.
    pub async fn post_plan(&self, body: &str) -> reqwest::Response {
        self.client
            .post(self.url("/plans"))
            .header("content-type", "application/json")
            .body(body.to_string())
            .send()
            .await
            .expect("POST /plans")
    }

    /// POSTs and expects 202; returns the plan id.
    pub async fn accept(&self, body: &str) -> String {
        let r = self.post_plan(body).await;
        assert_eq!(r.status(), 202, "{}", r.text().await.unwrap_or_default());
        let plan: Value = r.json().await.unwrap();
        plan["id"].as_str().unwrap().to_string()
    }

    pub async fn get_plan(&self, id: &str) -> Value {
        let r = self
            .client
            .get(self.url(&format!("/plans/{id}")))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200);
        r.json().await.unwrap()
    }

    /// Polls until the plan's status satisfies `done`, and returns the plan.
    pub async fn wait_for(&self, id: &str, done: impl Fn(&str) -> bool) -> Value {
        let start = Instant::now();
        loop {
            let plan = self.get_plan(id).await;
            if done(plan["status"].as_str().unwrap()) {
                return plan;
            }
            assert!(
                start.elapsed() < DEADLINE,
                "plan {id} still {} after {DEADLINE:?}",
                plan["status"]
            );
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }

    pub async fn wait_final(&self, id: &str) -> Value {
        self.wait_for(id, |s| matches!(s, "succeeded" | "failed" | "cancelled"))
            .await
    }

    /// A direct connection to the server's SQLite file, to check what is stored.
    pub async fn db(&self) -> sqlx::SqlitePool {
        sqlx::SqlitePool::connect(&self.database_url).await.unwrap()
    }

    pub async fn stop(mut self) {
        if let Some(s) = self.service.take() {
            s.shutdown().await.expect("clean shutdown");
        }
    }
}

/// `SELECT COUNT(*) …` on the server's database.
pub async fn count(pool: &sqlx::SqlitePool, sql: &str) -> i64 {
    sqlx::query_scalar(sql).fetch_one(pool).await.unwrap()
}

/// A gate that solves wait behind until the test opens it, to hold a plan in `running`.
#[derive(Default)]
pub struct Gate {
    open: Mutex<bool>,
    changed: Condvar,
}

impl Gate {
    pub fn new() -> Arc<Gate> {
        Arc::new(Gate::default())
    }

    pub fn open(&self) {
        *self.open.lock().unwrap() = true;
        self.changed.notify_all();
    }

    pub fn wait(&self) {
        let mut open = self.open.lock().unwrap();
        while !*open {
            open = self.changed.wait(open).unwrap();
        }
    }

    /// The engine's solve, behind this gate.
    pub fn solve(self: &Arc<Gate>) -> SolveFn {
        let gate = self.clone();
        Arc::new(move |req: &PlanRequest| -> Result<PlanResult, SolveError> {
            gate.wait();
            amr_planner::model::solve(req)
        })
    }
}

/// Asserts that a response is an RFC 9457 problem with this status; returns its body.
pub async fn assert_problem(r: reqwest::Response, status: u16) -> Value {
    assert_eq!(r.status(), status);
    let content_type = r
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string())
        .unwrap_or_default();
    assert_eq!(content_type, "application/problem+json");
    let body: Value = r.json().await.expect("a JSON problem");
    assert_eq!(body["status"], status);
    assert!(body["type"].is_string() && body["title"].is_string());
    body
}
