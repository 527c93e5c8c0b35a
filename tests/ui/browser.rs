//! The pages for people in a real browser (issue 12): Debian's Chromium, driven
//! through Debian's chromedriver with fantoccini, against a real server on
//! 127.0.0.1. Nothing leaves loopback: chromedriver is started here on a free
//! loopback port, Chromium gets the flags that switch off its background traffic,
//! and neither downloads anything.
//!
//! A person's path through the pages: the list, the link to paper-5's plan, its
//! figures read off the page; a request sent through the form; a bad one; a label
//! with a script in it; and a form on another origin that tries to post to ours.
//! Screenshots go to `target/ui-screenshots/` (docs/ui.md says what each shows).
//!
//! CI installs `chromium` and `chromium-driver` (scripts/install-deps.sh); when they
//! are missing this test fails and says so. `CHROMIUM` and `CHROMEDRIVER` name other
//! binaries.

use std::net::TcpListener;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::{per_group_request, Options, TestServer, PAPER_5};
use fantoccini::elements::Element;
use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::{json, Value};

const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
/// How long the browser has for anything it is waited for.
const BROWSER_DEADLINE: Duration = Duration::from_secs(60);

/// The label of paper-5 (`examples/paper-5.json`), the link text the list shows.
fn paper5_label() -> String {
    let request: Value = serde_json::from_str(PAPER_5).unwrap();
    request["label"].as_str().unwrap().to_string()
}

fn binary(var: &str, default: &str) -> PathBuf {
    let path = std::env::var_os(var).map_or_else(|| PathBuf::from(default), PathBuf::from);
    assert!(
        path.exists(),
        "{} is missing: the browser tests need Debian's chromium and chromium-driver \
         (`bash scripts/install-deps.sh` installs them; {var} names another binary)",
        path.display()
    );
    path
}

/// A Chrome DevTools Protocol command, sent through chromedriver's
/// `POST /session/{id}/goog/cdp/execute`.
#[derive(Debug)]
struct Cdp {
    cmd: String,
    params: Value,
}

impl fantoccini::wd::WebDriverCompatibleCommand for Cdp {
    fn endpoint(
        &self,
        base_url: &url::Url,
        session_id: Option<&str>,
    ) -> Result<url::Url, url::ParseError> {
        base_url.join(&format!(
            "session/{}/goog/cdp/execute",
            session_id.unwrap_or_default()
        ))
    }

    fn method_and_body(&self, _url: &url::Url) -> (axum::http::Method, Option<String>) {
        let body = json!({"cmd": self.cmd, "params": self.params});
        (axum::http::Method::POST, Some(body.to_string()))
    }
}

/// chromedriver and its Chromium; both are killed when this is dropped.
struct Browser {
    client: Option<Client>,
    driver: Child,
    _profile: tempfile::TempDir,
    shots: PathBuf,
}

impl Browser {
    async fn start() -> Browser {
        let chromium = binary("CHROMIUM", CHROMIUM);
        let chromedriver = binary("CHROMEDRIVER", CHROMEDRIVER);
        let port = TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let driver = Command::new(&chromedriver)
            .arg(format!("--port={port}"))
            .arg("--allowed-ips=127.0.0.1")
            .arg("--log-level=WARNING")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            // A group of its own, so that Drop ends Chromium with it.
            .process_group(0)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {}: {e}", chromedriver.display()));
        let profile = tempfile::tempdir().unwrap();
        let mut browser = Browser {
            client: None,
            driver,
            _profile: profile,
            shots: screenshots_dir(),
        };
        let base = format!("http://127.0.0.1:{port}");
        let http = reqwest::Client::new();
        let start = Instant::now();
        loop {
            let ready = http
                .get(format!("{base}/status"))
                .send()
                .await
                .ok()
                .filter(|r| r.status().is_success());
            if ready.is_some() {
                break;
            }
            assert!(
                start.elapsed() < BROWSER_DEADLINE,
                "chromedriver did not answer on {base}"
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let mut capabilities = serde_json::Map::new();
        capabilities.insert("browserName".into(), json!("chrome"));
        capabilities.insert(
            "goog:chromeOptions".into(),
            json!({
                "binary": chromium,
                "args": [
                    "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic",
                    "--no-first-run", "--disable-background-networking",
                    "--disable-component-update", "--disable-sync",
                    "--disable-default-apps", "--disable-extensions",
                    "--metrics-recording-only", "--no-default-browser-check",
                    "--hide-scrollbars", "--force-device-scale-factor=1",
                    "--window-size=1280,900",
                    format!("--user-data-dir={}", browser._profile.path().display()),
                ],
            }),
        );
        let client = ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
            .capabilities(capabilities)
            .connect(&base)
            .await
            .expect("a Chromium session");
        browser.client = Some(client);
        browser
    }

    fn client(&self) -> &Client {
        self.client.as_ref().unwrap()
    }

    async fn goto(&self, url: &str) {
        self.client().goto(url).await.unwrap();
    }

    async fn find(&self, css: &str) -> Element {
        self.client()
            .wait()
            .at_most(BROWSER_DEADLINE)
            .for_element(Locator::Css(css))
            .await
            .unwrap_or_else(|e| panic!("{css}: {e}"))
    }

    async fn text(&self, css: &str) -> String {
        self.find(css).await.text().await.unwrap()
    }

    /// What the form's request textarea holds now.
    async fn request_text(&self) -> String {
        self.find("textarea#request")
            .await
            .prop("value")
            .await
            .unwrap()
            .unwrap()
    }

    async fn texts(&self, css: &str) -> Vec<String> {
        let mut out = Vec::new();
        for e in self.client().find_all(Locator::Css(css)).await.unwrap() {
            out.push(e.text().await.unwrap());
        }
        out
    }

    async fn path(&self) -> String {
        self.client()
            .current_url()
            .await
            .unwrap()
            .path()
            .to_string()
    }

    async fn js(&self, script: &str) -> Value {
        self.client().execute(script, Vec::new()).await.unwrap()
    }

    /// Runs a Chrome DevTools command through chromedriver (`goog/cdp/execute`).
    async fn cdp(&self, cmd: &str, params: Value) -> Value {
        self.client()
            .issue_cmd(Cdp {
                cmd: cmd.to_string(),
                params,
            })
            .await
            .unwrap_or_else(|e| panic!("{cmd}: {e}"))
    }

    /// A screenshot of the whole page in a viewport `width` CSS px wide (a phone's
    /// when `mobile`), as `name`.png. The viewport stays so until [`Browser::desktop`].
    async fn screenshot_at(&self, name: &str, width: u32, mobile: bool) {
        let metrics = |height: u64| json!({"width": width, "height": height, "deviceScaleFactor": 1, "mobile": mobile});
        self.cdp("Emulation.setDeviceMetricsOverride", metrics(900))
            .await;
        let height = self
            .js("return document.documentElement.scrollHeight")
            .await
            .as_u64()
            .unwrap();
        self.cdp("Emulation.setDeviceMetricsOverride", metrics(height))
            .await;
        assert_eq!(
            self.js("return window.innerWidth").await,
            json!(width),
            "the viewport of {name}"
        );
        let png = self.client().screenshot().await.unwrap();
        std::fs::write(self.shots.join(format!("{name}.png")), png).unwrap();
    }

    /// A screenshot of the whole page at desktop width, 1280 px, as `name`.png.
    async fn screenshot(&self, name: &str) {
        self.screenshot_at(name, 1280, false).await;
        self.desktop().await;
    }

    /// Back to the window's own viewport.
    async fn desktop(&self) {
        self.cdp("Emulation.clearDeviceMetricsOverride", json!({}))
            .await;
    }

    /// A screenshot of one element, as `name`.png.
    async fn element_screenshot(&self, css: &str, name: &str) {
        let png = self.find(css).await.screenshot().await.unwrap();
        std::fs::write(self.shots.join(format!("{name}.png")), png).unwrap();
    }

    /// Replaces the request form's text with `text` and sends the form.
    async fn send_form(&self, base: &str, text: &str) {
        self.goto(&format!("{base}/ui/plans/new")).await;
        let area = self.find("textarea#request").await;
        area.clear().await.unwrap();
        area.send_keys(text).await.unwrap();
        self.find("form.request button[type=submit]")
            .await
            .click()
            .await
            .unwrap();
    }

    /// Waits until the page's path satisfies `done`; returns it.
    async fn wait_path(&self, done: impl Fn(&str) -> bool) -> String {
        let start = Instant::now();
        loop {
            let path = self.path().await;
            if done(&path) {
                return path;
            }
            assert!(start.elapsed() < BROWSER_DEADLINE, "still at {path}");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    async fn close(mut self) {
        if let Some(client) = self.client.take() {
            let _ = client.close().await;
        }
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        // The group chromedriver leads holds the Chromium it started.
        if let Ok(pgid) = i32::try_from(self.driver.id()) {
            // SAFETY: kill(2) on a process group this test created; no memory effects.
            unsafe {
                libc::kill(-pgid, libc::SIGKILL);
            }
        }
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

fn screenshots_dir() -> PathBuf {
    let target = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .parent()
        .unwrap()
        .to_path_buf();
    let dir = target.join("ui-screenshots");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Ten per-group groups whose releases come close together (windows of 10 to 20
/// minutes among hours): their labels would overlap on one row.
fn crowded_request() -> String {
    let windows_s = [7200, 900, 600, 900, 5400, 600, 1200, 600, 7200, 3600];
    let groups: Vec<Value> = windows_s
        .iter()
        .enumerate()
        .map(|(i, &w)| {
            json!({"id": format!("h{}", i + 1), "distance_m": (w as f64 * 0.6).round(), "window_s": w})
        })
        .collect();
    json!({"label": "aisle 7, night shift: ten groups, some released minutes apart",
           "decisions": "per_group", "task_groups": groups})
    .to_string()
}

/// A page on another origin (another loopback port) with a form that posts a plan
/// request to the service, as a forged cross-site request would.
async fn hostile_site(target: &str) -> (String, tokio::task::JoinHandle<()>) {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let page = format!(
        "<!doctype html><title>elsewhere</title>\
         <form method=post action=\"{target}/ui/plans\">\
         <input type=hidden name=request value='{{\"task_groups\":[{{\"distance_m\":1000,\"window_s\":3600}}]}}'>\
         <button id=go type=submit>win a prize</button></form>"
    );
    let app = axum::Router::new().route(
        "/",
        axum::routing::get(move || {
            let page = page.clone();
            async move { axum::response::Html(page) }
        }),
    );
    let task = tokio::spawn(async move {
        let _ = axum::serve(listener, app).await;
    });
    (format!("http://{addr}/"), task)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_person_reads_plans_and_requests_one_in_chromium() {
    let server = TestServer::start(Options::default()).await;
    let base = server.base.clone();
    let paper = server.accept(PAPER_5).await;
    let mut per_group: Value = serde_json::from_str(&per_group_request()).unwrap();
    per_group["label"] =
        json!("paper case study, per group: a target SOC, speed and C-rate for each group");
    let per_group = server.accept(&per_group.to_string()).await;
    let crowded = server.accept(&crowded_request()).await;
    let paper_json = server.wait_final(&paper).await;
    assert_eq!(paper_json["status"], "succeeded", "{paper_json}");
    for id in [&per_group, &crowded] {
        let plan = server.wait_final(id).await;
        assert_eq!(plan["status"], "succeeded", "{plan}");
    }
    let browser = Browser::start().await;

    // 1. The list, and the link to paper-5's plan.
    browser.goto(&format!("{base}/ui")).await;
    assert_eq!(
        browser.path().await,
        "/ui/plans",
        "/ui redirects to the list"
    );
    let labels = browser.texts("table.plans tbody th a").await;
    assert_eq!(labels.len(), 3, "{labels:?}");
    browser.screenshot("list").await;
    browser
        .client()
        .find(Locator::LinkText(&paper5_label()))
        .await
        .expect("a link with paper-5's label")
        .click()
        .await
        .unwrap();
    browser
        .wait_path(|p| p == format!("/ui/plans/{paper}"))
        .await;

    // 2. Its figures, against the API's JSON of the same plan and the committed
    // example (examples/plan-paper-5.json: S̄ = 0.59, the paper's figure).
    let example: Value =
        serde_json::from_str(include_str!("../../examples/plan-paper-5.json")).unwrap();
    let result = &paper_json["result"];
    let target = result["decisions"]["target_soc"].as_f64().unwrap();
    let example_target = example["result"]["decisions"]["target_soc"]
        .as_f64()
        .unwrap();
    assert!((target - example_target).abs() < 1e-9);
    assert_eq!(browser.text("#target-soc .value").await, "0.59");
    assert_eq!(
        browser.text("#target-soc .value").await,
        format!("{target:.2}")
    );
    assert_eq!(browser.text("#status").await, "succeeded");
    assert_eq!(browser.text("#plan-title").await, paper5_label());
    let speed = result["decisions"]["speed_mps"].as_f64().unwrap();
    assert_eq!(
        browser.text("#speed .value").await,
        format!("{speed:.2} m/s")
    );
    // The five groups, in the schedule table.
    let groups = browser.texts("#schedule tbody th").await;
    assert_eq!(groups, ["g1", "g2", "g3", "g4", "g5"]);
    assert_eq!(groups.len(), result["schedule"].as_array().unwrap().len());
    let headers = browser.texts("#schedule thead th").await;
    assert!(
        headers.contains(&"release (s)".to_string())
            && headers.contains(&"speed (m/s)".to_string()),
        "{headers:?}"
    );
    // The baseline column, beside the plan's.
    let columns = browser.texts("#compare thead th").await;
    assert_eq!(columns, ["Figure", "Plan", "Baseline", "Saving"]);
    let target_row = browser.texts("#compare tbody tr:first-child td").await;
    let baseline_target = result["baseline"]["target_soc"].as_f64().unwrap();
    assert_eq!(target_row[0], "0.59");
    assert_eq!(target_row[1], format!("{baseline_target:.2}"));
    let life_row = browser
        .js("return [...document.querySelectorAll('#compare tbody tr')].find(r => r.querySelector('th').textContent.startsWith('Projected life')).querySelector('td:nth-child(4)').textContent")
        .await;
    let gain = result["savings"]["life_days"].as_f64().unwrap().round();
    let pct = result["savings"]["life_pct"].as_f64().unwrap();
    assert_eq!(
        life_row.as_str().unwrap().replace('\u{202F}', ""),
        format!("+{gain} d (+{pct:.1} %)")
    );
    // The chart, inline, titled with the label.
    let chart = browser
        .js("const s = document.querySelector('#chart svg'); return [s.querySelector('title').textContent, s.querySelectorAll('polyline, path').length, s.getBoundingClientRect().width]")
        .await;
    assert!(
        chart[0].as_str().unwrap().ends_with(&paper5_label()),
        "{chart}"
    );
    assert!(
        chart[1].as_u64().unwrap() >= 3,
        "the lines are drawn: {chart}"
    );
    assert!(chart[2].as_f64().unwrap() > 600.0, "{chart}");
    // No script anywhere, and nothing loaded from elsewhere.
    let loads = browser
        .js("return [document.scripts.length, performance.getEntriesByType('resource').map(e => e.name).filter(n => !n.startsWith(location.origin))]")
        .await;
    assert_eq!(loads, json!([0, []]));
    browser.screenshot("plan-paper-5").await;
    browser.element_screenshot("#chart", "chart-paper-5").await;
    // At phone width: the whole page, and its parts at full size.
    browser.screenshot_at("plan-paper-5-phone", 390, true).await;
    for (css, name) in [
        ("main > .heading", "heading"),
        ("dl.meta", "meta"),
        ("ul.stats", "stats"),
        ("#compare", "compare"),
        ("#chart", "chart"),
        ("#schedule", "schedule"),
    ] {
        browser
            .element_screenshot(css, &format!("plan-paper-5-phone-{name}"))
            .await;
    }
    browser.desktop().await;

    // The per-group plan and the ten crowded groups: their charts.
    browser.goto(&format!("{base}/ui/plans/{per_group}")).await;
    // Per group: the range of the targets the charging groups charge to, from the API.
    let plan = server.get_plan(&per_group).await;
    let targets: Vec<f64> = plan["result"]["schedule"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["charge_s"].as_f64().unwrap() > 0.0)
        .map(|e| e["soc_after_charge"].as_f64().unwrap())
        .collect();
    let (lo, hi) = targets
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &t| {
            (lo.min(t), hi.max(t))
        });
    assert!(plan["result"]["decisions"]["target_soc"].is_null());
    assert_eq!(
        browser.text("#target-soc .value").await,
        format!("{lo:.2}–{hi:.2}")
    );
    assert!(browser
        .text("#target-soc .note")
        .await
        .starts_with("per group"));
    browser.screenshot("plan-per-group").await;
    browser
        .element_screenshot("#chart", "chart-per-group")
        .await;
    browser.goto(&format!("{base}/ui/plans/{crowded}")).await;
    assert_eq!(browser.texts("#schedule tbody th").await.len(), 10);
    browser
        .element_screenshot("#chart", "chart-ten-groups")
        .await;

    // 3. A request through the form: 303 to its page, which refreshes itself until
    // the plan has succeeded.
    browser.goto(&format!("{base}/ui/plans/new")).await;
    let prefilled = browser.request_text().await;
    assert_eq!(prefilled, PAPER_5, "prefilled with the paper's case study");
    browser.screenshot("form").await;
    let request = json!({"label": "form request: two groups", "task_groups": [
        {"distance_m": 6000, "window_s": 7200}, {"distance_m": 9000, "window_s": 10800}]});
    browser.send_form(&base, &request.to_string()).await;
    let path = browser
        .wait_path(|p| p.starts_with("/ui/plans/") && p != "/ui/plans/new")
        .await;
    let id = path.trim_start_matches("/ui/plans/").to_string();
    let start = Instant::now();
    loop {
        let status = browser
            .js("const s = document.getElementById('status'); return s && s.textContent")
            .await;
        if status == json!("succeeded") {
            break;
        }
        assert!(start.elapsed() < BROWSER_DEADLINE, "still {status}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let plan = server.get_plan(&id).await;
    assert_eq!(plan["status"], "succeeded");
    assert_eq!(plan["label"], "form request: two groups");
    assert_eq!(browser.texts("#schedule tbody th").await, ["g1", "g2"]);

    // 4. A bad request: the form again, the text kept, the field named.
    let mut bad: Value = serde_json::from_str(PAPER_5).unwrap();
    bad["task_groups"][0]["distance_m"] = json!(-5);
    let bad = serde_json::to_string_pretty(&bad).unwrap();
    let before = server.get("/plans").await.json::<Value>().await.unwrap()["plans"]
        .as_array()
        .unwrap()
        .len();
    browser.send_form(&base, &bad).await;
    let fields = {
        browser.find(".errors code.field").await;
        browser.texts(".errors code.field").await
    };
    assert_eq!(fields, ["task_groups[0].distance_m"]);
    let kept = browser.request_text().await;
    assert_eq!(kept, bad);
    let after = server.get("/plans").await.json::<Value>().await.unwrap()["plans"]
        .as_array()
        .unwrap()
        .len();
    assert_eq!(before, after, "nothing stored");
    browser.screenshot("form-errors").await;

    // 5. A label with a script in it: shown as text, not run.
    let hostile = r#"<script>document.title="pwned";window.pwned=1</script><img src=x onerror="window.pwned=2">"#;
    let request =
        json!({"label": hostile, "task_groups": [{"distance_m": 5000, "window_s": 7200}]});
    browser.send_form(&base, &request.to_string()).await;
    browser
        .wait_path(|p| p.starts_with("/ui/plans/") && p != "/ui/plans/new" && p != "/ui/plans")
        .await;
    assert_eq!(browser.text("#plan-title").await, hostile);
    let effects = browser
        .js("return [document.title, typeof window.pwned, document.scripts.length, document.images.length]")
        .await;
    assert_eq!(
        effects[0],
        json!(format!("{hostile} · amr-planner")),
        "the title is the text"
    );
    assert_eq!(effects[1], json!("undefined"), "no script ran");
    assert_eq!(effects[2], json!(0));
    assert_eq!(effects[3], json!(0));
    browser.goto(&format!("{base}/ui/plans")).await;
    let labels = browser.texts("table.plans tbody th a").await;
    assert!(labels.contains(&hostile.to_string()), "{labels:?}");
    assert_eq!(
        browser.js("return typeof window.pwned").await,
        json!("undefined")
    );
    browser.screenshot("list-after").await;

    // 6. A form on another origin that posts to the service: refused, nothing stored.
    let (elsewhere, site) = hostile_site(&base).await;
    let before = server.get("/plans").await.json::<Value>().await.unwrap()["plans"]
        .as_array()
        .unwrap()
        .len();
    browser.goto(&elsewhere).await;
    browser.find("#go").await.click().await.unwrap();
    browser.wait_path(|p| p == "/ui/plans").await;
    let refusal = browser.text("main").await;
    assert!(
        refusal.contains("403") && refusal.contains("another site"),
        "{refusal}"
    );
    let after = server.get("/plans").await.json::<Value>().await.unwrap()["plans"]
        .as_array()
        .unwrap()
        .len();
    assert_eq!(before, after, "the forged request stored nothing");
    site.abort();

    browser.close().await;
    server.stop().await;
}

/// A person opens a fleet plan from the list in Chromium: the Gantt chart is drawn with
/// a row per robot and per charger inside the page's width, and the comparisons table
/// reads as the API's savings.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_person_reads_a_fleet_plan_in_chromium() {
    let server = TestServer::start(Options::default()).await;
    let base = server.base.clone();
    let r = reqwest::Client::new()
        .post(format!("{base}/fleet-plans"))
        .header("content-type", "application/json")
        .body(include_str!("../../examples/fleet-night-shift.json"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let done: Value = reqwest::Client::new()
        .get(format!("{base}/fleet-plans/{id}"))
        .header("prefer", "wait=20")
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(done["status"], "succeeded");
    let browser = Browser::start().await;
    browser.goto(&format!("{base}/ui/plans")).await;
    let fleets = browser.texts("table#fleets tbody th a").await;
    assert_eq!(fleets.len(), 1, "{fleets:?}");
    browser
        .client()
        .find(Locator::Css("table#fleets tbody th a"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    browser
        .wait_path(|p| p == format!("/ui/fleet-plans/{id}"))
        .await;
    assert_eq!(browser.text("#status").await, "succeeded");
    // Every row label of the chart, robots then chargers, as the browser lays them out.
    let rows = browser
        .js(
            "return [...document.querySelectorAll('#gantt svg text[text-anchor=end]')]\
             .filter(t => t.textContent !== 'time (h)').map(t => t.textContent);",
        )
        .await;
    assert_eq!(
        rows,
        json!(["amr-01", "amr-02", "amr-03", "amr-04", "dock-1", "dock-2"])
    );
    let fits = browser
        .js("const svg = document.querySelector('#gantt svg');\
             const box = svg.getBoundingClientRect();\
             return box.width > 600 && box.right <= document.documentElement.clientWidth + 1;")
        .await;
    assert_eq!(fits, json!(true), "the chart is drawn within the page");
    let cells = browser
        .texts("#comparisons tbody tr td.num:last-child")
        .await;
    let saving = done["result"]["savings"]["threshold"]["objective_pct"]
        .as_f64()
        .unwrap();
    assert_eq!(cells.last().unwrap(), &format!("{saving:.1} %"));
    browser.screenshot("fleet-plan").await;
    browser.close().await;
    server.stop().await;
}

/// A shift lead opens the robots from the navigation in Chromium: each registered robot
/// is a row with its live SOC and whether it is usable, the robot whose connection broke
/// says why not, and the table fits the page.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_person_reads_the_robots_live_state_in_chromium() {
    let server = TestServer::start(Options::default()).await;
    crate::pages::seed_robots(&server.database_url).await;
    let base = server.base.clone();
    let browser = Browser::start().await;
    browser.goto(&format!("{base}/ui/plans")).await;
    browser
        .client()
        .find(Locator::Css("header nav a[href='/ui/robots']"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    browser.wait_path(|p| p == "/ui/robots").await;
    let ids = browser.texts("table#robots tbody th a").await;
    assert_eq!(ids, ["amr-01", "amr-02", "amr-03"]);
    let usable = browser
        .texts("table#robots tbody td:nth-child(3) span.badge")
        .await;
    assert_eq!(
        usable,
        [
            "usable",
            "not usable: connection broken",
            "not usable: not seen"
        ]
    );
    let socs = browser.texts("table#robots tbody td:nth-child(4)").await;
    assert_eq!(socs, ["62.0 %", "41.0 %", "—"]);
    let why = browser
        .text("table#robots tbody tr:nth-child(2) small.why")
        .await;
    assert!(why.contains("last will"), "{why}");
    let fits = browser
        .js(
            "const t = document.querySelector('#robots').closest('.scroll');\
             return t.getBoundingClientRect().right <= document.documentElement.clientWidth + 1;",
        )
        .await;
    assert_eq!(fits, json!(true), "the table is within the page");
    browser.screenshot("robots").await;
    browser.close().await;
    server.stop().await;
}

/// A shift lead opens a shift from the navigation in Chromium: its chart stands with the
/// line at now inside the plot, both revisions are listed with their reasons (the last
/// one amr-02's last will), the robot whose connection broke says why it is not usable,
/// and the label with a `<script>` in it is shown as text, with nothing run.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_person_reads_a_shift_in_chromium() {
    let server = crate::shift_pages::shift_server().await;
    let id = crate::shift_pages::seed_shift(&server).await;
    let base = server.base.clone();
    let browser = Browser::start().await;
    browser.goto(&format!("{base}/ui/plans")).await;
    browser
        .client()
        .find(Locator::Css("header nav a[href='/ui/shifts']"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    browser.wait_path(|p| p == "/ui/shifts").await;
    browser.screenshot("shifts").await;
    browser
        .client()
        .find(Locator::Css(&format!(
            "table#shifts a[href='/ui/shifts/{id}']"
        )))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    browser.wait_path(|p| p == format!("/ui/shifts/{id}")).await;
    assert_eq!(
        browser.text("#shift-title").await,
        crate::shift_pages::SHIFT_LABEL,
        "the label is shown as text"
    );
    // Had the script run, the title would be "pwned"; it is the label, as text.
    let title = browser.js("return document.title;").await;
    assert_eq!(
        title,
        json!(format!("{} · amr-planner", crate::shift_pages::SHIFT_LABEL)),
        "nothing in the label ran"
    );
    let reasons = browser.texts("table#revisions tbody td.reason").await;
    assert_eq!(reasons, ["robot unusable", "start of the shift"]);
    let triggers = browser.texts("table#revisions tbody td.triggers").await;
    assert_eq!(triggers[0], "robot unusable of amr-02");
    // The line at now stands inside the plot, between its first and last hour ticks.
    let now = browser
        .js("const svg = document.querySelector('#gantt svg');\
             const line = svg.querySelector('line.now');\
             if (!line) return null;\
             const l = line.getBoundingClientRect(), s = svg.getBoundingClientRect();\
             return {inside: l.left >= s.left && l.right <= s.right && l.height > 40,\
                     title: line.querySelector('title').textContent};")
        .await;
    assert_eq!(now["inside"], json!(true), "{now}");
    assert!(now["title"].as_str().unwrap().starts_with("now: "), "{now}");
    let usable = browser
        .texts("table#robots tbody td:nth-child(2) span.badge")
        .await;
    assert_eq!(usable, ["usable", "not usable: connection broken"]);
    browser.screenshot("shift").await;
    browser.element_screenshot("#gantt", "chart-shift").await;
    browser.close().await;
    server.stop().await;
}
