//! The dashboard in a real browser: Debian's Chromium driven over WebDriver (chromedriver, started
//! here on a free port; the W3C protocol spoken with reqwest). The scenario (docs/server.md, "Dashboard"):
//!
//! 1. open `/` before anything exists; submit a small repose campaign over HTTP (as with curl);
//! 2. see its row appear and its runs progress *without a reload* (a marker set in the page's
//!    `window` survives), and its status turn `succeeded` live;
//! 3. open its page and check that every plot rendered: each `<svg>` is present, has content and
//!    a non-zero size, and its title lies inside the figure (the cut-off contour title); a run's
//!    job page shows the heap profile;
//! 4. cancel a queued job with the button on the page;
//! 5. no console errors (Content-Security-Policy violations included) on any page.
//!
//! Screenshots go to `target/screenshots/browser_dashboard/` (override: `DEMCAL_SCREENSHOTS`).
//! Without chromium/chromedriver (`.ci/run` installs them with apt-get) the test says so and
//! skips; with `DEMCAL_REQUIRE_BROWSER=1` it fails instead.

mod server_common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use base64::Engine;
use serde_json::{Value, json};
use server_common::{TestServer, test_config, test_registry};

const CHROMIUM: &[&str] = &[
    "/usr/bin/chromium",
    "/usr/bin/chromium-browser",
    "/usr/bin/google-chrome",
];
const DRIVER: &[&str] = &["/usr/bin/chromedriver", "/usr/lib/chromium/chromedriver"];

fn first_existing(env: &str, candidates: &[&str]) -> Option<PathBuf> {
    if let Ok(p) = std::env::var(env) {
        return Some(PathBuf::from(p)).filter(|p| p.exists());
    }
    candidates.iter().map(PathBuf::from).find(|p| p.exists())
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A WebDriver session on a chromedriver child process (killed on drop).
struct Browser {
    http: reqwest::Client,
    base: String,
    session: String,
    driver: Child,
    shots: PathBuf,
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

impl Browser {
    async fn start(chromium: &Path, driver: &Path, shots: PathBuf) -> Browser {
        let port = free_port();
        let child = Command::new(driver)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start chromedriver");
        let http = reqwest::Client::new();
        let base = format!("http://127.0.0.1:{port}");
        let ready = Instant::now();
        loop {
            if let Ok(r) = http.get(format!("{base}/status")).send().await
                && let Ok(v) = r.json::<Value>().await
                && v["value"]["ready"] == true
            {
                break;
            }
            assert!(
                ready.elapsed() < Duration::from_secs(20),
                "chromedriver never ready"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        let caps = json!({"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {
                "binary": chromium.display().to_string(),
                "args": ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                         "--window-size=1300,1000", "--hide-scrollbars"]
            },
            "goog:loggingPrefs": {"browser": "ALL"}
        }}});
        let r: Value = http
            .post(format!("{base}/session"))
            .json(&caps)
            .send()
            .await
            .expect("new session")
            .json()
            .await
            .expect("session JSON");
        let session = r["value"]["sessionId"]
            .as_str()
            .unwrap_or_else(|| panic!("no session: {r}"))
            .to_string();
        std::fs::create_dir_all(&shots).expect("screenshot folder");
        Browser {
            http,
            base,
            session,
            driver: child,
            shots,
        }
    }

    async fn cmd(&self, method: reqwest::Method, path: &str, body: Option<Value>) -> Value {
        let url = format!("{}/session/{}{path}", self.base, self.session);
        let mut req = self.http.request(method, &url);
        if let Some(b) = body {
            req = req.json(&b);
        }
        let v: Value = req
            .send()
            .await
            .expect("webdriver")
            .json()
            .await
            .expect("webdriver JSON");
        if v["value"].get("error").is_some() {
            panic!("webdriver {path}: {}", v["value"]);
        }
        v["value"].clone()
    }

    async fn goto(&self, url: &str) {
        self.cmd(reqwest::Method::POST, "/url", Some(json!({"url": url})))
            .await;
    }

    async fn js(&self, script: &str, args: Value) -> Value {
        self.cmd(
            reqwest::Method::POST,
            "/execute/sync",
            Some(json!({"script": script, "args": args})),
        )
        .await
    }

    /// Poll `script` (returning a truthy value when done) for up to `timeout`.
    async fn wait_for(&self, what: &str, timeout: Duration, script: &str, args: Value) -> Value {
        let start = Instant::now();
        loop {
            let v = self.js(script, args.clone()).await;
            if !(v.is_null() || v == false || v == 0) {
                return v;
            }
            assert!(
                start.elapsed() < timeout,
                "timed out after {timeout:?} waiting for {what}"
            );
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    }

    /// A screenshot of the whole page (the window is stretched to the document's height).
    async fn screenshot(&self, name: &str) -> PathBuf {
        let h = self
            .js(
                "return Math.min(document.documentElement.scrollHeight, 12000);",
                json!([]),
            )
            .await
            .as_i64()
            .unwrap_or(1000);
        self.cmd(
            reqwest::Method::POST,
            "/window/rect",
            Some(json!({"width": 1300, "height": h.max(600)})),
        )
        .await;
        let b64 = self.cmd(reqwest::Method::GET, "/screenshot", None).await;
        let png = base64::engine::general_purpose::STANDARD
            .decode(b64.as_str().expect("base64 PNG"))
            .expect("PNG");
        assert!(png.starts_with(b"\x89PNG"), "a PNG");
        let path = self.shots.join(format!("{name}.png"));
        std::fs::write(&path, png).expect("write screenshot");
        self.cmd(
            reqwest::Method::POST,
            "/window/rect",
            Some(json!({"width": 1300, "height": 1000})),
        )
        .await;
        path
    }

    /// Console messages at level SEVERE since the last call (CSP violations, script errors,
    /// failed loads).
    async fn console_errors(&self) -> Vec<String> {
        let v = self
            .cmd(
                reqwest::Method::POST,
                "/se/log",
                Some(json!({"type": "browser"})),
            )
            .await;
        v.as_array()
            .into_iter()
            .flatten()
            .filter(|e| e["level"] == "SEVERE")
            .map(|e| e["message"].as_str().unwrap_or("").to_string())
            .collect()
    }

    async fn quit(&self) {
        let _ = self
            .http
            .delete(format!("{}/session/{}", self.base, self.session))
            .send()
            .await;
    }
}

/// Checks every `<svg>` of the page: content, size, title inside the figure. Returns a report
/// per figure.
const CHECK_PLOTS: &str = r#"
const out = [];
for (const svg of document.querySelectorAll('main svg')) {
  const box = svg.getBoundingClientRect();
  const vb = svg.viewBox && svg.viewBox.baseVal;
  const width = vb && vb.width ? vb.width : box.width;
  const shapes = svg.querySelectorAll('path, rect, circle, polyline, line, text').length;
  const title = [...svg.querySelectorAll('text')].find(t => t.getAttribute('font-weight') === 'bold');
  let tb = null;
  if (title) { const b = title.getBBox(); tb = {x: b.x, right: b.x + b.width, text: title.textContent}; }
  out.push({w: box.width, h: box.height, shapes, width, title: tb});
}
return out;
"#;

fn assert_plots(page: &str, plots: &Value, at_least: usize) {
    let plots = plots.as_array().expect("plot list");
    assert!(
        plots.len() >= at_least,
        "{page}: {} plots, expected ≥ {at_least}",
        plots.len()
    );
    for (i, p) in plots.iter().enumerate() {
        assert!(
            p["w"].as_f64().unwrap() > 50.0 && p["h"].as_f64().unwrap() > 50.0,
            "{page}: plot {i} has no size: {p}"
        );
        assert!(
            p["shapes"].as_u64().unwrap() > 5,
            "{page}: plot {i} is empty: {p}"
        );
        if p["title"].is_object() {
            let (x, right, width) = (
                p["title"]["x"].as_f64().unwrap(),
                p["title"]["right"].as_f64().unwrap(),
                p["width"].as_f64().unwrap(),
            );
            assert!(
                x >= -0.5 && right <= width + 0.5,
                "{page}: plot {i}'s title {:?} spans [{x:.1}, {right:.1}] of {width}",
                p["title"]["text"]
            );
        }
    }
}

/// Layout checks of issue 29's dashboard flaws on the page shown: run-table links beyond the
/// right edge of the window, tables whose last row is empty, date cells taller than one line,
/// and the "runs succeeded" text.
const LAYOUT_CHECKS: &str = r#"
const W = document.documentElement.clientWidth;
const links = [...document.querySelectorAll('.report td.links')];
const offscreen = links.filter(td => td.getBoundingClientRect().right > W + 0.5).length;
const empty = [...document.querySelectorAll('main table')].filter(t => {
  const rows = t.querySelectorAll('tr');
  return rows.length && rows[rows.length - 1].textContent.trim() === '';
}).length;
// The date text's own height (a cell is as tall as its row, which a long error elsewhere in
// the row may make several lines tall).
const wrapped = [...document.querySelectorAll('td.date')].filter(td => {
  const lh = parseFloat(getComputedStyle(td).lineHeight) || 20;
  const r = document.createRange();
  r.selectNodeContents(td);
  return r.getBoundingClientRect().height > 1.8 * lh;
}).length;
const runs = document.querySelector('.fields .runs');
return {offscreen_links: offscreen, links: links.length, empty_last_rows: empty, wrapped_dates: wrapped,
        dates: document.querySelectorAll('td.date').length, runs: runs ? runs.textContent : null};
"#;

/// Serve, on another loopback port (another origin, the same site), a page whose script tries to
/// write to the server at `target` the ways a page can: `no-cors` POSTs with `text/plain` and
/// form bodies (no preflight), a JSON POST (preflighted, refused), a DELETE, and a form posted
/// into a frame. The page records what its calls saw in `window.__results`.
async fn evil_origin(target: &str, job: &str) -> String {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let page = format!(
        r#"<!doctype html><html><body><h1>another origin</h1>
<iframe name="sink" style="width:10px;height:10px"></iframe>
<form id="f" method="post" action="{target}/jobs/{job}/cancel" target="sink"><input name="csrf" value="00"></form>
<script>
const T = "{target}";
const tries = [
  ["token, text/plain", T + "/api/v1/tokens", {{method: "POST", mode: "no-cors", headers: {{"Content-Type": "text/plain"}}, body: '{{"name":"evil","role":"admin"}}'}}],
  ["job, text/plain", T + "/api/v1/jobs", {{method: "POST", mode: "no-cors", headers: {{"Content-Type": "text/plain"}}, body: '{{"kind":"sleep","spec":{{"steps":1}}}}'}}],
  ["job, form", T + "/api/v1/jobs", {{method: "POST", mode: "no-cors", body: new URLSearchParams({{kind: "sleep"}})}}],
  ["job, JSON", T + "/api/v1/jobs", {{method: "POST", headers: {{"Content-Type": "application/json"}}, body: '{{"kind":"sleep","spec":{{"steps":1}}}}'}}],
  ["cancel, DELETE", T + "/api/v1/jobs/{job}", {{method: "DELETE", mode: "no-cors"}}],
];
window.__results = [];
Promise.all(tries.map(([what, url, init]) => fetch(url, init)
    .then(r => window.__results.push(what + ": " + r.type + " " + r.status))
    .catch(e => window.__results.push(what + ": " + e))))
  .then(() => {{ document.getElementById("f").submit(); setTimeout(() => {{ window.__done = true; }}, 1500); }});
</script></body></html>"#
    );
    tokio::spawn(async move {
        loop {
            let Ok((mut sock, _)) = listener.accept().await else {
                return;
            };
            let page = page.clone();
            tokio::spawn(async move {
                use tokio::io::{AsyncReadExt, AsyncWriteExt};
                let mut buf = [0u8; 4096];
                let _ = sock.read(&mut buf).await;
                let resp = format!(
                    "HTTP/1.1 200 OK\r\ncontent-type: text/html; charset=utf-8\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{page}",
                    page.len()
                );
                let _ = sock.write_all(resp.as_bytes()).await;
            });
        }
    });
    format!("http://127.0.0.1:{}/", addr.port())
}

/// The small campaign the scenario submits: the demo campaign's workflow (steepest path →
/// Box–Behnken → fit → optimum → verification) on a lighter heap, so it runs in about a minute.
fn plan_toml() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/campaign_browser.toml"
    ))
    .expect("tests/data/campaign_browser.toml")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn dashboard_in_chromium() {
    let (Some(chromium), Some(driver)) = (
        first_existing("CHROMIUM", CHROMIUM),
        first_existing("CHROMEDRIVER", DRIVER),
    ) else {
        let msg = "SKIPPED browser_dashboard: chromium and chromedriver are not installed \
                   (apt-get install chromium chromium-driver; .ci/run does)";
        assert!(std::env::var("DEMCAL_REQUIRE_BROWSER").is_err(), "{msg}");
        eprintln!("{msg}");
        return;
    };
    let shots = std::env::var("DEMCAL_SCREENSHOTS")
        .map(PathBuf::from)
        .unwrap_or_else(|_| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/screenshots/browser_dashboard")
        });
    let dir = tempfile::tempdir().unwrap();
    let mut config = test_config(&dir.path().join("demcal.db"));
    config.limits.max_particles = 20_000;
    let s = TestServer::start_with(config, test_registry()).await;
    let b = Browser::start(&chromium, &driver, shots.clone()).await;
    let mut taken = Vec::new();

    // 1. The empty dashboard, then a campaign submitted from outside the browser.
    b.goto(&s.url("/")).await;
    b.wait_for(
        "the live feed",
        Duration::from_secs(10),
        "return document.getElementById('live').textContent === 'live';",
        json!([]),
    )
    .await;
    b.js("window.__sameDocument = 'yes';", json!([])).await;
    let r = s
        .client
        .post(s.url("/api/v1/campaigns"))
        .header("content-type", "application/toml")
        .body(plan_toml())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 201);
    let c: Value = r.json().await.unwrap();
    let id = c["id"].as_str().unwrap().to_string();

    // 2. It appears and progresses without a reload.
    let row = "return document.querySelector('#campaigns tr[data-campaign-id=\"' + arguments[0] + '\"]') !== null;";
    b.wait_for(
        "the campaign's row",
        Duration::from_secs(10),
        row,
        json!([id]),
    )
    .await;
    let job_rows = "return document.querySelectorAll('#jobs tr[data-job-id]').length;";
    b.wait_for(
        "its jobs' rows",
        Duration::from_secs(10),
        job_rows,
        json!([]),
    )
    .await;
    taken.push(b.screenshot("01-campaign-appeared").await);
    let runs = "const r = document.querySelector('#campaigns tr[data-campaign-id=\"' + arguments[0] + '\"] .runs'); \
                return r && parseInt(r.textContent, 10) >= 2 ? r.textContent : null;";
    let progressed = b
        .wait_for(
            "runs to succeed",
            Duration::from_secs(240),
            runs,
            json!([id]),
        )
        .await;
    let running = b
        .js("return document.querySelectorAll('#jobs td.status.s-running, #jobs td.status.s-succeeded').length;", json!([]))
        .await;
    assert!(running.as_u64().unwrap() >= 1, "job rows change state live");
    taken.push(b.screenshot("02-campaign-progressing").await);
    let status = "const r = document.querySelector('#campaigns tr[data-campaign-id=\"' + arguments[0] + '\"] .status'); \
                  return r && r.textContent !== 'running' ? r.textContent : null;";
    let final_status = b
        .wait_for(
            "the campaign to finish",
            Duration::from_secs(600),
            status,
            json!([id]),
        )
        .await;
    assert_eq!(final_status, "succeeded", "progressed from {progressed}");
    assert_eq!(
        b.js("return window.__sameDocument || null;", json!([]))
            .await,
        "yes",
        "the page was never reloaded"
    );
    taken.push(b.screenshot("03-campaign-succeeded-live").await);
    let errors = b.console_errors().await;
    assert!(errors.is_empty(), "console errors on /: {errors:?}");

    // 3. Its page: every plot rendered.
    b.goto(&s.url(&format!("/campaigns/{id}"))).await;
    let plots = b.js(CHECK_PLOTS, json!([])).await;
    // Path angle, observed vs predicted, contour.
    assert_plots("campaign page", &plots, 3);
    let sections = b
        .js("return ['Steepest path','Box–Behnken design','Response surfaces','Optimum','Verification'].filter(h => ![...document.querySelectorAll('h2')].some(e => e.textContent === h));", json!([]))
        .await;
    assert_eq!(sections, json!([]), "missing sections");
    let set_link = b
        .js("return [...document.querySelectorAll('a')].some(a => a.getAttribute('href').startsWith('/parameter-sets/'));", json!([]))
        .await;
    assert_eq!(set_link, true, "the parameter set it produced");
    taken.push(b.screenshot("04-campaign-page").await);
    let errors = b.console_errors().await;
    assert!(
        errors.is_empty(),
        "console errors on the campaign page: {errors:?}"
    );
    // A run's job page: the heap profile.
    let job_href = b
        .js("const td = [...document.querySelectorAll('.report td.links')].find(td => [...td.querySelectorAll('a')].some(a => a.textContent === 'plot')); \
             return td ? td.querySelector('a').getAttribute('href') : null;", json!([]))
        .await;
    let job_href = job_href
        .as_str()
        .expect("a run links to its job")
        .to_string();
    b.goto(&s.url(&job_href)).await;
    let plots = b.js(CHECK_PLOTS, json!([])).await;
    assert_plots("job page", &plots, 1);
    taken.push(b.screenshot("05-run-heap-profile").await);
    for page in ["/campaigns", "/parameter-sets", "/measurements", "/gap"] {
        b.goto(&s.url(page)).await;
        let errors = b.console_errors().await;
        assert!(errors.is_empty(), "console errors on {page}: {errors:?}");
    }

    // 4. Cancel a queued job from the page (both workers busy, so the third job waits).
    let mut sleepers = Vec::new();
    for _ in 0..3 {
        let (code, j) = s
            .post(
                "/api/v1/jobs",
                &json!({"kind": "sleep", "spec": {"steps": 100000, "step_ms": 1}}),
            )
            .await;
        assert_eq!(code, 201);
        let jid = j["id"].as_str().unwrap().to_string();
        if sleepers.len() < 2 {
            s.wait_running(&jid).await;
        }
        sleepers.push(jid);
    }
    let queued = sleepers[2].clone();
    assert_eq!(
        s.get(&format!("/api/v1/jobs/{queued}")).await.1["status"],
        "queued"
    );
    b.goto(&s.url("/jobs?status=queued")).await;
    let button = b
        .cmd(
            reqwest::Method::POST,
            "/element",
            Some(json!({"using": "css selector", "value": format!("tr[data-job-id=\"{queued}\"] form.cancel button")})),
        )
        .await;
    let element = button
        .as_object()
        .and_then(|o| o.values().next())
        .and_then(Value::as_str)
        .expect("the cancel button")
        .to_string();
    taken.push(b.screenshot("06-queued-job-before-cancel").await);
    b.cmd(
        reqwest::Method::POST,
        &format!("/element/{element}/click"),
        Some(json!({})),
    )
    .await;
    let start = Instant::now();
    loop {
        let (_, j) = s.get(&format!("/api/v1/jobs/{queued}")).await;
        if j["status"] == "cancelled" {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "not cancelled: {j}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    b.goto(&s.url(&format!("/jobs/{queued}"))).await;
    let shown = b
        .js(
            "return document.querySelector('.fields .status').textContent;",
            json!([]),
        )
        .await;
    assert_eq!(shown, "cancelled");
    taken.push(b.screenshot("07-job-cancelled").await);
    let errors = b.console_errors().await;
    assert!(
        errors.is_empty(),
        "console errors after cancelling: {errors:?}"
    );

    // 5. A page on a second loopback origin tries every write it can send without a preflight
    //    (and one with): all must fail, and the dashboard keeps working.
    let victim = sleepers[0].clone();
    let (tokens_before, jobs_before) = (
        s.get("/api/v1/tokens").await.1["items"]
            .as_array()
            .map_or(0, Vec::len),
        s.job_rows().await,
    );
    let evil = evil_origin(&s.base, &victim).await;
    b.goto(&evil).await;
    let tried = b
        .wait_for(
            "the foreign page's attempts",
            Duration::from_secs(20),
            "return window.__done ? window.__results : null;",
            json!([]),
        )
        .await;
    taken.push(b.screenshot("08-foreign-origin").await);
    assert_eq!(
        s.get("/api/v1/tokens").await.1["items"]
            .as_array()
            .map_or(0, Vec::len),
        tokens_before,
        "a foreign page created a token: {tried}"
    );
    assert_eq!(
        s.job_rows().await,
        jobs_before,
        "a foreign page created a job: {tried}"
    );
    assert_eq!(
        s.get(&format!("/api/v1/jobs/{victim}")).await.1["cancel_requested"],
        false,
        "a foreign page cancelled a job: {tried}"
    );
    b.goto(&s.url("/")).await;
    b.wait_for(
        "the live feed after the foreign page",
        Duration::from_secs(10),
        "return document.getElementById('live').textContent === 'live';",
        json!([]),
    )
    .await;

    // 6. The dashboard flaws of issue 29, at 1300 and at 760 px.
    for width in [1300, 760] {
        b.cmd(
            reqwest::Method::POST,
            "/window/rect",
            Some(json!({"width": width, "height": 1000})),
        )
        .await;
        b.goto(&s.url(&format!("/campaigns/{id}"))).await;
        let layout = b.js(LAYOUT_CHECKS, json!([])).await;
        assert_eq!(
            layout["offscreen_links"], 0,
            "{width} px: run links off-screen: {layout}"
        );
        assert_eq!(
            layout["empty_last_rows"], 0,
            "{width} px: a table ends with an empty row: {layout}"
        );
        assert_eq!(
            layout["wrapped_dates"], 0,
            "{width} px: dates wrap: {layout}"
        );
        let runs = layout["runs"].as_str().unwrap_or("");
        assert_eq!(
            runs.split('/').nth(1),
            Some(c["runs_planned"].to_string().as_str()),
            "runs succeeded counts against the plan: {runs}"
        );
        taken.push(b.screenshot(&format!("09-campaign-page-{width}px")).await);
        b.goto(&s.url("/")).await;
        let layout = b.js(LAYOUT_CHECKS, json!([])).await;
        assert_eq!(
            layout["wrapped_dates"], 0,
            "{width} px: dates wrap on /: {layout}"
        );
    }
    b.cmd(
        reqwest::Method::POST,
        "/window/rect",
        Some(json!({"width": 1300, "height": 1000})),
    )
    .await;

    for jid in &sleepers[..2] {
        s.delete(&format!("/api/v1/jobs/{jid}")).await;
    }
    b.quit().await;
    s.stop().await;
    eprintln!("screenshots:");
    for p in &taken {
        eprintln!("  {}", p.display());
    }
}
