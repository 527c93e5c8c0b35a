//! A third subject, end to end on both backends: a stub subject ("echo", which
//! upper-cases its words) lives in this file only: its definition, its migration, its
//! engine and one registration line. On the queue, it is queued, claimed, solved,
//! requeued after a lost lease and finished by the same queue and workers as plans,
//! next to a plan; over HTTP, it is created, replayed, waited for, listed, cancelled,
//! deleted, swept, signed and counted by the same generic layers. Adding it took no
//! line of `src/`.

use std::sync::atomic::AtomicUsize;
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use crate::common::{assert_problem, count, Backend, Db, Options, TestDb, TestServer, DEADLINE};
use crate::webhooks::Signed;
use amr_planner::http::resource::{Resource, View};
use amr_planner::model::budget::Observer;
use amr_planner::model::{self, NotifySettings, SolveError, SolveErrorCode};
use amr_planner::retention::Retention;
use amr_planner::service::{plan_engine, resources};
use amr_planner::store::{Enqueued, New, NewPlan, Outcome, PlanStatus, Plans, Store, Subject};
use amr_planner::worker::{self, Step, WorkerContext};
use tokio::sync::Notify;

const PAPER_5: &str = include_str!("../../examples/paper-5.json");

/// The stub subject's request: words to upper-case.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Words {
    words: Vec<String>,
    label: Option<String>,
    notify: Option<NotifySettings>,
}

/// The stub subject's result.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Shout {
    shout: String,
}

/// The stub subject: its definition.
struct Echo;

impl Subject for Echo {
    const KIND: &'static str = "echo";
    const TABLE: &'static str = "echoes";
    const ROOT: &'static str = "/echoes";
    const NOUN: &'static str = "echo";
    type Request = Words;
    type Result = Shout;

    fn summary(result: &Shout) -> serde_json::Value {
        serde_json::json!({ "shout": result.shout })
    }
}

impl Resource for Echo {
    type View = View<Echo>;
}

/// Its engine. `hold` runs until it is abandoned (cancelled or deleted).
fn shout(request: &Words, observer: Observer) -> Result<Shout, SolveError> {
    while request.words == ["hold"] && !observer.abandoned() {
        std::thread::sleep(Duration::from_millis(5));
    }
    if request.words.is_empty() {
        return Err(SolveError {
            code: SolveErrorCode::Infeasible,
            detail: "nothing to echo".into(),
        });
    }
    Ok(Shout {
        shout: request.words.join(" ").to_uppercase(),
    })
}

/// Its migration, on each backend (times are text on SQLite, `TIMESTAMPTZ` on
/// PostgreSQL, as in `migrations/`).
fn migration(backend: Backend) -> String {
    let time = match backend {
        Backend::Sqlite => "TEXT",
        Backend::Postgres => "TIMESTAMPTZ",
    };
    format!(
        "CREATE TABLE echoes (id TEXT PRIMARY KEY, status TEXT NOT NULL, label TEXT, \
         request_json TEXT NOT NULL, idempotency_key TEXT UNIQUE, body_sha256 TEXT NOT NULL, \
         created_at {time} NOT NULL, started_at {time}, finished_at {time}, result_json TEXT, \
         error_code TEXT, error_detail TEXT, notify_url TEXT)"
    )
}

/// What the echo `id` shouted, read back through the store.
async fn shouted(store: &Store, id: &str) -> String {
    let echo = store
        .get::<Echo>(id)
        .await
        .unwrap()
        .expect("the echo is stored");
    echo.result.expect("the echo succeeded").shout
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
    let store = Store::connect(&test_db.url).await.unwrap();
    let db = Db::connect(&test_db.url).await;
    db.execute(&migration(backend)).await;
    // Its one registration line.
    let store = store.with_kinds(
        resources(plan_engine())
            .kinds()
            .with::<Echo>(Arc::new(shout)),
    );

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
    let echo_of = |w: &[&str], capacity: u64| {
        let new = New::<Echo> {
            request: Words {
                words: w.iter().map(|s| s.to_string()).collect(),
                label: None,
                notify: None,
            },
            idempotency_key: None,
            body_sha256: "0".repeat(64),
        };
        let store = store.clone();
        async move {
            match store.enqueue(new, capacity).await.unwrap() {
                Enqueued::Created(record) => Some(record.summary.id),
                Enqueued::QueueFull => None,
                other => panic!("{other:?}"),
            }
        }
    };
    let hello = echo_of(&["hello", "queue"], 100).await;
    let hello = hello.expect("the echo is queued");
    let empty = echo_of(&[], 100).await.unwrap();
    let again = echo_of(&["once", "more"], 100).await.unwrap();
    assert_eq!(
        count(
            &db,
            "SELECT COUNT(*) FROM jobs WHERE kind = 'echo' AND state = 'queued'"
        )
        .await,
        3
    );
    // The queue's capacity counts every kind's jobs.
    assert_eq!(echo_of(&["full"], 4).await, None);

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
            .get::<Plans>(&plan.summary.id)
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
    assert_eq!(shouted(&store, &hello).await, "HELLO QUEUE");
    assert_eq!(
        text(&db, &echo(&empty, "status")).await.as_deref(),
        Some("failed")
    );
    assert_eq!(
        text(&db, &echo(&empty, "error_detail")).await.as_deref(),
        Some("nothing to echo")
    );

    // A worker that claims the last echo and dies: its lease expires, the queue puts
    // the job back and the kind its subject, and another worker finishes it.
    let dying = store.claim("dying", Duration::ZERO).await.unwrap().unwrap();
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
    assert_eq!(shouted(&store, &again).await, "ONCE MORE");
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
    let late = Outcome::succeeded::<Echo>(Shout {
        shout: "LATE".into(),
    });
    assert!(!store.finish(&dying.job_id, "dying", &late).await.unwrap());
    assert_eq!(shouted(&store, &again).await, "ONCE MORE");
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

/// The stub subject over HTTP, end to end on a real server: create with an
/// Idempotency-Key and its replay, `Prefer: wait`, the list, cancel, delete, its signed
/// webhook events, its metrics and the retention sweep, all by the generic layers of
/// `src/` for a subject that `src/` does not name.
async fn a_stub_subject_is_served_end_to_end_over_http(backend: Backend) {
    let signed = Signed::start(0).await;
    let (receiver, key, allow) = (&signed.receiver, &signed.key, signed.allow());
    let server = TestServer::start(Options {
        backend,
        workers: 1,
        migration: Some(migration),
        // Its one registration line.
        register: Box::new(|resources| resources.with::<Echo>(Arc::new(shout))),
        configure: Box::new(move |c| {
            allow(c);
            c.retain_finished_for = Retention(Some(Duration::from_secs(15)));
        }),
        ..Options::default()
    })
    .await;
    let hooks = signed.url();
    let post = |body: Value, key: Option<&'static str>| {
        let mut request = server
            .client
            .post(server.url("/echoes"))
            .header("content-type", "application/json")
            .body(body.to_string());
        if let Some(key) = key {
            request = request.header("idempotency-key", key);
        }
        async move { request.send().await.expect("POST /echoes") }
    };

    // Create, with an Idempotency-Key; the same key and body replays it, another body
    // with the same key is refused, and a body of the wrong shape is a 422 with its path.
    let hello = json!({ "words": ["hello", "http"], "label": "greeting",
                        "notify": { "url": hooks } });
    let created = post(hello.clone(), Some("echo-key-1")).await;
    assert_eq!(created.status(), 202);
    let location = created.headers()["location"].to_str().unwrap().to_string();
    let created: Value = created.json().await.unwrap();
    let id = created["id"].as_str().unwrap().to_string();
    assert_eq!(location, format!("/echoes/{id}"));
    assert_eq!(created["label"], "greeting");
    let replay = post(hello.clone(), Some("echo-key-1")).await;
    assert_eq!(replay.status(), 202);
    assert_eq!(replay.json::<Value>().await.unwrap()["id"], id.as_str());
    let reused = post(json!({ "words": ["other"] }), Some("echo-key-1")).await;
    assert_problem(reused, 422).await;
    let bad = assert_problem(post(json!({ "words": "not a list" }), None).await, 422).await;
    assert_eq!(bad["errors"][0]["field"], "words", "{bad}");

    // `Prefer: wait` holds the answer until it is final.
    let waited = server
        .client
        .get(server.url(&location))
        .header("prefer", "wait=30")
        .send()
        .await
        .unwrap();
    assert_eq!(waited.status(), 200);
    assert!(waited.headers().contains_key("preference-applied"));
    let done: Value = waited.json().await.unwrap();
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["result"]["shout"], "HELLO HTTP");
    assert_eq!(done["request"]["words"], json!(["hello", "http"]));

    // The list, newest first, under the subject's table name.
    let failed = post(json!({ "words": [] }), None).await;
    let failed: Value = failed.json().await.unwrap();
    let failed_id = failed["id"].as_str().unwrap().to_string();
    let failed = server
        .wait_for_at("/echoes", &failed_id, |s| s == "failed")
        .await;
    assert_eq!(failed["error"]["code"], "infeasible", "{failed}");
    let list: Value = server.get("/echoes?limit=1").await.json().await.unwrap();
    assert_eq!(list["echoes"][0]["id"], failed_id.as_str(), "{list}");
    assert!(list["next_cursor"].is_string(), "{list}");

    // Cancel a running one (its engine runs until it is abandoned), then once more.
    let running = post(
        json!({ "words": ["hold"], "notify": { "url": hooks } }),
        None,
    )
    .await;
    let running: Value = running.json().await.unwrap();
    let running_id = running["id"].as_str().unwrap().to_string();
    server
        .wait_for_at("/echoes", &running_id, |s| s == "running")
        .await;
    let cancel = format!("/echoes/{running_id}/cancel");
    let cancelled = server.post_empty(&cancel).await;
    assert_eq!(cancelled.status(), 200);
    assert_eq!(
        cancelled.json::<Value>().await.unwrap()["status"],
        "cancelled"
    );
    assert_problem(server.post_empty(&cancel).await, 409).await;

    // Its signed events: succeeded and cancelled, named after its kind.
    let got = receiver.wait_for(2).await;
    let mut types = Vec::new();
    for r in &got {
        assert!(r.verifies(key), "signature {} does not verify", r.signature);
        let event = r.event();
        types.push(event["type"].as_str().unwrap().to_string());
        let subject = event["echo_id"].as_str().unwrap();
        assert_eq!(event["links"]["echo"], format!("/echoes/{subject}"));
    }
    types.sort();
    assert_eq!(types, ["echo.cancelled", "echo.succeeded"]);
    let succeeded = got
        .iter()
        .map(|r| r.event())
        .find(|e| e["type"] == "echo.succeeded");
    let succeeded = succeeded.unwrap();
    assert_eq!(succeeded["echo_id"], id.as_str());
    assert_eq!(succeeded["summary"]["shout"], "HELLO HTTP");

    // Its metrics: its subjects by status, the queue's depth and its accepted count.
    // Every server of the test binary shares one recorder, so another one may set the
    // queue's depth between this one's setting and rendering it: scrape until it is
    // this one's.
    let start = Instant::now();
    loop {
        let metrics = server.get("/metrics").await.text().await.unwrap();
        let has = |line: &str| metrics.lines().any(|l| l == line);
        let accepted = metrics
            .lines()
            .any(|l| l.starts_with("amr_planner_echoes_accepted_total "));
        let counted = has("amr_planner_echoes{status=\"succeeded\"} 1")
            && has("amr_planner_echoes{status=\"failed\"} 1")
            && has("amr_planner_echoes{status=\"cancelled\"} 1")
            && has("amr_planner_echoes{status=\"queued\"} 0");
        if counted && accepted && has("amr_planner_queue_depth 0") {
            break;
        }
        assert!(
            start.elapsed() < DEADLINE,
            "echoes not counted in\n{metrics}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }

    // Delete one: every route on it answers 404 afterwards, and its job is gone.
    let deleted = server.delete(&format!("/echoes/{failed_id}")).await;
    assert_eq!(deleted.status(), 204);
    assert_problem(server.get(&format!("/echoes/{failed_id}")).await, 404).await;
    assert_problem(server.delete(&format!("/echoes/{failed_id}")).await, 404).await;
    let db = server.db().await;
    let jobs = format!("SELECT COUNT(*) FROM jobs WHERE subject_id = '{failed_id}'");
    assert_eq!(count(&db, &jobs).await, 0);

    // The retention sweep takes the finished ones (their events delivered), with their
    // jobs; the Idempotency-Key goes with its subject.
    let start = Instant::now();
    while count(&db, "SELECT COUNT(*) FROM echoes").await > 0 {
        assert!(start.elapsed() < DEADLINE, "the sweep left echoes");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert_problem(server.get(&location).await, 404).await;
    let echo_jobs = "SELECT COUNT(*) FROM jobs WHERE kind = 'echo'";
    assert_eq!(count(&db, echo_jobs).await, 0);
    let again = post(hello, Some("echo-key-1")).await;
    assert_eq!(again.status(), 202);
    assert_ne!(again.json::<Value>().await.unwrap()["id"], id.as_str());
    server.stop().await;
}

on_both_backends! {
    #[tokio::test]
    a_second_kind_runs_from_queue_to_result,
    #[tokio::test]
    a_stub_subject_is_served_end_to_end_over_http,
}
