//! The pages for people (issue 12) over plain HTTP against a real server on
//! 127.0.0.1: the redirect, the security headers, escaping of every user-supplied
//! string, the same-origin check of the form, the Basic key prompt with API keys on,
//! the self-refresh of an unfinished plan, and bad input answered as a page, never a
//! 500. `tests/ui_browser.rs` drives the same pages in Chromium.

use crate::common::{gated_server, one_plan_held_running, Backend, Options, TestServer, PAPER_5};
use amr_planner::http::plans::SVG_CSP;
use amr_planner::http::ui::PAGE_CSP;
use serde_json::{json, Value};

/// A label that would run if it were not escaped, with the other characters HTML
/// gives a meaning to.
const HOSTILE_LABEL: &str = r#"<script>document.title="pwned"</script> & "quotes" 'too'"#;

/// A client that does not follow redirects, to see the 303s.
fn no_redirects() -> reqwest::Client {
    reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap()
}

/// Asserts the headers every page carries.
fn assert_page_headers(r: &reqwest::Response) {
    let h = r.headers();
    assert_eq!(h["content-security-policy"], PAGE_CSP, "{}", r.url());
    assert_eq!(h["x-content-type-options"], "nosniff", "{}", r.url());
    assert_eq!(h["x-frame-options"], "DENY");
}

async fn html(r: reqwest::Response, status: u16) -> String {
    assert_eq!(r.status(), status, "{}", r.url());
    assert_page_headers(&r);
    assert!(
        r.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/html"),
        "{:?}",
        r.headers()
    );
    r.text().await.unwrap()
}

/// The form's body for `request`, as a browser encodes it.
fn form_body(request: &str) -> String {
    url::form_urlencoded::Serializer::new(String::new())
        .append_pair("request", request)
        .finish()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pages_escape_what_users_wrote_and_send_their_security_headers() {
    let server = TestServer::start(Options::default()).await;
    let c = no_redirects();

    let r = c.get(server.url("/ui")).send().await.unwrap();
    assert_eq!(r.status(), 303);
    assert_eq!(r.headers()["location"], "/ui/plans");

    let mut request: Value = serde_json::from_str(PAPER_5).unwrap();
    request["label"] = json!(HOSTILE_LABEL);
    request["task_groups"][0]["id"] = json!("<b>g1</b>");
    let id = server.accept(&request.to_string()).await;
    let plan = server.wait_final(&id).await;
    assert_eq!(plan["status"], "succeeded", "{plan}");

    let escaped_label = "&#60;script&#62;document.title=&#34;pwned&#34;&#60;/script&#62; &#38; &#34;quotes&#34; &#39;too&#39;";
    for path in ["/ui/plans".to_string(), format!("/ui/plans/{id}")] {
        let page = html(c.get(server.url(&path)).send().await.unwrap(), 200).await;
        assert!(!page.contains("<script"), "{path}: an unescaped script tag");
        assert!(!page.contains("<b>g1"), "{path}: an unescaped group id");
        assert!(
            page.contains(escaped_label),
            "{path}: the label is not shown escaped"
        );
    }
    let page = html(
        c.get(server.url(&format!("/ui/plans/{id}")))
            .send()
            .await
            .unwrap(),
        200,
    )
    .await;
    // The group id, in the schedule table and in the chart's labels.
    assert!(page.contains("&#60;b&#62;g1&#60;/b&#62;"), "schedule table");
    assert!(page.contains("&lt;b&gt;g1&lt;/b&gt;"), "chart label");
    // The request, shown as JSON text, is escaped too.
    assert!(page.contains("&#60;script&#62;document.title=\\&#34;pwned"));

    // soc.svg escapes the label and cannot run anything.
    let r = c
        .get(server.url(&format!("/plans/{id}/soc.svg")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-security-policy"], SVG_CSP);
    assert_eq!(
        SVG_CSP, "default-src 'none'; style-src 'unsafe-inline'",
        "the policy docs/api.md names"
    );
    assert_eq!(r.headers()["x-content-type-options"], "nosniff");
    let svg = r.text().await.unwrap();
    assert!(!svg.contains("<script") && !svg.contains("<b>"));
    assert!(svg.contains("State of charge: &lt;script&gt;document.title=&quot;pwned&quot;&lt;/script&gt; &amp; &quot;quotes&quot; &apos;too&apos;"));

    // The stylesheet is served from the binary.
    let r = c.get(server.url("/ui/style.css")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert!(r.headers()["content-type"]
        .to_str()
        .unwrap()
        .starts_with("text/css"));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_form_refuses_cross_origin_posts_and_lists_every_violation() {
    let server = TestServer::start(Options::default()).await;
    let c = no_redirects();
    let host = server.base.trim_start_matches("http://").to_string();
    let post = |origin: Option<&str>, site: Option<&str>, body: String| {
        let mut r = c
            .post(server.url("/ui/plans"))
            .header("content-type", "application/x-www-form-urlencoded")
            .body(body);
        if let Some(o) = origin {
            r = r.header("origin", o);
        }
        if let Some(s) = site {
            r = r.header("sec-fetch-site", s);
        }
        r.send()
    };
    let plans = || async {
        let list: Value = server.get("/plans").await.json().await.unwrap();
        list["plans"].as_array().unwrap().len()
    };

    // Cross-site: refused, and nothing is stored.
    let page = html(
        post(Some("http://evil.example"), None, form_body(PAPER_5))
            .await
            .unwrap(),
        403,
    )
    .await;
    assert!(page.contains("another origin"), "{page}");
    let r = post(
        Some(&format!("http://{host}")),
        Some("cross-site"),
        form_body(PAPER_5),
    )
    .await
    .unwrap();
    html(r, 403).await;
    let r = post(None, Some("same-site"), form_body(PAPER_5))
        .await
        .unwrap();
    html(r, 403).await;
    assert_eq!(plans().await, 0);

    // Same origin: 303 to the plan's page, the plan made as POST /plans makes it.
    let r = post(
        Some(&format!("http://{host}")),
        Some("same-origin"),
        form_body(PAPER_5),
    )
    .await
    .unwrap();
    assert_eq!(r.status(), 303);
    let location = r.headers()["location"].to_str().unwrap().to_string();
    let id = location.strip_prefix("/ui/plans/").unwrap();
    let plan = server.wait_final(id).await;
    assert_eq!(plan["status"], "succeeded");
    let target = plan["result"]["decisions"]["target_soc"].as_f64().unwrap();
    assert!((target - 0.59).abs() < 1e-9, "{target}");
    assert_eq!(plans().await, 1);

    // Invalid: the form again, 422, the text kept (escaped), every violation by path.
    let mut bad: Value = serde_json::from_str(PAPER_5).unwrap();
    bad["task_groups"][0]["distance_m"] = json!(-5);
    bad["task_groups"][3]["window_s"] = json!(0);
    bad["vehicle"] = json!({"capacity": 10});
    let text = serde_json::to_string_pretty(&bad).unwrap();
    let page = html(post(None, None, form_body(&text)).await.unwrap(), 422).await;
    assert!(page.contains("vehicle.capacity"), "{page}");
    // Unknown fields are reported first and alone (as the API does): fix, send again.
    bad["vehicle"] = json!({});
    let text = serde_json::to_string_pretty(&bad).unwrap();
    let page = html(post(None, None, form_body(&text)).await.unwrap(), 422).await;
    for field in ["task_groups[0].distance_m", "task_groups[3].window_s"] {
        assert!(
            page.contains(&format!("<code class=\"field\">{field}</code>")),
            "{field}: {page}"
        );
    }
    let api = server.post_plan(&text).await;
    let problem: Value = api.json().await.unwrap();
    assert_eq!(
        page.matches("<code class=\"field\">").count(),
        problem["errors"].as_array().unwrap().len(),
        "as many as the API's problem lists"
    );
    let kept = text
        .replace('&', "&#38;")
        .replace('"', "&#34;")
        .replace('<', "&#60;")
        .replace('>', "&#62;");
    assert!(page.contains(&kept), "the text is kept");

    // Not JSON: 400, the form again with the parser's message.
    let page = html(
        post(None, None, form_body("{\"task_groups\": ["))
            .await
            .unwrap(),
        400,
    )
    .await;
    assert!(page.contains("The text is not JSON"), "{page}");
    assert!(page.contains("{&#34;task_groups&#34;: ["));

    // Not a form: 415, a page.
    let r = c
        .post(server.url("/ui/plans"))
        .header("content-type", "application/json")
        .body(PAPER_5)
        .send()
        .await
        .unwrap();
    html(r, 415).await;
    assert_eq!(plans().await, 1, "nothing else was stored");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_input_is_a_page_and_never_a_500() {
    let server = TestServer::start(Options::default()).await;
    let c = no_redirects();
    for (path, status) in [
        ("/ui/plans/no-such-plan", 404),
        ("/ui/plans?status=bogus", 400),
        ("/ui/plans?cursor=%21%21%21", 400),
        ("/ui/plans?status=&cursor=", 200),
        ("/ui/plans?status=failed", 200),
        ("/ui/plans?cursor=AAAA", 200),
        ("/ui/plans/new", 200),
        ("/ui/plans/%3Cscript%3E", 404),
    ] {
        let page = html(c.get(server.url(path)).send().await.unwrap(), status).await;
        assert!(!page.contains("<script"), "{path}");
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unfinished_plan_refreshes_itself() {
    let (gate, server, id) = one_plan_held_running(Backend::Sqlite).await;
    let path = format!("/ui/plans/{id}");
    let page = html(
        server.client.get(server.url(&path)).send().await.unwrap(),
        200,
    )
    .await;
    assert!(page.contains("<meta http-equiv=\"refresh\" content=\"2\">"));
    assert!(page.contains("<span id=\"status\" class=\"badge running\">running</span>"));
    gate.open();
    server.wait_final(&id).await;
    let page = html(
        server.client.get(server.url(&path)).send().await.unwrap(),
        200,
    )
    .await;
    assert!(!page.contains("http-equiv=\"refresh\""));
    assert!(page.contains("badge succeeded"));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_api_keys_the_pages_ask_for_the_key_as_the_basic_password() {
    const KEY: &str = "planner-key-7c1d9e2b4a";
    let dir = tempfile::tempdir().unwrap();
    let keys = dir.path().join("api-keys");
    std::fs::write(
        &keys,
        amr_planner::http::auth::hash_key(KEY).unwrap() + "\n",
    )
    .unwrap();
    let server = TestServer::start(Options {
        configure: Box::new(move |c| c.api_keys_file = Some(keys)),
        ..Options::default()
    })
    .await;
    let c = no_redirects();
    for path in [
        "/ui",
        "/ui/plans",
        "/ui/plans/new",
        "/ui/style.css",
        "/ui/shifts",
        "/ui/shifts/some-id",
    ] {
        let r = c.get(server.url(path)).send().await.unwrap();
        assert_eq!(r.status(), 401, "{path}");
        assert_eq!(
            r.headers()["www-authenticate"],
            "Basic realm=\"amr-planner\", charset=\"UTF-8\"",
            "{path}"
        );
        assert_page_headers(&r);
        let r = c
            .get(server.url(path))
            .basic_auth("shift-lead", Some("wrong-key-0000000000"))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 401, "{path}");
    }
    let page = html(
        c.get(server.url("/ui/plans"))
            .basic_auth("shift-lead", Some(KEY))
            .send()
            .await
            .unwrap(),
        200,
    )
    .await;
    assert!(page.contains("<h1>Plans</h1>"));
    // The form posts with the same credentials; the API still wants its bearer key.
    let r = c
        .post(server.url("/ui/plans"))
        .basic_auth("", Some(KEY))
        .header("content-type", "application/x-www-form-urlencoded")
        .body(form_body(PAPER_5))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 303);
    let r = c
        .get(server.url("/plans"))
        .basic_auth("", Some(KEY))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 401, "the API takes no Basic credentials");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failed_plan_says_why_and_a_cancelled_one_says_so() {
    use amr_planner::model::budget::Observer;
    use amr_planner::model::{PlanRequest, PlanResult, SolveError, SolveErrorCode};
    let fail: amr_planner::store::Engine<amr_planner::store::Plans> = std::sync::Arc::new(
        |_: &PlanRequest, _: Observer| -> Result<PlanResult, SolveError> {
            Err(SolveError {
                code: SolveErrorCode::Infeasible,
                detail: "group <g3> cannot keep the reserve".into(),
            })
        },
    );
    let server = TestServer::start(Options {
        solve: fail,
        ..Options::default()
    })
    .await;
    let id = server.accept(PAPER_5).await;
    let plan = server.wait_final(&id).await;
    assert_eq!(plan["status"], "failed");
    let page = html(server.get(&format!("/ui/plans/{id}")).await, 200).await;
    assert!(page.contains("badge failed"));
    assert!(page.contains("No plan: <code>infeasible</code>"), "{page}");
    assert!(page.contains("group &#60;g3&#62; cannot keep the reserve"));
    assert!(!page.contains("id=\"chart\""), "no result, no chart");
    assert!(!page.contains("http-equiv=\"refresh\""));
    // soc.svg of a plan without a result is a 409 problem; the page links it anyway.
    assert_eq!(
        server.get(&format!("/plans/{id}/soc.svg")).await.status(),
        409
    );
    server.stop().await;

    let (gate, server) = gated_server(Backend::Sqlite).await;
    let id = server.accept(PAPER_5).await;
    let r = server.post_empty(&format!("/plans/{id}/cancel")).await;
    assert_eq!(r.status(), 200);
    gate.open();
    let page = html(server.get(&format!("/ui/plans/{id}")).await, 200).await;
    assert!(page.contains("badge cancelled"));
    assert!(page.contains("was cancelled before it finished"));
    let list = html(server.get("/ui/plans?status=cancelled").await, 200).await;
    assert!(list.contains(&format!("/ui/plans/{id}")));
    assert!(list.contains("<option value=\"cancelled\" selected>"));
    let list = html(server.get("/ui/plans?status=succeeded").await, 200).await;
    assert!(!list.contains(&format!("/ui/plans/{id}")));
    assert!(list.contains("No succeeded plans yet."));
    server.stop().await;
}

/// The fleet plan page (docs/ui.md): the Gantt chart inline, the comparisons and the
/// robots in tables, the label escaped; the list page links it; an unknown id is a 404
/// page.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_fleet_plan_page_shows_its_gantt_chart_comparisons_and_robots() {
    let server = TestServer::start(Options::default()).await;
    let mut request: Value =
        serde_json::from_str(include_str!("../../examples/fleet-night-shift.json")).unwrap();
    request["label"] = json!(HOSTILE_LABEL);
    let r = reqwest::Client::new()
        .post(server.url("/fleet-plans"))
        .header("content-type", "application/json")
        .body(request.to_string())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let done: Value = reqwest::Client::new()
        .get(server.url(&format!("/fleet-plans/{id}")))
        .header("prefer", "wait=20")
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(done["status"], "succeeded");

    let page = html(server.get(&format!("/ui/fleet-plans/{id}")).await, 200).await;
    assert!(
        !page.contains("<script>document.title"),
        "the label is escaped"
    );
    assert!(page.contains("&lt;script&gt;"));
    assert!(page.contains("<figure class=\"chart\" id=\"gantt\">"));
    assert_eq!(
        page.matches("class=\"soc\"").count(),
        4,
        "a SOC line per robot"
    );
    let comparisons = page.split("id=\"comparisons\"").nth(1).unwrap();
    let comparisons = comparisons.split("</table>").next().unwrap();
    for name in ["plan", "dispatcher", "charger_unaware", "threshold"] {
        assert!(
            comparisons.contains(&format!("<code>{name}</code>")),
            "{name}"
        );
    }
    let saving = done["result"]["savings"]["dispatcher"]["objective_pct"]
        .as_f64()
        .unwrap();
    assert!(
        comparisons.contains(&format!("{saving:.1} %")),
        "{comparisons}"
    );
    let robots = page.split("id=\"robots\"").nth(1).unwrap();
    assert_eq!(
        robots
            .split("</table>")
            .next()
            .unwrap()
            .matches("<tr>")
            .count(),
        5
    );

    let list = html(server.get("/ui/plans").await, 200).await;
    assert!(list.contains(&format!("href=\"/ui/fleet-plans/{id}\"")));
    let missing = html(server.get("/ui/fleet-plans/nope").await, 404).await;
    assert!(missing.contains("no fleet plan"), "{missing}");
    server.stop().await;
}

/// A whole number as the pages group it, with narrow no-break spaces (`5 990`).
fn thousands(x: f64) -> String {
    let digits = format!("{}", x.round().abs() as u64);
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push('\u{202F}');
        }
        out.push(c);
    }
    if x.round() < 0.0 {
        format!("−{out}")
    } else {
        out
    }
}

/// `text` as askama escapes it in an `.html` template.
fn escaped(text: &str) -> String {
    text.replace('&', "&#38;")
        .replace('"', "&#34;")
        .replace('\'', "&#39;")
        .replace('<', "&#60;")
        .replace('>', "&#62;")
}

/// The plan page's table of lives by degradation model (docs/ui.md): a row per built-in
/// model in the order of `life_by_model`, the request's model marked, each life in
/// years and days as the JSON has it, and the tested-range phrases shown as text under a
/// flag. A result stored without `life_by_model` (an old plan) has no table.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_plan_page_shows_the_life_under_every_degradation_model() {
    use amr_planner::model::budget::Observer;
    use amr_planner::model::{PlanRequest, PlanResult, SolveError};
    let server = TestServer::start(Options::default()).await;
    let mut request: Value = serde_json::from_str(PAPER_5).unwrap();
    request["degradation"] = json!({"model": "lfp_gr_250ah"});
    let id = server.accept(&request.to_string()).await;
    let plan = server.wait_final(&id).await;
    assert_eq!(plan["status"], "succeeded", "{plan}");
    let lives = plan["result"]["life_by_model"].as_array().unwrap();
    let mut names: Vec<&str> = lives.iter().map(|l| l["model"].as_str().unwrap()).collect();
    names.sort_unstable();
    assert_eq!(
        names,
        ["lfp_gr_250ah", "nmc811_grsi_lgmj1", "nmc_lto_10ah", "paper"]
    );

    let page = html(server.get(&format!("/ui/plans/{id}")).await, 200).await;
    let table = page
        .split("<table class=\"life\" id=\"life-by-model\">")
        .nth(1)
        .expect("the table of lives by model")
        .split("</table>")
        .next()
        .unwrap();
    let rows: Vec<&str> = table.split("<tr class=\"model").skip(1).collect();
    assert_eq!(rows.len(), lives.len(), "a row per model: {table}");
    let mut flagged = 0;
    for (life, row) in lives.iter().zip(&rows) {
        let name = life["model"].as_str().unwrap();
        assert!(
            row.contains(&format!("<code>{name}</code>")),
            "{name}: {row}"
        );
        assert_eq!(
            row.contains("(chosen)"),
            name == "lfp_gr_250ah",
            "only the request's model is marked: {row}"
        );
        for side in ["plan", "baseline"] {
            let cell = row
                .split(&format!("<td class=\"fig {side}\">"))
                .nth(1)
                .unwrap_or_else(|| panic!("{name}: no {side} cell: {row}"))
                .split("</td>")
                .next()
                .unwrap();
            let days = life[format!("{side}_life_days")].as_f64().unwrap();
            for figure in [
                format!("{:.1} years", days / 365.25),
                format!("{} days", thousands(days)),
            ] {
                assert!(cell.contains(&figure), "{name} {side}: {figure} in {cell}");
            }
            let phrases = life[format!("{side}_outside_tested_range")]
                .as_array()
                .unwrap();
            assert_eq!(
                cell.contains("⚠ outside tested range"),
                !phrases.is_empty(),
                "{name} {side}: {cell}"
            );
            for phrase in phrases {
                let li = format!("<li>{}</li>", escaped(phrase.as_str().unwrap()));
                assert!(cell.contains(&li), "{name} {side}: {li} in {cell}");
                flagged += 1;
            }
        }
        if let Some(note) = life["note"].as_str() {
            assert!(row.contains(&escaped(note)), "{name}: the note in {row}");
        }
    }
    let lfp = lives.iter().find(|l| l["model"] == "lfp_gr_250ah").unwrap();
    assert!(
        !lfp["plan_outside_tested_range"]
            .as_array()
            .unwrap()
            .is_empty(),
        "paper-5's plan leaves the LFP cell's tested range: {lfp}"
    );
    assert!(flagged > 0);
    server.stop().await;

    // A result without `life_by_model`, as stored before the models existed.
    let old: amr_planner::store::Engine<amr_planner::store::Plans> = std::sync::Arc::new(
        |request: &PlanRequest, observer: Observer| -> Result<PlanResult, SolveError> {
            let mut result = amr_planner::model::solve_observed(request, observer)?;
            result.life_by_model.clear();
            Ok(result)
        },
    );
    let server = TestServer::start(Options {
        solve: old,
        ..Options::default()
    })
    .await;
    let id = server.accept(PAPER_5).await;
    let plan = server.wait_final(&id).await;
    assert_eq!(plan["status"], "succeeded", "{plan}");
    assert_eq!(plan["result"]["life_by_model"], json!([]));
    let page = html(server.get(&format!("/ui/plans/{id}")).await, 200).await;
    assert!(
        page.contains("id=\"compare\""),
        "the rest of the page is there"
    );
    assert!(
        !page.contains("id=\"life-by-model\""),
        "no table without lives"
    );
    server.stop().await;
}

/// A plan that shortens the battery's projected life (one horizon's objective with the
/// guard off, on a per-group request where that loses 7 % of life while fading 24 % less)
/// says so in words and in red, never as a saving; the same request under the default
/// aim and guard has no loss (docs/model.md §3.5, docs/ui.md).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_plan_that_shortens_the_life_says_so_in_red() {
    let server = TestServer::start(Options::default()).await;
    let c = no_redirects();
    let groups = json!([{"distance_m": 7853, "window_s": 12393}, {"distance_m": 10662, "window_s": 7849},
                        {"distance_m": 3317, "window_s": 11156}, {"distance_m": 7630, "window_s": 14328},
                        {"distance_m": 3942, "window_s": 10946}, {"distance_m": 8764, "window_s": 12814}]);
    let horizon = json!({"decisions": "per_group", "task_groups": groups,
                         "objective": {"aim": "horizon", "baseline_guard": false}});
    let life = json!({"decisions": "per_group", "task_groups": groups});
    for (request, loses) in [(horizon, true), (life, false)] {
        let id = server.accept(&request.to_string()).await;
        let plan = server.wait_final(&id).await;
        assert_eq!(plan["status"], "succeeded", "{plan}");
        let days = plan["result"]["savings"]["life_days"].as_f64().unwrap();
        assert_eq!(days < 0.0, loses, "{}", plan["result"]["savings"]);
        let page = html(
            c.get(server.url(&format!("/ui/plans/{id}")))
                .send()
                .await
                .unwrap(),
            200,
        )
        .await;
        let verdict = page
            .split("id=\"verdict\">")
            .nth(1)
            .and_then(|rest| rest.split("</p>").next())
            .unwrap();
        assert_eq!(verdict.contains("shorter"), loses, "{verdict}");
        assert_eq!(page.contains("class=\"verdict loss\""), loses);
        assert_eq!(page.contains("<li class=\"stat bad\" id=\"life\">"), loses);
        assert_eq!(page.contains("num saving bad"), loses);
        if loses {
            // The fade saved this horizon is still drawn as a saving; the loss in days and
            // in % carries a minus sign, not a hyphen.
            assert!(page.contains("<li class=\"stat good\" id=\"fade-saving\">"));
            assert!(
                page.contains(" days (−") && !page.contains("(-"),
                "a hyphen for minus"
            );
        }
    }
}

/// Registers `amr-01` to `amr-03` (acme / SN-01 … SN-03) in the store of the server at
/// `database_url` and feeds it what the listener would: SN-01 online at SOC 0.62 and
/// health 96 %, SN-02 at 0.41 and 88.5 % whose connection broke (its last will), no
/// state from SN-03 but a dropped message with markup in its reason, and a state from
/// SN-99, which no robot is registered with.
pub async fn seed_robots(database_url: &str) {
    use amr_planner::model::robot::RobotRegistration;
    use amr_planner::store::Store;
    use amr_planner::vda5050::{
        ConnectionReport, ConnectionState, Report, RobotKey, StateReading, StateReport,
    };
    let store = Store::connect(database_url).await.unwrap();
    let key = |serial: &str| RobotKey {
        manufacturer: "acme".into(),
        serial_number: serial.into(),
    };
    for (id, serial) in [
        ("amr-01", "SN-01"),
        ("amr-02", "SN-02"),
        ("amr-03", "SN-03"),
    ] {
        let registration: RobotRegistration = serde_json::from_value(json!({
            "vda5050": {"manufacturer": "acme", "serial_number": serial},
            "vehicle": {"capacity_ah": 100, "reserve_soc": 0.2},
        }))
        .unwrap();
        store.register_robot(id, &registration).await.unwrap();
    }
    let now = chrono::Utc::now();
    let state = |serial: &str, soc: f64, health: f64| {
        Report::State(StateReport {
            robot: key(serial),
            reading: StateReading {
                header_id: 1,
                observed_at: now,
                soc,
                state_of_health_pct: Some(health),
                charging: true,
                driving: false,
                operating_mode: "AUTOMATIC".into(),
                fatal_errors: vec![],
            },
            action_states: vec![],
        })
    };
    let connection = |serial: &str, state: ConnectionState| {
        Report::Connection(ConnectionReport {
            robot: key(serial),
            header_id: 2,
            observed_at: now,
            state,
        })
    };
    for report in [
        state("SN-01", 0.62, 96.0),
        connection("SN-01", ConnectionState::Online),
        state("SN-02", 0.41, 88.5),
        connection("SN-02", ConnectionState::ConnectionBroken),
        state("SN-99", 0.5, 90.0),
    ] {
        store.ingest(&report, now).await.unwrap();
    }
    store
        .record_invalid(&key("SN-03"), "<script>alert(1)</script> is not JSON", now)
        .await
        .unwrap();
}

/// `/ui/robots` lists the registered robots with their live state, as the store holds
/// it from the listener's reports: a usable robot with its SOC, health, connection and
/// age; one whose connection broke (its last will) and one never seen, each with why
/// not; a dropped message's reason escaped; and an identity heard but not registered.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_robots_page_shows_live_state_and_why_not() {
    let server = TestServer::start(Options::default()).await;
    seed_robots(&server.database_url).await;
    let page = html(server.get("/ui/robots").await, 200).await;
    assert!(
        page.contains(r#"<a href="/ui/robots">Robots</a>"#),
        "the navigation links it"
    );
    let row = |id: &str| {
        page.split_once(&format!(">{id}</a>"))
            .and_then(|(_, rest)| rest.split_once("</tr>"))
            .map(|(row, _)| row.to_string())
            .unwrap_or_else(|| panic!("{id}: {page}"))
    };
    let usable = row("amr-01");
    for cell in [
        "acme / SN-01",
        ">usable<",
        "62.0 %",
        "96.0 %",
        "ONLINE",
        "AUTOMATIC",
        "charging",
    ] {
        assert!(usable.contains(cell), "{cell}: {usable}");
    }
    let broken = row("amr-02");
    for cell in [
        "not usable: connection broken",
        "last will",
        "41.0 %",
        "88.5 %",
        "CONNECTIONBROKEN",
    ] {
        assert!(broken.contains(cell), "{cell}: {broken}");
    }
    let unseen = row("amr-03");
    assert!(unseen.contains("not usable: not seen"), "{unseen}");
    assert!(
        !page.contains("<script>alert"),
        "a dropped message's reason is escaped"
    );
    assert!(
        unseen.contains("&#60;script&#62;alert(1)&#60;/script&#62; is not JSON"),
        "{unseen}"
    );
    // Heard, not registered.
    let (_, heard) = page
        .split_once("id=\"unregistered\"")
        .expect("the sightings table");
    assert!(heard.contains("SN-99"), "{heard}");
    server.stop().await;
}
