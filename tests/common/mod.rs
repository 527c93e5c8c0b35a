//! Helpers of the service tests: a real server on 127.0.0.1 port 0 with a real
//! SQLite file in a temporary folder, or a fresh database on a real PostgreSQL server
//! the tests start themselves ([`postgres`]), and polling with generous deadlines.
#![allow(dead_code)]

pub mod mosquitto;
pub mod postgres;
pub mod robot;
pub mod vda5050_schema;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::{mpsc, Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use amr_planner::config::Config;
use amr_planner::http::Resources;
use amr_planner::model::budget::Observer;
use amr_planner::model::{PlanRequest, PlanResult, SolveError};
use amr_planner::service::Service;
use amr_planner::service::{plan_engine, resources};
use amr_planner::store::{Engine, Plans};

/// What a plan's job runs: the engine, or something slower or failing.
pub type SolveFn = Engine<Plans>;
use serde_json::Value;
use tokio::io::AsyncReadExt;
use tokio::net::TcpStream;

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

/// An HTTP client of one server (the in-process [`TestServer`] or the binary's
/// [`Server`], which both deref to it).
pub struct Client {
    pub base: String,
    pub client: reqwest::Client,
}

impl Client {
    pub fn new(base: String) -> Client {
        Client {
            base,
            client: reqwest::Client::new(),
        }
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.base, path)
    }

    /// GET of a path of this server.
    pub async fn get(&self, path: &str) -> reqwest::Response {
        self.client.get(self.url(path)).send().await.expect("GET")
    }

    /// POST with an empty body to a path of this server.
    pub async fn post_empty(&self, path: &str) -> reqwest::Response {
        self.client.post(self.url(path)).send().await.expect("POST")
    }

    /// DELETE of a path of this server.
    pub async fn delete(&self, path: &str) -> reqwest::Response {
        self.client
            .delete(self.url(path))
            .send()
            .await
            .expect("DELETE")
    }

    /// POSTs a JSON body to a path of this server; the status and the JSON answer (null
    /// when the answer is not JSON).
    pub async fn post_json(&self, path: &str, body: &Value) -> (u16, Value) {
        let r = self
            .client
            .post(self.url(path))
            .header("content-type", "application/json")
            .body(body.to_string())
            .send()
            .await
            .expect("POST");
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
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
        self.get_at("/plans", id).await
    }

    /// The ids of the first page of `GET {root}`, whose array is `field`.
    pub async fn listed_ids(&self, root: &str, field: &str) -> Vec<String> {
        let page: Value = self.get(root).await.json().await.unwrap();
        let items = page[field].as_array().expect("a page of the list");
        items
            .iter()
            .map(|item| item["id"].as_str().unwrap().to_string())
            .collect()
    }

    /// `GET {root}/{id}`, expected to be there.
    pub async fn get_at(&self, root: &str, id: &str) -> Value {
        let r = self
            .client
            .get(self.url(&format!("{root}/{id}")))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200);
        r.json().await.unwrap()
    }

    /// Polls until the plan's status satisfies `done`, and returns the plan.
    pub async fn wait_for(&self, id: &str, done: impl Fn(&str) -> bool) -> Value {
        self.wait_for_at("/plans", id, done).await
    }

    /// Polls until the status of `{root}/{id}` satisfies `done`, and returns it.
    pub async fn wait_for_at(&self, root: &str, id: &str, done: impl Fn(&str) -> bool) -> Value {
        let start = Instant::now();
        loop {
            let plan = self.get_at(root, id).await;
            if done(plan["status"].as_str().unwrap()) {
                return plan;
            }
            assert!(
                start.elapsed() < DEADLINE,
                "{root}/{id} still {} after {DEADLINE:?}",
                plan["status"]
            );
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }

    pub async fn wait_final(&self, id: &str) -> Value {
        self.wait_for(id, |s| matches!(s, "succeeded" | "failed" | "cancelled"))
            .await
    }

    /// A raw connection to the server, for what reqwest cannot send: chunked or
    /// trickled bodies, half-sent headers, a body that never comes.
    pub async fn connect(&self) -> TcpStream {
        TcpStream::connect(self.base.trim_start_matches("http://"))
            .await
            .expect("connect")
    }
}

impl std::ops::Deref for TestServer {
    type Target = Client;
    fn deref(&self) -> &Client {
        &self.http
    }
}

impl std::ops::Deref for Server {
    type Target = Client;
    fn deref(&self) -> &Client {
        &self.http
    }
}

/// Which database a test runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// A SQLite file in a temporary folder.
    Sqlite,
    /// A fresh database on the test binary's PostgreSQL server.
    Postgres,
}

/// A fresh, empty database of `backend`, and a temporary folder (which holds the
/// SQLite file); dropped, the folder goes away.
pub struct TestDb {
    pub url: String,
    pub dir: tempfile::TempDir,
}

impl TestDb {
    pub async fn new(backend: Backend) -> TestDb {
        let dir = tempfile::tempdir().expect("temp dir");
        let url = match backend {
            Backend::Sqlite => format!("sqlite://{}", dir.path().join("plans.db").display()),
            Backend::Postgres => postgres::fresh_database().await,
        };
        TestDb { url, dir }
    }
}

/// A direct connection to a test's database, to check what is stored.
pub enum Db {
    Sqlite(sqlx::SqlitePool),
    Postgres(sqlx::PgPool),
}

impl Db {
    pub async fn connect(url: &str) -> Db {
        if url.starts_with("sqlite:") {
            Db::Sqlite(sqlx::SqlitePool::connect(url).await.unwrap())
        } else {
            Db::Postgres(sqlx::PgPool::connect(url).await.unwrap())
        }
    }

    /// Closes the pool.
    pub async fn close(&self) {
        match self {
            Db::Sqlite(pool) => pool.close().await,
            Db::Postgres(pool) => pool.close().await,
        }
    }

    /// Runs one statement (a test's migration).
    pub async fn execute(&self, sql: &str) {
        match self {
            Db::Sqlite(pool) => drop(sqlx::query(sql).execute(pool).await.unwrap()),
            Db::Postgres(pool) => drop(sqlx::query(sql).execute(pool).await.unwrap()),
        }
    }
}

/// Held by the tests that load the machine or the database the most (a 10 000-plan
/// sweep, a thousand waiting readers, replicas killed mid-solve, SIGKILL rounds), so
/// that no two of them run at once. The service tests are one binary, whose tests run
/// side by side; these were in binaries of their own, run one after another, and their
/// bounds (a pool wait, a lease) were set for that.
pub async fn heavy() -> tokio::sync::MutexGuard<'static, ()> {
    static HEAVY: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());
    HEAVY.lock().await
}

/// Runs each named test function (an `async fn(Backend)`) once on SQLite and once
/// on PostgreSQL, as `sqlite::NAME` and `postgres::NAME`, each with the attributes
/// written before its name (`#[tokio::test]` and its flavour).
#[macro_export]
macro_rules! on_both_backends {
    ($($(#[$attr:meta])* $name:ident),+ $(,)?) => {
        mod sqlite {
            $( $(#[$attr])* async fn $name() {
                super::$name($crate::common::Backend::Sqlite).await
            } )+
        }
        mod postgres {
            $( $(#[$attr])* async fn $name() {
                super::$name($crate::common::Backend::Postgres).await
            } )+
        }
    };
}

/// A server with its database folder; dropped, the folder goes away.
pub struct TestServer {
    pub http: Client,
    pub service: Option<Service>,
    pub dir: tempfile::TempDir,
    pub database_url: String,
}

/// Knobs of a test server.
pub struct Options {
    pub backend: Backend,
    pub workers: usize,
    pub queue_capacity: u64,
    pub solve: SolveFn,
    /// Sets any other field of the configuration (limits, API keys, …).
    pub configure: Box<dyn FnOnce(&mut Config)>,
    /// Registers more resources than the service's own (a test's stub subject).
    pub register: Box<dyn FnOnce(Resources) -> Resources>,
    /// SQL a test's own subject needs on a fresh database before the service opens it
    /// (its migration), on each backend.
    pub migration: Option<fn(Backend) -> String>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            backend: Backend::Sqlite,
            workers: 2,
            queue_capacity: 10_000,
            solve: plan_engine(),
            configure: Box::new(|_| {}),
            register: Box::new(|resources| resources),
            migration: None,
        }
    }
}

impl Options {
    /// The defaults, on `backend`.
    pub fn on(backend: Backend) -> Options {
        Options {
            backend,
            ..Options::default()
        }
    }
}

impl TestServer {
    pub async fn start(options: Options) -> TestServer {
        init_log();
        let TestDb {
            url: database_url,
            dir,
        } = TestDb::new(options.backend).await;
        if let Some(migration) = options.migration {
            // The service creates a SQLite file when it opens it; here it opens one first.
            let url = match options.backend {
                Backend::Sqlite => format!("{database_url}?mode=rwc"),
                Backend::Postgres => database_url.clone(),
            };
            let db = Db::connect(&url).await;
            db.execute(&migration(options.backend)).await;
            db.close().await;
        }
        let mut config = Config::from_env();
        config.bind = "127.0.0.1:0".parse().unwrap();
        config.database_url = database_url.clone();
        config.workers = std::num::NonZeroUsize::new(options.workers);
        config.queue_capacity = options.queue_capacity;
        (options.configure)(&mut config);
        let resources = (options.register)(resources(options.solve));
        let service = Service::start_with(&config, resources)
            .await
            .expect("service starts");
        TestServer {
            http: Client::new(format!("http://{}", service.addr())),
            service: Some(service),
            dir,
            database_url,
        }
    }

    /// A direct connection to the server's database, to check what is stored.
    pub async fn db(&self) -> Db {
        Db::connect(&self.database_url).await
    }

    pub async fn stop(mut self) {
        if let Some(s) = self.service.take() {
            s.shutdown().await.expect("clean shutdown");
        }
    }
}

/// A connection that answers queries of one integer.
pub trait Scalar {
    async fn scalar(&self, sql: &str) -> i64;
}

impl Scalar for sqlx::SqlitePool {
    async fn scalar(&self, sql: &str) -> i64 {
        sqlx::query_scalar(sql).fetch_one(self).await.unwrap()
    }
}

impl Scalar for sqlx::PgPool {
    async fn scalar(&self, sql: &str) -> i64 {
        sqlx::query_scalar(sql).fetch_one(self).await.unwrap()
    }
}

impl Scalar for Db {
    async fn scalar(&self, sql: &str) -> i64 {
        match self {
            Db::Sqlite(pool) => pool.scalar(sql).await,
            Db::Postgres(pool) => pool.scalar(sql).await,
        }
    }
}

/// `SELECT COUNT(*) …`, or any query of one integer, on a test's database.
pub async fn count(db: &impl Scalar, sql: &str) -> i64 {
    db.scalar(sql).await
}

/// A one-worker server on `backend` whose solves wait behind a gate.
pub async fn gated_server(backend: Backend) -> (Arc<Gate>, TestServer) {
    let gate = Gate::new();
    let server = TestServer::start(Options {
        backend,
        workers: 1,
        solve: gate.solve(),
        ..Options::default()
    })
    .await;
    (gate, server)
}

/// [`gated_server`] with one paper-5 plan held `running`; returns the gate, the server
/// and the plan's id.
pub async fn one_plan_held_running(backend: Backend) -> (Arc<Gate>, TestServer, String) {
    let (gate, server) = gated_server(backend).await;
    let id = server.accept(PAPER_5).await;
    server.wait_for(&id, |s| s == "running").await;
    (gate, server, id)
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
        Arc::new(
            move |req: &PlanRequest, observer: Observer| -> Result<PlanResult, SolveError> {
                gate.wait();
                amr_planner::model::solve_observed(req, observer)
            },
        )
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

/// The case study in per-group mode with the paper's 2 × 4 grid: a real MILP with
/// binaries (tens of ms, against about 1 ms in paper mode and a few ms with the default
/// 1 × 1 grid, both LPs), so that the queue is still busy when the server is killed.
pub fn per_group_request() -> String {
    let mut v: Value = serde_json::from_str(PAPER_5).unwrap();
    v["decisions"] = Value::from("per_group");
    v["linearization"] = serde_json::json!({"soc_intervals": 2, "time_intervals": 4});
    v.to_string()
}

/// 2000 varied per-group groups under `idle_only` with this time limit: polishing alone
/// outlasts a few seconds, so the plan stays `running` until its limit, or until it is
/// cancelled or deleted.
pub fn long_per_group_request(time_limit_s: f64) -> String {
    let groups: Vec<Value> = (0..2000u64)
        .map(|i| {
            serde_json::json!({"distance_m": 3000 + (i * 7919) % 16000,
                               "window_s": 7200 + (i * 104_729) % 7200})
        })
        .collect();
    serde_json::json!({"decisions": "per_group", "task_groups": groups,
                       "objective": {"calendar_aging": "idle_only"},
                       "solver": {"time_limit_s": time_limit_s}})
    .to_string()
}

/// The real binary, serving on 127.0.0.1:0 over a SQLite file; killed when dropped.
pub struct Server {
    pub child: Child,
    pub http: Client,
    /// How many log lines of each message the server has written so far.
    pub messages: Arc<Mutex<std::collections::HashMap<String, usize>>>,
}

/// How the server is configured: `serve` with flags, or a bare `amr-planner` with
/// the env fallbacks.
#[derive(Clone, Copy)]
pub enum Invocation {
    Flags,
    BareWithEnv,
}

impl Server {
    /// `amr-planner serve` with `workers` workers and a 2 s lease over `db`.
    pub fn spawn(db: &Path, workers: usize, how: Invocation) -> Server {
        Server::spawn_with(
            db,
            how,
            &[("workers", &workers.to_string()), ("lease-s", "2")],
        )
    }

    /// The binary over `db` with these settings (flag names without `--`), given as
    /// flags or as `AMR_PLANNER_*` variables.
    pub fn spawn_with(db: &Path, how: Invocation, settings: &[(&str, &str)]) -> Server {
        Server::spawn_on(&format!("sqlite://{}", db.display()), how, settings)
    }

    /// The binary over the database at `database_url` with these settings.
    pub fn spawn_on(database_url: &str, how: Invocation, settings: &[(&str, &str)]) -> Server {
        let mut command = Command::new(env!("CARGO_BIN_EXE_amr-planner"));
        let common = [
            ("bind", "127.0.0.1:0"),
            ("log-format", "json"),
            ("database-url", database_url),
        ];
        let all = common.iter().chain(settings);
        match how {
            Invocation::Flags => {
                command.arg("serve");
                for (flag, value) in all {
                    command.arg(format!("--{flag}")).arg(value);
                }
            }
            Invocation::BareWithEnv => {
                for (flag, value) in all {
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
        let messages = Arc::new(Mutex::new(std::collections::HashMap::new()));
        let counts = messages.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if let Ok(v) = serde_json::from_str::<Value>(&line) {
                    if let Some(message) = v["message"].as_str() {
                        let mut counts = counts.lock().unwrap();
                        *counts.entry(message.to_string()).or_insert(0) += 1;
                    }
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
            http: Client::new(format!("http://{addr}")),
            messages,
        }
    }

    /// How many log lines with this message the server has written.
    pub fn logged(&self, message: &str) -> usize {
        self.messages
            .lock()
            .unwrap()
            .get(message)
            .copied()
            .unwrap_or(0)
    }

    /// SIGKILLs the server and reaps it.
    pub fn kill(&mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }

    /// SIGTERMs the server and waits, within [`DEADLINE`], for it to exit cleanly.
    pub async fn terminate(&mut self) {
        let pid = i32::try_from(self.child.id()).unwrap();
        // SAFETY: kill(2) with a child's pid and a valid signal number has no memory effects.
        assert_eq!(unsafe { libc::kill(pid, libc::SIGTERM) }, 0);
        let start = Instant::now();
        let status = loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                break status;
            }
            assert!(
                start.elapsed() < DEADLINE,
                "the server did not stop after SIGTERM"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        };
        assert!(status.success(), "exit status {status:?}");
    }

    /// Panics if the server has exited.
    pub fn assert_alive(&mut self) {
        assert!(
            self.child.try_wait().unwrap().is_none(),
            "the server exited"
        );
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Waits, polling the database, until `sql` (a `COUNT(*)`) reaches `n`.
pub async fn wait_count(pool: &impl Scalar, sql: &str, n: i64) -> Duration {
    wait_count_for(pool, sql, &format!("= {n}"), |now| now == n).await
}

/// Waits, polling the database, until `sql` (a `COUNT(*)`) is at least `n`.
pub async fn wait_count_at_least(pool: &impl Scalar, sql: &str, n: i64) -> Duration {
    wait_count_for(pool, sql, &format!(">= {n}"), |now| now >= n).await
}

async fn wait_count_for(
    pool: &impl Scalar,
    sql: &str,
    wanted: &str,
    done: impl Fn(i64) -> bool,
) -> Duration {
    let start = Instant::now();
    loop {
        let now = count(pool, sql).await;
        if done(now) {
            return start.elapsed();
        }
        assert!(
            start.elapsed() < DEADLINE,
            "{sql}: {now}, not {wanted}, after {DEADLINE:?}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Reads one HTTP/1.1 response (headers, then a Content-Length body) off `stream`;
/// returns the status and the body as JSON.
pub async fn read_response(stream: &mut TcpStream) -> (u16, Vec<(String, String)>, Value) {
    let read = async {
        let mut buf = Vec::new();
        let mut chunk = [0u8; 4096];
        let head_end = loop {
            if let Some(i) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
                break i + 4;
            }
            let n = stream.read(&mut chunk).await.expect("read");
            assert!(n > 0, "the connection closed before a response");
            buf.extend_from_slice(&chunk[..n]);
        };
        let head = String::from_utf8(buf[..head_end].to_vec()).unwrap();
        let mut lines = head.split("\r\n");
        let status: u16 = lines
            .next()
            .unwrap()
            .split(' ')
            .nth(1)
            .unwrap()
            .parse()
            .unwrap();
        let headers: Vec<(String, String)> = lines
            .filter_map(|l| l.split_once(':'))
            .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_string()))
            .collect();
        let length: usize = headers
            .iter()
            .find(|(k, _)| k == "content-length")
            .map(|(_, v)| v.parse().unwrap())
            .expect("a Content-Length");
        while buf.len() < head_end + length {
            let n = stream.read(&mut chunk).await.expect("read");
            assert!(n > 0, "the connection closed inside the body");
            buf.extend_from_slice(&chunk[..n]);
        }
        let body = serde_json::from_slice(&buf[head_end..head_end + length]).expect("a JSON body");
        (status, headers, body)
    };
    tokio::time::timeout(DEADLINE, read)
        .await
        .expect("a response within the deadline")
}

/// Checks a raw response is a problem with `status`; returns the problem.
pub fn raw_problem(response: (u16, Vec<(String, String)>, Value), status: u16) -> Value {
    let (got, headers, body) = response;
    assert_eq!(got, status, "{body}");
    assert!(
        headers.contains(&("content-type".into(), "application/problem+json".into())),
        "{headers:?}"
    );
    assert_eq!(body["status"], status);
    body
}
