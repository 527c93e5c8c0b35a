//! A real PostgreSQL server for the tests, started by the tests themselves: initdb in
//! a fresh folder and a free loopback port, through `scripts/pg-throwaway.sh` (which
//! runs it as the `postgres` user when the tests run as root). One server per test
//! binary, shared, with a fresh database per test; it is stopped and its folder
//! removed when the binary exits. A test that restarts the server starts its own.
//! The load benchmark (`benches/load.rs`) includes this file too, for a durable server.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, OnceLock};

/// The script that starts and stops throwaway servers.
fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/pg-throwaway.sh")
}

/// A server in a folder of its own.
pub struct PgServer {
    dir: PathBuf,
    port: u16,
    durable: bool,
    /// The `name=value` settings it was started with, besides the defaults.
    pub settings: Vec<String>,
    /// URL of its `postgres` database.
    pub url: String,
}

impl PgServer {
    /// Starts a new server for tests, which need not wait for the disk; `settings` are
    /// more `name=value` server settings.
    pub fn start(settings: &[&str]) -> PgServer {
        PgServer::launch(false, settings.iter().map(|s| s.to_string()).collect())
    }

    /// Starts a new server with PostgreSQL's durable defaults (fsync and
    /// synchronous_commit on), but for `settings`.
    pub fn start_durable(settings: Vec<String>) -> PgServer {
        PgServer::launch(true, settings)
    }

    fn launch(durable: bool, settings: Vec<String>) -> PgServer {
        // Directly in the temp folder, so that the `postgres` user the script runs the
        // server as (when root) can reach it.
        let dir = std::env::temp_dir().join(format!("amr-pg-{}", uuid::Uuid::new_v4().simple()));
        // A port that was free a moment ago; another process may take it meanwhile,
        // so a start that fails is tried again on another.
        for _ in 0..5 {
            let port = free_port();
            if let Some(url) = run(&dir, port, durable, &settings) {
                return PgServer {
                    dir,
                    port,
                    durable,
                    settings,
                    url,
                };
            }
        }
        panic!(
            "could not start a throwaway PostgreSQL server in {} (is Debian's postgresql \
             installed? scripts/install-deps.sh installs it)",
            dir.display()
        );
    }

    /// Stops the server: `fast` (clients are disconnected, a clean shutdown) or
    /// `immediate` (as a crash).
    pub fn stop(&self, mode: &str) {
        let status = Command::new("bash")
            .arg(script())
            .args(["stop"])
            .arg(&self.dir)
            .arg(mode)
            .status()
            .expect("run pg-throwaway.sh stop");
        assert!(status.success(), "stopping PostgreSQL failed");
    }

    /// Starts the stopped server again on the same port, with the same data.
    pub fn restart(&self) {
        assert!(
            run(&self.dir, self.port, self.durable, &self.settings).is_some(),
            "restarting PostgreSQL on port {} failed",
            self.port
        );
    }

    /// The server's folder (its data is in `data/`).
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// A new, empty database on this server; its URL.
    pub async fn fresh_database(&self) -> String {
        create_database(&self.url).await
    }
}

impl Drop for PgServer {
    fn drop(&mut self) {
        let _ = Command::new("bash")
            .arg(script())
            .args(["stop"])
            .arg(&self.dir)
            .arg("immediate")
            .status();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn run(dir: &Path, port: u16, durable: bool, settings: &[String]) -> Option<String> {
    // The tests' data is thrown away: no need to wait for the disk.
    let fast: &[&str] = if durable {
        &[]
    } else {
        &[
            "fsync=off",
            "synchronous_commit=off",
            "full_page_writes=off",
        ]
    };
    let out = Command::new("bash")
        .arg(script())
        .arg("start")
        .arg(dir)
        .arg(port.to_string())
        .args(fast)
        .args(settings)
        .output()
        .expect("run pg-throwaway.sh start");
    if !out.status.success() {
        eprintln!(
            "pg-throwaway.sh start failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        return None;
    }
    Some(String::from_utf8(out.stdout).ok()?.trim().to_string())
}

fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind a free port");
    listener.local_addr().unwrap().port()
}

/// The binary's shared server, started at first use; stopped at exit.
static SHARED: OnceLock<Mutex<Option<PgServer>>> = OnceLock::new();

extern "C" fn stop_shared() {
    if let Some(lock) = SHARED.get() {
        if let Ok(mut server) = lock.lock() {
            drop(server.take());
        }
    }
}

/// A fresh database on the test binary's shared server; its URL.
pub async fn fresh_database() -> String {
    let url = {
        let lock = SHARED.get_or_init(|| {
            let server = PgServer::start(&[]);
            // SAFETY: registers a plain function without arguments, which runs once,
            // at exit, after every test.
            unsafe { libc::atexit(stop_shared) };
            Mutex::new(Some(server))
        });
        let server = lock.lock().unwrap();
        server.as_ref().expect("the shared server runs").url.clone()
    };
    create_database(&url).await
}

/// Creates a database with a new name on the server of `url` (any database of it);
/// returns the new database's URL, with the query string of `url` kept.
pub async fn create_database(url: &str) -> String {
    let name = format!("t_{}", uuid::Uuid::new_v4().simple());
    let admin = sqlx::PgPool::connect(url)
        .await
        .expect("connect to postgres");
    sqlx::query(&format!("CREATE DATABASE {name}"))
        .execute(&admin)
        .await
        .expect("CREATE DATABASE");
    admin.close().await;
    let mut parsed = url::Url::parse(url).expect("a database URL");
    parsed.set_path(&format!("/{name}"));
    parsed.to_string()
}
