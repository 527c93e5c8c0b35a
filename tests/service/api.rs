//! The HTTP contract against a real server on 127.0.0.1:0 with a real SQLite file
//! (issue 3, "must show" 1, 2, 3, 5, 6).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use crate::common::{
    assert_problem, count, gated_server, one_plan_held_running, raw_problem, read_response,
    Backend, Gate, Options, TestServer, PAPER_5,
};
use amr_planner::model::budget::Observer;
use amr_planner::model::{self, PlanRequest, PlanResult, SolveError, SolveErrorCode};
use serde_json::{json, Value};
use tokio::io::AsyncWriteExt;

/// |a − b| within an absolute-plus-relative tolerance.
fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 + 1e-9 * b.abs()
}

/// Every number of two JSON values agrees within [`close`]; other values are equal.
fn assert_numbers_match(got: &Value, want: &Value, path: &str) {
    match (got, want) {
        (Value::Number(g), Value::Number(w)) => {
            let (g, w) = (g.as_f64().unwrap(), w.as_f64().unwrap());
            assert!(close(g, w), "{path}: {g} != {w}");
        }
        (Value::Object(g), Value::Object(w)) => {
            assert_eq!(
                g.keys().collect::<Vec<_>>(),
                w.keys().collect::<Vec<_>>(),
                "{path}"
            );
            for (k, wv) in w {
                assert_numbers_match(&g[k], wv, &format!("{path}.{k}"));
            }
        }
        (Value::Array(g), Value::Array(w)) => {
            assert_eq!(g.len(), w.len(), "{path}");
            for (i, (gv, wv)) in g.iter().zip(w).enumerate() {
                assert_numbers_match(gv, wv, &format!("{path}[{i}]"));
            }
        }
        _ => assert_eq!(got, want, "{path}"),
    }
}

async fn paper5_is_queued_solved_listed_and_charted(backend: Backend) {
    let server = TestServer::start(Options::on(backend)).await;
    let r = server.post_plan(PAPER_5).await;
    assert_eq!(r.status(), 202);
    let location = r.headers()["location"].to_str().unwrap().to_string();
    let accepted: Value = r.json().await.unwrap();
    let id = accepted["id"].as_str().unwrap();
    assert_eq!(location, format!("/plans/{id}"));
    assert_eq!(accepted["status"], "queued");
    assert!(accepted["result"].is_null() && accepted["error"].is_null());

    let plan = server.wait_final(id).await;
    assert_eq!(plan["status"], "succeeded", "{plan}");
    for field in ["created_at", "started_at", "finished_at"] {
        let t = plan[field].as_str().unwrap();
        assert!(
            chrono::DateTime::parse_from_rfc3339(t).is_ok() && t.ends_with('Z'),
            "{t}"
        );
    }

    // The stored request is the normalised one, and the result is the engine's on it.
    let expected_request = model::parse_request(PAPER_5.as_bytes())
        .unwrap()
        .normalized()
        .unwrap();
    let request: PlanRequest = serde_json::from_value(plan["request"].clone()).unwrap();
    assert_eq!(request, expected_request);
    let engine = serde_json::to_value(model::solve(&expected_request).unwrap()).unwrap();
    let got = &plan["result"];
    for part in [
        "decisions",
        "objective",
        "schedule",
        "estimate",
        "baseline",
        "savings",
        "coefficients",
        "approximation",
        "life_by_model",
    ] {
        assert_numbers_match(&got[part], &engine[part], part);
    }
    for stat in [
        "status",
        "objective_ah",
        "best_bound_ah",
        "variables",
        "binaries",
        "constraints",
    ] {
        assert_numbers_match(&got["solver"][stat], &engine["solver"][stat], stat);
    }
    // The whole result parses as the engine's type (nothing missing, nothing extra).
    let _: PlanResult = serde_json::from_value(got.clone()).unwrap();
    assert!(close(
        got["decisions"]["target_soc"].as_f64().unwrap(),
        0.59
    ));

    // The list shows it.
    let list: Value = server.get("/plans").await.json().await.unwrap();
    assert_eq!(list["plans"][0]["id"], id);
    assert_eq!(list["plans"][0]["status"], "succeeded");
    assert!(list["plans"][0].get("request").is_none());
    assert!(list["next_cursor"].is_null());

    // The chart is an SVG.
    let r = server.get(&format!("/plans/{id}/soc.svg")).await;
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "image/svg+xml");
    let svg = r.text().await.unwrap();
    assert!(svg.contains("<svg") && svg.trim_end().ends_with("</svg>"));
    if let Some(path) = std::env::var_os("SOC_SVG_OUT") {
        std::fs::write(path, &svg).unwrap();
    }

    // Results are rows a reporting tool can query, not only JSON.
    let db = server.db().await;
    let rows = count(
        &db,
        &format!("SELECT COUNT(*) FROM schedule_entries WHERE plan_id = '{id}'"),
    )
    .await;
    assert_eq!(rows, 10, "5 plan rows and 5 baseline rows");
    let estimates = count(
        &db,
        &format!("SELECT COUNT(*) FROM estimates WHERE plan_id = '{id}'"),
    )
    .await;
    assert_eq!(estimates, 2);
    server.stop().await;
}

async fn every_error_is_a_problem(backend: Backend) {
    let server = TestServer::start(Options::on(backend)).await;
    let c = &server.client;

    let body = assert_problem(server.post_plan("{\"task_groups\": [").await, 400).await;
    assert_eq!(body["title"], "Malformed JSON");

    let r = c
        .post(server.url("/plans"))
        .header("content-type", "text/plain")
        .body(PAPER_5)
        .send()
        .await
        .unwrap();
    assert_problem(r, 415).await;
    let r = c
        .post(server.url("/plans"))
        .body(PAPER_5)
        .send()
        .await
        .unwrap();
    assert_problem(r, 415).await;

    let unknown =
        r#"{"task_groups": [{"distance_m": 1000, "window_s": 3600}], "vehicle": {"capacity": 10}}"#;
    let body = assert_problem(server.post_plan(unknown).await, 422).await;
    assert_eq!(body["errors"][0]["field"], "vehicle.capacity", "{body}");
    assert!(body["errors"][0]["message"]
        .as_str()
        .unwrap()
        .contains("capacity"));

    let mut negative: Value = serde_json::from_str(PAPER_5).unwrap();
    negative["task_groups"][2]["distance_m"] = json!(-5);
    let body = assert_problem(server.post_plan(&negative.to_string()).await, 422).await;
    let fields: Vec<&str> = body["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["field"].as_str().unwrap())
        .collect();
    assert_eq!(fields, ["task_groups[2].distance_m"], "{body}");

    let r = server.get("/plans/no-such-plan").await;
    assert_problem(r, 404).await;
    let r = server.get("/plans/no-such-plan/soc.svg").await;
    assert_problem(r, 404).await;
    let r = server.delete("/plans/no-such-plan").await;
    assert_problem(r, 404).await;
    let r = server.post_empty("/plans/no-such-plan/cancel").await;
    assert_problem(r, 404).await;
    let r = server.get("/no/such/route").await;
    assert_problem(r, 404).await;

    let r = c.put(server.url("/plans")).send().await.unwrap();
    let allow = r
        .headers()
        .get("allow")
        .map(|v| v.to_str().unwrap().to_string());
    assert_problem(r, 405).await;
    assert!(allow.unwrap_or_default().contains("POST"));

    // A body announced over the limit is refused from its headers. Sending the 4 MiB
    // would race the early answer: the server may close while the client still writes.
    let mut stream = server.connect().await;
    let head = format!(
        "POST /plans HTTP/1.1\r\nHost: test\r\nContent-Type: application/json\r\n\
         Content-Length: {}\r\n\r\n",
        amr_planner::http::BODY_LIMIT_BYTES + 1
    );
    stream.write_all(head.as_bytes()).await.unwrap();
    raw_problem(read_response(&mut stream).await, 413);

    let r = server.get("/plans?limit=0").await;
    assert_eq!(assert_problem(r, 422).await["errors"][0]["field"], "limit");
    let r = server.get("/plans?status=sleeping").await;
    assert_problem(r, 400).await;
    let r = server.get("/plans?cursor=%%%").await;
    assert_problem(r, 400).await;
    server.stop().await;
}

async fn idempotency_key_replays_and_rejects_another_body(backend: Backend) {
    let server = TestServer::start(Options::on(backend)).await;
    let post = |key: &'static str, body: String| {
        let c = server.client.clone();
        let url = server.url("/plans");
        async move {
            c.post(url)
                .header("content-type", "application/json")
                .header("idempotency-key", key)
                .body(body)
                .send()
                .await
                .unwrap()
        }
    };
    let first = post("key-sequential", PAPER_5.to_string()).await;
    assert_eq!(first.status(), 202);
    let first: Value = first.json().await.unwrap();
    let again = post("key-sequential", PAPER_5.to_string()).await;
    assert_eq!(again.status(), 202);
    let again: Value = again.json().await.unwrap();
    assert_eq!(first["id"], again["id"]);

    // Concurrent identical requests: one plan.
    let racers: Vec<_> = (0..8)
        .map(|_| tokio::spawn(post("key-concurrent", PAPER_5.to_string())))
        .collect();
    let mut ids = Vec::new();
    for racer in racers {
        let r = racer.await.unwrap();
        assert_eq!(r.status(), 202);
        let plan: Value = r.json().await.unwrap();
        ids.push(plan["id"].as_str().unwrap().to_string());
    }
    ids.dedup();
    assert_eq!(ids.len(), 1, "{ids:?}");
    assert_ne!(ids[0], first["id"].as_str().unwrap());

    // The same key with another body.
    let other = PAPER_5.replace("five task groups", "another label");
    let body = assert_problem(post("key-sequential", other).await, 422).await;
    assert!(body["title"].as_str().unwrap().contains("Idempotency-Key"));

    let db = server.db().await;
    let plans = count(&db, "SELECT COUNT(*) FROM plans").await;
    let jobs = count(&db, "SELECT COUNT(*) FROM jobs").await;
    assert_eq!((plans, jobs), (2, 2));
    server.stop().await;
}

async fn full_queue_answers_503_and_stores_nothing(backend: Backend) {
    let gate = Gate::new();
    let server = TestServer::start(Options {
        backend,
        workers: 1,
        queue_capacity: 5,
        solve: gate.solve(),
        ..Options::default()
    })
    .await;
    // One plan held running by the gate, then 20 concurrent POSTs race for 5 places.
    let running = server.accept(PAPER_5).await;
    server.wait_for(&running, |s| s == "running").await;
    let racers: Vec<_> = (0..20)
        .map(|_| {
            let c = server.client.clone();
            let url = server.url("/plans");
            tokio::spawn(async move {
                c.post(url)
                    .header("content-type", "application/json")
                    .body(PAPER_5)
                    .send()
                    .await
                    .unwrap()
            })
        })
        .collect();
    let mut accepted = 0;
    for racer in racers {
        let r = racer.await.unwrap();
        if r.status() == 202 {
            accepted += 1;
            continue;
        }
        let retry_after: u64 = r.headers()["retry-after"]
            .to_str()
            .unwrap()
            .parse()
            .unwrap();
        assert!(retry_after > 0);
        assert_problem(r, 503).await;
    }
    assert_eq!(accepted, 5, "the queue holds exactly its capacity");

    let db = server.db().await;
    for table in ["plans", "jobs"] {
        let n = count(&db, &format!("SELECT COUNT(*) FROM {table}")).await;
        assert_eq!(
            n, 6,
            "{table}: the running plan and the 5 queued ones, no more"
        );
    }
    gate.open();
    server.stop().await;
}

async fn cancel_a_queued_and_a_running_plan(backend: Backend) {
    let (gate, server, running) = one_plan_held_running(backend).await;
    let queued = server.accept(PAPER_5).await;
    assert_eq!(server.get_plan(&queued).await["status"], "queued");

    let cancel = |id: &str| {
        let path = format!("/plans/{id}/cancel");
        let server = &server;
        async move { server.post_empty(&path).await }
    };
    for id in [&queued, &running] {
        let r = cancel(id).await;
        assert_eq!(r.status(), 200);
        let plan: Value = r.json().await.unwrap();
        assert_eq!(plan["status"], "cancelled");
        assert!(plan["finished_at"].is_string());
    }

    // Let the running solve finish; its result is discarded. A later plan on the only
    // worker succeeding shows that the worker has moved past it.
    gate.open();
    let later = server.accept(PAPER_5).await;
    assert_eq!(server.wait_final(&later).await["status"], "succeeded");
    for id in [&queued, &running] {
        let plan = server.get_plan(id).await;
        assert_eq!(plan["status"], "cancelled");
        assert!(plan["result"].is_null());
    }
    assert!(server.get_plan(&queued).await["started_at"].is_null());
    let db = server.db().await;
    let results = count(&db, "SELECT COUNT(*) FROM plan_results").await;
    assert_eq!(results, 1, "only the later plan has a result");

    // A finished plan cannot be cancelled; a cancelled one has no chart.
    assert_problem(cancel(&later).await, 409).await;
    assert_problem(cancel(&running).await, 409).await;
    let r = server.get(&format!("/plans/{running}/soc.svg")).await;
    assert_problem(r, 409).await;
    server.stop().await;
}

async fn solve_failures_fail_the_plan_and_the_worker_lives_on(backend: Backend) {
    let calls = Arc::new(AtomicUsize::new(0));
    let counted = calls.clone();
    let server = TestServer::start(Options {
        backend,
        workers: 1,
        solve: Arc::new(
            move |req: &PlanRequest, observer: Observer| -> Result<PlanResult, SolveError> {
                match req.label.as_deref() {
                    Some("panic") => panic!("injected panic"),
                    Some("infeasible") => Err(SolveError {
                        code: SolveErrorCode::Infeasible,
                        detail: "group g3 cannot be done".into(),
                    }),
                    Some("flaky") => {
                        counted.fetch_add(1, Ordering::SeqCst);
                        Err(SolveError {
                            code: SolveErrorCode::SolverError,
                            detail: "HiGHS failed".into(),
                        })
                    }
                    _ => model::solve_observed(req, observer),
                }
            },
        ),
        ..Options::default()
    })
    .await;
    let labelled = |label: &str| {
        let mut v: Value = serde_json::from_str(PAPER_5).unwrap();
        v["label"] = json!(label);
        v.to_string()
    };
    let panic = server.accept(&labelled("panic")).await;
    let infeasible = server.accept(&labelled("infeasible")).await;
    let flaky = server.accept(&labelled("flaky")).await;
    let fine = server.accept(PAPER_5).await;

    let plan = server.wait_final(&panic).await;
    assert_eq!(plan["status"], "failed");
    assert_eq!(plan["error"]["code"], "solver_error");
    assert!(!plan["error"]["detail"]
        .as_str()
        .unwrap()
        .contains("injected"));

    let plan = server.wait_final(&infeasible).await;
    assert_eq!(plan["status"], "failed");
    assert_eq!(plan["error"]["code"], "infeasible");
    assert_eq!(plan["error"]["detail"], "group g3 cannot be done");

    let plan = server.wait_final(&flaky).await;
    assert_eq!(plan["status"], "failed");
    assert_eq!(plan["error"]["code"], "solver_error");
    assert_eq!(
        calls.load(Ordering::SeqCst),
        3,
        "solver_error is tried 3 times"
    );

    assert_eq!(server.wait_final(&fine).await["status"], "succeeded");
    // Only that plan: the panic was not retried, and the one worker still serves.
    let db = server.db().await;
    let attempts = count(
        &db,
        &format!("SELECT attempts FROM jobs WHERE subject_id = '{panic}'"),
    )
    .await;
    assert_eq!(attempts, 1, "a panicking solve is not retried");
    assert_eq!(server.get("/readyz").await.status(), 200);
    let after = server.accept(PAPER_5).await;
    assert_eq!(server.wait_final(&after).await["status"], "succeeded");
    server.stop().await;
}

async fn list_pages_with_a_cursor(backend: Backend) {
    let (gate, server) = gated_server(backend).await;
    let mut ids = Vec::new();
    for _ in 0..5 {
        ids.push(server.accept(PAPER_5).await);
    }
    // The oldest is held running by the gate; the other four stay queued.
    server.wait_for(&ids[0], |s| s == "running").await;
    ids.reverse(); // newest first
    let mut seen = Vec::new();
    let mut url = server.url("/plans?limit=2");
    loop {
        let r = server.client.get(&url).send().await.unwrap();
        assert_eq!(r.status(), 200);
        let link = r
            .headers()
            .get("link")
            .map(|v| v.to_str().unwrap().to_string());
        let page: Value = r.json().await.unwrap();
        for p in page["plans"].as_array().unwrap() {
            seen.push(p["id"].as_str().unwrap().to_string());
        }
        match page["next_cursor"].as_str() {
            Some(cursor) => {
                let link = link.expect("a Link header with the next page");
                assert!(
                    link.contains(cursor) && link.ends_with("rel=\"next\""),
                    "{link}"
                );
                url = server.url(&format!("/plans?limit=2&cursor={cursor}"));
            }
            None => break,
        }
    }
    assert_eq!(seen, ids);
    let running: Value = server
        .get("/plans?status=running")
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(running["plans"].as_array().unwrap().len(), 1);
    gate.open();
    server.stop().await;
}

async fn operations_routes(backend: Backend) {
    let server = TestServer::start(Options::on(backend)).await;
    let id = server.accept(PAPER_5).await;
    server.wait_final(&id).await;
    assert_eq!(server.get("/healthz").await.status(), 200);
    assert_eq!(server.get("/readyz").await.status(), 200);
    let metrics = server.get("/metrics").await.text().await.unwrap();
    for name in [
        "amr_planner_queue_depth",
        "amr_planner_plans{status=\"succeeded\"}",
        "amr_planner_solve_seconds_bucket",
        "amr_planner_http_request_duration_seconds_bucket",
    ] {
        assert!(metrics.contains(name), "{name} missing from\n{metrics}");
    }
    let served: Value = server.get("/openapi.json").await.json().await.unwrap();
    assert_eq!(
        served,
        serde_json::to_value(amr_planner::http::openapi()).unwrap()
    );
    let docs = server.get("/docs/").await;
    assert_eq!(docs.status(), 200);
    assert!(docs.text().await.unwrap().contains("swagger"));
    server.stop().await;
}

/// A long solve shows its progress on `GET /plans/{id}` while it runs, and none once
/// it has ended.
async fn a_running_plan_shows_its_progress(backend: Backend) {
    let server = TestServer::start(Options {
        backend,
        workers: 1,
        ..Options::default()
    })
    .await;
    // 2000 varied groups in idle_only: polishing alone takes longer than the 3 s limit,
    // so the plan runs for about 3 s.
    let limit_ms = 3000.0;
    let body = crate::common::long_per_group_request(limit_ms / 1e3);
    let id = server.http.accept(&body).await;
    let mut seen = Vec::new();
    let last = loop {
        let plan = server.http.get_plan(&id).await;
        match plan["status"].as_str().unwrap() {
            "queued" => assert!(plan["progress"].is_null()),
            "running" => {
                if !plan["progress"].is_null() {
                    seen.push(plan["progress"].clone());
                }
            }
            _ => break plan,
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    };
    assert_eq!(last["status"], "succeeded");
    assert!(last["progress"].is_null());
    assert!(!seen.is_empty(), "no progress seen while the plan ran");
    for p in &seen {
        let phase = p["phase"].as_str().unwrap();
        assert!(
            ["building", "solving", "polishing", "estimating"].contains(&phase),
            "{p}"
        );
        let (elapsed, remaining) = (
            p["elapsed_ms"].as_f64().unwrap(),
            p["remaining_ms"].as_f64().unwrap(),
        );
        // Both read at the same report: while time is left they add up to the limit.
        if remaining > 0.0 {
            assert!((elapsed + remaining - limit_ms).abs() < 1.0, "{p}");
        }
        if let (Some(incumbent), Some(bound)) = (p["incumbent_ah"].as_f64(), p["bound_ah"].as_f64())
        {
            assert_eq!(phase, "solving");
            assert!(bound <= incumbent * (1.0 + 1e-9), "{p}");
        }
    }
    let result = &last["result"]["solver"];
    assert!(result["total_ms"].as_f64().unwrap() > 0.0);
    assert!(["time_limit", "deadline_in_polish"].contains(&result["stopped_by"].as_str().unwrap()));
}

/// DELETE removes the plan with everything stored with it: every route on its id is
/// then a 404, its Idempotency-Key makes a new plan, and a running plan's solve is
/// abandoned. Cancel keeps the record.
async fn delete_removes_a_plan_and_everything_with_it(backend: Backend) {
    let server = TestServer::start(Options {
        backend,
        workers: 1,
        configure: Box::new(|c| c.max_solve_time_s = 600),
        ..Options::default()
    })
    .await;
    let keyed = |key: &str| {
        server
            .http
            .client
            .post(server.http.url("/plans"))
            .header("content-type", "application/json")
            .header("idempotency-key", key.to_string())
            .body(PAPER_5)
            .send()
    };
    let first: Value = keyed("k-1").await.unwrap().json().await.unwrap();
    let id = first["id"].as_str().unwrap().to_string();
    assert_eq!(server.wait_final(&id).await["status"], "succeeded");
    let db = server.db().await;
    for table in [
        "plans",
        "jobs",
        "plan_results",
        "schedule_entries",
        "estimates",
    ] {
        let n = count(&db, &format!("SELECT COUNT(*) FROM {table}")).await;
        assert!(n > 0, "{table} is empty before the delete");
    }
    let r = server.delete(&format!("/plans/{id}")).await;
    assert_eq!(r.status(), 204);
    assert!(r.bytes().await.unwrap().is_empty());
    for table in [
        "plans",
        "jobs",
        "plan_results",
        "schedule_entries",
        "estimates",
    ] {
        let n = count(&db, &format!("SELECT COUNT(*) FROM {table}")).await;
        assert_eq!(n, 0, "{table} still holds rows of the deleted plan");
    }
    for path in [format!("/plans/{id}"), format!("/plans/{id}/soc.svg")] {
        assert_problem(server.get(&path).await, 404).await;
    }
    assert_problem(server.delete(&format!("/plans/{id}")).await, 404).await;
    assert_problem(server.post_empty(&format!("/plans/{id}/cancel")).await, 404).await;
    // The key is forgotten: the same key and body make a new plan.
    let again: Value = keyed("k-1").await.unwrap().json().await.unwrap();
    assert_ne!(again["id"], first["id"]);
    server.wait_final(again["id"].as_str().unwrap()).await;

    // A running solve that would take up to 600 s is abandoned by DELETE and by cancel:
    // the only worker then solves the next plan (wait_final gives up after its deadline).
    let long = crate::common::long_per_group_request(600.0);
    for how in ["delete", "cancel"] {
        let big = server.accept(&long).await;
        server.wait_for(&big, |s| s == "running").await;
        let r = if how == "delete" {
            server.delete(&format!("/plans/{big}")).await
        } else {
            server.post_empty(&format!("/plans/{big}/cancel")).await
        };
        assert!(r.status().is_success(), "{how}: {}", r.status());
        let next = server.accept(PAPER_5).await;
        assert_eq!(
            server.wait_final(&next).await["status"],
            "succeeded",
            "{how}"
        );
        if how == "cancel" {
            let plan = server.get_plan(&big).await;
            assert_eq!(plan["status"], "cancelled");
            assert!(plan["result"].is_null());
        }
    }
    server.stop().await;
}

/// `Prefer: wait=N` holds a GET until the plan is final: the answer is the final plan,
/// with `Preference-Applied` and `Vary: Prefer`; an unknown id is a 404 at once, and a
/// malformed preference is ignored.
async fn prefer_wait_returns_the_plan_once_it_is_final(backend: Backend) {
    let (gate, server, id) = one_plan_held_running(backend).await;
    let waiting = {
        let request = server
            .http
            .client
            .get(server.http.url(&format!("/plans/{id}")))
            .header("prefer", "respond-async, wait=20")
            .send();
        tokio::spawn(request)
    };
    // The waiter is held while the solve is gated.
    tokio::time::sleep(std::time::Duration::from_millis(300)).await;
    assert!(
        !waiting.is_finished(),
        "the wait returned before the plan ended"
    );
    gate.open();
    let r = waiting.await.unwrap().unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["preference-applied"], "wait=20");
    assert_eq!(r.headers()["vary"], "Prefer");
    let plan: Value = r.json().await.unwrap();
    assert_eq!(plan["status"], "succeeded");
    assert!(plan["result"]["decisions"]["target_soc"].is_number());

    // More than 60 s is clamped (and to the request timeout less 1 s).
    let r = server
        .http
        .client
        .get(server.http.url(&format!("/plans/{id}")))
        .header("prefer", "wait=3600")
        .send()
        .await
        .unwrap();
    let applied = r.headers()["preference-applied"]
        .to_str()
        .unwrap()
        .to_string();
    let n: u64 = applied.strip_prefix("wait=").unwrap().parse().unwrap();
    assert!(n <= 60, "{applied}");
    // Malformed: ignored, no Preference-Applied, but Vary still.
    let r = server
        .http
        .client
        .get(server.http.url(&format!("/plans/{id}")))
        .header("prefer", "wait=soon")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert!(r.headers().get("preference-applied").is_none());
    assert_eq!(r.headers()["vary"], "Prefer");
    // Unknown id: 404 without waiting.
    let r = server
        .http
        .client
        .get(server.http.url("/plans/no-such-plan"))
        .header("prefer", "wait=30")
        .send()
        .await
        .unwrap();
    assert_problem(r, 404).await;
    server.stop().await;
}

/// A 2 s retention sweeps a finished plan (it becomes a 404, and `/metrics` counts it)
/// and leaves the queued and the running ones alone.
async fn retention_sweeps_finished_plans_and_leaves_the_others(backend: Backend) {
    // Plans labelled "held" wait behind the gate; the others are solved at once.
    let gate = Gate::new();
    let held = gate.solve();
    let server = TestServer::start(Options {
        backend,
        workers: 1,
        solve: Arc::new(move |req: &PlanRequest, observer: Observer| {
            if req.label.as_deref() == Some("held") {
                held(req, observer)
            } else {
                model::solve_observed(req, observer)
            }
        }),
        configure: Box::new(|c| {
            c.retain_finished_for =
                amr_planner::retention::Retention(Some(std::time::Duration::from_secs(2)))
        }),
        ..Options::default()
    })
    .await;
    let done = server.accept(PAPER_5).await;
    assert_eq!(server.wait_final(&done).await["status"], "succeeded");
    let mut held_request: Value = serde_json::from_str(PAPER_5).unwrap();
    held_request["label"] = json!("held");
    let held_request = held_request.to_string();
    let running = server.accept(&held_request).await;
    server.wait_for(&running, |s| s == "running").await;
    let queued = server.accept(&held_request).await;
    // Wait for the sweep (every 0.5 s with a 2 s retention) to take the finished plan.
    let start = std::time::Instant::now();
    loop {
        let r = server.get(&format!("/plans/{done}")).await;
        if r.status() == 404 {
            break;
        }
        assert!(start.elapsed() < crate::common::DEADLINE, "never swept");
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    assert_eq!(server.get_plan(&running).await["status"], "running");
    assert_eq!(server.get_plan(&queued).await["status"], "queued");
    let metrics = server.get("/metrics").await.text().await.unwrap();
    let swept: f64 = metrics
        .lines()
        .find(|l| l.starts_with("amr_planner_plans_swept_total"))
        .and_then(|l| l.split_whitespace().last())
        .and_then(|v| v.parse().ok())
        .expect("the swept counter");
    assert!(swept >= 1.0, "{swept}");
    gate.open();
    for id in [&running, &queued] {
        assert_eq!(server.wait_final(id).await["status"], "succeeded");
    }
    server.stop().await;
}

/// A thousand clients waiting on one running plan do not hold the database pool: while
/// they wait, a new plan is accepted and read; when the plan ends, every one of them
/// gets it final.
async fn a_thousand_waiters_leave_the_database_pool_free(backend: Backend) {
    let _heavy = crate::common::heavy().await;
    // Two sockets per waiter in this process (client and server side).
    let want: libc::rlim_t = 8192;
    unsafe {
        let mut limit = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        libc::getrlimit(libc::RLIMIT_NOFILE, &mut limit);
        limit.rlim_cur = want.min(limit.rlim_max);
        libc::setrlimit(libc::RLIMIT_NOFILE, &limit);
    }
    let (gate, server, id) = one_plan_held_running(backend).await;
    let client = reqwest::Client::builder()
        .pool_max_idle_per_host(0)
        .build()
        .unwrap();
    let url = server.url(&format!("/plans/{id}"));
    let waiters: Vec<_> = (0..1000)
        .map(|_| {
            let request = client.get(&url).header("prefer", "wait=25").send();
            tokio::spawn(request)
        })
        .collect();
    tokio::time::sleep(std::time::Duration::from_millis(500)).await;
    // The pool still serves: a POST is stored and read back while all of them wait.
    let other = server.accept(PAPER_5).await;
    assert_eq!(server.get_plan(&other).await["status"], "queued");
    assert!(
        waiters.iter().all(|w| !w.is_finished()),
        "a waiter returned early"
    );
    gate.open();
    for waiter in waiters {
        let r = waiter.await.unwrap().unwrap();
        assert_eq!(r.status(), 200);
        let plan: Value = r.json().await.unwrap();
        assert_eq!(plan["status"], "succeeded");
    }
    server.stop().await;
}

/// A cursor is base64url text of at most 128 characters (docs/api.md, "List plans"):
/// anything else is a 400 on the API and on the list page, never a 500. Among them the
/// cursors that once panicked the handler, which sliced the text by bytes inside a
/// character: non-ASCII text whose byte length leaves a lone final byte.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_cursors_are_a_400_and_never_a_500() {
    let server = TestServer::start(Options::default()).await;
    server.wait_final(&server.accept(PAPER_5).await).await;
    let longest = "A".repeat(128);
    let too_long = "A".repeat(129);
    let very_long = "A".repeat(10_000);
    let bad = [
        // "aaaé": 5 bytes, so the old code cut at byte 4, inside the "é".
        "aaa%C3%A9",
        "%C3%A9",
        "AAAA%E2%82%AC",
        "%F0%9F%A6%80AAA",
        too_long.as_str(),
        very_long.as_str(),
        "AA%20A",
        "AA%2BA",
    ];
    for cursor in bad {
        let r = server.get(&format!("/plans?cursor={cursor}")).await;
        let body = assert_problem(r, 400).await;
        assert!(
            body["detail"].as_str().unwrap().contains("cursor"),
            "{body}"
        );
        let r = server.get(&format!("/ui/plans?cursor={cursor}")).await;
        assert_eq!(r.status(), 400, "/ui/plans?cursor={cursor}");
        let page = r.text().await.unwrap();
        assert!(page.contains("cursor"), "{page}");
    }
    // Odd-length base64url text, and the longest allowed, are cursors: a page each.
    for cursor in ["AAAAA", "zzz", longest.as_str()] {
        let r = server.get(&format!("/plans?cursor={cursor}")).await;
        assert_eq!(r.status(), 200, "/plans?cursor={cursor}");
        let r = server.get(&format!("/ui/plans?cursor={cursor}")).await;
        assert_eq!(r.status(), 200, "/ui/plans?cursor={cursor}");
    }
    server.stop().await;
}

/// A plan judged and optimised by a fitted cell (docs/model.md §3.4) is stored and read
/// back as the engine made it, `life_by_model` and the cell's linear costs included; an
/// unknown model is a 422 at `degradation.model`.
async fn a_fitted_cell_plan_is_stored_whole(backend: Backend) {
    let server = TestServer::start(Options::on(backend)).await;
    let mut body: Value = serde_json::from_str(PAPER_5).unwrap();
    body["decisions"] = json!("per_group");
    body["degradation"] = json!({"model": "nmc811_grsi_lgmj1"});
    let r = server.post_plan(&body.to_string()).await;
    assert_eq!(r.status(), 202);
    let accepted: Value = r.json().await.unwrap();
    let plan = server.wait_final(accepted["id"].as_str().unwrap()).await;
    assert_eq!(plan["status"], "succeeded", "{plan}");
    assert_eq!(plan["request"]["degradation"]["model"], "nmc811_grsi_lgmj1");
    let request: PlanRequest = serde_json::from_value(plan["request"].clone()).unwrap();
    let engine = serde_json::to_value(model::solve(&request).unwrap()).unwrap();
    let got = &plan["result"];
    for part in [
        "estimate",
        "baseline",
        "coefficients",
        "life_by_model",
        "schedule",
    ] {
        assert_numbers_match(&got[part], &engine[part], part);
    }
    let models: Vec<&str> = got["life_by_model"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["model"].as_str().unwrap())
        .collect();
    assert_eq!(
        models,
        ["paper", "lfp_gr_250ah", "nmc811_grsi_lgmj1", "nmc_lto_10ah"]
    );
    assert_eq!(
        got["life_by_model"][2]["plan_life_days"],
        got["estimate"]["projected_life_days"]
    );
    // A model that is not built in is a 422 that names the field.
    body["degradation"] = json!({"model": "nmc_nope"});
    let problem = assert_problem(server.post_plan(&body.to_string()).await, 422).await;
    assert_eq!(
        problem["errors"][0]["field"], "degradation.model",
        "{problem}"
    );
    server.stop().await;
}

on_both_backends! {
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_fitted_cell_plan_is_stored_whole,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    paper5_is_queued_solved_listed_and_charted,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    every_error_is_a_problem,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    idempotency_key_replays_and_rejects_another_body,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    full_queue_answers_503_and_stores_nothing,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    cancel_a_queued_and_a_running_plan,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    solve_failures_fail_the_plan_and_the_worker_lives_on,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    list_pages_with_a_cursor,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    operations_routes,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_running_plan_shows_its_progress,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    delete_removes_a_plan_and_everything_with_it,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    prefer_wait_returns_the_plan_once_it_is_final,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    retention_sweeps_finished_plans_and_leaves_the_others,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_thousand_waiters_leave_the_database_pool_free,
}
