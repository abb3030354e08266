//! The paper's steepest-ascent path (Table 2, `tests/data/paper/table2_steepest_ascent_soil_0_50.csv`)
//! through demcal's repose test at the Korla configs' resolution: `configs/soil_0_50.toml` with
//! X1–X3 of each of the six points, 4 seeds each (docs/repose.md, "The paper's path").
//!
//! Required (docs/repose.md, "The paper's path"): the angle rises along the path as EDEM's does (each step's mean above the
//! previous one, or within its noise), and the cohesionless point lies within 3° of EDEM's 39.06°.
//! One soil particle model for all six points: nothing here is tuned per point.
//!
//! Heavy (six points × 4 seeds of 1420 grains, 259 s on 2 cores), so ignored by default:
//! `cargo test --release --test repose_paper_path -- --ignored --nocapture`. It writes the table
//! and the plot to `target/repose_paper_path/` (`path.md`, `path.svg`).

use demcal::lab::{RunContext, run_experiment};
use demcal::plot::{Chart, Plot};
use serde_json::{Value, json};

fn template() -> Value {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/configs/soil_0_50.toml"
    ))
    .expect("configs/soil_0_50.toml");
    let t: toml::Value = toml::from_str(&text).expect("toml");
    serde_json::to_value(t).expect("json")
}

/// (γ J/m², e, μ_r, EDEM angle °) per row of Table 2.
fn table2() -> Vec<(f64, f64, f64, f64)> {
    include_str!("data/paper/table2_steepest_ascent_soil_0_50.csv")
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().expect("number")).collect();
            (v[1], v[2], v[3], v[4])
        })
        .collect()
}

#[test]
#[ignore = "heavy study (~4.5 min on 2 cores); see the module doc for the command"]
fn the_paper_path_rises_and_starts_at_edem_s_cohesionless_angle() {
    let rows = table2();
    let mut results = Vec::new();
    for (k, &(gamma, e, mu_r, edem)) in rows.iter().enumerate() {
        let mut spec = template();
        spec["soil"]["surface_energy_j_m2"] = json!(gamma);
        spec["soil"]["restitution"] = json!(e);
        spec["soil"]["rolling_friction"] = json!(mu_r);
        spec["replicates"] = json!(4);
        spec["seed"] = json!(1);
        let out = run_experiment(&spec, &RunContext::serial()).expect("repose runs");
        let s = &out["summary"]["angle_deg"];
        let (mean, sd) = (s["mean"].as_f64().unwrap(), s["sd"].as_f64().unwrap());
        let per: Vec<f64> = out["angles_deg"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        eprintln!(
            "point {}: γ {gamma} e {e} μ_r {mu_r}: {mean:.2} ± {sd:.2}° {per:.1?} (EDEM {edem}°)",
            k + 1
        );
        results.push((gamma, e, mu_r, edem, mean, sd, per));
    }
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/repose_paper_path");
    std::fs::create_dir_all(&dir).expect("output dir");
    let mut md = String::from(
        "| point | γ (J/m²) | e | μ_r | EDEM (°) | demcal (mean ± sd, 4 seeds) | per seed |\n| --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for (k, r) in results.iter().enumerate() {
        let per: Vec<String> = r.6.iter().map(|a| format!("{a:.2}")).collect();
        md.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.2} ± {:.2}° | {} |\n",
            k + 1,
            r.0,
            r.1,
            r.2,
            r.3,
            r.4,
            r.5,
            per.join(" / ")
        ));
    }
    std::fs::write(dir.join("path.md"), &md).expect("write table");
    let x: Vec<f64> = (1..=results.len()).map(|k| k as f64).collect();
    let edem: Vec<(f64, f64)> = x.iter().zip(&results).map(|(x, r)| (*x, r.3)).collect();
    let ours: Vec<(f64, f64)> = x.iter().zip(&results).map(|(x, r)| (*x, r.4)).collect();
    let sds: Vec<f64> = results.iter().map(|r| r.5).collect();
    let svg = Chart::new("Table 2 steepest-ascent path: angle of repose")
        .x_label("path point (γ 0 → 3 J/m², e 0.15 → 0.75, μ_r 0.15 → 0.05)")
        .y_label("angle of repose (°)")
        .line("EDEM (paper, Table 2)", &edem)
        .points_with_errors("demcal, rising pour (mean ± sd, 4 seeds)", &ours, &sds)
        .to_svg();
    std::fs::write(dir.join("path.svg"), svg).expect("write plot");

    let first = results[0].4;
    assert!(
        (first - 39.06).abs() <= 3.0,
        "cohesionless point {first:.2}° vs EDEM 39.06° (limit 3°)"
    );
    for k in 1..results.len() {
        let (m0, s0) = (results[k - 1].4, results[k - 1].5);
        let (m1, s1) = (results[k].4, results[k].5);
        // "Within its noise": the standard error of the difference of two 4-seed means.
        let noise = ((s0 * s0 + s1 * s1) / 4.0).sqrt();
        assert!(
            m1 > m0 || m0 - m1 <= 2.0 * noise,
            "point {} ({m1:.2}°) falls below point {} ({m0:.2}°) by more than 2 standard errors ({:.2}°)",
            k + 1,
            k,
            2.0 * noise
        );
    }
}
