//! Invalid submissions over HTTP: every one is answered 4xx with an error that names the
//! offending field (or, for bodies that are not JSON/TOML or are too large, says so), and none of
//! them writes a row (jobs, campaigns, parameter sets, measurements — read back from the SQLite file).

mod server_common;

use serde_json::{Value, json};
use server_common::{TestServer, tiny_scene};

/// A valid tiny repose spec (validated, never run here).
fn repose() -> Value {
    json!({"experiment": "repose", "seed": 1, "layer": "0-50", "method": "cylinder", "sample_mass_g": 50.0,
           "scaling_factor": 1.0, "soil": {"radius_m": 2.5e-3}, "cylinder": {"diameter_mm": 50.0}})
}

fn tensile() -> Value {
    json!({"experiment": "tensile", "seed": 1, "h": 4.0, "speedup": 200.0, "post_break_mm": 0.5})
}

fn plan() -> Value {
    let mut t = repose();
    t["soil"] = json!({"radius_m": 2.5e-3, "surface_energy_j_m2": 1.0, "restitution": 0.4, "rolling_friction": 0.1});
    json!({
        "name": "invalid-check", "template": t,
        "factors": [{"name": "x1", "path": "/soil/surface_energy_j_m2"}, {"name": "x2", "path": "/soil/restitution"},
                    {"name": "x3", "path": "/soil/rolling_friction"}],
        "responses": [{"name": "angle_deg", "target": 44.42}],
        "steepest": {"start": [0.0, 0.15, 0.15], "step": [0.6, 0.12, -0.02], "points": 6}
    })
}

fn with(mut v: Value, pointer: &str, x: Value) -> Value {
    *v.pointer_mut(pointer)
        .unwrap_or_else(|| panic!("{pointer}")) = x;
    v
}

fn without(mut v: Value, key: &str) -> Value {
    v.as_object_mut().unwrap().remove(key);
    v
}

enum Body {
    Json(Value),
    Raw(&'static str, String),
}

struct Case {
    what: &'static str,
    path: &'static str,
    body: Body,
    status: u16,
    /// A field the error must name (in `error.fields[].field`, as a prefix), or for 400/413 a
    /// word the message must contain.
    names: &'static str,
}

fn case(
    what: &'static str,
    path: &'static str,
    body: Value,
    status: u16,
    names: &'static str,
) -> Case {
    Case {
        what,
        path,
        body: Body::Json(body),
        status,
        names,
    }
}

fn cases() -> Vec<Case> {
    let job = |kind: &str, spec: Value| json!({"kind": kind, "spec": spec});
    let mut scene_big = tiny_scene();
    scene_big["generators"][0]["count"] = json!(6_000);
    vec![
        Case {
            what: "malformed JSON",
            path: "/api/v1/jobs",
            body: Body::Raw("application/json", "{\"kind\": \"scene\", ".into()),
            status: 400,
            names: "malformed",
        },
        Case {
            what: "empty body",
            path: "/api/v1/jobs",
            body: Body::Raw("application/json", String::new()),
            status: 400,
            names: "empty",
        },
        Case {
            what: "malformed TOML",
            path: "/api/v1/campaigns",
            body: Body::Raw("application/toml", "name = \n[[factors]".into()),
            status: 400,
            names: "TOML",
        },
        Case {
            what: "oversized body",
            path: "/api/v1/jobs",
            body: Body::Raw(
                "application/json",
                format!(
                    "{{\"kind\": \"scene\", \"spec\": {{\"pad\": \"{}\"}}}}",
                    "x".repeat(70 * 1024)
                ),
            ),
            status: 413,
            names: "larger than",
        },
        case(
            "body is an array",
            "/api/v1/jobs",
            json!([1, 2]),
            422,
            "body",
        ),
        case(
            "missing kind",
            "/api/v1/jobs",
            json!({"spec": tiny_scene()}),
            422,
            "kind",
        ),
        case(
            "missing spec",
            "/api/v1/jobs",
            json!({"kind": "scene"}),
            422,
            "spec",
        ),
        case(
            "kind of wrong type",
            "/api/v1/jobs",
            json!({"kind": 7, "spec": tiny_scene()}),
            422,
            "kind",
        ),
        case(
            "unknown kind",
            "/api/v1/jobs",
            job("bogus", tiny_scene()),
            422,
            "kind",
        ),
        case(
            "spec of wrong type",
            "/api/v1/jobs",
            json!({"kind": "scene", "spec": "scene.toml"}),
            422,
            "spec",
        ),
        case(
            "unknown top-level field",
            "/api/v1/jobs",
            json!({"kind": "scene", "spec": tiny_scene(), "colour": "red"}),
            422,
            "colour",
        ),
        case(
            "priority out of range",
            "/api/v1/jobs",
            json!({"kind": "scene", "spec": tiny_scene(), "priority": 1000}),
            422,
            "priority",
        ),
        case(
            "priority of wrong type",
            "/api/v1/jobs",
            json!({"kind": "scene", "spec": tiny_scene(), "priority": "high"}),
            422,
            "priority",
        ),
        case(
            "experiment disagrees with kind",
            "/api/v1/jobs",
            job("repose", with(repose(), "/experiment", json!("tensile"))),
            422,
            "spec.experiment",
        ),
        case(
            "scene particle count above the limit",
            "/api/v1/jobs",
            job("scene", scene_big),
            422,
            "spec.generators[0].count",
        ),
        case(
            "repose particles above the limit",
            "/api/v1/jobs",
            job(
                "repose",
                with(repose(), "/sample_mass_g", json!(50.0))
                    .as_object()
                    .cloned()
                    .map(|mut m| {
                        m.insert("particles".into(), json!(100_000));
                        Value::Object(m)
                    })
                    .unwrap(),
            ),
            422,
            "spec.particles",
        ),
        case(
            "repose sample mass implying too many particles",
            "/api/v1/jobs",
            job("repose", with(repose(), "/sample_mass_g", json!(5_000.0))),
            422,
            "spec.sample_mass_g",
        ),
        case(
            "tensile resolution implying too many particles",
            "/api/v1/jobs",
            job("tensile", with(tensile(), "/h", json!(1.0))),
            422,
            "spec.h",
        ),
        case(
            "replicates above the limit",
            "/api/v1/jobs",
            job(
                "repose",
                with(repose(), "/seed", json!(1))
                    .as_object()
                    .cloned()
                    .map(|mut m| {
                        m.insert("replicates".into(), json!(1000));
                        Value::Object(m)
                    })
                    .unwrap(),
            ),
            422,
            "spec.replicates",
        ),
        case(
            "negative seed",
            "/api/v1/jobs",
            job("repose", with(repose(), "/seed", json!(-3))),
            422,
            "spec.seed",
        ),
        case(
            "repose method unknown",
            "/api/v1/jobs",
            job("repose", with(repose(), "/method", json!("bucket"))),
            422,
            "spec.method",
        ),
        case(
            "repose soil field of wrong type",
            "/api/v1/jobs",
            job("repose", with(repose(), "/soil/radius_m", json!("big"))),
            422,
            "spec.soil",
        ),
        case(
            "repose unknown spec field",
            "/api/v1/jobs",
            job(
                "repose",
                with(repose(), "/layer", json!("0-50"))
                    .as_object()
                    .cloned()
                    .map(|mut m| {
                        m.insert("colour".into(), json!(1));
                        Value::Object(m)
                    })
                    .unwrap(),
            ),
            422,
            "spec.colour",
        ),
        case(
            "repose layer unknown",
            "/api/v1/jobs",
            job("repose", with(repose(), "/layer", json!("0-500"))),
            422,
            "spec.soil.layer",
        ),
        case(
            "scene restitution out of range",
            "/api/v1/jobs",
            job(
                "scene",
                with(tiny_scene(), "/interactions/0/restitution", json!(1.5)),
            ),
            422,
            "spec.interactions",
        ),
        case(
            "scene duration of wrong type",
            "/api/v1/jobs",
            job("scene", with(tiny_scene(), "/duration_s", json!("long"))),
            422,
            "spec.duration_s",
        ),
        case(
            "tensile speedup out of range",
            "/api/v1/jobs",
            job("tensile", with(tensile(), "/speedup", json!(0.5))),
            422,
            "spec.speedup",
        ),
        case(
            "tensile direction unknown",
            "/api/v1/jobs",
            job(
                "tensile",
                json!({"experiment": "tensile", "direction": "diagonal"}),
            ),
            422,
            "spec.direction",
        ),
        // Campaigns.
        case(
            "campaign: missing name",
            "/api/v1/campaigns",
            without(plan(), "name"),
            422,
            "name",
        ),
        case(
            "campaign: unknown field",
            "/api/v1/campaigns",
            with(plan(), "/name", json!("x"))
                .as_object()
                .cloned()
                .map(|mut m| {
                    m.insert("stages".into(), json!(3));
                    Value::Object(m)
                })
                .unwrap(),
            422,
            "stages",
        ),
        case(
            "campaign: two factors",
            "/api/v1/campaigns",
            with(
                with(
                    plan(),
                    "/factors",
                    json!([{"name": "a", "path": "/soil/restitution"}, {"name": "b", "path": "/soil/rolling_friction"}]),
                ),
                "/steepest/start",
                json!([0.2, 0.1]),
            ),
            422,
            "factors",
        ),
        case(
            "campaign: factor path missing from template",
            "/api/v1/campaigns",
            with(plan(), "/factors/1/path", json!("/soil/stickiness")),
            422,
            "factors[1].path",
        ),
        case(
            "campaign: steepest start of wrong length",
            "/api/v1/campaigns",
            with(plan(), "/steepest/start", json!([0.0, 0.15])),
            422,
            "steepest.start",
        ),
        case(
            "campaign: steepest points out of range",
            "/api/v1/campaigns",
            with(plan(), "/steepest/points", json!(1)),
            422,
            "steepest.points",
        ),
        case(
            "campaign: target of wrong type",
            "/api/v1/campaigns",
            with(plan(), "/responses/0/target", json!("44.42")),
            422,
            "responses[0].target",
        ),
        case(
            "campaign: no responses",
            "/api/v1/campaigns",
            with(plan(), "/responses", json!([])),
            422,
            "responses",
        ),
        case(
            "campaign: verification replicates 0",
            "/api/v1/campaigns",
            with(plan(), "/name", json!("v"))
                .as_object()
                .cloned()
                .map(|mut m| {
                    m.insert("verification".into(), json!({"replicates": 0}));
                    Value::Object(m)
                })
                .unwrap(),
            422,
            "verification.replicates",
        ),
        case(
            "campaign: path leaves the valid range",
            "/api/v1/campaigns",
            with(plan(), "/steepest/step/1", json!(0.3)),
            422,
            "template.soil",
        ),
        case(
            "campaign: template experiment not runnable",
            "/api/v1/campaigns",
            with(plan(), "/template/experiment", json!("sleep")),
            422,
            "template",
        ),
        case(
            "campaign: template too large",
            "/api/v1/campaigns",
            with(plan(), "/template/sample_mass_g", json!(5_000.0)),
            422,
            "template.sample_mass_g",
        ),
        case(
            "campaign as a job: bad spec",
            "/api/v1/jobs",
            json!({"kind": "campaign", "spec": with(plan(), "/factors/0/path", json!("/nope"))}),
            422,
            "spec.factors[0].path",
        ),
        // Records.
        case(
            "parameter set without params",
            "/api/v1/parameter-sets",
            json!({"name": "p"}),
            422,
            "params",
        ),
        case(
            "parameter set with unknown parent",
            "/api/v1/parameter-sets",
            json!({"name": "p", "params": {}, "parent_id": 999}),
            422,
            "parent_id",
        ),
        case(
            "measurement value not a number",
            "/api/v1/measurements",
            json!({"items": [{"experiment": "repose", "quantity": "angle_deg", "unit": "deg", "value": "high"}]}),
            422,
            "items[0].value",
        ),
        case(
            "measurement with negative sd",
            "/api/v1/measurements",
            json!({"items": [{"experiment": "repose", "quantity": "angle_deg", "unit": "deg", "value": 44.4, "sd": -1.0}]}),
            422,
            "items[0].sd",
        ),
    ]
}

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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invalid_payloads_are_rejected_naming_the_field_and_write_nothing() {
    let s = TestServer::start().await;
    let cases = cases();
    assert!(cases.len() >= 20);
    let mut failures = Vec::new();
    for c in &cases {
        let req = s.client.post(s.url(c.path));
        let req = match &c.body {
            Body::Json(v) => req.json(v),
            Body::Raw(ct, text) => req.header("content-type", *ct).body(text.clone()),
        };
        let resp = req.send().await.unwrap();
        let code = resp.status().as_u16();
        let body: Value = resp.json().await.unwrap_or(Value::Null);
        let fields: Vec<String> = body["error"]["fields"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|f| f["field"].as_str().map(str::to_string))
            .collect();
        let message = body["error"]["message"].as_str().unwrap_or("");
        let named = if c.status == 422 {
            fields.iter().any(|f| f.starts_with(c.names))
        } else {
            message.contains(c.names)
        };
        if code != c.status || !named || message.is_empty() {
            failures.push(format!(
                "{}: expected {} naming {:?}, got {code}: {body}",
                c.what, c.status, c.names
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases wrong:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
    assert_eq!(
        rows(&s).await,
        (0, 0, 0, 0),
        "an invalid submission wrote a row"
    );

    // Bad query parameters and headers: 400 naming them.
    for (path, field) in [
        ("/api/v1/jobs?status=done", "status"),
        ("/api/v1/jobs?limit=0", "limit"),
        ("/api/v1/jobs?offset=-1", "offset"),
        ("/api/v1/campaigns?limit=100000", "limit"),
    ] {
        let (code, e) = s.get(path).await;
        assert_eq!(code, 400, "{path}: {e}");
        assert_eq!(e["error"]["fields"][0]["field"], field, "{path}: {e}");
    }
    let r = s
        .client
        .post(s.url("/api/v1/jobs"))
        .header("Idempotency-Key", "k".repeat(300))
        .json(&json!({"kind": "scene", "spec": tiny_scene()}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 400);
    assert_eq!(
        r.json::<Value>().await.unwrap()["error"]["fields"][0]["field"],
        "Idempotency-Key"
    );
    assert_eq!(rows(&s).await, (0, 0, 0, 0));

    // The same bodies made valid are accepted (the checks reject the fault, not the shape).
    let (code, j) = s
        .post("/api/v1/jobs", &json!({"kind": "repose", "spec": repose()}))
        .await;
    assert_eq!(code, 201, "{j}");
    let (code, j) = s
        .delete(&format!("/api/v1/jobs/{}", j["id"].as_str().unwrap()))
        .await;
    assert!(code == 200 || code == 202, "{j}");
    assert_eq!(rows(&s).await.0, 1);
    s.stop().await;
}

/// The campaign files shipped in `configs/` are valid plans for this server (defaults), and encode
/// the paper: the soil path is Table 2's (read from its CSV), the Box–Behnken levels of the film
/// are Table 6's, the targets are the Korla measurements.
#[test]
fn shipped_campaign_configs_are_valid_plans_matching_the_paper() {
    let registry = demcal::jobs::Registry::standard();
    let limits = demcal::api::ServerConfig::defaults().limits;
    let read = |name: &str| -> Value {
        let text =
            std::fs::read_to_string(format!("{}/configs/{name}", env!("CARGO_MANIFEST_DIR")))
                .unwrap();
        serde_json::to_value(
            toml::from_str::<toml::Table>(&text).unwrap_or_else(|e| panic!("{name}: {e}")),
        )
        .unwrap()
    };
    let csv = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/paper/table2_steepest_ascent_soil_0_50.csv"
    ))
    .unwrap();
    let table2: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .skip(1)
                .take(3)
                .map(|x| x.parse().unwrap())
                .collect()
        })
        .collect();
    for (file, target) in [
        ("campaign_soil_0_50.toml", 44.42),
        ("campaign_soil_0_50_coarse.toml", 44.42),
        ("campaign_soil_50_100.toml", 45.84),
        ("campaign_soil_100_150.toml", 47.90),
        ("campaign_soil_150_200.toml", 49.72),
        ("campaign_demo.toml", 44.42),
    ] {
        let plan = demcal::jobs::campaign::check_plan(&read(file), &registry, &limits)
            .unwrap_or_else(|e| panic!("{file}: {e:?}"));
        assert_eq!(plan.kind(), "repose", "{file}");
        assert_eq!(plan.responses[0].name, "angle_deg");
        assert_eq!(plan.responses[0].target, target, "{file}");
        let path = plan.path().unwrap();
        for (i, p) in path.iter().enumerate() {
            for j in 0..3 {
                assert!(
                    (p[j] - table2[i][j]).abs() < 1e-9,
                    "{file}: path point {} factor {j}: {} vs Table 2 {}",
                    i + 1,
                    p[j],
                    table2[i][j]
                );
            }
        }
    }
    let korla =
        demcal::jobs::campaign::check_plan(&read("campaign_korla.toml"), &registry, &limits)
            .expect("korla plan");
    let targets: Vec<(String, f64)> = korla
        .targets
        .iter()
        .map(|t| (t.name.clone(), t.value))
        .collect();
    assert_eq!(
        targets,
        [
            ("0-50", 44.42),
            ("50-100", 45.84),
            ("100-150", 47.90),
            ("150-200", 49.72)
        ]
        .map(|(n, v)| (n.to_string(), v))
    );
    assert!(korla.sequential_enabled() && korla.verification.replicates >= 10);
    assert!(korla.run_count() <= limits.max_campaign_runs);
    let film = demcal::jobs::campaign::check_plan(&read("campaign_film.toml"), &registry, &limits)
        .expect("film plan");
    assert!(
        !film.sequential_enabled(),
        "two responses: the one-shot method"
    );
    assert_eq!(film.kind(), "tensile");
    let (c, h) = (
        film.box_behnken.centre.clone().unwrap(),
        film.box_behnken.half_range.clone().unwrap(),
    );
    let levels: Vec<(f64, f64)> = c.iter().zip(&h).map(|(c, h)| (c - h, c + h)).collect();
    for ((lo, hi), (want_lo, want_hi)) in
        levels
            .iter()
            .zip([(5e7, 9e7), (5e7, 9e7), (0.23e-3, 0.25e-3)])
    {
        assert!(
            (lo / want_lo - 1.0).abs() < 1e-9 && (hi / want_hi - 1.0).abs() < 1e-9,
            "film levels {levels:?}"
        );
    }
    assert_eq!(film.box_behnken.centre_points, 3);
    assert_eq!(
        film.responses
            .iter()
            .map(|r| (r.name.as_str(), r.target))
            .collect::<Vec<_>>(),
        [("peak_force_n", 1.877), ("tensile_distance_mm", 25.36)]
    );
    assert_eq!(film.run_count(), 15 + 3);
}
