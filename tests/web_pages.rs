//! The dashboard's pages over HTTP against a real server: every page renders, values are
//! escaped, lists filter and paginate, downloads have the data, cancel forms need a valid CSRF
//! token (tokens off and on), and with tokens on the login form sets an HttpOnly, SameSite=Strict
//! cookie that the pages and the API's reads accept (and the API's writes do not).

mod server_common;

use std::time::Duration;

use reqwest::header::{COOKIE, LOCATION, ORIGIN, SET_COOKIE};
use serde_json::{Value, json};
use server_common::{TestServer, wait_campaign};

/// A client that does not follow redirects (we check them).
fn client() -> reqwest::Client {
    reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap()
}

struct Page {
    status: u16,
    headers: reqwest::header::HeaderMap,
    body: String,
}

async fn get(s: &TestServer, path: &str, cookie: Option<&str>) -> Page {
    let mut req = client().get(s.url(path));
    if let Some(c) = cookie {
        req = req.header(COOKIE, c);
    }
    let r = req.send().await.expect("get");
    Page {
        status: r.status().as_u16(),
        headers: r.headers().clone(),
        body: r.text().await.unwrap_or_default(),
    }
}

async fn post_form(
    s: &TestServer,
    path: &str,
    cookie: Option<&str>,
    form: &[(&str, &str)],
) -> Page {
    let mut req = client().post(s.url(path)).form(form);
    if let Some(c) = cookie {
        req = req.header(COOKIE, c);
    }
    let r = req.send().await.expect("post");
    Page {
        status: r.status().as_u16(),
        headers: r.headers().clone(),
        body: r.text().await.unwrap_or_default(),
    }
}

/// `name=value` of a Set-Cookie header of the response, and the header itself.
fn set_cookie(p: &Page, name: &str) -> Option<(String, String)> {
    p.headers
        .get_all(SET_COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .find(|v| v.starts_with(&format!("{name}=")))
        .map(|v| (v.split(';').next().unwrap().to_string(), v.to_string()))
}

/// The CSRF token a page's forms carry.
fn csrf_field(html: &str) -> String {
    html.split("name=\"csrf\" value=\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .expect("a form with a CSRF token")
        .to_string()
}

async fn job_status(s: &TestServer, id: &str) -> Value {
    s.get(&format!("/api/v1/jobs/{id}")).await.1["status"].clone()
}

fn long_sleep() -> Value {
    json!({"kind": "sleep", "spec": {"steps": 100000, "step_ms": 1}})
}

async fn submit(s: &TestServer, body: &Value) -> String {
    let (code, j) = s.post("/api/v1/jobs", body).await;
    assert_eq!(code, 201, "{j}");
    j["id"].as_str().unwrap().to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn every_page_renders_escaped_with_security_headers() {
    let s = TestServer::start().await;
    let evil = "<script>alert('x')</script>";
    let (code, base) = s
        .post(
            "/api/v1/parameter-sets",
            &json!({"name": evil, "params": {"soil": {"restitution": 0.4}}, "note": evil}),
        )
        .await;
    assert_eq!(code, 201, "{base}");
    let (code, m) = s
        .post(
            "/api/v1/measurements",
            &json!({"items": [{"experiment": "repose", "quantity": "angle_deg", "value": 44.42, "unit": "deg", "source": evil}]}),
        )
        .await;
    assert_eq!(code, 201, "{m}");
    let job = submit(
        &s,
        &json!({"kind": "sleep", "spec": {"steps": 2, "value": 1.5}}),
    )
    .await;
    s.wait_job(&job, Duration::from_secs(30)).await;
    for path in [
        "/",
        "/jobs",
        "/campaigns",
        "/parameter-sets",
        &format!("/parameter-sets/{}", base["id"]),
        "/gap",
        "/measurements",
        "/login",
        &format!("/jobs/{job}"),
    ] {
        let p = get(&s, path, None).await;
        assert_eq!(p.status, 200, "{path}: {}", p.body);
        assert!(
            p.headers["content-type"]
                .to_str()
                .unwrap()
                .starts_with("text/html"),
            "{path}"
        );
        let csp = p.headers["content-security-policy"].to_str().unwrap();
        assert!(csp.contains("script-src 'self'"), "{path}: {csp}");
        assert!(!p.body.contains(evil), "{path} shows unescaped markup");
        assert!(p.body.contains("/static/live.js"), "{path}");
    }
    let sets = get(&s, "/parameter-sets", None).await;
    assert!(
        sets.body.contains("&lt;script&gt;"),
        "the name is shown, escaped"
    );
    let ms = get(&s, "/measurements", None).await;
    assert!(ms.body.contains("44.42") && ms.body.contains("&lt;script&gt;"));
    let js = get(&s, "/static/live.js", None).await;
    assert_eq!(js.status, 200);
    assert!(js.body.contains("EventSource") && !js.body.contains("innerHTML ="));
    assert_eq!(get(&s, "/jobs/no-such-job", None).await.status, 404);
    assert_eq!(get(&s, "/campaigns/no-such", None).await.status, 404);
    assert_eq!(get(&s, "/parameter-sets/999999", None).await.status, 404);
    assert_eq!(get(&s, "/jobs?status=bogus", None).await.status, 400);
    assert_eq!(get(&s, "/jobs?page=0", None).await.status, 400);
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn job_page_shows_result_plot_and_downloads() {
    let s = TestServer::start().await;
    let id = submit(
        &s,
        &json!({"kind": "sleep", "spec": {"steps": 3, "value": 21.0}}),
    )
    .await;
    s.wait_job(&id, Duration::from_secs(30)).await;
    let p = get(&s, &format!("/jobs/{id}"), None).await;
    assert_eq!(p.status, 200);
    // The sleep kind's plot: an SVG with the doubled value.
    assert!(
        p.body.contains("<svg") && p.body.contains("<text>42.0</text>"),
        "{}",
        p.body
    );
    assert!(p.body.contains(&format!("/jobs/{id}/result.json")));
    assert!(p.body.contains("succeeded"));
    let d = get(&s, &format!("/jobs/{id}/result.json"), None).await;
    assert_eq!(d.status, 200);
    assert!(
        d.headers["content-disposition"]
            .to_str()
            .unwrap()
            .starts_with("attachment")
    );
    let v: Value = serde_json::from_str(&d.body).unwrap();
    assert_eq!(v["value"], 42.0);
    // Not yet succeeded: no result.
    let q = submit(&s, &long_sleep()).await;
    assert_eq!(
        get(&s, &format!("/jobs/{q}/result.json"), None)
            .await
            .status,
        409
    );
    s.delete(&format!("/api/v1/jobs/{q}")).await;
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn job_list_filters_and_paginates() {
    let s = TestServer::start().await;
    let mut ids = Vec::new();
    for _ in 0..55 {
        ids.push(submit(&s, &json!({"kind": "sleep", "spec": {"steps": 1}})).await);
    }
    let tensile = submit(
        &s,
        &json!({"kind": "tensile", "spec": {"experiment": "tensile", "h": 4, "speedup": 200, "post_break_mm": 0.5}}),
    )
    .await;
    s.delete(&format!("/api/v1/jobs/{tensile}")).await;
    for id in &ids {
        s.wait_job(id, Duration::from_secs(60)).await;
    }
    let rows = |html: &str| html.matches("<tr data-job-id=").count();
    let p1 = get(&s, "/jobs", None).await;
    assert_eq!(rows(&p1.body), 50);
    assert!(p1.body.contains("jobs 1–50 of 56"), "{}", p1.body);
    assert!(p1.body.contains("href=\"/jobs?page=2\""));
    let p2 = get(&s, "/jobs?page=2", None).await;
    assert_eq!(rows(&p2.body), 6);
    assert!(p2.body.contains("jobs 51–56 of 56"));
    // Newest first: the tensile job heads page 1, the first sleep job ends page 2.
    assert!(p1.body.find(&tensile).unwrap() < p1.body.find(&ids[54]).unwrap());
    assert!(p2.body.contains(&ids[0]));
    let t = get(&s, "/jobs?kind=tensile", None).await;
    assert_eq!(rows(&t.body), 1);
    assert!(t.body.contains(&tensile));
    let c = get(&s, "/jobs?status=cancelled", None).await;
    assert_eq!(rows(&c.body), 1);
    let sl = get(&s, "/jobs?kind=sleep&status=succeeded&page=2", None).await;
    assert_eq!(rows(&sl.body), 5);
    assert!(
        sl.body.contains("kind=sleep") && sl.body.contains("status=succeeded"),
        "pager keeps the filter"
    );
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn cancel_form_needs_a_valid_csrf_token_with_tokens_off() {
    let s = TestServer::start().await;
    // Two workers busy, so the third job stays queued.
    let a = submit(&s, &long_sleep()).await;
    let b = submit(&s, &long_sleep()).await;
    s.wait_running(&a).await;
    s.wait_running(&b).await;
    let q = submit(&s, &long_sleep()).await;
    let page = get(&s, "/", None).await;
    let (nonce, header) = set_cookie(&page, "demcal_csrf").expect("CSRF cookie");
    assert!(
        header.contains("HttpOnly") && header.contains("SameSite=Strict"),
        "{header}"
    );
    let token = csrf_field(&page.body);
    let action = format!("/jobs/{q}/cancel");
    assert!(page.body.contains(&format!("action=\"{action}\"")));

    // No token, a wrong token, a token without its cookie, a foreign Origin: all refused.
    for (cookie, form_token) in [
        (Some(nonce.as_str()), None),
        (Some(nonce.as_str()), Some("00".repeat(32))),
        (None, Some(token.clone())),
    ] {
        let mut form = vec![("next", "/")];
        if let Some(t) = &form_token {
            form.push(("csrf", t.as_str()));
        }
        let r = post_form(&s, &action, cookie, &form).await;
        assert_eq!(r.status, 403, "{}", r.body);
        assert_eq!(job_status(&s, &q).await, "queued");
    }
    let other_nonce = format!("demcal_csrf={}", "ab".repeat(32));
    let r = post_form(&s, &action, Some(&other_nonce), &[("csrf", &token)]).await;
    assert_eq!(r.status, 403, "a token for another nonce");
    let forged = client()
        .post(s.url(&action))
        .header(COOKIE, &nonce)
        .header(ORIGIN, "http://evil.example")
        .form(&[("csrf", token.as_str())])
        .send()
        .await
        .unwrap();
    assert_eq!(forged.status().as_u16(), 403);
    assert_eq!(job_status(&s, &q).await, "queued");
    // The page's own form: cancelled, back to the page it came from.
    let r = post_form(
        &s,
        &action,
        Some(&nonce),
        &[("csrf", &token), ("next", "/jobs?status=queued")],
    )
    .await;
    assert_eq!(r.status, 303, "{}", r.body);
    assert_eq!(r.headers[LOCATION], "/jobs?status=queued");
    assert_eq!(job_status(&s, &q).await, "cancelled");
    // An off-site `next` is not followed.
    let r = post_form(
        &s,
        &format!("/jobs/{a}/cancel"),
        Some(&nonce),
        &[("csrf", &token), ("next", "//evil.example/")],
    )
    .await;
    assert_eq!(r.status, 303);
    assert_eq!(r.headers[LOCATION], format!("/jobs/{a}").as_str());
    s.wait_job(&a, Duration::from_secs(10)).await;
    s.delete(&format!("/api/v1/jobs/{b}")).await;
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn login_cookie_with_tokens_on() {
    let s = TestServer::start().await;
    let admin = s.create_token("admin", demcal::store::Role::Admin).await;
    let bearer = |role: &str| {
        let admin = admin.clone();
        let s = &s;
        let role = role.to_string();
        async move {
            let r = s
                .client
                .post(s.url("/api/v1/tokens"))
                .bearer_auth(&admin)
                .json(&json!({"name": role, "role": role}))
                .send()
                .await
                .unwrap();
            let v: Value = r.json().await.unwrap();
            v["token"].as_str().unwrap().to_string()
        }
    };
    let read = bearer("read").await;
    let submitter = bearer("submit").await;
    // Not logged in: every page goes to the login form, which comes back to it.
    let p = get(&s, "/jobs?kind=sleep", None).await;
    assert_eq!(p.status, 303);
    assert_eq!(p.headers[LOCATION], "/login?next=%2Fjobs%3Fkind%3Dsleep");
    assert_eq!(get(&s, "/campaigns", None).await.status, 303);
    let form = get(&s, "/login?next=%2Fjobs%3Fkind%3Dsleep", None).await;
    assert_eq!(form.status, 200);
    assert!(form.body.contains("type=\"password\""));
    let (nonce, _) = set_cookie(&form, "demcal_csrf").unwrap();
    let token = csrf_field(&form.body);
    // A wrong token is refused; the login form itself is CSRF-checked.
    let bad = post_form(
        &s,
        "/login",
        Some(&nonce),
        &[("csrf", &token), ("token", "dmc_wrong")],
    )
    .await;
    assert_eq!(bad.status, 401);
    assert!(set_cookie(&bad, "demcal_session").is_none());
    let no_csrf = post_form(&s, "/login", Some(&nonce), &[("token", read.as_str())]).await;
    assert_eq!(no_csrf.status, 403);
    let ok = post_form(
        &s,
        "/login",
        Some(&nonce),
        &[
            ("csrf", &token),
            ("token", &read),
            ("next", "/jobs?kind=sleep"),
        ],
    )
    .await;
    assert_eq!(ok.status, 303);
    assert_eq!(ok.headers[LOCATION], "/jobs?kind=sleep");
    let (login, header) = set_cookie(&ok, "demcal_session").expect("session cookie");
    assert!(
        header.contains("HttpOnly") && header.contains("SameSite=Strict"),
        "{header}"
    );
    assert!(header.contains("Max-Age=43200"), "12 h session: {header}");
    assert!(
        !login.contains(&read) && login.starts_with("demcal_session=dms_"),
        "the cookie is a session id, not the token: {login}"
    );
    // Login draws a new CSRF nonce: the form token seen before it is worth nothing after.
    let (new_nonce, _) = set_cookie(&ok, "demcal_csrf").expect("CSRF rotated at login");
    assert_ne!(new_nonce, nonce);
    let read_cookie = format!("{login}; {new_nonce}");
    let stale = post_form(&s, "/logout", Some(&read_cookie), &[("csrf", &token)]).await;
    assert_eq!(stale.status, 403, "a pre-login CSRF token after login");
    let read_csrf = csrf_field(&get(&s, "/jobs", Some(&read_cookie)).await.body);
    // A read token: pages yes, cancel buttons no.
    let job = {
        let r = s
            .client
            .post(s.url("/api/v1/jobs"))
            .bearer_auth(&submitter)
            .json(&long_sleep())
            .send()
            .await
            .unwrap();
        let v: Value = r.json().await.unwrap();
        v["id"].as_str().unwrap().to_string()
    };
    let page = get(&s, "/jobs", Some(&read_cookie)).await;
    assert_eq!(page.status, 200, "{}", page.body);
    assert!(page.body.contains(&job));
    assert!(
        !page.body.contains("/cancel\""),
        "no cancel button for a read token"
    );
    let refused = post_form(
        &s,
        &format!("/jobs/{job}/cancel"),
        Some(&read_cookie),
        &[("csrf", &read_csrf)],
    )
    .await;
    assert_eq!(refused.status, 403);
    // The cookie reads the API (the event feed, plots), but never writes through it; the raw
    // token in a cookie is no credential at all.
    let api_get = |cookie: String| {
        let url = s.url("/api/v1/jobs");
        async move {
            client()
                .get(url)
                .header(COOKIE, cookie)
                .send()
                .await
                .unwrap()
                .status()
                .as_u16()
        }
    };
    assert_eq!(api_get(read_cookie.clone()).await, 200);
    assert_eq!(api_get(format!("demcal_session={read}")).await, 401);
    assert_eq!(api_get(format!("demcal_token={read}")).await, 401);
    let submit_cookie = login_as(&s, &submitter).await;
    let api_write = client()
        .post(s.url("/api/v1/jobs"))
        .header(COOKIE, &submit_cookie)
        .json(&long_sleep())
        .send()
        .await
        .unwrap();
    assert_eq!(api_write.status().as_u16(), 401, "no API write by cookie");
    let api_cancel = client()
        .delete(s.url(&format!("/api/v1/jobs/{job}")))
        .header(COOKIE, &submit_cookie)
        .send()
        .await
        .unwrap();
    assert_eq!(api_cancel.status().as_u16(), 401);
    // A submit token cancels through the page's form — with its own login's CSRF token only.
    let page = get(&s, &format!("/jobs/{job}"), Some(&submit_cookie)).await;
    assert!(page.body.contains(&format!("/jobs/{job}/cancel")));
    let submit_csrf = csrf_field(&page.body);
    let other_login = post_form(
        &s,
        &format!("/jobs/{job}/cancel"),
        Some(&submit_cookie),
        &[("csrf", &read_csrf)],
    )
    .await;
    assert_eq!(other_login.status, 403, "a CSRF token of another login");
    let r = post_form(
        &s,
        &format!("/jobs/{job}/cancel"),
        Some(&submit_cookie),
        &[("csrf", &submit_csrf)],
    )
    .await;
    assert_eq!(r.status, 303, "{}", r.body);
    // A queued job is cancelled at once; one a worker already runs stops at its next progress
    // check (docs/design.md, "Queue rules"), so wait for that, within 5 s.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
    let status = loop {
        let v = s
            .client
            .get(s.url(&format!("/api/v1/jobs/{job}")))
            .bearer_auth(&read)
            .send()
            .await
            .unwrap()
            .json::<Value>()
            .await
            .unwrap();
        if v["status"] == "cancelled" || std::time::Instant::now() > deadline {
            break v;
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    };
    assert!(
        matches!(status["status"].as_str(), Some("cancelled")),
        "{status}"
    );
    assert_eq!(status["cancel_requested"], true);
    // Logging out ends the session in the store (the old cookie stops working) and clears it.
    let out = post_form(&s, "/logout", Some(&read_cookie), &[("csrf", &read_csrf)]).await;
    assert_eq!(out.status, 303);
    let (cleared, header) = set_cookie(&out, "demcal_session").unwrap();
    assert_eq!(cleared, "demcal_session=");
    assert!(header.contains("Max-Age=0"));
    assert!(
        set_cookie(&out, "demcal_csrf").is_some(),
        "CSRF rotated at logout"
    );
    assert_eq!(api_get(read_cookie.clone()).await, 401, "the session ended");
    assert_eq!(get(&s, "/jobs", Some(&read_cookie)).await.status, 303);
    s.stop().await;
}

/// Log in with `token` through the form; the `Cookie` header of the logged-in browser.
async fn login_as(s: &TestServer, token: &str) -> String {
    let form = get(s, "/login", None).await;
    let (nonce, _) = set_cookie(&form, "demcal_csrf").unwrap();
    let csrf = csrf_field(&form.body);
    let ok = post_form(
        s,
        "/login",
        Some(&nonce),
        &[("csrf", &csrf), ("token", token)],
    )
    .await;
    assert_eq!(ok.status, 303, "{}", ok.body);
    let (session, _) = set_cookie(&ok, "demcal_session").unwrap();
    let (nonce, _) = set_cookie(&ok, "demcal_csrf").unwrap();
    format!("{session}; {nonce}")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn campaign_page_has_every_section_links_and_downloads() {
    let s = TestServer::start().await;
    let plan = json!({
        "name": "web-surface",
        "template": {"experiment": "surface", "x": [0.0, 0.0, 0.0]},
        "factors": [{"name": "a", "path": "/x/0"}, {"name": "b", "path": "/x/1"}, {"name": "c", "path": "/x/2"}],
        "responses": [{"name": "y", "target": 45.0}], "sequential": {"enabled": false},
        "steepest": {"start": [0.0, 0.1, 0.0], "step": [0.2, 0.05, 0.1], "points": 5},
        "box_behnken": {"centre_points": 3},
        "verification": {"replicates": 2},
        "seed": 5
    });
    let (code, c) = s.post("/api/v1/campaigns", &plan).await;
    assert_eq!(code, 201, "{c}");
    let id = c["id"].as_str().unwrap().to_string();
    let done = wait_campaign(&s, &id, Duration::from_secs(90)).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let runs = done["runs"].as_array().unwrap();
    let p = get(&s, &format!("/campaigns/{id}"), None).await;
    assert_eq!(p.status, 200);
    for section in [
        "Steepest path",
        "Box–Behnken design",
        "Fit of y",
        "Optimum",
        "Verification",
        "prediction interval",
    ] {
        assert!(p.body.contains(section), "no {section}");
    }
    assert!(
        p.body.matches("<svg").count() >= 3,
        "path, observed-vs-predicted and contour plots"
    );
    for r in runs {
        assert!(
            p.body
                .contains(&format!("href=\"/jobs/{}\"", r["job_id"].as_str().unwrap()))
        );
    }
    // The parameter set it produced, with a link.
    let (_, sets) = s.get("/api/v1/parameter-sets?name=web-surface").await;
    let set_id = sets["items"][0]["id"].clone();
    assert!(
        p.body
            .contains(&format!("href=\"/parameter-sets/{set_id}\"")),
        "{sets}"
    );
    let lineage = get(&s, &format!("/parameter-sets/{set_id}"), None).await;
    assert!(lineage.body.contains("calibrated"));
    // CSV of the DOE runs: header + one row per run, factors by name.
    let csv = get(&s, &format!("/campaigns/{id}/runs.csv"), None).await;
    assert_eq!(csv.status, 200);
    assert!(
        csv.headers["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/csv")
    );
    let lines: Vec<&str> = csv.body.lines().collect();
    assert_eq!(lines.len(), runs.len() + 1);
    assert_eq!(
        lines[0],
        "stage,run,label,a_coded,b_coded,c_coded,a,b,c,seed,job_id,job_status,y"
    );
    assert!(lines[1].starts_with("steepest,1,"));
    let json = get(&s, &format!("/campaigns/{id}/campaign.json"), None).await;
    let v: Value = serde_json::from_str(&json.body).unwrap();
    assert_eq!(v["id"], id.as_str());
    assert_eq!(v["runs"].as_array().unwrap().len(), runs.len());
    // The home page lists it with its run count.
    let home = get(&s, "/", None).await;
    assert!(home.body.contains(&format!("data-campaign-id=\"{id}\"")));
    assert!(home.body.contains(&format!("{n}/{n}", n = runs.len())));
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn parameter_set_page_shows_lineage_root_first() {
    let s = TestServer::start().await;
    let (_, base) = s
        .post(
            "/api/v1/parameter-sets",
            &json!({"name": "soil", "params": {"soil": {"restitution": 0.4}}}),
        )
        .await;
    let (_, cal) = s
        .post(
            "/api/v1/parameter-sets",
            &json!({"name": "soil", "parent_id": base["id"], "source": "campaign", "params": {"soil": {"restitution": 0.5}}}),
        )
        .await;
    let (code, ext) = s
        .post(
            "/api/v1/parameter-sets",
            &json!({"name": "soil-extended", "parent_id": cal["id"], "source": "gap", "params": {"soil": {"restitution": 0.5, "extra": 1}}}),
        )
        .await;
    assert_eq!(code, 201, "{ext}");
    let p = get(&s, &format!("/parameter-sets/{}", ext["id"]), None).await;
    assert_eq!(p.status, 200);
    let lineage = p
        .body
        .split("<ol class=\"lineage\">")
        .nth(1)
        .unwrap()
        .split("</ol>")
        .next()
        .unwrap();
    let (i0, i1, i2) = (
        lineage.find("soil v1").expect("baseline"),
        lineage.find("soil v2").expect("calibrated"),
        lineage.find("soil-extended v1").expect("extended"),
    );
    assert!(i0 < i1 && i1 < i2, "{lineage}");
    assert!(p.body.contains("/soil/extra"));
    let mid = get(&s, &format!("/parameter-sets/{}", cal["id"]), None).await;
    assert!(
        mid.body
            .contains(&format!("href=\"/parameter-sets/{}\"", ext["id"])),
        "derived sets listed"
    );
    s.stop().await;
}
