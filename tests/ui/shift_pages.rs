//! The shift pages (`/ui/shifts`, `/ui/shifts/{id}`) and `GET /shifts/{id}/gantt.svg`
//! over plain HTTP against a real server on 127.0.0.1: a shift made through the API of
//! two registered robots whose live states the store holds as the listener writes them,
//! one of which then loses its connection (its last will), so that the shift revises;
//! the list, the page's chart with its line at now, its revisions with their reasons,
//! triggers and fleet plans, its groups and its robots' live state with why not; the
//! label escaped everywhere; the chart's headers; bad input answered as pages.
//! `browser.rs` reads the same page in Chromium.

use std::time::{Duration, Instant};

use crate::common::{Options, TestServer};
use amr_planner::http::plans::SVG_CSP;
use amr_planner::http::ui::PAGE_CSP;
use serde_json::{json, Value};

/// A label that would run if it were not escaped.
pub const SHIFT_LABEL: &str = r#"<script>document.title="pwned"</script> night & "hall 2""#;

/// How long a shift has to plan.
const DEADLINE: Duration = Duration::from_secs(90);

/// A test server whose live states stay fresh for the whole test.
pub async fn shift_server() -> TestServer {
    TestServer::start(Options {
        configure: Box::new(|c| c.vda5050_stale_after_s = 3600),
        ..Options::default()
    })
    .await
}

async fn get_json(server: &TestServer, path: &str) -> Value {
    let r = server.http.get(path).await;
    assert_eq!(r.status(), 200, "GET {path}");
    r.json().await.unwrap()
}

/// Polls shift `id` until `done` holds.
async fn wait_shift(server: &TestServer, id: &str, what: &str, done: impl Fn(&Value) -> bool) {
    let start = Instant::now();
    loop {
        let shift = get_json(server, &format!("/shifts/{id}")).await;
        if done(&shift) {
            return;
        }
        assert!(start.elapsed() < DEADLINE, "{what}: {shift:#}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Registers `amr-01` and `amr-02` (acme / SH-01, SH-02) with live states at SOC 0.8
/// and 0.7, starts a shift of three groups on them through `POST /shifts`, waits for
/// revision 0, then breaks amr-02's connection (its last will) and waits for the
/// revision that causes. The shift's id.
pub async fn seed_shift(server: &TestServer) -> String {
    use amr_planner::model::robot::RobotRegistration;
    use amr_planner::store::Store;
    use amr_planner::vda5050::{
        ConnectionReport, ConnectionState, Report, RobotKey, StateReading, StateReport,
    };
    let store = Store::connect(&server.database_url).await.unwrap();
    let key = |serial: &str| RobotKey {
        manufacturer: "acme".into(),
        serial_number: serial.into(),
    };
    let robots = [("amr-01", "SH-01", 0.8), ("amr-02", "SH-02", 0.7)];
    let now = chrono::Utc::now();
    for (id, serial, soc) in robots {
        let registration: RobotRegistration = serde_json::from_value(json!({
            "vda5050": {"manufacturer": "acme", "serial_number": serial},
            "vehicle": {"capacity_ah": 100, "nominal_voltage_v": 48, "reserve_soc": 0.2},
        }))
        .unwrap();
        store.register_robot(id, &registration).await.unwrap();
        for report in [
            Report::State(StateReport {
                robot: key(serial),
                reading: StateReading {
                    header_id: 1,
                    observed_at: now,
                    soc,
                    state_of_health_pct: Some(95.0),
                    charging: false,
                    driving: false,
                    operating_mode: "AUTOMATIC".into(),
                    fatal_errors: vec![],
                },
                action_states: vec![],
            }),
            Report::Connection(ConnectionReport {
                robot: key(serial),
                header_id: 2,
                observed_at: now,
                state: ConnectionState::Online,
            }),
        ] {
            store.ingest(&report, now).await.unwrap();
        }
    }
    let body = json!({
        "label": SHIFT_LABEL,
        "horizon_s": 14400,
        "robots": [{"id": "amr-01", "live": true}, {"id": "amr-02", "live": true}],
        "chargers": [{"id": "c0"}],
        "task_groups": [
            {"id": "g1", "distance_m": 3000, "release_s": 0},
            {"id": "g2", "distance_m": 2500, "release_s": 1800},
            {"id": "g3", "distance_m": 3000, "release_s": 3600},
        ],
        "solver": {"time_limit_s": 2},
        "replan": {"soc_tolerance": 0.05, "min_interval_s": 1, "lead_s": 2},
    });
    let r = reqwest::Client::new()
        .post(server.http.url("/shifts"))
        .header("content-type", "application/json")
        .body(body.to_string())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let shift: Value = r.json().await.unwrap();
    let id = shift["id"].as_str().unwrap().to_string();
    wait_shift(server, &id, "revision 0", |s| {
        s["current"]["status"] == "succeeded"
    })
    .await;
    let broken = Report::Connection(ConnectionReport {
        robot: key("SH-02"),
        header_id: 3,
        observed_at: chrono::Utc::now(),
        state: ConnectionState::ConnectionBroken,
    });
    store.ingest(&broken, chrono::Utc::now()).await.unwrap();
    wait_shift(server, &id, "the revision of amr-02's last will", |s| {
        s["current"]["revision"] == 1 && s["current"]["status"] == "succeeded"
    })
    .await;
    id
}

fn assert_page_headers(r: &reqwest::Response) {
    let h = r.headers();
    assert_eq!(h["content-security-policy"], PAGE_CSP, "{}", r.url());
    assert_eq!(h["x-content-type-options"], "nosniff", "{}", r.url());
    assert_eq!(h["x-frame-options"], "DENY");
}

async fn html(r: reqwest::Response, status: u16) -> String {
    assert_eq!(r.status(), status, "{}", r.url());
    assert_page_headers(&r);
    r.text().await.unwrap()
}

/// The label as askama escapes it.
const ESCAPED_LABEL: &str =
    "&#60;script&#62;document.title=&#34;pwned&#34;&#60;/script&#62; night &#38; &#34;hall 2&#34;";

/// `/ui/shifts` lists the shift; `/ui/shifts/{id}` shows its chart with the line at
/// now, both revisions (start, then amr-02's last will, with its trigger and fleet
/// plan), its groups, and its robots' live state with why amr-02 is not usable; the
/// label is escaped on both and in `gantt.svg`, which carries the charts' headers.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_shift_pages_show_the_chart_revisions_and_live_robots() {
    let server = shift_server().await;
    let id = seed_shift(&server).await;
    let shift = get_json(&server, &format!("/shifts/{id}")).await;

    let list = html(server.http.get("/ui/shifts").await, 200).await;
    assert!(
        list.contains(r#"<a href="/ui/shifts">Shifts</a>"#),
        "the navigation links it"
    );
    assert!(
        list.contains(&format!("href=\"/ui/shifts/{id}\"")),
        "{list}"
    );
    assert!(!list.contains("<script"), "an unescaped label");
    assert!(list.contains(ESCAPED_LABEL), "{list}");
    for cell in [">active<", "4 h", "1 (succeeded)"] {
        assert!(list.contains(cell), "{cell}: {list}");
    }

    let page = html(server.http.get(&format!("/ui/shifts/{id}")).await, 200).await;
    assert!(!page.contains("<script"), "an unescaped label");
    assert!(page.contains(ESCAPED_LABEL));
    assert!(
        page.contains("&lt;script&gt;document.title"),
        "the chart's title"
    );
    assert!(page.contains(r#"<meta http-equiv="refresh" content="10">"#));
    // The chart: a row per robot and charger, the line at now.
    let (_, chart) = page.split_once("id=\"gantt\"").expect("the chart");
    let chart = chart.split_once("</figure>").unwrap().0;
    assert_eq!(chart.matches("<line class=\"now\"").count(), 1, "{chart}");
    for row in [">amr-01</text>", ">amr-02</text>", ">c0</text>"] {
        assert!(chart.contains(row), "{row}");
    }
    // The revisions, newest first, each with its reason, triggers and fleet plan.
    let row = |html: &str, from: &str| {
        html.split_once(from)
            .and_then(|(_, rest)| rest.split_once("</tr>"))
            .map(|(row, _)| row.to_string())
            .unwrap_or_else(|| panic!("{from}: {html}"))
    };
    let revisions = shift["revisions"].as_array().unwrap();
    assert_eq!(revisions.len(), 2, "{shift:#}");
    let rev1 = row(&page, "id=\"revision-1\"");
    for cell in [
        "(current)",
        "succeeded",
        "robot unusable",
        "robot unusable of amr-02",
    ] {
        assert!(rev1.contains(cell), "{cell}: {rev1}");
    }
    let rev0 = row(&page, "id=\"revision-0\"");
    assert!(rev0.contains("start of the shift"), "{rev0}");
    for r in revisions {
        let plan = r["fleet_plan"].as_str().unwrap();
        assert!(
            page.contains(&format!("href=\"/ui/fleet-plans/{plan}\"")),
            "{plan}"
        );
    }
    assert!(page.find("id=\"revision-1\"") < page.find("id=\"revision-0\""));
    // The groups, where the API says they are.
    for g in shift["groups"].as_array().unwrap() {
        let cells = row(
            &page,
            &format!(
                "<th scope=\"row\" class=\"id\">{}</th>",
                g["id"].as_str().unwrap()
            ),
        );
        let state = g["state"].as_str().unwrap().replace('_', " ");
        assert!(cells.contains(&format!(">{state}<")), "{state}: {cells}");
    }
    // The robots, live.
    let amr01 = row(&page, ">amr-01</a>");
    for cell in [">usable<", "80.0 %", "95.0 %", "ONLINE"] {
        assert!(amr01.contains(cell), "{cell}: {amr01}");
    }
    let amr02 = row(&page, ">amr-02</a>");
    for cell in [
        "not usable: connection broken",
        "last will",
        "70.0 %",
        "CONNECTIONBROKEN",
    ] {
        assert!(amr02.contains(cell), "{cell}: {amr02}");
    }

    // gantt.svg: the same drawing, with the charts' headers.
    let r = server.http.get(&format!("/shifts/{id}/gantt.svg")).await;
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "image/svg+xml");
    assert_eq!(r.headers()["content-security-policy"], SVG_CSP);
    assert_eq!(r.headers()["x-content-type-options"], "nosniff");
    let svg = r.text().await.unwrap();
    assert!(svg.starts_with("<svg") && svg.ends_with("</svg>"));
    assert_eq!(svg.matches("<line class=\"now\"").count(), 1);
    assert!(!svg.contains("<script"));
    assert!(svg.contains("&lt;script&gt;document.title=&quot;pwned&quot;&lt;/script&gt; night &amp; &quot;hall 2&quot;"));
    for g in ["g1", "g2", "g3"] {
        assert!(svg.contains(&format!("{g} released at")), "{g}");
    }

    // Ended: no refresh, and the list says so.
    let r = server.http.post_empty(&format!("/shifts/{id}/end")).await;
    assert_eq!(r.status(), 200);
    let page = html(server.http.get(&format!("/ui/shifts/{id}")).await, 200).await;
    assert!(page.contains(">ended<") && !page.contains("http-equiv=\"refresh\""));
    server.stop().await;
}

/// An unknown shift is a 404 page (and a 404 problem for its chart), a bad cursor a 400
/// page, and an empty list says how to start a shift.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_shift_input_is_a_page_and_never_a_500() {
    let server = shift_server().await;
    let page = html(server.http.get("/ui/shifts").await, 200).await;
    assert!(page.contains("No shifts yet") && page.contains("POST /shifts"));
    let page = html(server.http.get("/ui/shifts/nope").await, 404).await;
    assert!(page.contains("There is no shift with this id"));
    let r = server.http.get("/ui/shifts?cursor=%21%21").await;
    html(r, 400).await;
    let r = server.http.get("/shifts/nope/gantt.svg").await;
    assert_eq!(r.status(), 404);
    assert_eq!(r.headers()["content-type"], "application/problem+json");
    server.stop().await;
}
