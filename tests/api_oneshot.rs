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
