//! Several replicas of the real binary on one PostgreSQL database (docs/deploy.md):
//! a replica killed mid-solve, an Idempotency-Key raced across replicas, the queue
//! capacity raced across replicas, and the database server restarted mid-run. Every
//! server, PostgreSQL included, runs on 127.0.0.1 and is started by the test.

use std::time::{Duration, Instant};

use crate::common::postgres::{self, PgServer};
use crate::common::{
    count, long_per_group_request, per_group_request, wait_count, wait_count_at_least, Client, Db,
    Invocation, Server, DEADLINE, PAPER_5,
};
use serde_json::Value;

/// One worker per replica, and a lease short enough for a quick recovery but long
/// enough that a live replica under load keeps its leases.
const SETTINGS: [(&str, &str); 2] = [("workers", "1"), ("lease-s", "5")];

fn replica(url: &str) -> Server {
    Server::spawn_on(url, Invocation::Flags, &SETTINGS)
}

/// Sum of the "solving" lines the replicas logged: one per solve that started.
fn solves(replicas: &[&Server]) -> usize {
    replicas.iter().map(|r| r.logged("solving")).sum()
}

async fn post_keyed(client: &Client, body: &str, key: &str) -> reqwest::Response {
    client
        .client
        .post(client.url("/plans"))
        .header("content-type", "application/json")
        .header("idempotency-key", key)
        .body(body.to_string())
        .send()
        .await
        .expect("POST /plans")
}

/// 3 replicas take 300 plans round-robin; the one solving a long plan is SIGKILLed
/// and started again. Every plan ends succeeded with one result, and the solves the
/// replicas logged are the attempts the store counted: the 300 plans once each, and
/// the long plan twice (the killed attempt and the one after its lease expired).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replica_killed_mid_solve_loses_nothing_and_solves_nothing_twice() {
    let _heavy = crate::common::heavy().await;
    let url = postgres::fresh_database().await;
    let db = Db::connect(&url).await;
    // The long plan is claimed by replica 0 alone: the others do not run yet.
    let mut first = replica(&url);
    let long = first.accept(&long_per_group_request(8.0)).await;
    first.wait_for(&long, |s| s == "running").await;
    let others = [replica(&url), replica(&url)];

    let body = per_group_request();
    let mut accepted = vec![long.clone()];
    for i in 0..300 {
        let target = match i % 3 {
            0 => &first.http,
            k => &others[k - 1].http,
        };
        accepted.push(target.accept(&body).await);
    }
    // Some of the others' plans have succeeded while replica 0 still holds the long one:
    // 10 of them, about 2.5 s of two workers (a per-group paper-5 solve takes 0.2–0.5 s,
    // and the long plan holds its worker for 8 s).
    wait_count_at_least(
        &db,
        "SELECT COUNT(*) FROM plans WHERE status = 'succeeded'",
        10,
    )
    .await;
    let pid = first.child.id();
    let held = count(
        &db,
        &format!(
            "SELECT COUNT(*) FROM jobs WHERE state = 'running' AND subject_id = '{long}' \
             AND lease_owner LIKE '{pid}-%'"
        ),
    )
    .await;
    assert_eq!(held, 1, "replica 0 is still solving the long plan");
    first.kill();
    let killed_at = Instant::now();
    let killed_solves = first.logged("solving");
    let restarted = replica(&url);

    wait_count(
        &db,
        "SELECT COUNT(*) FROM plans WHERE status = 'succeeded'",
        301,
    )
    .await;
    for id in &accepted {
        assert_eq!(restarted.get_plan(id).await["status"], "succeeded", "{id}");
    }
    assert_eq!(count(&db, "SELECT COUNT(*) FROM plans").await, 301);
    assert_eq!(count(&db, "SELECT COUNT(*) FROM plan_results").await, 301);
    assert_eq!(count(&db, "SELECT COUNT(*) FROM estimates").await, 602);
    let long_attempts = count(
        &db,
        &format!("SELECT attempts FROM jobs WHERE subject_id = '{long}'"),
    )
    .await;
    assert_eq!(long_attempts, 2, "the killed attempt and the one after it");
    let attempts = count(&db, "SELECT SUM(attempts)::BIGINT FROM jobs").await;
    assert_eq!(attempts, 302, "every other plan was solved once");
    let logged = killed_solves + solves(&[&others[0], &others[1], &restarted]);
    assert_eq!(
        logged as i64, attempts,
        "each solve is an attempt the store counted"
    );
    println!(
        "replica 0 killed holding the long plan; all 301 plans succeeded {:.1?} after the \
         kill; {attempts} attempts, {logged} solves logged ({killed_solves} by the killed \
         replica)",
        killed_at.elapsed()
    );
}

/// The same Idempotency-Key sent to two replicas at the same moment, 20 times with
/// 20 keys: each pair gets one plan, the same one from both. The replicas have a pool
/// of one connection each, which the notification listener does not take.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_key_sent_to_two_replicas_at_once_makes_one_plan() {
    let url = postgres::fresh_database().await;
    let db = Db::connect(&url).await;
    let settings = [("workers", "1"), ("lease-s", "5"), ("max-connections", "1")];
    let (a, b) = (
        Server::spawn_on(&url, Invocation::Flags, &settings),
        Server::spawn_on(&url, Invocation::Flags, &settings),
    );
    for i in 0..20 {
        let key = format!("race-{i}");
        let (ra, rb) = tokio::join!(
            post_keyed(&a.http, PAPER_5, &key),
            post_keyed(&b.http, PAPER_5, &key)
        );
        assert_eq!(
            (ra.status().as_u16(), rb.status().as_u16()),
            (202, 202),
            "key {key}"
        );
        let (pa, pb): (Value, Value) = (ra.json().await.unwrap(), rb.json().await.unwrap());
        assert_eq!(pa["id"], pb["id"], "key {key}: one plan");
    }
    assert_eq!(count(&db, "SELECT COUNT(*) FROM plans").await, 20);
    for i in 0..20 {
        let key = format!("race-{i}");
        let id = post_keyed(&a.http, PAPER_5, &key)
            .await
            .json::<Value>()
            .await
            .unwrap()["id"]
            .as_str()
            .unwrap()
            .to_string();
        assert_eq!(b.wait_final(&id).await["status"], "succeeded");
    }
}

/// Two replicas, each with its one worker held by a long solve and a queue capacity
/// of 5: 20 concurrent POSTs, 10 to each, accept exactly 5 and answer the other 15
/// with 503 and Retry-After.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn queue_capacity_holds_across_replicas() {
    let url = postgres::fresh_database().await;
    let db = Db::connect(&url).await;
    let settings = [("workers", "1"), ("lease-s", "5"), ("queue-capacity", "5")];
    let replicas = [
        Server::spawn_on(&url, Invocation::Flags, &settings),
        Server::spawn_on(&url, Invocation::Flags, &settings),
    ];
    let long = long_per_group_request(60.0);
    for r in &replicas {
        r.accept(&long).await;
    }
    wait_count(
        &db,
        "SELECT COUNT(*) FROM plans WHERE status = 'running'",
        2,
    )
    .await;

    let racers: Vec<_> = (0..20)
        .map(|i| {
            let client = Client::new(replicas[i % 2].http.base.clone());
            tokio::spawn(async move { client.post_plan(PAPER_5).await })
        })
        .collect();
    let mut statuses = Vec::new();
    for racer in racers {
        let r = racer.await.unwrap();
        if r.status() == 503 {
            assert!(r.headers().contains_key("retry-after"));
        }
        statuses.push(r.status().as_u16());
    }
    let accepted = statuses.iter().filter(|s| **s == 202).count();
    let refused = statuses.iter().filter(|s| **s == 503).count();
    assert_eq!((accepted, refused), (5, 15), "{statuses:?}");
    assert_eq!(
        count(&db, "SELECT COUNT(*) FROM jobs WHERE state = 'queued'").await,
        5
    );
}

/// The PostgreSQL server stops (a clean, fast shutdown, as a restart or failover does)
/// while two replicas work through 60 plans. Meanwhile requests answer 503 with
/// Retry-After and `/readyz` says so; once the server is back, the same replica
/// processes serve again without a restart, and every accepted plan ends succeeded
/// with one result.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_database_restart_mid_run_loses_nothing() {
    let server = PgServer::start(&[]);
    let url = server.fresh_database().await;
    let db = Db::connect(&url).await;
    let mut replicas = [replica(&url), replica(&url)];
    let body = per_group_request();
    let mut accepted = Vec::new();
    for i in 0..60 {
        accepted.push(replicas[i % 2].accept(&body).await);
    }
    wait_count_at_least(
        &db,
        "SELECT COUNT(*) FROM plans WHERE status = 'succeeded'",
        10,
    )
    .await;
    drop(db);

    server.stop("fast");
    let down = Instant::now();
    for r in &replicas {
        let post = r.post_plan(&body).await;
        assert_eq!(post.status(), 503);
        let retry: u64 = post.headers()["retry-after"]
            .to_str()
            .unwrap()
            .parse()
            .unwrap();
        assert!(retry >= 1, "Retry-After {retry}");
        let problem: Value = post.json().await.unwrap();
        assert_eq!(problem["title"], "Database unavailable");
        assert_eq!(r.get("/readyz").await.status(), 503);
    }
    tokio::time::sleep(Duration::from_secs(2)).await;
    server.restart();
    let outage = down.elapsed();

    let back = Instant::now();
    for r in &mut replicas {
        loop {
            if r.get("/readyz").await.status() == 200 {
                break;
            }
            assert!(back.elapsed() < DEADLINE, "/readyz stays 503");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        r.assert_alive();
    }
    let ready_after = back.elapsed();
    accepted.push(replicas[0].accept(&body).await);
    let db = Db::connect(&url).await;
    wait_count(
        &db,
        "SELECT COUNT(*) FROM plans WHERE status = 'succeeded'",
        61,
    )
    .await;
    let all_done = back.elapsed();
    for id in &accepted {
        assert_eq!(
            replicas[1].get_plan(id).await["status"],
            "succeeded",
            "{id}"
        );
    }
    assert_eq!(count(&db, "SELECT COUNT(*) FROM plans").await, 61);
    assert_eq!(count(&db, "SELECT COUNT(*) FROM plan_results").await, 61);
    println!(
        "database down {outage:.1?}; both replicas ready {ready_after:.1?} after the \
         restart; all 61 plans succeeded {all_done:.1?} after it"
    );
}

/// The `amr_planner_notifications_total` count of a replica for `channel`.
async fn notifications(replica: &Server, channel: &str) -> u64 {
    let text = replica.get("/metrics").await.text().await.unwrap();
    let prefix = format!("amr_planner_notifications_total{{channel=\"{channel}\"}} ");
    text.lines()
        .find_map(|l| l.strip_prefix(&prefix))
        .map_or(0, |n| n.trim().parse().unwrap())
}

/// A `Prefer: wait` on one replica ends when another replica cancels the plan: the
/// cancel's notification reaches the waiting replica, which counts it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_waiter_on_one_replica_hears_of_a_cancel_on_another() {
    let url = postgres::fresh_database().await;
    let db = Db::connect(&url).await;
    let (a, b) = (replica(&url), replica(&url));
    let id = a.accept(&long_per_group_request(60.0)).await;
    a.wait_for(&id, |s| s == "running").await;
    let before = notifications(&b, "finished").await;

    let waiter = {
        let client = Client::new(b.http.base.clone());
        let id = id.clone();
        tokio::spawn(async move {
            client
                .client
                .get(client.url(&format!("/plans/{id}")))
                .header("prefer", "wait=25")
                .send()
                .await
                .unwrap()
        })
    };
    // The waiter is waiting once the plan is still running and B has it open; the
    // cancel goes to A.
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(
        a.post_empty(&format!("/plans/{id}/cancel")).await.status(),
        200
    );
    let answer: Value = waiter.await.unwrap().json().await.unwrap();
    assert_eq!(answer["status"], "cancelled");
    assert!(
        notifications(&b, "finished").await > before,
        "replica B was notified of the cancel"
    );
    assert_eq!(
        count(&db, "SELECT COUNT(*) FROM plans WHERE status = 'cancelled'").await,
        1
    );
}
