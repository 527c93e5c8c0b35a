//! Faults (issue 5, item 3) against the real binary and a real SQLite file: a solve
//! past its time limit, a database locked by another process, a full disk, a read-only
//! file system. Each ends in an answer (a plan, or a 503 problem), never a hang, a crash
//! or a lost plan.
//!
//! The disk tests mount a tmpfs, so they need root (CI runs as root); without it they
//! fail with a message saying so rather than pass without testing anything.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::str::FromStr;
use std::time::{Duration, Instant};

use crate::common::{
    assert_problem, count, per_group_request, wait_count, Invocation, Server, DEADLINE,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};
use sqlx::sqlite::SqliteConnectOptions;
use sqlx::{ConnectOptions, Connection};

/// The service's busy timeout (`src/store/sqlite.rs`): a lock held longer gives 503.
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

/// A tmpfs mounted on a temporary folder; unmounted when dropped, even in a panic.
struct Tmpfs {
    dir: tempfile::TempDir,
}

impl Tmpfs {
    fn mount(size: &str) -> Tmpfs {
        let dir = tempfile::tempdir().unwrap();
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir.path())
            .output()
            .expect("mount(8) runs");
        assert!(
            out.status.success(),
            "this test needs root to mount a tmpfs (`mount -t tmpfs`): {}",
            String::from_utf8_lossy(&out.stderr)
        );
        Tmpfs { dir }
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }

    /// `mount -o remount,MODE`: `ro` or `rw`.
    fn remount(&self, mode: &str) {
        let out = Command::new("mount")
            .args(["-o", &format!("remount,{mode}")])
            .arg(self.dir.path())
            .output()
            .expect("mount(8) runs");
        assert!(
            out.status.success(),
            "mount -o remount,{mode} {}: {}",
            self.dir.path().display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        // Lazy, so that it succeeds even if a panic left a file open.
        let _ = Command::new("umount")
            .arg("-l")
            .arg(self.dir.path())
            .status();
    }
}

fn url(db: &Path) -> String {
    format!("sqlite://{}", db.display())
}

async fn pool(db: &Path) -> sqlx::SqlitePool {
    sqlx::SqlitePool::connect(&url(db)).await.unwrap()
}

/// Every plan in the file: (id, status, attempts).
async fn plans(pool: &sqlx::SqlitePool) -> Vec<(String, String, i64)> {
    sqlx::query_as(
        "SELECT p.id, p.status, j.attempts FROM plans p JOIN jobs j ON j.subject_id = p.id \
         ORDER BY p.id",
    )
    .fetch_all(pool)
    .await
    .unwrap()
}

/// Asserts a 503 database problem whose detail names `what`, with a Retry-After.
async fn assert_unavailable(r: reqwest::Response, what: &str, retry_after: &str) -> Value {
    assert_eq!(
        r.headers().get("retry-after").map(|v| v.to_str().unwrap()),
        Some(retry_after)
    );
    let problem = assert_problem(r, 503).await;
    assert_eq!(problem["title"], "Database unavailable");
    let detail = problem["detail"].as_str().unwrap();
    assert!(detail.contains(what), "{detail}");
    assert!(
        !detail.contains("code:") && !detail.contains("sqlite"),
        "internal text in {detail}"
    );
    problem
}

/// Waits until every plan in the file has succeeded, and checks that each has one
/// result and was solved once.
async fn assert_all_succeeded_once(pool: &sqlx::SqlitePool, accepted: &[String]) -> Duration {
    let n = accepted.len() as i64;
    let took = wait_count(
        pool,
        "SELECT COUNT(*) FROM plans WHERE status = 'succeeded'",
        n,
    )
    .await;
    let stored = plans(pool).await;
    let mut ids = accepted.to_vec();
    ids.sort();
    assert_eq!(
        stored.iter().map(|p| p.0.clone()).collect::<Vec<_>>(),
        ids,
        "every accepted plan, and no other"
    );
    for (id, _, attempts) in &stored {
        assert_eq!(*attempts, 1, "plan {id} was solved {attempts} times");
    }
    assert_eq!(count(pool, "SELECT COUNT(*) FROM plan_results").await, n);
    took
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_solve_past_its_time_limit_ends_with_its_best_plan_or_a_reason() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::spawn_with(
        &dir.path().join("plans.db"),
        Invocation::Flags,
        &[("workers", "1")],
    );
    let mut rng = ChaCha8Rng::seed_from_u64(1000);
    let groups: Vec<Value> = (0..1000)
        .map(|_| {
            json!({"distance_m": rng.random_range(3000.0..19000.0),
                   "window_s": rng.random_range(7200.0..14400.0)})
        })
        .collect();
    let body = json!({
        "decisions": "per_group",
        "task_groups": groups,
        "solver": {"time_limit_s": 0.01}
    })
    .to_string();
    let id = server.accept(&body).await;
    let start = Instant::now();
    let plan = server
        .wait_for(&id, |s| s != "queued" && s != "running")
        .await;
    eprintln!(
        "1000 groups, time limit 0.01 s: {} after {:?}",
        plan["status"],
        start.elapsed()
    );
    match plan["status"].as_str().unwrap() {
        "succeeded" => {
            let solver = &plan["result"]["solver"];
            assert_eq!(solver["status"], "time_limit", "{solver}");
            assert!(solver["mip_gap"].as_f64().unwrap() > 0.0, "{solver}");
            assert_eq!(plan["result"]["schedule"].as_array().unwrap().len(), 1000);
        }
        "failed" => {
            assert_eq!(plan["error"]["code"], "no_solution_in_time_limit");
            assert!(!plan["error"]["detail"].as_str().unwrap().is_empty());
        }
        other => panic!("the plan ended {other}"),
    }
    // The worker is free again.
    let next = server.accept(&per_group_request()).await;
    assert_eq!(server.wait_final(&next).await["status"], "succeeded");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_locked_database_answers_503_and_loses_no_plan() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("plans.db");
    // One worker and the default 30 s lease: an outcome the worker dropped would show
    // as a second attempt.
    let mut server = Server::spawn_with(&db, Invocation::Flags, &[("workers", "1")]);
    let body = per_group_request();
    let mut accepted = Vec::new();
    for _ in 0..10 {
        accepted.push(server.accept(&body).await);
    }

    // Another process's writer: hold BEGIN EXCLUSIVE while the worker is mid-solve, so
    // that the write of its outcome has to wait past the busy timeout.
    let mut locker = SqliteConnectOptions::from_str(&url(&db))
        .unwrap()
        .busy_timeout(DEADLINE)
        .connect()
        .await
        .unwrap();
    let start = Instant::now();
    let solving = loop {
        sqlx::query("BEGIN EXCLUSIVE")
            .execute(&mut locker)
            .await
            .unwrap();
        let running: Option<String> =
            sqlx::query_scalar("SELECT id FROM plans WHERE status = 'running'")
                .fetch_optional(&mut locker)
                .await
                .unwrap();
        if let Some(id) = running {
            break id;
        }
        sqlx::query("COMMIT").execute(&mut locker).await.unwrap();
        assert!(start.elapsed() < DEADLINE, "no plan was ever running");
        tokio::time::sleep(Duration::from_millis(2)).await;
    };
    let queued = accepted.last().unwrap().clone();
    let locked_at = Instant::now();
    let (post, cancel) = tokio::join!(
        server.post_plan(&body),
        server
            .client
            .delete(server.url(&format!("/plans/{queued}")))
            .send(),
    );
    let waited = locked_at.elapsed();
    assert!(
        waited >= BUSY_TIMEOUT,
        "503 before the busy timeout: {waited:?}"
    );
    assert_unavailable(post, "locked", "5").await;
    assert_unavailable(cancel.unwrap(), "locked", "5").await;
    // WAL readers do not wait for the writer: reads and readiness still answer.
    let plan = server.get_plan(&solving).await;
    assert_eq!(plan["id"], solving.as_str());
    assert_eq!(server.get("/readyz").await.status(), 200);
    server.assert_alive();
    sqlx::query("COMMIT").execute(&mut locker).await.unwrap();
    let held = locked_at.elapsed();
    locker.close().await.unwrap();

    // Released: writes work again, and every plan accepted before completes, once.
    accepted.push(server.accept(&body).await);
    let pool = pool(&db).await;
    let recovered = assert_all_succeeded_once(&pool, &accepted).await;
    eprintln!(
        "lock held {held:?}: POST and DELETE answered 503 after {waited:?}; \
         {} plans succeeded once, {recovered:?} after the release",
        accepted.len()
    );
    server.assert_alive();
}

/// Fills the file system that holds `dir` with a file in it; returns the file.
fn fill(dir: &Path) -> PathBuf {
    let path = dir.join("filler");
    let mut file = std::fs::File::create(&path).unwrap();
    let chunk = vec![0u8; 4096];
    loop {
        match file.write_all(&chunk) {
            Ok(()) => {}
            Err(e) if e.raw_os_error() == Some(libc::ENOSPC) => break,
            Err(e) => panic!("filling {}: {e}", path.display()),
        }
    }
    path
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_disk_refuses_new_plans_with_503_and_loses_none() {
    let disk = Tmpfs::mount("4m");
    let db = disk.path().join("plans.db");
    let mut server = Server::spawn_with(&db, Invocation::Flags, &[("workers", "1")]);
    let body = per_group_request();
    // About a second of solving, so that plans are still queued when the disk fills.
    let mut accepted = Vec::new();
    for _ in 0..30 {
        accepted.push(server.accept(&body).await);
    }
    let filler = fill(disk.path());

    // A commit that fits in WAL pages the file already has still succeeds; keep
    // posting until the WAL needs a page the disk does not have.
    let mut after_full = 0;
    let refused = loop {
        let r = server.post_plan(&body).await;
        if r.status() == 503 {
            break r;
        }
        assert_eq!(r.status(), 202, "{}", r.text().await.unwrap());
        let plan: Value = r.json().await.unwrap();
        accepted.push(plan["id"].as_str().unwrap().to_string());
        after_full += 1;
        assert!(after_full < 5000, "the full disk never refused a plan");
    };
    assert_unavailable(refused, "full", "30").await;
    // Reads still work; the server has not crashed.
    let r = server.get(&format!("/plans/{}", accepted[0])).await;
    assert_eq!(r.status(), 200);
    server.assert_alive();
    let pool = pool(&db).await;
    assert_eq!(
        count(&pool, "SELECT COUNT(*) FROM plans").await,
        accepted.len() as i64,
        "every accepted plan is stored"
    );
    let pending = count(
        &pool,
        "SELECT COUNT(*) FROM plans WHERE status IN ('queued', 'running')",
    )
    .await;
    assert!(pending > 0, "every plan was done before the disk filled");

    // Space again: new plans are accepted and every plan completes, once.
    std::fs::remove_file(&filler).unwrap();
    accepted.push(server.accept(&body).await);
    let recovered = assert_all_succeeded_once(&pool, &accepted).await;
    eprintln!(
        "disk full: {after_full} plans accepted after the disk filled, then 503 with \
         {pending} plans pending; all {} succeeded once, {recovered:?} after the filler \
         was removed",
        accepted.len()
    );
    server.assert_alive();
    pool.close().await;
    drop(server);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_read_only_database_answers_503_and_recovers_without_a_restart() {
    let disk = Tmpfs::mount("16m");
    let db = disk.path().join("plans.db");
    let settings = [("workers", "1")];
    let mut server = Server::spawn_with(&db, Invocation::Flags, &settings);
    let body = per_group_request();
    let mut accepted = Vec::new();
    for _ in 0..30 {
        accepted.push(server.accept(&body).await);
    }
    // One connection, not a pool, and closed before the remount. `Pool::close` may
    // return while a connection it just took back is still open (sqlx #3217: the
    // connection being returned lands in the idle queue after `close` drained it),
    // and that open file made `remount,ro` fail with "mount point is busy" about one
    // run in five. `SqliteConnection::close` returns only once its worker thread has
    // closed the database.
    let mut before = SqliteConnectOptions::from_str(&url(&db))
        .unwrap()
        .connect()
        .await
        .unwrap();
    let start = Instant::now();
    loop {
        let succeeded: i64 =
            sqlx::query_scalar("SELECT COUNT(*) FROM plans WHERE status = 'succeeded'")
                .fetch_one(&mut before)
                .await
                .unwrap();
        if succeeded >= 2 {
            break;
        }
        assert!(start.elapsed() < DEADLINE, "{succeeded} plans succeeded");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    before.close().await.unwrap();
    // The kernel refuses `remount,ro` while a file on the file system is open for
    // writing, so the server stops first (as an operator would); SIGTERM lets the
    // running solve finish and leaves the queued plans in the file.
    server.terminate().await;
    for suffix in ["-wal", "-shm"] {
        let file = disk.path().join(format!("plans.db{suffix}"));
        assert!(
            file.exists(),
            "{} is gone: SQLite cannot open a WAL database on a read-only file system \
             without it",
            file.display()
        );
    }
    disk.remount("ro");

    let mut server = Server::spawn_with(&db, Invocation::Flags, &settings);
    let refused = assert_unavailable(server.post_plan(&body).await, "read-only", "30").await;
    let pending = &accepted[accepted.len() - 1];
    let cancel = server
        .client
        .delete(server.url(&format!("/plans/{pending}")))
        .send()
        .await
        .unwrap();
    assert_unavailable(cancel, "read-only", "30").await;
    // Everything accepted is there to read, with the results of the plans solved.
    let mut solved = 0;
    for id in &accepted {
        let plan = server.get_plan(id).await;
        match plan["status"].as_str().unwrap() {
            "succeeded" => {
                assert_eq!(plan["result"]["schedule"].as_array().unwrap().len(), 5);
                solved += 1;
            }
            "queued" => {}
            other => panic!("plan {id} is {other}"),
        }
    }
    assert!(solved >= 2, "{solved} plans solved before the stop");
    assert!(
        solved < accepted.len(),
        "no plan was left queued at the stop"
    );
    let listed: Value = server.get("/plans?limit=500").await.json().await.unwrap();
    assert_eq!(listed["plans"].as_array().unwrap().len(), accepted.len());
    assert_eq!(server.get("/healthz").await.status(), 200);
    assert_eq!(server.get("/readyz").await.status(), 200);
    server.assert_alive();

    // Writable again, the same server takes new plans and solves the old ones.
    disk.remount("rw");
    let remounted = Instant::now();
    let mut refusals = 0;
    let id = loop {
        let r = server.post_plan(&body).await;
        if r.status() == 202 {
            let plan: Value = r.json().await.unwrap();
            break plan["id"].as_str().unwrap().to_string();
        }
        assert_unavailable(r, "read-only", "30").await;
        refusals += 1;
        assert!(
            refusals < 3,
            "still read-only after the remount: {refusals} POSTs refused"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    let first_accepted = remounted.elapsed();
    accepted.push(id);
    let pool = pool(&db).await;
    let recovered = assert_all_succeeded_once(&pool, &accepted).await;
    server.assert_alive();
    eprintln!(
        "read-only: {solved} of {} plans solved before the stop; POST and DELETE 503 \
         ({}), reads 200; after remount,rw: {refusals} POSTs refused, first 202 after \
         {first_accepted:?}, all {} succeeded once {recovered:?} later",
        accepted.len() - 1,
        refused["detail"],
        accepted.len(),
    );
    pool.close().await;
    drop(server);
}
