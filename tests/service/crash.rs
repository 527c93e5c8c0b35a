//! Crash safety of the queue (issue 3, "must show" 4; issue 5, item 3): the real binary
//! is SIGKILLed while it solves, five times in a row, each time restarted on the same
//! SQLite file with new plans, and every accepted plan ends `succeeded` exactly once.
//! Also: SIGTERM shuts down cleanly and leaves queued jobs.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use crate::common::{count, per_group_request, wait_count, Invocation, Server, DEADLINE};

/// SIGKILLs in a row, each on a server started over the file the previous one left.
const ROUNDS: usize = 5;
/// Plans each round keeps queued ahead of its worker, topping up as it solves.
const QUEUE_AHEAD: i64 = 10;

/// id, status, finished_at, attempts, lease_owner of every plan.
type Row = (String, String, Option<String>, i64, Option<String>);

async fn rows(pool: &sqlx::SqlitePool) -> Vec<Row> {
    sqlx::query_as(
        "SELECT p.id, p.status, p.finished_at, j.attempts, j.lease_owner \
         FROM plans p JOIN jobs j ON j.subject_id = p.id ORDER BY p.id",
    )
    .fetch_all(pool)
    .await
    .unwrap()
}

/// Lease owners are `{pid}-{uuid}-w{n}`: was the row's lease taken by process `pid`?
fn leased_by(row: &Row, pid: u32) -> bool {
    row.4
        .as_deref()
        .is_some_and(|o| o.starts_with(&format!("{pid}-")))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkill_five_times_in_a_row_loses_no_plan_and_solves_none_twice() {
    let _heavy = crate::common::heavy().await;
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("plans.db");
    let body = per_group_request();
    let mut pool = None;
    let mut ids = Vec::new();
    // Plans seen succeeded at a kill, as they were then; and kills that hit each plan mid-solve.
    let mut done: BTreeMap<String, Row> = BTreeMap::new();
    let mut interrupted: BTreeMap<String, i64> = BTreeMap::new();
    // A solve can end between the look at the table and the kill; such a round still
    // kills, but hits no solve, so rounds go on until ROUNDS kills have hit one.
    let mut round = 0;
    while interrupted.len() < ROUNDS {
        round += 1;
        assert!(
            round <= 3 * ROUNDS,
            "{round} kills, only {} hit a solve",
            interrupted.len()
        );
        let mut server = Server::spawn(&db, 1, Invocation::Flags);
        let pid = server.child.id();
        let pool = match &pool {
            Some(p) => p,
            None => pool.insert(
                sqlx::SqlitePool::connect(&format!("sqlite://{}", db.display()))
                    .await
                    .unwrap(),
            ),
        };
        // New plans every round, and the kill mid-solve: once this server has finished
        // two plans, is solving a plan for the first time, and the lease the previous
        // kill left has expired and been requeued (so that no plan is hit twice).
        let start = Instant::now();
        let mut accepted = 0;
        loop {
            let now = rows(pool).await;
            let queued = now.iter().filter(|r| r.1 == "queued").count() as i64;
            for _ in queued..QUEUE_AHEAD {
                ids.push(server.accept(&body).await);
                accepted += 1;
            }
            let running: Vec<_> = now.iter().filter(|r| r.1 == "running").collect();
            let finished_here = now
                .iter()
                .filter(|r| r.1 == "succeeded" && !done.contains_key(&r.0))
                .count();
            if finished_here >= 2
                && running.len() == 1
                && leased_by(running[0], pid)
                && running[0].3 == 1
            {
                break;
            }
            assert!(
                start.elapsed() < DEADLINE,
                "round {round}: no plan to kill the server in"
            );
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        server.kill();

        let at_kill = rows(pool).await;
        assert_eq!(
            at_kill.len(),
            ids.len(),
            "round {round}: every accepted plan is stored"
        );
        let (mut queued, mut running) = (0, 0);
        for row in &at_kill {
            match row.1.as_str() {
                "succeeded" => {
                    let before = done.entry(row.0.clone()).or_insert_with(|| row.clone());
                    assert_eq!(before, row, "a plan done before a kill was touched again");
                }
                "running" if leased_by(row, pid) => {
                    *interrupted.entry(row.0.clone()).or_default() += 1;
                    running += 1;
                }
                "queued" => queued += 1,
                other => panic!("round {round}: plan {} is {other}", row.0),
            }
        }
        assert!(
            queued > 0,
            "round {round}: the kill came before the queue was drained"
        );
        eprintln!(
            "round {round}: {accepted} plans accepted; at SIGKILL {} succeeded, {running} running, \
             {queued} queued, after {:?}",
            done.len(),
            start.elapsed()
        );
    }
    let pool = pool.unwrap();

    // Restart on the same file: the expired lease goes back to the queue and all finish.
    let server = Server::spawn(&db, 2, Invocation::Flags);
    let total = ids.len() as i64;
    let recovered = wait_count(
        &pool,
        "SELECT COUNT(*) FROM plans WHERE status = 'succeeded'",
        total,
    )
    .await;
    eprintln!("all {total} succeeded {recovered:?} after the last restart");

    let after = rows(&pool).await;
    let after_ids: Vec<_> = after.iter().map(|p| p.0.clone()).collect();
    let mut sorted_ids = ids.clone();
    sorted_ids.sort();
    assert_eq!(after_ids, sorted_ids, "no plan lost, none added");
    // One result per plan, and the plans done before a kill were not solved again.
    assert_eq!(
        count(&pool, "SELECT COUNT(*) FROM plan_results").await,
        total
    );
    assert_eq!(
        count(&pool, "SELECT COUNT(*) FROM estimates").await,
        2 * total
    );
    assert_eq!(
        count(&pool, "SELECT COUNT(*) FROM schedule_entries").await,
        10 * total
    );
    for row in &after {
        if let Some(before) = done.get(&row.0) {
            assert_eq!(before, row, "a plan done before a kill was touched again");
        }
        let expected = 1 + interrupted.get(&row.0).copied().unwrap_or(0);
        assert_eq!(row.3, expected, "attempts of {}", row.0);
    }
    // Through the API too.
    for id in ids.iter().step_by(17) {
        let plan = server.get_plan(id).await;
        assert_eq!(plan["status"], "succeeded");
        assert_eq!(plan["result"]["schedule"].as_array().unwrap().len(), 5);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bare_binary_with_env_config_shuts_down_on_sigterm_and_keeps_queued_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("plans.db");
    let body = per_group_request();
    let mut server = Server::spawn(&db, 1, Invocation::BareWithEnv);
    for _ in 0..60 {
        server.accept(&body).await;
    }
    server.terminate().await;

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
