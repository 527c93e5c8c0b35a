//! A second kind of job on the one queue, end to end on both backends: a stub kind
//! ("echo", which upper-cases its words) lives in this file only, keeps its subjects
//! in a table of its own, and is queued, claimed, solved, requeued after a lost lease
//! and finished by the same queue and workers as plans, next to a plan. Adding it
//! took no line of the queue's code (`src/store/queue.rs`, `src/worker.rs`).

use std::sync::atomic::AtomicUsize;
use std::sync::Arc;
use std::time::Duration;

use chrono::{DateTime, Utc};

use crate::common::{count, Backend, Db, TestDb};
use amr_planner::model::budget::Observer;
use amr_planner::model::{self, SolveError, SolveErrorCode};
use amr_planner::store::{
    Arg, Enqueued, JobKind, NewPlan, Payload, PlanStatus, StepFuture, Store, StoredRow, Tx,
};
use amr_planner::worker::{self, Step, WorkerContext};
use tokio::sync::Notify;

const PAPER_5: &str = include_str!("../../examples/paper-5.json");

/// The stub kind's request: words to upper-case.
struct Words(Vec<String>);

/// The stub kind's result.
struct Shout(String);

/// The stub kind. Its subjects are rows of `echoes`, which it creates when it stores
/// its first one.
struct Echo;

impl JobKind for Echo {
    fn name(&self) -> &'static str {
        "echo"
    }

    fn link(&self, subject_id: &str) -> String {
        format!("/echoes/{subject_id}")
    }

    fn stored<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        request: &'a Payload,
    ) -> StepFuture<'a, bool> {
        Box::pin(async move {
            let words = request.downcast_ref::<Words>().expect("echo's own request");
            tx.execute(
                "CREATE TABLE IF NOT EXISTS echoes (id TEXT PRIMARY KEY, status TEXT NOT NULL, \
                 words TEXT NOT NULL, shout TEXT, error TEXT)",
                &[],
            )
            .await?;
            let joined = words.0.join(" ");
            tx.execute(
                "INSERT INTO echoes (id, status, words) VALUES (?, 'queued', ?)",
                &[Arg::from(subject_id), Arg::from(joined.as_str())],
            )
            .await?;
            Ok(true)
        })
    }

    fn claimed<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        _now: DateTime<Utc>,
    ) -> StepFuture<'a, Payload> {
        Box::pin(async move {
            let row = tx
                .fetch_one(
                    "UPDATE echoes SET status = 'running' WHERE id = ? RETURNING words",
                    &[Arg::from(subject_id)],
                )
                .await?;
            let words = row.text("words")?;
            let words: Vec<String> = words.split_whitespace().map(str::to_string).collect();
            Ok(Box::new(Words(words)) as Payload)
        })
    }

    fn solve(&self, request: &Payload, _observer: Observer<'_>) -> Result<Payload, SolveError> {
        let words = request.downcast_ref::<Words>().expect("echo's own request");
        if words.0.is_empty() {
            return Err(SolveError {
                code: SolveErrorCode::Infeasible,
                detail: "nothing to echo".into(),
            });
        }
        Ok(Box::new(Shout(words.0.join(" ").to_uppercase())))
    }

    fn requeued<'a>(&'a self, tx: &'a mut Tx, subject_id: &'a str) -> StepFuture<'a> {
        Box::pin(async move {
            tx.execute(
                "UPDATE echoes SET status = 'queued' WHERE id = ?",
                &[Arg::from(subject_id)],
            )
            .await
            .map(drop)
        })
    }

    fn succeeded<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        result: &'a Payload,
        _now: DateTime<Utc>,
    ) -> StepFuture<'a> {
        Box::pin(async move {
            let shout = result.downcast_ref::<Shout>().expect("echo's own result");
            tx.execute(
                "UPDATE echoes SET status = 'succeeded', shout = ? WHERE id = ?",
                &[Arg::from(shout.0.as_str()), Arg::from(subject_id)],
            )
            .await
            .map(drop)
        })
    }

    fn failed<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        err: &'a SolveError,
        _now: DateTime<Utc>,
    ) -> StepFuture<'a> {
        Box::pin(async move {
            tx.execute(
                "UPDATE echoes SET status = 'failed', error = ? WHERE id = ?",
                &[Arg::from(err.detail.as_str()), Arg::from(subject_id)],
            )
            .await
            .map(drop)
        })
    }

    fn cancelled<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        _now: DateTime<Utc>,
    ) -> StepFuture<'a> {
        Box::pin(async move {
            tx.execute(
                "UPDATE echoes SET status = 'cancelled' WHERE id = ?",
                &[Arg::from(subject_id)],
            )
            .await
            .map(drop)
        })
    }
}

/// One text column of one row, read directly from the test's database.
async fn text(db: &Db, sql: &str) -> Option<String> {
    match db {
        Db::Sqlite(pool) => sqlx::query_scalar(sql).fetch_one(pool).await.unwrap(),
        Db::Postgres(pool) => sqlx::query_scalar(sql).fetch_one(pool).await.unwrap(),
    }
}

fn context(store: &Store) -> WorkerContext {
    WorkerContext {
        store: store.clone(),
        wake: Arc::new(Notify::new()),
        lease: Duration::from_secs(600),
        instance: "kinds".into(),
        alive: Arc::new(AtomicUsize::new(0)),
        progress: Arc::default(),
        finished: tokio::sync::broadcast::channel(16).0,
    }
}

async fn a_second_kind_runs_from_queue_to_result(backend: Backend) {
    let test_db = TestDb::new(backend).await;
    let store = Store::connect(&test_db.url)
        .await
        .unwrap()
        .with_kind(Arc::new(Echo));
    let db = Db::connect(&test_db.url).await;

    // A plan and three echoes on the one queue, served oldest first.
    let plan = NewPlan {
        request: model::parse_request(PAPER_5.as_bytes())
            .unwrap()
            .normalized()
            .unwrap(),
        idempotency_key: None,
        body_sha256: "0".repeat(64),
    };
    let Enqueued::Created(plan) = store.enqueue(plan, 100).await.unwrap() else {
        panic!("the plan is queued");
    };
    let words =
        |w: &[&str]| -> Payload { Box::new(Words(w.iter().map(|s| s.to_string()).collect())) };
    let hello = store
        .submit("echo", &words(&["hello", "queue"]), 100)
        .await
        .unwrap();
    let hello = hello.expect("the echo is queued");
    let empty = store
        .submit("echo", &words(&[]), 100)
        .await
        .unwrap()
        .unwrap();
    let again = store
        .submit("echo", &words(&["once", "more"]), 100)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(
        count(
            &db,
            "SELECT COUNT(*) FROM jobs WHERE kind = 'echo' AND state = 'queued'"
        )
        .await,
        3
    );
    // The queue's capacity counts every kind's jobs.
    assert_eq!(
        store.submit("echo", &words(&["full"]), 4).await.unwrap(),
        None
    );

    let ctx = context(&store);
    for subject in [&plan.summary.id, &hello, &empty] {
        assert_eq!(
            worker::run_once(&ctx, "kinds-w0").await.unwrap(),
            Step::Completed {
                subject_id: subject.clone()
            }
        );
    }
    assert_eq!(
        store
            .get(&plan.summary.id)
            .await
            .unwrap()
            .unwrap()
            .summary
            .status,
        PlanStatus::Succeeded
    );
    let echo = |id: &str, column: &str| format!("SELECT {column} FROM echoes WHERE id = '{id}'");
    assert_eq!(
        text(&db, &echo(&hello, "status")).await.as_deref(),
        Some("succeeded")
    );
    assert_eq!(
        text(&db, &echo(&hello, "shout")).await.as_deref(),
        Some("HELLO QUEUE")
    );
    assert_eq!(
        text(&db, &echo(&empty, "status")).await.as_deref(),
        Some("failed")
    );
    assert_eq!(
        text(&db, &echo(&empty, "error")).await.as_deref(),
        Some("nothing to echo")
    );

    // A worker that claims the last echo and dies: its lease expires, the queue puts
    // the job back and the kind its subject, and another worker finishes it.
    let dying = store
        .claim_job("dying", Duration::ZERO)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(
        (dying.kind.name(), dying.subject_id.as_str()),
        ("echo", again.as_str())
    );
    assert_eq!(
        text(&db, &echo(&again, "status")).await.as_deref(),
        Some("running")
    );
    tokio::time::sleep(Duration::from_millis(5)).await;
    let recovered = store.requeue_expired(worker::MAX_ATTEMPTS).await.unwrap();
    assert_eq!(recovered.requeued, 1);
    assert_eq!(
        text(&db, &echo(&again, "status")).await.as_deref(),
        Some("queued")
    );
    assert_eq!(
        worker::run_once(&ctx, "kinds-w0").await.unwrap(),
        Step::Completed {
            subject_id: again.clone()
        }
    );
    assert_eq!(
        text(&db, &echo(&again, "shout")).await.as_deref(),
        Some("ONCE MORE")
    );
    assert_eq!(
        worker::run_once(&ctx, "kinds-w0").await.unwrap(),
        Step::EmptyQueue
    );
    assert_eq!(
        count(
            &db,
            &format!("SELECT attempts FROM jobs WHERE kind = 'echo' AND subject_id = '{again}'")
        )
        .await,
        2
    );
    // The outcome of the dead worker's attempt is fenced off.
    let late = amr_planner::store::Outcome::Succeeded(Box::new(Shout("LATE".into())));
    assert!(!store
        .finish_job(&dying.job_id, "dying", &late)
        .await
        .unwrap());
    assert_eq!(
        text(&db, &echo(&again, "shout")).await.as_deref(),
        Some("ONCE MORE")
    );
    // Every job is done, and each has an id of its own apart from its subject's.
    assert_eq!(
        count(&db, "SELECT COUNT(*) FROM jobs WHERE state = 'done'").await,
        4
    );
    assert_eq!(
        count(&db, "SELECT COUNT(*) FROM jobs WHERE id = subject_id").await,
        0
    );
}

on_both_backends! {
    #[tokio::test]
    a_second_kind_runs_from_queue_to_result,
}
