//! Calibration campaigns on the real engine through a real server with the default settings
//! (docs/perf/campaign.md). One small sequential campaign runs in CI; the Korla calibrations and
//! the demo-on-ten-seeds study are `#[ignore]`d benchmarks:
//!
//! ```text
//! cargo test --release --test campaign_calibration -- --ignored korla_four_layers --nocapture    # ~1 h on 2 cores
//! cargo test --release --test campaign_calibration -- --ignored layer_0_50 --nocapture
//! cargo test --release --test campaign_calibration -- --ignored demo_on_ten_seeds --nocapture
//! ```

mod server_common;

use std::time::{Duration, Instant};

use demcal::api::ServerConfig;
use serde_json::{Value, json};
use server_common::{TestServer, test_registry};

fn plan_file(path: &str) -> Value {
    let text = std::fs::read_to_string(path).expect("plan file");
    let v: toml::Value = toml::from_str(&text).expect("plan TOML");
    serde_json::to_value(v).expect("plan JSON")
}

/// A server with the shipped defaults (workers = one per core, limits as configs/default.toml),
/// on a temporary SQLite file.
async fn default_server() -> (TestServer, tempfile::TempDir) {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut c = ServerConfig::defaults();
    c.server.database_url = dir.path().join("demcal.db").display().to_string();
    (TestServer::start_with(c, test_registry()).await, dir)
}

async fn get_text(s: &TestServer, path: &str) -> (u16, String) {
    let r = s.client.get(s.url(path)).send().await.expect("get");
    (r.status().as_u16(), r.text().await.unwrap_or_default())
}

/// Poll a campaign to its end, printing each change of stage and run count.
async fn follow(s: &TestServer, id: &str, timeout: Duration) -> Value {
    let start = Instant::now();
    let mut last = String::new();
    loop {
        let (code, c) = s.get(&format!("/api/v1/campaigns/{id}")).await;
        assert_eq!(code, 200, "{c}");
        let line = format!(
            "{} {} runs {}/{}",
            c["status"], c["stage"], c["progress"]["runs_succeeded"], c["progress"]["runs_total"]
        );
        if line != last {
            eprintln!("[{:7.1} s] {line}", start.elapsed().as_secs_f64());
            last = line;
        }
        if c["status"] != "running" {
            return c;
        }
        assert!(
            start.elapsed() < timeout,
            "campaign {id} still running after {timeout:?}"
        );
        tokio::time::sleep(Duration::from_secs(2)).await;
    }
}

/// Print and check each target: verified, mean within ±1.0° of the measured angle, the measured
/// angle inside the mean's 95 % CI.
fn report_targets(c: &Value) -> usize {
    let mut verified = 0;
    eprintln!("target | measured | factors | mean | 95 % CI | n | ended by | runs");
    for s in c["sequential"].as_array().into_iter().flatten() {
        let o = &s["outcome"];
        let v = &o["verification"];
        eprintln!(
            "{} | {} | {} | {} | {} | {} | {} | {}",
            s["name"],
            s["search"]["target"],
            o["actual"],
            v["mean"],
            v["ci"],
            v["n"],
            o["ended_by"],
            o["runs_used"]
        );
        if o["ended_by"] == "verified" {
            verified += 1;
        }
    }
    verified
}

fn runs_by_stage(c: &Value) -> Value {
    let runs = c["runs"].as_array().cloned().unwrap_or_default();
    let n = |st: &str| runs.iter().filter(|r| r["stage"] == st).count();
    json!({"steepest": n("steepest"), "box_behnken": n("box_behnken"), "sequential_and_verification": n("verification"),
           "no_heap": c["no_heap_runs"].as_array().map_or(0, Vec::len)})
}

/// A small real sequential campaign (the 290-grain tiny heap, ~1 s a run): a Box–Behnken design
/// around γ = 0.2 J/m², then probes along the factor with the largest effect and a verification on
/// 6 fresh seeds. The target 33° lies inside the design's range (measured: 29–38° over the box).
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_small_real_campaign_runs_the_sequential_stage_to_a_verdict() {
    let s = TestServer::start().await;
    let mut template = plan_file("configs/repose_tiny.toml");
    template["soil"]["restitution"] = json!(0.35);
    template["soil"]["rolling_friction"] = json!(0.1);
    let plan = json!({
        "name": "tiny-sequential",
        "template": template,
        "factors": [
            {"name": "surface_energy_j_m2", "path": "/soil/surface_energy_j_m2"},
            {"name": "restitution", "path": "/soil/restitution"},
            {"name": "rolling_friction", "path": "/soil/rolling_friction"}
        ],
        "responses": [{"name": "angle_deg", "target": 33.0, "tolerance": 2.0}],
        "box_behnken": {"centre": [0.2, 0.35, 0.1], "half_range": [0.15, 0.1, 0.05], "centre_points": 3},
        "sequential": {"replicates": 3, "max_runs": 15},
        "verification": {"replicates": 6},
        "seed": 5
    });
    let (code, c) = s.post("/api/v1/campaigns", &plan).await;
    assert_eq!(code, 201, "{c}");
    assert_eq!(c["runs_planned"], 15 + 15);
    let id = c["id"].as_str().unwrap().to_string();
    let c = follow(&s, &id, Duration::from_secs(600)).await;
    assert_eq!(c["status"], "succeeded", "{}", c["error"]);
    let seq = &c["sequential"][0];
    eprintln!("{}", serde_json::to_string_pretty(&seq["rounds"]).unwrap());
    let o = &seq["outcome"];
    assert!(
        ["verified", "budget", "unreachable"].contains(&o["ended_by"].as_str().unwrap()),
        "{o}"
    );
    let runs = c["runs"].as_array().unwrap();
    let sequential = runs.iter().filter(|r| r["stage"] == "verification").count();
    assert!((3..=15).contains(&sequential), "{sequential}");
    assert_eq!(o["runs_used"].as_u64().unwrap() as usize, sequential);
    // Every sequential run lies on the searched line: only the searched factor moves.
    let j = seq["factor_index"].as_u64().unwrap() as usize;
    let line = &seq["start"];
    for r in runs.iter().filter(|r| r["stage"] == "verification") {
        for (k, x) in r["actual"].as_array().unwrap().iter().enumerate() {
            if k != j {
                assert_eq!(x, &line[k]);
            }
        }
    }
    // The proposal's seed sd comes from the replicates.
    assert!(seq["proposal"]["seed_sd_dof"].as_u64().unwrap() >= 2);
    if o["ended_by"] == "verified" {
        let v = &o["verification"];
        assert!(v["n"] == 6 && v["within_tolerance"] == true && v["target_in_ci"] == true);
        let (_, sets) = s.get("/api/v1/parameter-sets?name=tiny-sequential").await;
        assert_eq!(sets["items"].as_array().map_or(0, Vec::len), 1, "{sets}");
        assert_eq!(sets["items"][0]["params"]["verified"], true);
    }
    let (code, report) = get_text(&s, &format!("/api/v1/campaigns/{id}/report")).await;
    assert_eq!(code, 200);
    assert!(report.contains("Sequential stage"));
    // The dashboard's live view: the page's rows and plot images, and the two routes live.js
    // re-reads (the rows as JSON, each target's plot as SVG).
    let (code, page) = get_text(&s, &format!("/campaigns/{id}")).await;
    assert_eq!(code, 200);
    assert!(page.contains("data-sequential=\"0\""), "{page}");
    assert!(page.contains(&format!("/campaigns/{id}/sequential/0/plot.svg")));
    let (code, rows) = s.get(&format!("/campaigns/{id}/sequential.json")).await;
    assert_eq!(code, 200, "{rows}");
    let row = &rows["rows"][0];
    assert_eq!(row["ended_by"], o["ended_by"], "{rows}");
    assert_eq!(row["runs"], o["runs_used"].to_string(), "{rows}");
    assert_eq!(row["actual"].as_array().map_or(0, Vec::len), 3, "{rows}");
    let (code, svg) = get_text(&s, &format!("/campaigns/{id}/sequential/0/plot.svg")).await;
    assert_eq!(code, 200);
    assert!(svg.contains("<svg") && svg.contains("probe means"), "{svg}");
    let (code, _) = get_text(&s, &format!("/campaigns/{id}/sequential/1/plot.svg")).await;
    assert_eq!(code, 404, "a target the plan does not have");
    s.stop().await;
}

/// Issue 28's benchmark: all four Korla layers, one POST, default server settings.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
#[ignore = "about an hour on 2 cores: cargo test --release --test campaign_calibration -- --ignored korla_four_layers --nocapture"]
async fn korla_four_layers() {
    let (s, _dir) = default_server().await;
    let started = Instant::now();
    let (code, c) = s
        .post(
            "/api/v1/campaigns",
            &plan_file("configs/campaign_korla.toml"),
        )
        .await;
    assert_eq!(code, 201, "{c}");
    let id = c["id"].as_str().unwrap().to_string();
    let c = follow(&s, &id, Duration::from_secs(4 * 3600)).await;
    let wall = started.elapsed().as_secs_f64();
    eprintln!("wall {:.1} min, runs {}", wall / 60.0, runs_by_stage(&c));
    assert_eq!(c["status"], "succeeded", "{}", c["error"]);
    let verified = report_targets(&c);
    eprintln!("{}", serde_json::to_string(&c["sequential"]).unwrap());
    std::fs::write(
        "target/korla_campaign.json",
        serde_json::to_string_pretty(&c).unwrap(),
    )
    .ok();
    let (_, report) = get_text(&s, &format!("/api/v1/campaigns/{id}/report")).await;
    std::fs::write("target/korla_campaign_report.html", report).ok();
    assert_eq!(verified, 4, "every layer verified");
    s.stop().await;
}

/// The 0–50 mm layer alone (configs/campaign_soil_0_50.toml).
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
#[ignore = "about 30 min on 2 cores: cargo test --release --test campaign_calibration -- --ignored layer_0_50 --nocapture"]
async fn layer_0_50() {
    let (s, _dir) = default_server().await;
    let started = Instant::now();
    let (code, c) = s
        .post(
            "/api/v1/campaigns",
            &plan_file("configs/campaign_soil_0_50.toml"),
        )
        .await;
    assert_eq!(code, 201, "{c}");
    let c = follow(&s, c["id"].as_str().unwrap(), Duration::from_secs(3 * 3600)).await;
    eprintln!(
        "wall {:.1} min, runs {}",
        started.elapsed().as_secs_f64() / 60.0,
        runs_by_stage(&c)
    );
    assert_eq!(c["status"], "succeeded", "{}", c["error"]);
    assert_eq!(report_targets(&c), 1);
    s.stop().await;
}

/// The README's demo on ten campaign seeds it was not tuned on, two at a time: none may fail.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
#[ignore = "about 45 min on 2 cores: cargo test --release --test campaign_calibration -- --ignored demo_on_ten_seeds --nocapture"]
async fn demo_on_ten_seeds() {
    let (s, _dir) = default_server().await;
    let seeds: Vec<u64> = std::env::var("DEMO_SEEDS")
        .ok()
        .map(|v| v.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![7321, 11, 23, 42, 97, 256, 1009, 2024, 31337, 65521]);
    let mut failed = Vec::new();
    for pair in seeds.chunks(2) {
        let mut ids = Vec::new();
        for seed in pair {
            let mut plan = plan_file("configs/campaign_demo.toml");
            plan["seed"] = json!(seed);
            plan["name"] = json!(format!("demo-{seed}"));
            let (code, c) = s.post("/api/v1/campaigns", &plan).await;
            assert_eq!(code, 201, "{c}");
            ids.push((*seed, c["id"].as_str().unwrap().to_string(), Instant::now()));
        }
        for (seed, id, started) in ids {
            let c = follow(&s, &id, Duration::from_secs(3 * 3600)).await;
            let o = &c["sequential"][0]["outcome"];
            eprintln!(
                "seed {seed}: {} in {:.1} min, runs {}, ended by {}, mean {} CI {}, seed sd {}",
                c["status"],
                started.elapsed().as_secs_f64() / 60.0,
                runs_by_stage(&c),
                o["ended_by"],
                o["verification"]["mean"],
                o["verification"]["ci"],
                c["sequential"][0]["proposal"]["seed_sd"]
            );
            if c["status"] != "succeeded" {
                failed.push((seed, c["error"].clone()));
            }
        }
    }
    assert!(failed.is_empty(), "demo campaigns failed: {failed:?}");
    s.stop().await;
}
