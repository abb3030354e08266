//! Campaigns through every stage over HTTP: on a synthetic experiment whose response surface is a
//! known quadratic (the fit must recover it), and on a real small scene.

mod server_common;

use std::time::Duration;

use serde_json::{Value, json};
use server_common::{TestServer, surface_truth, tiny_scene, wait_campaign};

fn surface_plan() -> Value {
    json!({
        "name": "surface-check",
        "template": {"experiment": "surface", "x": [0.0, 0.0, 0.0]},
        "factors": [{"name": "a", "path": "/x/0"}, {"name": "b", "path": "/x/1"}, {"name": "c", "path": "/x/2"}],
        "responses": [{"name": "y", "target": 45.0}],
        "steepest": {"start": [0.0, 0.1, 0.0], "step": [0.2, 0.05, 0.1], "points": 5},
        "box_behnken": {"centre_points": 5},
        "verification": {"replicates": 3},
        "sequential": {"enabled": false},
        "seed": 11
    })
}

fn coefficient(fit: &Value, key: &str, term: &str) -> f64 {
    match &fit[key] {
        Value::Object(m) => m[term].as_f64().unwrap(),
        Value::Array(a) => a.iter().find(|p| p[0] == term).unwrap()[1]
            .as_f64()
            .unwrap(),
        other => panic!("no {key} in {other}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn campaign_recovers_a_known_quadratic_through_every_stage() {
    let s = TestServer::start().await;
    let (code, c) = s.post("/api/v1/campaigns", &surface_plan()).await;
    assert_eq!(code, 201, "{c}");
    assert_eq!(c["stage"], "steepest");
    assert_eq!(c["runs_planned"], 5 + 17 + 3);
    let id = c["id"].as_str().unwrap().to_string();
    let c = wait_campaign(&s, &id, Duration::from_secs(60)).await;
    assert_eq!(c["status"], "succeeded", "{}", c["error"]);
    assert_eq!(c["stage"], "done");

    let runs = c["runs"].as_array().unwrap();
    let count = |stage: &str| runs.iter().filter(|r| r["stage"] == stage).count();
    assert_eq!(
        (
            count("steepest"),
            count("box_behnken"),
            count("verification")
        ),
        (5, 17, 3)
    );
    let mut seeds: Vec<u64> = runs.iter().map(|r| r["seed"].as_u64().unwrap()).collect();
    seeds.sort();
    seeds.dedup();
    assert_eq!(
        seeds.len(),
        25,
        "every run, centre points included, has its own seed"
    );
    for r in runs {
        let y = r["responses"]["y"].as_f64().unwrap();
        let x: Vec<f64> = r["actual"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert!(
            (y - surface_truth(&x)).abs() <= 1e-4 + 1e-12,
            "stored response {y} at {x:?}"
        );
    }

    // Path: y = 45 is crossed between points; the closest one is the design centre.
    let path_y: Vec<f64> = runs
        .iter()
        .filter(|r| r["stage"] == "steepest")
        .map(|r| r["responses"]["y"].as_f64().unwrap())
        .collect();
    let best = c["steepest"]["best_point"].as_u64().unwrap() as usize;
    let closest = path_y
        .iter()
        .enumerate()
        .min_by(|a, b| (a.1 - 45.0).abs().total_cmp(&(b.1 - 45.0).abs()))
        .unwrap()
        .0
        + 1;
    assert_eq!(best, closest);
    let centre: Vec<f64> = c["box_behnken"]["centre"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(
        centre,
        vec![
            0.2 * (best - 1) as f64,
            0.1 + 0.05 * (best - 1) as f64,
            0.1 * (best - 1) as f64
        ]
    );

    // The quadratic fit recovers the true polynomial in actual units.
    let fit = &c["fits"]["y"];
    assert!(fit["r2"].as_f64().unwrap() > 0.999_99, "{}", fit["r2"]);
    for (term, truth) in [
        ("intercept", 40.0),
        ("X1", 3.0),
        ("X2", 10.0),
        ("X3", 1.0),
        ("X1X3", 50.0),
        ("X2^2", -20.0),
        ("X1X2", 0.0),
        ("X1^2", 0.0),
    ] {
        let got = coefficient(fit, "actual_coefficients", term);
        assert!(
            (got - truth).abs() < 0.05,
            "{term}: fitted {got}, true {truth}"
        );
    }
    assert!(fit["anova_terms"].is_object() || fit["anova_terms"].is_array());
    assert!(
        fit["pure_error"]["df"] == 4,
        "5 centre points give 4 pure-error df: {}",
        fit["pure_error"]
    );

    // Optimum hits the target on the fit and on the truth; verification agrees.
    let opt = &c["optimum"];
    assert!(
        (opt["predictions"][0]["value"].as_f64().unwrap() - 45.0).abs() < 0.01,
        "{opt}"
    );
    let xo: Vec<f64> = opt["actual"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(
        (surface_truth(&xo) - 45.0).abs() < 0.02,
        "truth at optimum {}",
        surface_truth(&xo)
    );
    let ver = &c["verification"][0];
    assert_eq!(ver["n"], 3);
    assert!(
        ver["error_vs_target_percent"].as_f64().unwrap().abs() < 0.05,
        "{ver}"
    );
    assert_eq!(ver["within"], true, "{ver}");
    let ver_runs: Vec<&Value> = runs
        .iter()
        .filter(|r| r["stage"] == "verification")
        .collect();
    assert!(ver_runs.iter().all(|r| r["actual"] == opt["actual"]));

    // Parameter set with lineage: a second campaign of the same name is version 2, parent version 1.
    let (_, sets) = s.get("/api/v1/parameter-sets?name=surface-check").await;
    let sets = sets["items"].as_array().unwrap().clone();
    assert_eq!(sets.len(), 1);
    assert_eq!(sets[0]["version"], 1);
    assert_eq!(sets[0]["params"]["factors"][0]["value"], opt["actual"][0]);

    let (_, jobs) = s
        .get(&format!("/api/v1/jobs?campaign_id={id}&limit=100"))
        .await;
    assert_eq!(jobs["total"], 25);

    let html = s
        .client
        .get(s.url(&format!("/api/v1/campaigns/{id}/report")))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(html.starts_with("<!DOCTYPE html>"));
    assert!(
        html.matches("<svg").count() >= 3,
        "path, observed-vs-predicted and contour plots"
    );
    assert!(
        html.contains("Steepest path")
            && html.contains("Box–Behnken")
            && html.contains("Verification")
    );
    assert!(html.contains("lack of fit") && html.contains("pure error"));

    let mut again = surface_plan();
    again["seed"] = json!(12);
    let (_, c2) = s.post("/api/v1/campaigns", &again).await;
    let c2 = wait_campaign(&s, c2["id"].as_str().unwrap(), Duration::from_secs(60)).await;
    assert_eq!(c2["status"], "succeeded");
    let (_, sets) = s.get("/api/v1/parameter-sets?name=surface-check").await;
    let v2 = sets["items"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["version"] == 2)
        .unwrap()
        .clone();
    let (_, detail) = s.get(&format!("/api/v1/parameter-sets/{}", v2["id"])).await;
    assert_eq!(detail["lineage"].as_array().unwrap().len(), 2);
    assert_eq!(detail["parent_id"], sets["items"][0]["id"]);
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn campaign_on_a_real_scene_runs_every_stage_and_can_be_submitted_as_a_job() {
    let s = TestServer::start().await;
    let plan = json!({
        "name": "scene-drop",
        "template": tiny_scene(),
        "factors": [
            {"name": "restitution", "path": "/interactions/0/restitution"},
            {"name": "static_friction", "path": "/interactions/0/static_friction"},
            {"name": "rolling_friction", "path": "/interactions/0/rolling_friction"}
        ],
        "responses": [{"name": "kinetic_energy_j", "target": 1e-4}],
        "box_behnken": {"centre": [0.5, 0.5, 0.1], "half_range": [0.2, 0.2, 0.05], "centre_points": 3},
        "verification": {"replicates": 2},
        "sequential": {"enabled": false}
    });
    let (code, c) = s
        .post("/api/v1/jobs", &json!({"kind": "campaign", "spec": plan}))
        .await;
    assert_eq!(code, 201, "{c}");
    assert_eq!(c["stage"], "box_behnken");
    let c = wait_campaign(&s, c["id"].as_str().unwrap(), Duration::from_secs(120)).await;
    assert_eq!(c["status"], "succeeded", "{}", c["error"]);
    let runs = c["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 15 + 2);
    assert!(
        runs.iter()
            .all(|r| r["job_status"] == "succeeded"
                && r["responses"]["kinetic_energy_j"].is_number())
    );
    assert!(c["fits"]["kinetic_energy_j"]["r2"].is_number());
    assert_eq!(c["verification"][0]["n"], 2);
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn cancelling_a_campaign_stops_its_runs() {
    let s = TestServer::start().await;
    let mut plan = surface_plan();
    plan["template"] =
        json!({"experiment": "sleep", "steps": 2000, "step_ms": 2, "x": [0.0, 0.0, 0.0]});
    let (code, e) = s.post("/api/v1/campaigns", &plan).await;
    assert_eq!(code, 422, "sleep is not an experiment kind: {e}");
    let mut plan = surface_plan();
    plan["factors"][0]["path"] = json!("/x/7");
    let (code, e) = s.post("/api/v1/campaigns", &plan).await;
    assert_eq!(code, 422);
    assert_eq!(e["error"]["fields"][0]["field"], "factors[0].path");
    let rows_before = s.job_rows().await;
    assert_eq!(rows_before, 0);

    let mut slow = tiny_scene();
    slow["duration_s"] = json!(0.5);
    let plan = json!({
        "name": "to-cancel", "template": slow,
        "factors": [
            {"name": "restitution", "path": "/interactions/0/restitution"},
            {"name": "static_friction", "path": "/interactions/0/static_friction"},
            {"name": "rolling_friction", "path": "/interactions/0/rolling_friction"}
        ],
        "responses": [{"name": "kinetic_energy_j", "target": 1e-4}],
        "steepest": {"start": [0.2, 0.2, 0.05], "step": [0.02, 0.02, 0.005], "points": 30}
    });
    let (code, c) = s.post("/api/v1/campaigns", &plan).await;
    assert_eq!(code, 201, "{c}");
    let id = c["id"].as_str().unwrap();
    let (code, cancelled) = s.delete(&format!("/api/v1/campaigns/{id}")).await;
    assert_eq!(code, 200, "{cancelled}");
    let c = wait_campaign(&s, id, Duration::from_secs(30)).await;
    assert_eq!(c["status"], "cancelled");
    tokio::time::sleep(Duration::from_millis(300)).await;
    let (_, jobs) = s
        .get(&format!("/api/v1/jobs?campaign_id={id}&status=queued"))
        .await;
    assert_eq!(jobs["total"], 0);
    let (code, _) = s.delete(&format!("/api/v1/campaigns/{id}")).await;
    assert_eq!(code, 409);
    s.stop().await;
}
