//! Regression tests of issue 18 ("a server that no request can crash or fool"), one per defect,
//! each named after what it pins, against a real server over HTTP. Every rejection must also
//! leave the store unchanged, and the server must answer `/health` afterwards.

mod server_common;

use std::time::Duration;

use demcal::jobs::FnKind;
use demcal::lab::LabError;
use serde_json::{Value, json};
use server_common::{TestServer, test_config, test_registry, tiny_scene};

/// `(jobs, campaigns, parameter sets, measurements)` read back from the SQLite file.
async fn rows(s: &TestServer) -> (i64, i64, usize, usize) {
    let store = demcal::store::Store::open(&demcal::store::StoreOptions::new(
        s.db_path.display().to_string(),
    ))
    .await
    .unwrap();
    let jobs = store.job_total().await.unwrap();
    let (_, campaigns) = store.list_campaigns(1, 0).await.unwrap();
    let sets = store.list_parameter_sets(None).await.unwrap().len();
    let ms = store.list_measurements(None, None).await.unwrap().len();
    store.close().await;
    (jobs, campaigns, sets, ms)
}

async fn alive(s: &TestServer) {
    let (code, h) = s.get("/health").await;
    assert_eq!((code, h["status"].as_str()), (200, Some("ok")), "{h}");
}

/// The fields named by a 4xx answer, checking the one error shape on the way.
fn fields(code: u16, body: &Value) -> Vec<String> {
    assert!(
        body["error"]["code"].is_string() && body["error"]["message"].is_string(),
        "{code}: not the error shape: {body}"
    );
    body["error"]["fields"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|f| f["field"].as_str().map(str::to_string))
        .collect()
}

async fn post_raw(s: &TestServer, path: &str, ct: &str, body: String) -> (u16, Value) {
    let r = s
        .client
        .post(s.url(path))
        .header("content-type", ct)
        .body(body)
        .send()
        .await
        .unwrap();
    let code = r.status().as_u16();
    (code, r.json().await.unwrap_or(Value::Null))
}

fn scene_with_counts(counts: &[Value]) -> Value {
    let mut scene = tiny_scene();
    let g = scene["generators"][0].clone();
    scene["generators"] = Value::Array(
        counts
            .iter()
            .map(|c| {
                let mut g = g.clone();
                g["count"] = c.clone();
                g
            })
            .collect(),
    );
    scene
}

/// A scene campaign whose template is `scene` (factors on three interaction coefficients).
fn scene_plan(scene: Value) -> Value {
    json!({
        "name": "wrap-check", "template": scene,
        "factors": [{"name": "e", "path": "/interactions/0/restitution"},
                    {"name": "mu", "path": "/interactions/0/static_friction"},
                    {"name": "mur", "path": "/interactions/0/rolling_friction"}],
        "responses": [{"name": "particles", "target": 20.0}], "sequential": {"enabled": false},
        "box_behnken": {"centre": [0.4, 0.5, 0.1], "half_range": [0.1, 0.1, 0.05]}
    })
}

fn surface_plan() -> Value {
    json!({
        "name": "surface-check",
        "template": {"experiment": "surface", "x": [0.0, 0.0, 0.0]},
        "factors": [{"name": "a", "path": "/x/0"}, {"name": "b", "path": "/x/1"}, {"name": "c", "path": "/x/2"}],
        "responses": [{"name": "y", "target": 45.0}], "sequential": {"enabled": false},
        "box_behnken": {"centre": [0.0, 0.0, 0.0], "half_range": [0.2, 0.2, 0.2], "centre_points": 1},
        "verification": {"replicates": 1},
        "seed": 11
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn particle_budget_sum_cannot_wrap_around_and_abort_the_server() {
    let s = TestServer::start().await;
    // 2^40 + (2^64 − 2^40) wraps to 0 in a plain u64 sum: the SIGABRT body.
    let wrap = scene_with_counts(&[json!(1u64 << 40), json!(u64::MAX - (1u64 << 40) + 1)]);
    let (code, e) = s
        .post("/api/v1/jobs", &json!({"kind": "scene", "spec": wrap}))
        .await;
    assert_eq!(code, 422, "{e}");
    assert!(fields(code, &e)[0].starts_with("spec.generators["), "{e}");
    assert!(
        e["error"]["message"]
            .as_str()
            .unwrap()
            .contains("max_particles"),
        "{e}"
    );
    // One count of u64::MAX (a `capacity overflow` panic before).
    let (code, e) = s
        .post(
            "/api/v1/jobs",
            &json!({"kind": "scene", "spec": scene_with_counts(&[json!(u64::MAX)])}),
        )
        .await;
    assert_eq!(code, 422, "{e}");
    assert_eq!(fields(code, &e), ["spec.generators[0].count"]);
    // A float count of 1e30 saturates instead of wrapping.
    let (code, e) = s
        .post(
            "/api/v1/jobs",
            &json!({"kind": "scene", "spec": scene_with_counts(&[json!(1e30)])}),
        )
        .await;
    assert_eq!(code, 422, "{e}");
    // The same through a campaign template, on POST /campaigns and POST /jobs.
    let (code, e) = s.post("/api/v1/campaigns", &scene_plan(wrap.clone())).await;
    assert_eq!(code, 422, "{e}");
    assert!(
        fields(code, &e)[0].starts_with("template.generators["),
        "{e}"
    );
    let (code, e) = s
        .post(
            "/api/v1/jobs",
            &json!({"kind": "campaign", "spec": scene_plan(wrap)}),
        )
        .await;
    assert_eq!(code, 422, "{e}");
    assert!(
        fields(code, &e)[0].starts_with("spec.template.generators["),
        "{e}"
    );
    alive(&s).await;
    assert_eq!(rows(&s).await, (0, 0, 0, 0));
    // Made small, the same plan is accepted: the check rejects the size, not the shape.
    let (code, c) = s.post("/api/v1/campaigns", &scene_plan(tiny_scene())).await;
    assert_eq!(code, 201, "{c}");
    let (code, _) = s
        .delete(&format!("/api/v1/campaigns/{}", c["id"].as_str().unwrap()))
        .await;
    assert_eq!(code, 200);
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_kind_states_its_budget_mixture_and_simulated_time_included() {
    let s = TestServer::start().await;
    // A mixture layer of 1e5 g of soil was accepted (201): no case for mixture_repose.
    let mixture = json!({"kind": "mixture_repose", "spec": {
        "layers": [{"layer": "0-50", "soil_mass_g": 1e5, "pieces": {"small": 1, "medium": 0, "large": 0}}]}});
    let (code, e) = s.post("/api/v1/jobs", &mixture).await;
    assert_eq!(code, 422, "{e}");
    assert_eq!(fields(code, &e), ["spec.layers[0].soil_mass_g"]);
    // Film pieces count too: a piece count that wrapped a plain usize sum.
    let pieces = json!({"kind": "mixture_repose", "spec": {
        "layers": [{"layer": "0-50", "soil_mass_g": 10.0,
                    "pieces": {"small": u64::MAX, "medium": 1, "large": 0}}]}});
    let (code, e) = s.post("/api/v1/jobs", &pieces).await;
    assert_eq!(code, 422, "{e}");
    // Simulated time: a scene running 1e6 s, a tensile pull of 1e4 mm at 1 mm/s, a repose rest
    // phase past the limit (test config: default max_simulated_s = 600).
    let mut long = tiny_scene();
    long["duration_s"] = json!(1e6);
    let (code, e) = s
        .post("/api/v1/jobs", &json!({"kind": "scene", "spec": long}))
        .await;
    assert_eq!(code, 422, "{e}");
    assert_eq!(fields(code, &e), ["spec.duration_s"]);
    assert!(
        e["error"]["message"]
            .as_str()
            .unwrap()
            .contains("max_simulated_s")
    );
    let pull = json!({"kind": "tensile", "spec": {"h": 4.0, "speed_mm_s": 1.0, "speedup": 1.0,
                      "max_displacement_mm": 1e4}});
    let (code, e) = s.post("/api/v1/jobs", &pull).await;
    assert_eq!(code, 422, "{e}");
    assert_eq!(fields(code, &e), ["spec.max_displacement_mm"]);
    // A fixed time step: steps = duration / dt over max_steps (1e8).
    let mut fine = tiny_scene();
    fine.as_object_mut().unwrap().remove("time_step_fraction");
    fine["time_step_s"] = json!(1e-12);
    let (code, e) = s
        .post("/api/v1/jobs", &json!({"kind": "scene", "spec": fine}))
        .await;
    assert_eq!(code, 422, "{e}");
    assert_eq!(fields(code, &e), ["spec.time_step_s"]);
    assert_eq!(rows(&s).await, (0, 0, 0, 0));
    s.stop().await;
}

#[test]
fn budgets_are_the_experiments_own_numbers() {
    // Repose: the particle count the parse derives from the sample mass, times replicates.
    let spec = json!({"experiment": "repose", "method": "cylinder", "sample_mass_g": 50.0, "scaling_factor": 1.0,
        "soil": {"radius_m": 2.5e-3}, "cylinder": {"diameter_mm": 50.0}, "replicates": 3});
    let cfg = demcal::lab::repose::ReposeConfig::from_spec(&spec).unwrap();
    let b = demcal::lab::spec_budget(&spec).unwrap();
    assert_eq!(b.particles, 3 * cfg.particles as u64);
    assert_eq!(b.particles_field, "sample_mass_g");
    assert!(
        b.simulated_s > cfg.rest.max_time_s && b.simulated_s < cfg.rest.max_time_s + 30.0,
        "{b:?}"
    );
    // Tensile: the lattice of the strip; 100 mm of travel at 5 mm/s × 200 = 0.1 s.
    let t = demcal::lab::spec_budget(&json!({"experiment": "tensile", "h": 4.0})).unwrap();
    let c = demcal::lab::tensile::parse_spec(&json!({"experiment": "tensile", "h": 4.0})).unwrap();
    let n: u64 = c.sheet_spec(0).counts().iter().map(|&k| k as u64).product();
    assert_eq!(t.particles, n);
    assert!((t.simulated_s - 0.1).abs() < 1e-12, "{t:?}");
    // Mixture: soil grains of every layer plus the film spheres (8 per small piece at 2.5 mm).
    let m = json!({"experiment": "mixture_repose",
        "layers": [{"layer": "0-50", "soil_mass_g": 20.0, "pieces": {"small": 2, "medium": 0, "large": 0}}]});
    let mc = demcal::lab::mixture::MixtureConfig::from_spec(&m).unwrap();
    let mb = demcal::lab::spec_budget(&m).unwrap();
    assert_eq!(mb.particles, mc.layers[0].soil_particles as u64 + 2 * 8);
    // Scene: explicit particles plus generator counts, duration as stated.
    let sb = demcal::lab::spec_budget(&scene_with_counts(&[json!(20), json!(30)])).unwrap();
    assert_eq!((sb.particles, sb.simulated_s), (50, 0.1));
    assert_eq!(sb.particles_field, "generators[1].count");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn toml_nan_and_inf_are_rejected_naming_the_field() {
    let s = TestServer::start().await;
    for (line, field) in [
        ("sample_mass_g = nan", "spec.sample_mass_g"),
        ("scaling_factor = +inf", "spec.scaling_factor"),
        ("sample_mass_g = -inf", "spec.sample_mass_g"),
    ] {
        let body = format!(
            "kind = \"repose\"\n[spec]\nmethod = \"cylinder\"\n{line}\n[spec.cylinder]\ndiameter_mm = 50.0\n"
        );
        let (code, e) = post_raw(&s, "/api/v1/jobs", "application/toml", body).await;
        assert_eq!(code, 422, "{line}: {e}");
        assert_eq!(fields(code, &e), [field], "{line}");
    }
    // Nested and in arrays, in a campaign file.
    let plan = "name = \"p\"\n[template]\nexperiment = \"surface\"\nx = [0.0, nan, 0.0]\n";
    let (code, e) = post_raw(&s, "/api/v1/campaigns", "application/toml", plan.into()).await;
    assert_eq!(code, 422, "{e}");
    assert_eq!(fields(code, &e), ["template.x[1]"]);
    assert_eq!(rows(&s).await, (0, 0, 0, 0));
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mistyped_measurement_and_parameter_set_fields_are_rejected_not_dropped() {
    let s = TestServer::start().await;
    let item =
        json!({"experiment": "repose", "quantity": "angle_deg", "unit": "deg", "value": 44.4});
    for (key, bad, field) in [
        ("sd", json!("wide"), "items[0].sd"),
        ("n", json!(2.5), "items[0].n"),
        ("source", json!(42), "items[0].source"),
        ("condition", json!([1]), "items[0].condition"),
    ] {
        let mut m = item.clone();
        m[key] = bad;
        let (code, e) = s
            .post("/api/v1/measurements", &json!({"items": [item.clone(), m]}))
            .await;
        assert_eq!(code, 422, "{key}: {e}");
        assert_eq!(fields(code, &e), [field.replace("[0]", "[1]")], "{key}");
    }
    for (key, bad) in [
        ("source", json!(42)),
        ("note", json!(["x"])),
        ("parent_id", json!("one")),
        ("params", json!("none")),
    ] {
        let mut p = json!({"name": "korla", "params": {"e": 0.4}});
        p[key] = bad;
        let (code, e) = s.post("/api/v1/parameter-sets", &p).await;
        assert_eq!(code, 422, "{key}: {e}");
        assert_eq!(fields(code, &e), [key], "{key}");
    }
    let (code, e) = s
        .post("/api/v1/tokens", &json!({"name": 7, "role": "read"}))
        .await;
    assert_eq!((code, fields(code, &e)), (422, vec!["name".to_string()]));
    assert_eq!(rows(&s).await, (0, 0, 0, 0));
    // Well-typed, the same bodies are stored with their values.
    let mut m = item.clone();
    m["sd"] = json!(1.5);
    m["n"] = json!(4);
    m["source"] = json!("lab book 3");
    let (code, _) = s.post("/api/v1/measurements", &json!({"items": [m]})).await;
    assert_eq!(code, 201);
    let (_, list) = s.get("/api/v1/measurements").await;
    let stored = &list["items"][0];
    assert_eq!(
        (stored["sd"].as_f64(), stored["n"].as_i64()),
        (Some(1.5), Some(4)),
        "{list}"
    );
    assert_eq!(stored["source"], "lab book 3");
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_rejection_uses_the_error_shape_with_its_field() {
    let s = TestServer::start().await;
    for (path, code_want, field) in [
        ("/api/v1/jobs?limit=abc", 400, "limit"),
        ("/api/v1/jobs?limit=1e9", 400, "limit"),
        ("/api/v1/jobs?limit=1.5", 400, "limit"),
        ("/api/v1/jobs?offset=abc", 400, "offset"),
        ("/api/v1/campaigns?limit=abc", 400, "limit"),
        ("/api/v1/jobs?limit=1&limit=2", 400, "limit"),
        ("/api/v1/parameter-sets/abc", 400, "id"),
        ("/api/v1/jobs/%FF%FE", 400, "id"),
        ("/api/v1/campaigns/%C3%28", 400, "id"),
    ] {
        let r = s.client.get(s.url(path)).send().await.unwrap();
        let code = r.status().as_u16();
        let ct = r.headers()["content-type"].to_str().unwrap().to_string();
        let body: Value = r.json().await.unwrap_or(Value::Null);
        assert_eq!(code, code_want, "{path}: {body}");
        assert!(ct.starts_with("application/json"), "{path}: {ct}");
        assert_eq!(fields(code, &body), [field], "{path}");
    }
    // A wrong method: 405 in the error shape, with the Allow header.
    for (method, path, allow) in [
        (reqwest::Method::PUT, "/api/v1/jobs", "POST, GET"),
        (reqwest::Method::DELETE, "/health", "GET"),
        (reqwest::Method::POST, "/api/v1/jobs/x/result", "GET"),
    ] {
        let r = s
            .client
            .request(method.clone(), s.url(path))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status().as_u16(), 405, "{method} {path}");
        assert_eq!(r.headers()["allow"], allow, "{method} {path}");
        let body: Value = r.json().await.unwrap();
        assert_eq!(body["error"]["code"], "method_not_allowed", "{body}");
    }
    // An unknown route stays a JSON 404.
    let (code, body) = s.get("/api/v1/nothing").await;
    assert_eq!(
        (code, body["error"]["code"].as_str()),
        (404, Some("not_found"))
    );
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn campaign_plan_type_errors_name_the_field_not_body() {
    let s = TestServer::start().await;
    let mut p = surface_plan();
    p["verification"]["replicates"] = json!(-1);
    let (code, e) = s.post("/api/v1/campaigns", &p).await;
    assert_eq!(
        (code, fields(code, &e)),
        (422, vec!["verification.replicates".to_string()]),
        "{e}"
    );
    let mut p = surface_plan();
    p["seed"] = json!(-1);
    let (code, e) = s.post("/api/v1/campaigns", &p).await;
    assert_eq!(
        (code, fields(code, &e)),
        (422, vec!["seed".to_string()]),
        "{e}"
    );
    assert!(
        e["error"]["message"]
            .as_str()
            .unwrap()
            .contains("non-negative integer"),
        "{e}"
    );
    let (code, e) = s
        .post("/api/v1/jobs", &json!({"kind": "campaign", "spec": p}))
        .await;
    assert_eq!(
        (code, fields(code, &e)),
        (422, vec!["spec.seed".to_string()]),
        "{e}"
    );
    let mut p = surface_plan();
    p["factors"][1]["path"] = json!(7);
    let (code, e) = s.post("/api/v1/campaigns", &p).await;
    assert_eq!(
        (code, fields(code, &e)),
        (422, vec!["factors[1].path".to_string()]),
        "{e}"
    );
    let mut p = surface_plan();
    p["factors"][2]["weight"] = json!(1);
    let (code, e) = s.post("/api/v1/campaigns", &p).await;
    assert_eq!(
        (code, fields(code, &e)),
        (422, vec!["factors[2].weight".to_string()]),
        "{e}"
    );
    assert_eq!(rows(&s).await, (0, 0, 0, 0));
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn factors_on_one_path_or_on_the_seed_are_rejected() {
    let s = TestServer::start().await;
    let mut p = surface_plan();
    p["factors"][2]["path"] = json!("/x/0");
    let (code, e) = s.post("/api/v1/campaigns", &p).await;
    assert_eq!(
        (code, fields(code, &e)),
        (422, vec!["factors[2].path".to_string()]),
        "{e}"
    );
    let mut p = surface_plan();
    p["template"]["seed"] = json!(3);
    p["factors"][0]["path"] = json!("/seed");
    let (code, e) = s.post("/api/v1/campaigns", &p).await;
    assert_eq!(
        (code, fields(code, &e)),
        (422, vec!["factors[0].path".to_string()]),
        "{e}"
    );
    assert_eq!(rows(&s).await, (0, 0, 0, 0));
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn one_idempotency_key_creates_one_resource_across_jobs_and_campaigns() {
    let s = TestServer::start().await;
    let job = json!({"kind": "sleep", "spec": {"steps": 1}});
    let campaign = json!({"kind": "campaign", "spec": surface_plan()});
    let send = |path: &'static str, key: String, body: Value| {
        let req = s
            .client
            .post(s.url(path))
            .header("Idempotency-Key", key)
            .json(&body);
        async move { req.send().await.unwrap().status().as_u16() }
    };
    // Sequential, both orders, both campaign routes.
    assert_eq!(send("/api/v1/jobs", "k1".into(), job.clone()).await, 201);
    assert_eq!(
        send("/api/v1/jobs", "k1".into(), campaign.clone()).await,
        409
    );
    assert_eq!(
        send("/api/v1/campaigns", "k1".into(), surface_plan()).await,
        409
    );
    assert_eq!(send("/api/v1/jobs", "k1".into(), job.clone()).await, 200);
    assert_eq!(
        send("/api/v1/campaigns", "k2".into(), surface_plan()).await,
        201
    );
    assert_eq!(send("/api/v1/jobs", "k2".into(), job.clone()).await, 409);
    // The same plan through the other route is the same request.
    assert_eq!(
        send("/api/v1/jobs", "k2".into(), campaign.clone()).await,
        200
    );
    // Concurrent: each key sent as a job and as a campaign at once — one 201, one 409.
    let mut handles = Vec::new();
    for i in 0..10 {
        let key = format!("race-{i}");
        handles.push(tokio::spawn(send("/api/v1/jobs", key.clone(), job.clone())));
        handles.push(tokio::spawn(send("/api/v1/jobs", key, campaign.clone())));
    }
    let mut codes = Vec::new();
    for h in handles {
        codes.push(h.await.unwrap());
    }
    for pair in codes.chunks(2) {
        let mut p = pair.to_vec();
        p.sort();
        assert_eq!(p, [201, 409], "{codes:?}");
    }
    let (jobs_created, campaigns_created) =
        codes.chunks(2).fold(
            (1, 1),
            |(j, c), p| if p[0] == 201 { (j + 1, c) } else { (j, c + 1) },
        );
    let (_, campaigns) = s.get("/api/v1/campaigns?limit=100").await;
    assert_eq!(campaigns["total"], campaigns_created, "{campaigns}");
    let (_, standalone) = s.get("/api/v1/jobs?kind=sleep&limit=100").await;
    assert_eq!(standalone["total"], jobs_created, "{standalone}");
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn migration_gives_existing_keys_to_their_first_resource() {
    use sqlx::Row;
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("old.db");
    // A schema-1 database (only 0001 applied) where one key made a job and, later, a campaign.
    {
        let opts = sqlx::sqlite::SqliteConnectOptions::new()
            .filename(&db)
            .create_if_missing(true);
        let pool = sqlx::SqlitePool::connect_with(opts).await.unwrap();
        let mut m = sqlx::migrate::Migrator::new(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/migrations"
        )))
        .await
        .unwrap();
        m.migrations = m
            .migrations
            .iter()
            .filter(|x| x.version == 1)
            .cloned()
            .collect::<Vec<_>>()
            .into();
        m.run(&pool).await.unwrap();
        sqlx::query("INSERT INTO jobs (id, kind, spec, input_hash, status, idempotency_key, request_hash, created_at, updated_at) VALUES ('j1', 'sleep', '{}', 'h', 'queued', 'dup', 'rj', 1, 1)")
            .execute(&pool).await.unwrap();
        sqlx::query("INSERT INTO campaigns (id, name, kind, status, stage, plan, idempotency_key, request_hash, created_at, updated_at) VALUES ('c1', 'n', 'surface', 'running', 'steepest', '{}', 'dup', 'rc', 2, 2)")
            .execute(&pool).await.unwrap();
        sqlx::query("INSERT INTO campaigns (id, name, kind, status, stage, plan, idempotency_key, request_hash, created_at, updated_at) VALUES ('c2', 'n', 'surface', 'running', 'steepest', '{}', 'solo', 'rs', 3, 3)")
            .execute(&pool).await.unwrap();
        pool.close().await;
    }
    let store =
        demcal::store::Store::open(&demcal::store::StoreOptions::new(db.display().to_string()))
            .await
            .unwrap();
    store.close().await;
    let pool = sqlx::SqlitePool::connect(&format!("sqlite://{}", db.display()))
        .await
        .unwrap();
    let keys: Vec<(String, String, String)> =
        sqlx::query("SELECT key, resource, resource_id FROM idempotency_keys ORDER BY key")
            .fetch_all(&pool)
            .await
            .unwrap()
            .iter()
            .map(|r| (r.get(0), r.get(1), r.get(2)))
            .collect();
    assert_eq!(
        keys,
        [
            ("dup".to_string(), "job".to_string(), "j1".to_string()),
            ("solo".to_string(), "campaign".to_string(), "c2".to_string())
        ]
    );
    // The rows themselves are unchanged.
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM campaigns")
        .fetch_one(&pool)
        .await
        .unwrap();
    assert_eq!(n, 2);
    pool.close().await;
}

/// A kind that exists only in this test: its validation panics inside the request handler.
fn panicking_validation_kind() -> FnKind {
    FnKind::new(
        "panic_in_handler",
        |_spec: &Value| -> Result<(), LabError> { panic!("deliberate panic in validation") },
        |_spec: &Value, _ctx: &demcal::lab::RunContext| Ok(json!({})),
        |_| None,
    )
}

/// A kind whose budget function panics (the budget runs before validation).
fn panicking_budget_kind() -> FnKind {
    FnKind::new(
        "panic_in_budget",
        |_spec: &Value| Ok(()),
        |_spec: &Value, _ctx: &demcal::lab::RunContext| Ok(json!({})),
        |_| None,
    )
    .with_budget(|_| panic!("deliberate panic in budget"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn handler_panic_is_a_500_in_the_error_shape_and_the_server_keeps_serving() {
    let dir = tempfile::tempdir().unwrap();
    let registry = test_registry()
        .with(panicking_validation_kind())
        .with(panicking_budget_kind());
    let s = TestServer::start_with(test_config(&dir.path().join("p.db")), registry).await;
    for kind in ["panic_in_handler", "panic_in_budget"] {
        let (code, e) = s
            .post("/api/v1/jobs", &json!({"kind": kind, "spec": {}}))
            .await;
        assert_eq!(code, 500, "{kind}: {e}");
        assert_eq!(e["error"]["code"], "internal", "{e}");
        assert!(
            !e["error"]["message"]
                .as_str()
                .unwrap()
                .contains("deliberate"),
            "the panic message leaked: {e}"
        );
        alive(&s).await;
    }
    // A worker panic fails only its job, with the reason, and the pool keeps running jobs.
    let (_, job) = s
        .post(
            "/api/v1/jobs",
            &json!({"kind": "sleep", "spec": {"steps": 4, "panic": true}}),
        )
        .await;
    let done = s
        .wait_job(job["id"].as_str().unwrap(), Duration::from_secs(30))
        .await;
    assert_eq!(done["status"], "failed");
    assert!(
        done["error"].as_str().unwrap().contains("deliberate panic"),
        "{done}"
    );
    let (_, ok) = s
        .post(
            "/api/v1/jobs",
            &json!({"kind": "sleep", "spec": {"steps": 1}}),
        )
        .await;
    let ok = s
        .wait_job(ok["id"].as_str().unwrap(), Duration::from_secs(30))
        .await;
    assert_eq!(ok["status"], "succeeded");
    assert_eq!(s.job_rows().await, 2);
    s.stop().await;
}
