//! The 4xx paths of the HTTP API, in-process: the router is built on a temporary SQLite store
//! and each request is sent with `tower::ServiceExt::oneshot` (no port, no spawned binary, no
//! worker). Every answer is checked for its status and the one error shape
//! (`{"error": {"code", "message", "fields"?}}`), and every rejected request for leaving the
//! store empty.

mod server_common;

use axum::Router;
use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use demcal::api::{AppState, ServerConfig};
use demcal::jobs::Registry;
use demcal::store::Role;
use serde_json::{Value, json};
use server_common::tiny_scene;
use tower::ServiceExt;

const BODY_LIMIT: usize = 64 * 1024;

struct App {
    router: Router,
    state: AppState,
    _dir: tempfile::TempDir,
}

/// The standard kinds on a fresh store; `auth_required` closes `/api` to requests without a
/// token.
async fn app(auth_required: bool) -> App {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut config = ServerConfig::defaults();
    config.server.database_url = dir.path().join("demcal.db").display().to_string();
    config.queue.workers = 1;
    config.limits.max_particles = 5_000;
    config.limits.max_body_bytes = BODY_LIMIT;
    config.auth.required = auth_required;
    let state = demcal::api::server::open_state(config, Registry::standard())
        .await
        .expect("state");
    App {
        router: demcal::api::app(state.clone()),
        state,
        _dir: dir,
    }
}

/// The answer's status and its JSON body (`Null` when it is not JSON).
async fn send(app: &App, req: Request<Body>) -> (StatusCode, Value, axum::http::HeaderMap) {
    let resp = app.router.clone().oneshot(req).await.expect("infallible");
    let status = resp.status();
    let headers = resp.headers().clone();
    let bytes = axum::body::to_bytes(resp.into_body(), usize::MAX)
        .await
        .expect("body");
    let body = serde_json::from_slice(&bytes).unwrap_or(Value::Null);
    (status, body, headers)
}

fn post(path: &str, body: impl Into<Body>) -> Request<Body> {
    Request::post(path)
        .header(header::CONTENT_TYPE, "application/json")
        .body(body.into())
        .expect("request")
}

fn post_json(path: &str, body: &Value) -> Request<Body> {
    post(path, body.to_string())
}

fn get(path: &str) -> Request<Body> {
    Request::get(path).body(Body::empty()).expect("request")
}

/// `(code, message, [(field, message)])` of an error answer, asserting the error shape.
fn error(body: &Value) -> (String, String, Vec<(String, String)>) {
    let e = &body["error"];
    let code = e["code"]
        .as_str()
        .unwrap_or_else(|| panic!("no error.code: {body}"));
    let message = e["message"]
        .as_str()
        .unwrap_or_else(|| panic!("no error.message: {body}"));
    let fields = e["fields"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|f| {
            (
                f["field"].as_str().unwrap_or_default().to_string(),
                f["message"].as_str().unwrap_or_default().to_string(),
            )
        })
        .collect();
    (code.to_string(), message.to_string(), fields)
}

/// `(jobs, campaigns, parameter sets, measurements)` in the store.
async fn rows(app: &App) -> (i64, i64, usize, usize) {
    let store = app.state.store();
    let jobs = store.job_total().await.expect("jobs");
    let (_, campaigns) = store.list_campaigns(1, 0).await.expect("campaigns");
    let sets = store.list_parameter_sets(None).await.expect("sets").len();
    let ms = store.list_measurements(None, None).await.expect("ms").len();
    (jobs, campaigns, sets, ms)
}

async fn assert_nothing_stored(app: &App) {
    assert_eq!(
        rows(app).await,
        (0, 0, 0, 0),
        "a rejected request wrote a row"
    );
}

/// A valid tiny repose spec (checked, never run here).
fn repose() -> Value {
    json!({"experiment": "repose", "seed": 1, "layer": "0-50", "method": "cylinder", "sample_mass_g": 50.0,
           "scaling_factor": 1.0, "soil": {"radius_m": 2.5e-3}, "cylinder": {"diameter_mm": 50.0}})
}

#[tokio::test]
async fn a_valid_submission_is_stored_so_the_empty_store_checks_mean_something() {
    let app = app(false).await;
    let (status, body, _) = send(
        &app,
        post_json(
            "/api/v1/jobs",
            &json!({"kind": "scene", "spec": tiny_scene()}),
        ),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    assert_eq!(body["status"], "queued", "{body}");
    assert_eq!(rows(&app).await, (1, 0, 0, 0));
}

#[tokio::test]
async fn unknown_kind_is_422_naming_kind_and_the_kinds_there_are() {
    let app = app(false).await;
    let (status, body, _) = send(
        &app,
        post_json(
            "/api/v1/jobs",
            &json!({"kind": "bogus", "spec": tiny_scene()}),
        ),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    let (code, _, fields) = error(&body);
    assert_eq!(code, "invalid");
    assert_eq!(fields.len(), 1, "{body}");
    assert_eq!(fields[0].0, "kind");
    for word in ["\"bogus\"", "repose", "tensile", "gap", "campaign"] {
        assert!(fields[0].1.contains(word), "{word} not in {body}");
    }
    assert_nothing_stored(&app).await;
}

#[tokio::test]
async fn out_of_range_field_is_422_naming_the_field_and_its_range() {
    let app = app(false).await;
    let mut spec = repose();
    spec["scaling_factor"] = json!(500.0);
    let (status, body, _) = send(
        &app,
        post_json("/api/v1/jobs", &json!({"kind": "repose", "spec": spec})),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    let (code, message, fields) = error(&body);
    assert_eq!(code, "invalid");
    assert_eq!(fields.len(), 1, "{body}");
    assert_eq!(fields[0].0, "spec.scaling_factor");
    assert!(
        fields[0].1.contains("[0.1, 100]") && fields[0].1.contains("500"),
        "{body}"
    );
    assert!(message.starts_with("spec.scaling_factor: "), "{body}");
    assert_nothing_stored(&app).await;
}

/// The defect: the particle budget summed generator counts in a plain `u64`, so 2^40 and
/// 2^64 − 2^40 wrapped to 0 particles, passed the limit, and building 2^40 spheres aborted the
/// process (an allocation failure no `catch_unwind` stops).
#[tokio::test]
async fn two_particle_counts_whose_u64_sum_wrapped_to_zero_are_refused_before_anything_is_built() {
    let app = app(false).await;
    let mut spec = tiny_scene();
    let g = spec["generators"][0].clone();
    let counts = [1u64 << 40, u64::MAX - (1u64 << 40) + 1];
    assert_eq!(counts[0].wrapping_add(counts[1]), 0);
    spec["generators"] = counts
        .iter()
        .map(|c| {
            let mut g = g.clone();
            g["count"] = json!(c);
            g
        })
        .collect();
    let (status, body, _) = send(
        &app,
        post_json("/api/v1/jobs", &json!({"kind": "scene", "spec": spec})),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    let (code, _, fields) = error(&body);
    assert_eq!(code, "invalid");
    assert_eq!(fields.len(), 1, "{body}");
    assert!(fields[0].0.starts_with("spec.generators["), "{body}");
    assert!(
        fields[0].1.contains("max_particles") && fields[0].1.contains("5000"),
        "{body}"
    );
    assert_nothing_stored(&app).await;
}

#[tokio::test]
async fn malformed_json_is_400_malformed_json() {
    let app = app(false).await;
    let (status, body, _) = send(&app, post("/api/v1/jobs", "{\"kind\": \"scene\", ")).await;
    assert_eq!(status, StatusCode::BAD_REQUEST, "{body}");
    let (code, message, fields) = error(&body);
    assert_eq!(code, "malformed_json");
    assert!(message.starts_with("malformed JSON"), "{body}");
    assert!(fields.is_empty(), "{body}");
    assert_nothing_stored(&app).await;
}

#[tokio::test]
async fn oversize_body_is_413_naming_the_limit() {
    let app = app(false).await;
    let pad = "x".repeat(BODY_LIMIT + 1024);
    let body = format!("{{\"kind\": \"scene\", \"spec\": {{\"pad\": \"{pad}\"}}}}");
    let (status, body, _) = send(&app, post("/api/v1/jobs", body)).await;
    assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE, "{body}");
    let (code, message, _) = error(&body);
    assert_eq!(code, "payload_too_large");
    assert_eq!(
        message,
        format!("request body larger than {BODY_LIMIT} bytes")
    );
    assert_nothing_stored(&app).await;
}

#[tokio::test]
async fn unknown_job_id_is_404_naming_the_job() {
    let app = app(false).await;
    let id = "00000000-0000-4000-8000-000000000000";
    for path in [
        format!("/api/v1/jobs/{id}"),
        format!("/api/v1/jobs/{id}/result"),
        format!("/api/v1/jobs/{id}/plot.svg"),
    ] {
        let (status, body, _) = send(&app, get(&path)).await;
        assert_eq!(status, StatusCode::NOT_FOUND, "{path}: {body}");
        let (code, message, _) = error(&body);
        assert_eq!(code, "not_found", "{path}");
        assert_eq!(message, format!("job {id} not found"), "{path}");
    }
    let req = Request::delete(format!("/api/v1/jobs/{id}"))
        .body(Body::empty())
        .expect("request");
    let (status, body, _) = send(&app, req).await;
    assert_eq!(status, StatusCode::NOT_FOUND, "{body}");
    assert_eq!(error(&body).0, "not_found");
    assert_nothing_stored(&app).await;
}

#[tokio::test]
async fn missing_or_unknown_token_is_401_when_auth_is_on() {
    let app = app(true).await;
    let valid = json!({"kind": "scene", "spec": tiny_scene()});
    let with_token = |token: &str| {
        let mut req = post_json("/api/v1/jobs", &valid);
        req.headers_mut().insert(
            header::AUTHORIZATION,
            format!("Bearer {token}").parse().expect("header"),
        );
        req
    };
    for (what, req) in [
        ("no token", post_json("/api/v1/jobs", &valid)),
        ("unknown token", with_token("not-a-token")),
        ("no token, GET", get("/api/v1/jobs")),
    ] {
        let (status, body, headers) = send(&app, req).await;
        assert_eq!(status, StatusCode::UNAUTHORIZED, "{what}: {body}");
        let (code, message, _) = error(&body);
        assert_eq!(code, "unauthorized", "{what}");
        assert_eq!(message, "missing or unknown bearer token", "{what}");
        assert_eq!(
            headers.get(header::WWW_AUTHENTICATE).map(|v| v.as_bytes()),
            Some(&b"Bearer"[..]),
            "{what}"
        );
    }
    assert_nothing_stored(&app).await;
    // A read token may not submit; a submit token passes auth and meets the 422 of its body.
    let (read, _) = app
        .state
        .store()
        .create_token("reader", Role::Read)
        .await
        .expect("token");
    let (status, body, _) = send(&app, with_token(&read)).await;
    assert_eq!(status, StatusCode::FORBIDDEN, "{body}");
    assert_eq!(error(&body).0, "forbidden");
    let (submit, _) = app
        .state
        .store()
        .create_token("lab", Role::Submit)
        .await
        .expect("token");
    let mut req = post_json("/api/v1/jobs", &json!({"kind": "bogus", "spec": {}}));
    req.headers_mut().insert(
        header::AUTHORIZATION,
        format!("Bearer {submit}").parse().expect("header"),
    );
    let (status, body, _) = send(&app, req).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert_eq!(error(&body).2[0].0, "kind");
    assert_eq!(app.state.store().job_total().await.expect("jobs"), 0);
}

#[tokio::test]
async fn a_bad_gap_spec_is_422_naming_the_field_inside_the_model() {
    let app = app(false).await;
    let spec = json!({"model": {"name": "m"}, "measurements": {"measurements": []}, "colour": 1});
    let (status, body, _) = send(
        &app,
        post_json("/api/v1/jobs", &json!({"kind": "gap", "spec": spec})),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    let (code, _, fields) = error(&body);
    assert_eq!(code, "invalid");
    assert_eq!(fields[0].0, "spec.colour", "{body}");
    assert!(fields[0].1.contains("model, measurements"), "{body}");
    assert_nothing_stored(&app).await;
}

/// A request as a browser sends it: `Host` of this server plus the given headers.
fn browser(method: &str, path: &str, headers: &[(&str, &str)], body: &str) -> Request<Body> {
    let mut r = Request::builder()
        .method(method)
        .uri(path)
        .header(header::HOST, "127.0.0.1:8080");
    for (k, v) in headers {
        r = r.header(*k, *v);
    }
    r.body(Body::from(body.to_string())).expect("request")
}

/// Issue 29, defect 1: cross-site writes on the default configuration. Every POST route refuses
/// the bodies a page of another site can send without a preflight (415), a JSON request whose
/// `Origin` or `Sec-Fetch-Site` names another origin is a JSON 403 unless it carries a bearer
/// token, and nothing is stored — not an admin token, not a job. The same requests from curl
/// (no Origin) and from the server's own origin are served.
#[tokio::test]
async fn cross_site_writes_are_refused_and_same_origin_ones_served() {
    let app = app(false).await;
    let job = json!({"kind": "scene", "spec": tiny_scene()}).to_string();
    let token = json!({"name": "evil", "role": "admin"}).to_string();
    let posts: Vec<&str> = demcal::api::ROUTES
        .iter()
        .filter(|(m, _)| *m == "POST")
        .map(|(_, p)| *p)
        .collect();
    assert_eq!(posts.len(), 5, "{posts:?}");
    for path in &posts {
        for ct in [
            None,
            Some("text/plain"),
            Some("text/plain;charset=UTF-8"),
            Some("application/x-www-form-urlencoded"),
            Some("multipart/form-data; boundary=x"),
        ] {
            let headers: Vec<(&str, &str)> = ct.map(|c| ("content-type", c)).into_iter().collect();
            let (status, body, _) = send(&app, browser("POST", path, &headers, &job)).await;
            assert_eq!(
                status,
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "{path} {ct:?}: {body}"
            );
            let (code, message, _) = error(&body);
            assert_eq!(code, "unsupported_media_type");
            assert!(message.contains("application/json"), "{message}");
        }
    }
    // TOML only where the API reads TOML.
    let (status, _, _) = send(
        &app,
        browser(
            "POST",
            "/api/v1/tokens",
            &[("content-type", "application/toml")],
            "name = 'x'\nrole = 'admin'",
        ),
    )
    .await;
    assert_eq!(status, StatusCode::UNSUPPORTED_MEDIA_TYPE);
    // A JSON body from a page of another origin (a preflight the server does not grant would
    // have stopped a browser; a script without one is stopped here).
    let json_ct = ("content-type", "application/json");
    for foreign in [
        ("origin", "http://evil.example"),
        ("origin", "http://127.0.0.1:9999"),
        ("origin", "null"),
        ("sec-fetch-site", "cross-site"),
        ("sec-fetch-site", "same-site"),
    ] {
        for (method, path, body) in [
            ("POST", "/api/v1/jobs", job.as_str()),
            ("POST", "/api/v1/tokens", token.as_str()),
            ("DELETE", "/api/v1/jobs/x", ""),
            ("POST", "/jobs/x/cancel", "csrf=0"),
        ] {
            let (status, body, _) =
                send(&app, browser(method, path, &[json_ct, foreign], body)).await;
            assert_eq!(
                status,
                StatusCode::FORBIDDEN,
                "{method} {path} {foreign:?}: {body}"
            );
            assert_eq!(error(&body).0, "cross_site", "{body}");
        }
    }
    assert_nothing_stored(&app).await;
    assert!(
        !app.state.auth_enforced().await.unwrap(),
        "no token was created"
    );
    // Reading from another origin is not refused by the guard (the browser keeps the answer
    // from the page: no CORS header).
    let (status, _, _) = send(
        &app,
        browser(
            "GET",
            "/api/v1/jobs",
            &[("origin", "http://evil.example")],
            "",
        ),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    // curl (no Origin), the server's own origin, and a bearer token from anywhere are served.
    for extra in [
        vec![],
        vec![
            ("origin", "http://127.0.0.1:8080"),
            ("sec-fetch-site", "same-origin"),
        ],
        vec![
            ("origin", "http://evil.example"),
            ("authorization", "Bearer dmc_x"),
        ],
    ] {
        let mut headers = vec![json_ct];
        headers.extend(extra.iter().copied());
        let (status, body, _) = send(&app, browser("POST", "/api/v1/jobs", &headers, &job)).await;
        assert_eq!(status, StatusCode::CREATED, "{extra:?}: {body}");
    }
    assert_eq!(rows(&app).await, (3, 0, 0, 0));
}

/// Issue 29, defect 1 (DNS rebinding): a loopback server answers only to `localhost` and its
/// bound address; a page under its own name (rebound to 127.0.0.1) is refused on every route.
#[tokio::test]
async fn a_loopback_server_refuses_foreign_host_names() {
    let app = app(false).await;
    for host in [
        "evil.example",
        "evil.example:8080",
        "127.0.0.2:8080",
        "localhost.evil.example",
    ] {
        for (method, path) in [
            ("GET", "/api/v1/jobs"),
            ("GET", "/"),
            ("POST", "/api/v1/jobs"),
            ("GET", "/metrics"),
        ] {
            let req = Request::builder()
                .method(method)
                .uri(path)
                .header(header::HOST, host)
                .header(header::CONTENT_TYPE, "application/json")
                .body(Body::from(
                    json!({"kind": "scene", "spec": tiny_scene()}).to_string(),
                ))
                .unwrap();
            let (status, body, _) = send(&app, req).await;
            assert_eq!(status, StatusCode::FORBIDDEN, "{method} {path} Host {host}");
            assert_eq!(error(&body).0, "host_not_allowed");
        }
    }
    for host in [
        "127.0.0.1:8080",
        "localhost:8080",
        "localhost:9000",
        "LOCALHOST",
    ] {
        let req = Request::get("/api/v1/jobs")
            .header(header::HOST, host)
            .body(Body::empty())
            .unwrap();
        assert_eq!(send(&app, req).await.0, StatusCode::OK, "Host {host}");
    }
    assert_nothing_stored(&app).await;
}

/// Issue 29, defect 1 (bootstrap): the first token cannot be created anonymously over HTTP. It
/// needs `auth.bootstrap_secret` as the bearer token (when one is configured); after that, only
/// an admin token creates tokens, and the secret is worth nothing.
#[tokio::test]
async fn the_first_token_needs_the_cli_or_the_bootstrap_secret() {
    let app = app(false).await;
    let body = json!({"name": "ops", "role": "admin"});
    let (status, e, _) = send(&app, post_json("/api/v1/tokens", &body)).await;
    assert_eq!(status, StatusCode::FORBIDDEN, "{e}");
    let (code, message, _) = error(&e);
    assert_eq!(code, "bootstrap_required");
    assert!(message.contains("demcal token create"), "{message}");
    assert!(!app.state.auth_enforced().await.unwrap());

    let dir = tempfile::tempdir().unwrap();
    let mut config = ServerConfig::defaults();
    config.server.database_url = dir.path().join("b.db").display().to_string();
    let secret = "s3cret-s3cret-s3cret-s3cret-s3cret";
    config.auth.bootstrap_secret = secret.into();
    let state = demcal::api::server::open_state(config, Registry::standard())
        .await
        .unwrap();
    let router = demcal::api::app(state.clone());
    let call = |auth: Option<String>| {
        let mut r =
            Request::post("/api/v1/tokens").header(header::CONTENT_TYPE, "application/json");
        if let Some(a) = auth {
            r = r.header(header::AUTHORIZATION, a);
        }
        let router = router.clone();
        let req = r.body(Body::from(body.to_string())).unwrap();
        async move {
            let resp = router.oneshot(req).await.unwrap();
            let status = resp.status();
            let bytes = axum::body::to_bytes(resp.into_body(), usize::MAX)
                .await
                .unwrap();
            (
                status,
                serde_json::from_slice::<Value>(&bytes).unwrap_or(Value::Null),
            )
        }
    };
    assert_eq!(call(None).await.0, StatusCode::FORBIDDEN);
    assert_eq!(
        call(Some(format!("Bearer {secret}x"))).await.0,
        StatusCode::FORBIDDEN
    );
    let (status, made) = call(Some(format!("Bearer {secret}"))).await;
    assert_eq!(status, StatusCode::CREATED, "{made}");
    assert!(state.auth_enforced().await.unwrap());
    // The secret made the first token only.
    assert_eq!(
        call(Some(format!("Bearer {secret}"))).await.0,
        StatusCode::UNAUTHORIZED
    );
    let admin = made["token"].as_str().unwrap();
    assert_eq!(
        call(Some(format!("Bearer {admin}"))).await.0,
        StatusCode::CREATED
    );
}

/// Issue 29, defect 5: `/health` names the database's state and this process's worker slots,
/// and answers 503 within a second when the database is gone.
#[tokio::test]
async fn health_names_the_database_state_and_answers_fast_when_it_is_gone() {
    let app = app(false).await;
    let (status, body, _) = send(&app, get("/health")).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert_eq!(body["database"]["state"], "ok");
    assert_eq!(body["database"]["backend"], "sqlite");
    assert_eq!(body["workers"], 1);

    let dir = tempfile::tempdir().unwrap();
    let mut config = ServerConfig::defaults();
    config.server.database_url = dir.path().join("h.db").display().to_string();
    config.queue.workers = 2;
    config.queue.local_workers = false;
    let state = demcal::api::server::open_state(config, Registry::standard())
        .await
        .unwrap();
    let router = demcal::api::app(state.clone());
    let resp = router.clone().oneshot(get("/health")).await.unwrap();
    let bytes = axum::body::to_bytes(resp.into_body(), usize::MAX)
        .await
        .unwrap();
    let body: Value = serde_json::from_slice(&bytes).unwrap();
    assert_eq!(
        body["workers"], 0,
        "--no-local-workers runs no simulations here: {body}"
    );

    state.store().close().await;
    let started = std::time::Instant::now();
    let resp = router.oneshot(get("/health")).await.unwrap();
    let took = started.elapsed();
    assert_eq!(resp.status(), StatusCode::SERVICE_UNAVAILABLE);
    let bytes = axum::body::to_bytes(resp.into_body(), usize::MAX)
        .await
        .unwrap();
    let body: Value = serde_json::from_slice(&bytes).unwrap();
    assert_eq!(body["status"], "unavailable");
    assert_eq!(body["database"]["state"], "unreachable", "{body}");
    assert!(took < std::time::Duration::from_secs(1), "{took:?}");
}

/// Issue 29, defect 2: back-pressure. Past `admission.max_queued_jobs` queued jobs a submission
/// is a 429, and a heavy one that finds no validation slot within `validation_wait_ms` a 503,
/// both with `Retry-After`; a light one needs no slot. Nothing is stored by either refusal.
#[tokio::test]
async fn back_pressure_answers_429_and_503_with_retry_after() {
    let dir = tempfile::tempdir().unwrap();
    let mut config = ServerConfig::defaults();
    config.server.database_url = dir.path().join("p.db").display().to_string();
    config.limits.max_particles = 50_000;
    config.admission.validation_slots = 1;
    config.admission.validation_wait_ms = 50;
    config.admission.max_queued_jobs = 2;
    config.admission.retry_after_s = 7;
    let state = demcal::api::server::open_state(config, Registry::standard())
        .await
        .unwrap();
    let router = demcal::api::app(state.clone());
    let call = |body: Value| {
        let router = router.clone();
        async move {
            let resp = router
                .oneshot(post_json("/api/v1/jobs", &body))
                .await
                .unwrap();
            let status = resp.status();
            let retry = resp.headers().get(header::RETRY_AFTER).cloned();
            let bytes = axum::body::to_bytes(resp.into_body(), usize::MAX)
                .await
                .unwrap();
            (
                status,
                retry,
                serde_json::from_slice::<Value>(&bytes).unwrap_or(Value::Null),
            )
        }
    };
    let mut heavy = tiny_scene();
    heavy["generators"][0]["count"] = json!(20_000);
    let heavy = json!({"kind": "scene", "spec": heavy});
    let light = json!({"kind": "scene", "spec": tiny_scene()});

    // Every validation slot taken (held here): a heavy submission waits 50 ms, then 503.
    let held = state.admission.validation_slot().await.unwrap();
    let (status, retry, body) = call(heavy.clone()).await;
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE, "{body}");
    assert_eq!(error(&body).0, "busy");
    assert_eq!(retry.as_ref().map(|v| v.as_bytes()), Some(&b"7"[..]));
    // A light one is checked at once, slot or not.
    let (status, _, body) = call(light.clone()).await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    drop(held);
    assert_eq!(state.store().job_total().await.unwrap(), 1);

    // The queue cap: a second job fills it, the third is a 429.
    assert_eq!(call(light.clone()).await.0, StatusCode::CREATED);
    let (status, retry, body) = call(light.clone()).await;
    assert_eq!(status, StatusCode::TOO_MANY_REQUESTS, "{body}");
    assert_eq!(error(&body).0, "queue_full");
    assert!(error(&body).1.contains("max_queued_jobs"), "{body}");
    assert_eq!(retry.as_ref().map(|v| v.as_bytes()), Some(&b"7"[..]));
    let (status, _, _) = call(heavy).await;
    assert_eq!(status, StatusCode::TOO_MANY_REQUESTS);
    assert_eq!(state.store().job_total().await.unwrap(), 2);
}
