//! A SQLite database from before a resource was one typed subject (issue 35) opens and
//! serves its plans and fleet plans.
//!
//! `fixtures/before-subjects.sqlite` was made by the binary of main's last commit before
//! the change (55433a2, the first parent of the merge of branch `subjects`, d52e53d),
//! over HTTP, by `fixtures/before-subjects.sh` (which says how to build that binary):
//! the paper-5 plan solved (with the Idempotency-Key `before-subjects-plan`), the
//! night-shift fleet plan solved (with the Idempotency-Key `before-subjects-fleet`), the
//! same fleet once more without a key, and a plan of 2000 groups cancelled while it ran.
//! `fixtures/before-subjects.*.json` are the old server's answers to `GET /plans/{id}`
//! and `GET /fleet-plans/{id}`. The new code opens a copy, answers the same, replays the
//! keys, and goes on.

use crate::common::Client;
use crate::upgrade::serve;
use serde_json::Value;

const FIXTURE: &[u8] = include_bytes!("fixtures/before-subjects.sqlite");
const PLAN: &str = include_str!("fixtures/before-subjects.plan.json");
const FLEET_PLAN: &str = include_str!("fixtures/before-subjects.fleet-plan.json");
const PAPER_5: &str = include_str!("../../examples/paper-5.json");
const NIGHT_SHIFT: &str = include_str!("../../examples/fleet-night-shift.json");

const PLAN_ID: &str = "01a2aa46-b7f7-72d3-8e5f-77448d056e30";
const FLEET_PLAN_ID: &str = "01a2aa46-b88a-758b-b7b0-70a112e19a01";
const UNKEYED_FLEET_PLAN_ID: &str = "01a2aa46-b9ff-734f-935c-2ce8734710cf";
const CANCELLED_ID: &str = "01a2aa46-bd03-70d7-a684-545238869521";

/// POSTs `body` to `root` with `key`; the answer's id.
async fn post_keyed(http: &Client, root: &str, body: &str, key: &str) -> String {
    let r = http
        .client
        .post(http.url(root))
        .header("content-type", "application/json")
        .header("idempotency-key", key)
        .body(body.to_string())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202, "POST {root}");
    let body: Value = r.json().await.unwrap();
    body["id"].as_str().unwrap().to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_database_from_before_subjects_serves_its_plans_and_fleet_plans() {
    crate::common::init_log();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("before-subjects.db");
    std::fs::write(&file, FIXTURE).unwrap();
    let (service, http) = serve(&format!("sqlite://{}", file.display())).await;

    // Field for field, as the old server answered.
    let plan: Value = serde_json::from_str(PLAN).unwrap();
    assert_eq!(http.get_at("/plans", PLAN_ID).await, plan);
    let fleet_plan: Value = serde_json::from_str(FLEET_PLAN).unwrap();
    assert_eq!(http.get_at("/fleet-plans", FLEET_PLAN_ID).await, fleet_plan);
    let cancelled = http.get_at("/plans", CANCELLED_ID).await;
    assert_eq!(cancelled["status"], "cancelled");
    assert_eq!(cancelled["label"], "cancelled before subjects");
    assert!(cancelled["result"].is_null() && cancelled["finished_at"].is_string());
    for chart in [
        format!("/plans/{PLAN_ID}/soc.svg"),
        format!("/fleet-plans/{FLEET_PLAN_ID}/gantt.svg"),
    ] {
        assert_eq!(http.get(&chart).await.status(), 200, "{chart}");
    }

    // The lists, newest first.
    let plans = http.listed_ids("/plans", "plans").await;
    assert_eq!(plans, [CANCELLED_ID, PLAN_ID]);
    let fleets = http.listed_ids("/fleet-plans", "fleet_plans").await;
    assert_eq!(fleets, [UNKEYED_FLEET_PLAN_ID, FLEET_PLAN_ID]);

    // The Idempotency-Keys still name their subjects (the fixture's bodies were sent by
    // `curl --data-binary @examples/…`, byte for byte).
    let replayed = post_keyed(&http, "/plans", PAPER_5, "before-subjects-plan").await;
    assert_eq!(replayed, PLAN_ID);
    let replayed = post_keyed(&http, "/fleet-plans", NIGHT_SHIFT, "before-subjects-fleet").await;
    assert_eq!(replayed, FLEET_PLAN_ID);

    // New subjects go next to the old ones, and old ones can be deleted.
    let new = post_keyed(&http, "/fleet-plans", NIGHT_SHIFT, "after-subjects").await;
    let new = http
        .wait_for_at("/fleet-plans", &new, |s| s.ne("queued") && s.ne("running"))
        .await;
    assert_eq!(new["status"], "succeeded", "{new}");
    let deleted = http
        .delete(&format!("/fleet-plans/{UNKEYED_FLEET_PLAN_ID}"))
        .await;
    assert_eq!(deleted.status(), 204);
    let deleted = http.delete(&format!("/plans/{CANCELLED_ID}")).await;
    assert_eq!(deleted.status(), 204);
    service.shutdown().await.unwrap();
}
