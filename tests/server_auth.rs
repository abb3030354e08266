//! Access control over HTTP: once tokens exist, `/api` needs a bearer token of a sufficient role
//! (no token / unknown token → 401 with `WWW-Authenticate: Bearer`; a read token on POST, a submit
//! token on token management → 403; the right role → 2xx; a revoked token → 401), `/health`
//! stays open and `/metrics` needs a read token (or `auth.metrics_need_token = false`); revoking
//! every token keeps the API closed across a restart; and a non-loopback bind without tokens is
//! refused unless explicitly allowed (library and the real `demcal serve` binary).

mod server_common;

use std::time::Duration;

use demcal::api::server::ServerError;
use demcal::store::{Role, Store, StoreOptions};
use serde_json::{Value, json};
use server_common::{TestServer, test_config, test_registry};

async fn call(
    s: &TestServer,
    method: reqwest::Method,
    path: &str,
    token: Option<&str>,
    body: Option<Value>,
) -> (u16, Value, Option<String>) {
    let mut req = s.client.request(method, s.url(path));
    if let Some(t) = token {
        req = req.bearer_auth(t);
    }
    if let Some(b) = body {
        req = req.json(&b);
    }
    let r = req.send().await.unwrap();
    let code = r.status().as_u16();
    let www = r
        .headers()
        .get("www-authenticate")
        .and_then(|v| v.to_str().ok())
        .map(str::to_string);
    (code, r.json().await.unwrap_or(Value::Null), www)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tokens_and_roles_gate_the_api() {
    let s = TestServer::start().await;
    let job = json!({"kind": "sleep", "spec": {"steps": 1, "value": 1}});
    // No token exists yet: the loopback server is open.
    let (code, _, _) = call(&s, reqwest::Method::GET, "/api/v1/jobs", None, None).await;
    assert_eq!(code, 200);

    // Tokens made by the CLI's code path (hashed in the database), one per role.
    let store = Store::open(&StoreOptions::new(s.db_path.display().to_string()))
        .await
        .unwrap();
    let (read, _) = store.create_token("reader", Role::Read).await.unwrap();
    let (submit, _) = store.create_token("lab", Role::Submit).await.unwrap();
    let (admin, _) = store.create_token("ops", Role::Admin).await.unwrap();
    assert!(read.starts_with("dmc_") && read.len() == 68);

    use reqwest::Method as M;
    let wrong = format!("dmc_{}", "0".repeat(64));
    // (method, path, bearer token, body, expected status)
    type Case<'a> = (M, &'a str, Option<&'a str>, Option<Value>, u16);
    let cases: Vec<Case> = vec![
        (M::GET, "/api/v1/jobs", None, None, 401),
        (M::GET, "/api/v1/jobs", Some(&wrong), None, 401),
        (M::GET, "/api/v1/jobs", Some("not-a-token"), None, 401),
        (M::POST, "/api/v1/jobs", None, Some(job.clone()), 401),
        (M::POST, "/api/v1/jobs", Some(&read), Some(job.clone()), 403),
        (
            M::POST,
            "/api/v1/campaigns",
            Some(&read),
            Some(json!({})),
            403,
        ),
        (M::DELETE, "/api/v1/jobs/x", Some(&read), None, 403),
        (M::GET, "/api/v1/tokens", Some(&submit), None, 403),
        (
            M::POST,
            "/api/v1/tokens",
            Some(&submit),
            Some(json!({"name": "x", "role": "admin"})),
            403,
        ),
        (M::GET, "/api/v1/jobs", Some(&read), None, 200),
        (M::GET, "/api/v1/campaigns", Some(&read), None, 200),
        (
            M::POST,
            "/api/v1/jobs",
            Some(&submit),
            Some(job.clone()),
            201,
        ),
        (
            M::POST,
            "/api/v1/jobs",
            Some(&admin),
            Some(job.clone()),
            201,
        ),
        (M::GET, "/api/v1/tokens", Some(&admin), None, 200),
        (
            M::POST,
            "/api/v1/tokens",
            Some(&admin),
            Some(json!({"name": "ci", "role": "read"})),
            201,
        ),
        (M::GET, "/health", None, None, 200),
        (M::GET, "/metrics", None, None, 401),
        (M::GET, "/metrics", Some(&wrong), None, 401),
        (M::GET, "/metrics", Some(&read), None, 200),
    ];
    for (method, path, token, body, want) in cases {
        let label = format!(
            "{method} {path} with {}",
            token.map_or("no token".to_string(), |t| t[..t.len().min(8)].to_string())
        );
        let (code, body, www) = call(&s, method, path, token, body).await;
        assert_eq!(code, want, "{label}: {body}");
        match code {
            401 => {
                assert_eq!(www.as_deref(), Some("Bearer"), "{label}");
                assert_eq!(body["error"]["code"], "unauthorized", "{label}");
            }
            403 => assert_eq!(body["error"]["code"], "forbidden", "{label}"),
            _ => {}
        }
    }
    // Exactly the two authorised submissions were written.
    assert_eq!(s.job_rows().await, 2);

    // A revoked token stops working at once.
    let (_, list, _) = call(&s, M::GET, "/api/v1/tokens", Some(&admin), None).await;
    let lab_id = list["items"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["name"] == "lab")
        .unwrap()["id"]
        .as_i64()
        .unwrap();
    let (code, _, _) = call(
        &s,
        M::DELETE,
        &format!("/api/v1/tokens/{lab_id}"),
        Some(&admin),
        None,
    )
    .await;
    assert_eq!(code, 204);
    let (code, _, _) = call(
        &s,
        M::POST,
        "/api/v1/jobs",
        Some(&submit),
        Some(job.clone()),
    )
    .await;
    assert_eq!(code, 401);
    // The token list never shows token values or hashes.
    assert!(!list.to_string().contains(&admin[4..20]));
    store.close().await;
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn auth_required_closes_the_api_before_any_token_exists() {
    let dir = tempfile::tempdir().unwrap();
    let mut config = test_config(&dir.path().join("a.db"));
    config.auth.required = true;
    let s = TestServer::start_with(config, test_registry()).await;
    let (code, _, _) = call(&s, reqwest::Method::GET, "/api/v1/jobs", None, None).await;
    assert_eq!(code, 401);
    let (code, _, _) = call(
        &s,
        reqwest::Method::POST,
        "/api/v1/tokens",
        None,
        Some(json!({"name": "x", "role": "admin"})),
    )
    .await;
    assert_eq!(
        code, 401,
        "no bootstrap through the API when auth is required"
    );
    let (code, _, _) = call(&s, reqwest::Method::GET, "/health", None, None).await;
    assert_eq!(code, 200);
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn non_loopback_bind_without_tokens_is_refused_unless_allowed() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("remote.db");
    let serve = |allow: bool| {
        let mut config = test_config(&db);
        config.auth.allow_unauthenticated_remote = allow;
        async move {
            let listener = tokio::net::TcpListener::bind("0.0.0.0:0").await.unwrap();
            let port = listener.local_addr().unwrap().port();
            let (tx, rx) = tokio::sync::oneshot::channel::<()>();
            let h = tokio::spawn(demcal::api::server::run_with(
                config,
                test_registry(),
                listener,
                async {
                    let _ = rx.await;
                },
            ));
            (port, tx, h)
        }
    };
    // Refused: the server returns an error before serving.
    let (_, _tx, h) = serve(false).await;
    let out = tokio::time::timeout(Duration::from_secs(20), h)
        .await
        .expect("refusal is immediate")
        .unwrap();
    assert!(
        matches!(out, Err(ServerError::InsecureBind { .. })),
        "{out:?}"
    );
    // Explicitly allowed: it serves.
    let (port, tx, h) = serve(true).await;
    let client = reqwest::Client::new();
    let mut ok = false;
    for _ in 0..200 {
        if let Ok(r) = client
            .get(format!("http://127.0.0.1:{port}/health"))
            .send()
            .await
        {
            ok = r.status().is_success();
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(ok, "allowed remote bind did not serve");
    let _ = tx.send(());
    h.await.unwrap().unwrap();
    // With a token in the database it serves without the override.
    let store = Store::open(&StoreOptions::new(db.display().to_string()))
        .await
        .unwrap();
    store.create_token("ops", Role::Admin).await.unwrap();
    store.close().await;
    let (port, tx, h) = serve(false).await;
    let mut code = 0;
    for _ in 0..200 {
        if let Ok(r) = client
            .get(format!("http://127.0.0.1:{port}/api/v1/jobs"))
            .send()
            .await
        {
            code = r.status().as_u16();
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert_eq!(
        code, 401,
        "remote server with tokens serves and demands them"
    );
    let _ = tx.send(());
    h.await.unwrap().unwrap();
}

#[test]
fn the_binary_refuses_a_remote_bind_without_tokens() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("bin.db");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_demcal"))
        .args([
            "serve",
            "--bind",
            "0.0.0.0:0",
            "--db",
            &db.display().to_string(),
        ])
        .env("RUST_LOG", "error")
        .output()
        .unwrap();
    assert!(
        !out.status.success(),
        "demcal serve on 0.0.0.0 without tokens must fail"
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("not a loopback address") && err.contains("demcal token create"),
        "{err}"
    );

    // `demcal token create` then makes the same bind acceptable (checked by the library test
    // above); here: the CLI prints a token once and stores only its hash.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_demcal"))
        .args([
            "token",
            "create",
            "--role",
            "submit",
            "--name",
            "ci",
            "--db",
            &db.display().to_string(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let token = String::from_utf8_lossy(&out.stdout).trim().to_string();
    assert!(token.starts_with("dmc_") && token.len() == 68, "{token}");
    for file in [db.clone(), db.with_extension("db-wal")] {
        let raw = std::fs::read(&file).unwrap_or_default();
        assert!(
            !raw.windows(token.len()).any(|w| w == token.as_bytes()),
            "the plain token is in {}",
            file.display()
        );
    }
}

/// Issue 29, defect 6: "once tokens exist it never turns back" held only within one process — a
/// restart after every token was revoked opened the API again. The state is the token table now:
/// closed after the restart too, and `/metrics` with it (unless configured open).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn revoking_every_token_keeps_the_api_closed_across_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("p.db");
    let s = TestServer::start_with(test_config(&db), test_registry()).await;
    let admin = s.create_token("ops", Role::Admin).await;
    let (_, list, _) = call(
        &s,
        reqwest::Method::GET,
        "/api/v1/tokens",
        Some(&admin),
        None,
    )
    .await;
    let id = list["items"][0]["id"].as_i64().unwrap();
    let path = format!("/api/v1/tokens/{id}");
    let (code, _, _) = call(&s, reqwest::Method::DELETE, &path, Some(&admin), None).await;
    assert_eq!(code, 204);
    let (code, _, _) = call(&s, reqwest::Method::GET, "/api/v1/jobs", None, None).await;
    assert_eq!(code, 401, "closed in this process");
    s.stop().await;

    let s = TestServer::start_with(test_config(&db), test_registry()).await;
    let (code, _, _) = call(&s, reqwest::Method::GET, "/api/v1/jobs", None, None).await;
    assert_eq!(code, 401, "closed after the restart");
    let job = json!({"kind": "sleep", "spec": {"steps": 1}});
    let (code, _, _) = call(&s, reqwest::Method::POST, "/api/v1/jobs", None, Some(job)).await;
    assert_eq!(code, 401);
    let (code, _, _) = call(&s, reqwest::Method::GET, "/metrics", None, None).await;
    assert_eq!(code, 401);
    s.stop().await;

    let mut open_metrics = test_config(&db);
    open_metrics.auth.metrics_need_token = false;
    let s = TestServer::start_with(open_metrics, test_registry()).await;
    let (code, _, _) = call(&s, reqwest::Method::GET, "/metrics", None, None).await;
    assert_eq!(code, 200, "auth.metrics_need_token = false");
    assert_eq!(s.job_rows().await, 0);
    s.stop().await;
}
