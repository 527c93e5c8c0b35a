//! A SQLite database from before jobs had kinds opens and serves its plans.
//!
//! `fixtures/before-job-kinds.sqlite` was made by the binary of commit 0a8074b+ (the
//! last before migration 0005), over HTTP: the paper-5 plan solved (with the
//! Idempotency-Key `old-db-paper-5`), a 400-group plan running when the server was
//! SIGKILLed, a small plan queued behind it (key `queued-before`), and a plan
//! cancelled; `fixtures/before-job-kinds.*.json` are the old server's answers to
//! `GET /plans/{id}` for the solved and the cancelled plan. The new code migrates a
//! copy, answers the same, and goes on with the queued and the running plan; an event
//! of the outbox from before migration 0006 keeps its state.

use crate::common::{count, init_log, Client, Db};
use amr_planner::config::Config;
use amr_planner::service::Service;
use serde_json::Value;

const FIXTURE: &[u8] = include_bytes!("fixtures/before-job-kinds.sqlite");
const SUCCEEDED: &str = include_str!("fixtures/before-job-kinds.succeeded.json");
const CANCELLED: &str = include_str!("fixtures/before-job-kinds.cancelled.json");
const PAPER_5: &str = include_str!("../../examples/paper-5.json");

const SUCCEEDED_ID: &str = "01a28785-4287-73f2-b4d8-515145bc7e22";
const RUNNING_ID: &str = "01a28785-5a1d-73d3-beb6-ad8374023c52";
const QUEUED_ID: &str = "01a28785-5abd-75a1-b1cf-4d6d44449a09";
const CANCELLED_ID: &str = "01a28785-5acf-7720-97ca-0bbf7231c4df";

/// `plan` without the fields that charge timing added (docs/model.md §2.1), each checked
/// first against what a plan from before it did: the request's `charge_timing` is
/// `after_tasks`, and each schedule row's `charge_start_s` is the end of its drive (null
/// when the row charges nothing).
///
/// The same for the published cell models (docs/model.md §3.4): the request's
/// `degradation.model` is `paper`, and the result's `life_by_model` is empty (an old
/// plan was never projected under the fitted cells).
fn without_charge_timing(mut plan: Value) -> Value {
    let objective = plan["request"]["objective"].as_object_mut().unwrap();
    let timing = objective.remove("charge_timing");
    assert_eq!(timing, Some(Value::from("after_tasks")));
    // Planned before the aim: for one horizon, with no guard (docs/model.md §3.5).
    assert_eq!(objective.remove("aim"), Some(Value::from("horizon")));
    assert_eq!(objective.remove("baseline_guard"), Some(Value::from(false)));
    let degradation = plan["request"]["degradation"].as_object_mut().unwrap();
    assert_eq!(degradation.remove("model"), Some(Value::from("paper")));
    if plan["result"].is_null() {
        return plan;
    }
    let result = plan["result"].as_object_mut().unwrap();
    assert_eq!(
        result.remove("life_by_model"),
        Some(Value::Array(Vec::new()))
    );
    // The life saved in %, derived from the two stored lives.
    let days = |who: &str| plan["result"].pointer(who).and_then(Value::as_f64).unwrap();
    let (p, b) = (
        days("/estimate/projected_life_days"),
        days("/baseline/estimate/projected_life_days"),
    );
    let life_pct = plan["result"]["savings"]
        .as_object_mut()
        .unwrap()
        .remove("life_pct");
    assert_eq!(life_pct.and_then(|v| v.as_f64()), Some(100.0 * (p - b) / b));
    for series in ["/result/schedule", "/result/baseline/schedule"] {
        for row in plan.pointer_mut(series).unwrap().as_array_mut().unwrap() {
            let row = row.as_object_mut().unwrap();
            let start = row.remove("charge_start_s").unwrap();
            if row["c_rate"].is_null() {
                assert!(start.is_null(), "{row:?}");
            } else {
                let end_of_drive =
                    row["start_s"].as_f64().unwrap() + row["drive_s"].as_f64().unwrap();
                assert_eq!(start.as_f64(), Some(end_of_drive), "{row:?}");
            }
        }
    }
    plan
}

/// A copy of the fixture in `dir`; returns its URL.
fn copy_of_the_fixture(dir: &tempfile::TempDir) -> String {
    let file = dir.path().join("old.db");
    std::fs::write(&file, FIXTURE).unwrap();
    format!("sqlite://{}", file.display())
}

/// The service on the database at `url` (migrated at start), on a free port.
pub(crate) async fn serve(url: &str) -> (Service, Client) {
    let mut config = Config::from_env();
    config.bind = "127.0.0.1:0".parse().unwrap();
    config.database_url = url.to_string();
    config.workers = std::num::NonZeroUsize::new(2);
    // No retention sweep: the fixture's plans were made on 2026-12-18, and the sweep
    // would forget their Idempotency-Keys 24 h later and delete the plans 30 days later,
    // by the clock and not by the upgrade this test is about.
    config.retain_finished_for = amr_planner::retention::Retention(None);
    let service = Service::start(&config, amr_planner::service::plan_engine())
        .await
        .unwrap();
    let http = Client::new(format!("http://{}", service.addr()));
    (service, http)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_database_from_before_job_kinds_serves_its_plans() {
    init_log();
    let dir = tempfile::tempdir().unwrap();
    let url = copy_of_the_fixture(&dir);
    let (service, http) = serve(&url).await;

    // Finished plans read back as the old server answered, field for field, but for
    // the fields added since (charge timing), which say what the old plans did.
    for (id, before) in [(SUCCEEDED_ID, SUCCEEDED), (CANCELLED_ID, CANCELLED)] {
        let before: Value = serde_json::from_str(before).unwrap();
        let now = without_charge_timing(http.get_plan(id).await);
        assert_eq!(now, before, "plan {id}");
    }
    let r = http.get(&format!("/plans/{SUCCEEDED_ID}/soc.svg")).await;
    assert_eq!(r.status(), 200);

    // Its Idempotency-Keys still name their plans (the fixture's body was sent by
    // `curl --data @examples/paper-5.json`, which drops the line breaks; the example had
    // no `objective` line then).
    let old_body = PAPER_5.replace("  \"objective\": {\"aim\": \"horizon\"},\n", "");
    assert_ne!(old_body, PAPER_5);
    let r = reqwest::Client::new()
        .post(http.url("/plans"))
        .header("content-type", "application/json")
        .header("idempotency-key", "old-db-paper-5")
        .body(old_body.replace(['\n', '\r'], ""))
        .send()
        .await
        .unwrap();
    assert!(r.status().is_success(), "{}", r.status());
    let replayed: Value = r.json().await.unwrap();
    assert_eq!(replayed["id"], SUCCEEDED_ID);

    // The plan that was queued is solved; the one whose worker died is running again
    // (its lease expired long ago) or queued, and can be cancelled.
    let queued = http.wait_final(QUEUED_ID).await;
    assert_eq!(queued["status"], "succeeded", "{queued}");
    assert_eq!(queued["result"]["schedule"].as_array().unwrap().len(), 1);
    let r = http
        .post_empty(&format!("/plans/{RUNNING_ID}/cancel"))
        .await;
    assert_eq!(r.status(), 200);
    let running: Value = r.json().await.unwrap();
    assert_eq!(running["status"], "cancelled");

    // The list has all four, newest first, and every job is a plan's, with the id of
    // the plan it had.
    let list: Value = http.get("/plans").await.json().await.unwrap();
    let ids: Vec<&str> = list["plans"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["id"].as_str().unwrap())
        .collect();
    assert_eq!(ids, [CANCELLED_ID, QUEUED_ID, RUNNING_ID, SUCCEEDED_ID]);
    let db = Db::connect(&url).await;
    assert_eq!(
        count(
            &db,
            "SELECT COUNT(*) FROM jobs WHERE kind = 'plan' AND id = subject_id"
        )
        .await,
        4
    );
    // A plan accepted now gets a job of its own id.
    let new = http.accept(PAPER_5).await;
    assert_eq!(http.wait_final(&new).await["status"], "succeeded");
    assert_eq!(
        count(
            &db,
            &format!("SELECT COUNT(*) FROM jobs WHERE subject_id = '{new}' AND id <> subject_id")
        )
        .await,
        1
    );
    service.shutdown().await.unwrap();
}

/// A webhook event written before the outbox had kinds (migration 0006 keys it by kind
/// and subject, without the foreign key to `plans`) keeps its delivery state, and goes
/// with its plan when the plan is deleted.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_event_from_before_the_outbox_had_kinds_keeps_its_state() {
    init_log();
    let dir = tempfile::tempdir().unwrap();
    let url = copy_of_the_fixture(&dir);
    const TARGET: &str = "https://wms.example/hooks";
    {
        // The cancelled plan notifies TARGET, and its event was delivered at the second
        // attempt: rows as the binary before 0006 wrote them.
        let old = sqlx::SqlitePool::connect(&url).await.unwrap();
        sqlx::query(
            "UPDATE plans SET notify_url = ?1, \
             request_json = json_set(request_json, '$.notify', json_object('url', ?1)) \
             WHERE id = ?2",
        )
        .bind(TARGET)
        .bind(CANCELLED_ID)
        .execute(&old)
        .await
        .unwrap();
        sqlx::query(
            "INSERT INTO deliveries (plan_id, event_id, url, body, status, attempts, \
             created_ms, next_attempt_ms, last_error, delivered_at) \
             VALUES (?1, 'event-before', ?2, '{}', 'delivered', 2, 0, 0, 'HTTP 500', \
                     '2026-12-01T00:00:00Z')",
        )
        .bind(CANCELLED_ID)
        .bind(TARGET)
        .execute(&old)
        .await
        .unwrap();
        old.close().await;
    }
    let (service, http) = serve(&url).await;
    let plan = http.get_plan(CANCELLED_ID).await;
    assert_eq!(
        plan["notify"],
        serde_json::json!({"url": TARGET, "status": "delivered", "attempts": 2,
                           "last_error": "HTTP 500", "delivered_at": "2026-12-01T00:00:00Z"}),
        "{plan}"
    );
    let db = Db::connect(&url).await;
    let event = format!(
        "SELECT COUNT(*) FROM deliveries WHERE kind = 'plan' AND subject_id = '{CANCELLED_ID}' \
         AND event_id = 'event-before'"
    );
    assert_eq!(count(&db, &event).await, 1);
    let r = http.delete(&format!("/plans/{CANCELLED_ID}")).await;
    assert_eq!(r.status(), 204);
    assert_eq!(count(&db, "SELECT COUNT(*) FROM deliveries").await, 0);
    service.shutdown().await.unwrap();
}
