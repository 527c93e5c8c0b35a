//! The store's queue semantics, step by step without a server: claims, the lease
//! fence that keeps a requeued job to one result, and the attempt limit.

use std::sync::atomic::AtomicUsize;
use std::sync::Arc;
use std::time::Duration;

use crate::common::{count, Backend, Db, TestDb};
use amr_planner::model::{self, PlanRequest};
use amr_planner::service::{plan_engine, resources};
use amr_planner::store::{Enqueued, ListQuery, NewPlan, Outcome, PlanStatus, Plans, Store};
use amr_planner::worker::{self, Step, WorkerContext, MAX_ATTEMPTS};
use tokio::sync::Notify;

const PAPER_5: &str = include_str!("../../examples/paper-5.json");
/// Long enough for any claim in these tests.
const LONG: Duration = Duration::from_secs(600);
/// Expires before the next statement.
const EXPIRED: Duration = Duration::ZERO;

fn request() -> PlanRequest {
    model::parse_request(PAPER_5.as_bytes())
        .unwrap()
        .normalized()
        .unwrap()
}

async fn store(backend: Backend) -> (Store, TestDb) {
    let db = TestDb::new(backend).await;
    let store = Store::connect(&db.url).await.unwrap();
    (store.with_kinds(resources(plan_engine()).kinds()), db)
}

async fn enqueue(store: &Store) -> String {
    let plan = NewPlan {
        request: request(),
        idempotency_key: None,
        body_sha256: "0".repeat(64),
    };
    match store.enqueue(plan, 100).await.unwrap() {
        Enqueued::Created(record) => record.summary.id,
        other => panic!("expected a new plan, got {other:?}"),
    }
}

/// Waits until a lease given with [`EXPIRED`] is in the past on the millisecond clock.
async fn let_leases_expire() {
    tokio::time::sleep(Duration::from_millis(5)).await;
}

async fn a_requeued_job_keeps_one_result(backend: Backend) {
    let (store, _dir) = store(backend).await;
    let id = enqueue(&store).await;

    let first = store.claim("worker-a", EXPIRED).await.unwrap().unwrap();
    assert_eq!((first.subject_id.as_str(), first.attempt), (id.as_str(), 1));
    assert!(
        store.claim("worker-b", LONG).await.unwrap().is_none(),
        "one claim per job"
    );

    // worker-a goes silent; its lease expires and the job is queued again.
    let_leases_expire().await;
    let recovered = store.requeue_expired(MAX_ATTEMPTS).await.unwrap();
    assert_eq!((recovered.requeued, recovered.failed), (1, 0));
    assert_eq!(
        store
            .get::<Plans>(&id)
            .await
            .unwrap()
            .unwrap()
            .summary
            .status,
        PlanStatus::Queued
    );
    let second = store.claim("worker-b", LONG).await.unwrap().unwrap();
    assert_eq!(second.attempt, 2);

    // Both solve; only the lease holder's result is written.
    assert_eq!(second.job_id, first.job_id, "the same job, claimed again");
    let result = model::solve(first.request_of::<Plans>().unwrap()).unwrap();
    let outcome = || Outcome::succeeded::<Plans>(result.clone());
    assert!(!store
        .heartbeat(&first.job_id, "worker-a", LONG)
        .await
        .unwrap());
    assert!(!store
        .finish(&first.job_id, "worker-a", &outcome())
        .await
        .unwrap());
    assert!(store
        .finish(&second.job_id, "worker-b", &outcome())
        .await
        .unwrap());
    assert!(!store
        .finish(&second.job_id, "worker-b", &outcome())
        .await
        .unwrap());

    let plan = store.get::<Plans>(&id).await.unwrap().unwrap();
    assert_eq!(plan.summary.status, PlanStatus::Succeeded);
    assert_eq!(plan.attempts, 2);
    assert_eq!(
        plan.result.as_ref(),
        Some(&result),
        "rows read back to the same result"
    );
}

async fn a_job_whose_worker_dies_three_times_fails(backend: Backend) {
    let (store, _dir) = store(backend).await;
    let id = enqueue(&store).await;
    for attempt in 1..=MAX_ATTEMPTS {
        let job = store.claim("dying", EXPIRED).await.unwrap().unwrap();
        assert_eq!(job.attempt, attempt);
        let_leases_expire().await;
        let recovered = store.requeue_expired(MAX_ATTEMPTS).await.unwrap();
        let expected = if attempt < MAX_ATTEMPTS {
            (1, 0)
        } else {
            (0, 1)
        };
        assert_eq!((recovered.requeued, recovered.failed), expected);
    }
    let plan = store.get::<Plans>(&id).await.unwrap().unwrap();
    assert_eq!(plan.summary.status, PlanStatus::Failed);
    let error = plan.error.unwrap();
    assert_eq!(error.code, model::SolveErrorCode::SolverError);
    assert!(error.detail.contains("interrupted"), "{}", error.detail);
    assert!(store.claim("late", LONG).await.unwrap().is_none());
}

async fn run_once_drains_the_queue_in_order(backend: Backend) {
    let (store, _dir) = store(backend).await;
    let ids = [enqueue(&store).await, enqueue(&store).await];
    let ctx = WorkerContext {
        store: store.clone(),
        wake: Arc::new(Notify::new()),
        lease: LONG,
        instance: "test".into(),
        alive: Arc::new(AtomicUsize::new(0)),
        progress: Arc::default(),
        finished: tokio::sync::broadcast::channel(16).0,
    };
    for id in &ids {
        let step = worker::run_once(&ctx, "test-w0").await.unwrap();
        assert_eq!(
            step,
            Step::Completed {
                subject_id: id.clone()
            }
        );
    }
    assert_eq!(
        worker::run_once(&ctx, "test-w0").await.unwrap(),
        Step::EmptyQueue
    );
    for id in &ids {
        let plan = store.get::<Plans>(id).await.unwrap().unwrap();
        assert_eq!(plan.summary.status, PlanStatus::Succeeded);
        assert_eq!(plan.attempts, 1);
        assert_eq!(
            plan.request,
            request(),
            "the stored request reads back bit for bit"
        );
    }
}

/// The list with figures reads each plan's result figures, the same as the whole
/// result says, and none for a plan that has no result; and pages like the list.
async fn the_list_with_figures_matches_each_result(backend: Backend) {
    let (store, _dir) = store(backend).await;
    let solved = enqueue(&store).await;
    let job = store.claim("w", LONG).await.unwrap().unwrap();
    let result = model::solve(job.request_of::<Plans>().unwrap()).unwrap();
    let outcome = Outcome::succeeded::<Plans>(result.clone());
    assert!(store.finish(&job.job_id, "w", &outcome).await.unwrap());
    let queued = enqueue(&store).await;
    let query = ListQuery {
        status: None,
        limit: 1,
        before_id: None,
    };
    let first = store.list_figures(&query).await.unwrap();
    assert_eq!(first.plans.len(), 1);
    let newest = &first.plans[0];
    assert_eq!(newest.summary.id, queued);
    assert!(!newest.solved);
    assert_eq!(
        (
            newest.target_soc,
            newest.fade_saving_pct,
            newest.life_gain_days
        ),
        (None, None, None)
    );
    assert_eq!(first.next_before_id.as_deref(), Some(queued.as_str()));
    let second = store
        .list_figures(&ListQuery {
            before_id: first.next_before_id.clone(),
            ..query
        })
        .await
        .unwrap();
    assert_eq!(second.next_before_id, None);
    let older = &second.plans[0];
    assert_eq!(older.summary.id, solved);
    assert_eq!(older.summary.status, PlanStatus::Succeeded);
    assert!(older.solved);
    assert_eq!(older.request, request());
    assert_eq!(older.target_soc, result.decisions.target_soc);
    assert_eq!(older.fade_saving_pct, Some(result.savings.fade_pct));
    assert_eq!(older.life_gain_days, Some(result.savings.life_days));
}

async fn a_plan_of_2500_groups_reads_back_whole(backend: Backend) {
    let (store, _dir) = store(backend).await;
    let groups: Vec<_> = (0..2500)
        .map(|i| serde_json::json!({"distance_m": 4000 + 10 * (i % 7), "window_s": 7200}))
        .collect();
    let body = serde_json::json!({ "task_groups": groups }).to_string();
    let request = model::parse_request(body.as_bytes())
        .unwrap()
        .normalized()
        .unwrap();
    let plan = NewPlan {
        request: request.clone(),
        idempotency_key: None,
        body_sha256: "1".repeat(64),
    };
    let Enqueued::Created(record) = store.enqueue(plan, 100).await.unwrap() else {
        panic!("expected a new plan");
    };
    let job = store.claim("w", LONG).await.unwrap().unwrap();
    assert_eq!(job.subject_id, record.summary.id);
    let result = model::solve(job.request_of::<Plans>().unwrap()).unwrap();
    let outcome = Outcome::succeeded::<Plans>(result.clone());
    assert!(store.finish(&job.job_id, "w", &outcome).await.unwrap());
    let stored = store
        .get::<Plans>(&record.summary.id)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(stored.request, request);
    assert_eq!(stored.result.as_ref(), Some(&result));
    assert_eq!(result.schedule.len(), 2500);
}

/// File size of a SQLite database with its WAL, in bytes.
fn db_bytes(dir: &std::path::Path) -> u64 {
    ["plans.db", "plans.db-wal"]
        .iter()
        .filter_map(|f| std::fs::metadata(dir.join(f)).ok())
        .map(|m| m.len())
        .sum()
}

/// The retention sweep deletes finished plans past the retention in batches, leaves
/// the others alone, and the file gives the space back (incremental vacuum). Prints
/// the sizes for docs/service.md ("Retention").
async fn a_sweep_of_10000_plans_gives_the_space_back(backend: Backend) {
    let _heavy = crate::common::heavy().await;
    let (store, dir) = store(backend).await;
    let result = model::solve(&request()).unwrap();
    let n = 10_000;
    for _ in 0..n {
        let id = enqueue(&store).await;
        let job = store.claim("w", LONG).await.unwrap().unwrap();
        assert_eq!(job.subject_id, id);
        let outcome = Outcome::succeeded::<Plans>(result.clone());
        assert!(store.finish(&job.job_id, "w", &outcome).await.unwrap());
    }
    let kept = enqueue(&store).await;
    let db = Db::connect(&dir.url).await;
    // Checkpoint the WAL so that the file holds the data before it is measured.
    let checkpoint = "PRAGMA wal_checkpoint(TRUNCATE)";
    let sqlite_bytes = async || match &db {
        Db::Sqlite(pool) => {
            sqlx::query(checkpoint).execute(pool).await.unwrap();
            Some(db_bytes(dir.dir.path()))
        }
        Db::Postgres(_) => None,
    };
    let before = sqlite_bytes().await;

    let (finished, _) = tokio::sync::broadcast::channel(16);
    let retain = Duration::from_millis(1);
    tokio::time::sleep(Duration::from_millis(5)).await;
    let swept = amr_planner::retention::sweep_once(&store, retain, &finished)
        .await
        .unwrap();
    assert_eq!(swept, n);
    let after = sqlite_bytes().await;
    assert_eq!(
        store
            .get::<Plans>(&kept)
            .await
            .unwrap()
            .unwrap()
            .summary
            .status,
        PlanStatus::Queued
    );
    for table in ["plan_results", "schedule_entries", "estimates"] {
        let rows = count(&db, &format!("SELECT COUNT(*) FROM {table}")).await;
        assert_eq!(rows, 0, "{table}");
    }
    assert_eq!(count(&db, "SELECT COUNT(*) FROM plans").await, 1);
    // What is left is one queued plan: a SQLite file shrinks to a small part of its
    // size (PostgreSQL's autovacuum keeps the space for reuse: docs/deploy.md).
    if let (Some(before), Some(after)) = (before, after) {
        println!("sweep of {n} plans: {before} bytes before, {after} after");
        assert!(after * 10 < before, "{before} bytes before, {after} after");
    }
}

on_both_backends! {
    #[tokio::test]
    a_requeued_job_keeps_one_result,
    #[tokio::test]
    a_job_whose_worker_dies_three_times_fails,
    #[tokio::test]
    run_once_drains_the_queue_in_order,
    #[tokio::test]
    the_list_with_figures_matches_each_result,
    #[tokio::test]
    a_plan_of_2500_groups_reads_back_whole,
    #[tokio::test]
    a_sweep_of_10000_plans_gives_the_space_back,
}
