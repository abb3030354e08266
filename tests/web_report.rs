//! The campaign report's four flaws seen in Chromium at 1300 px (issue 22), one test each, on the
//! rendering functions directly: raw floats in the design heading, coefficient rows in string
//! order, the contour title cut off at the left, and run rows without links to their results.

use demcal::api::report::{Links, render, render_body};
use demcal::jobs::campaign::Campaign;
use demcal::plot::{Contour, Plot};
use demcal::store::{CampaignRow, CampaignStage, CampaignStatus, DoeRunRow, DoeStage, JobStatus};
use serde_json::{Value, json};

fn plan() -> Value {
    json!({
        "name": "report-check",
        "template": {"experiment": "surface", "x": [0.0, 0.0, 0.0]},
        "factors": [{"name": "surface_energy_j_m2", "path": "/x/0"}, {"name": "restitution", "path": "/x/1"},
                    {"name": "rolling_friction", "path": "/x/2"}],
        "responses": [{"name": "angle_deg", "target": 44.42}],
        "steepest": {"start": [0.0, 0.15, 0.15], "step": [0.6, 0.12, -0.02], "points": 4},
        "box_behnken": {"centre_points": 3},
        "verification": {"replicates": 2},
        "seed": 1
    })
}

fn campaign(state: Value) -> Campaign {
    Campaign::parse(CampaignRow {
        id: "c-1".into(),
        name: "report-check".into(),
        kind: "surface".into(),
        status: CampaignStatus::Running,
        stage: CampaignStage::BoxBehnken,
        plan: plan(),
        state,
        error: None,
        request_hash: String::new(),
        created_at: 0,
        updated_at: 0,
        finished_at: None,
    })
    .expect("a stored campaign that parses")
}

fn run(stage: DoeStage, order: i64, job: &str, status: JobStatus) -> DoeRunRow {
    DoeRunRow {
        id: order + 1,
        stage,
        run_order: order,
        label: format!("run {order}"),
        coded: vec![0.0, 0.0, 0.0],
        actual: vec![1.2, 0.39, 0.10999999999999999],
        seed: 7,
        job_id: job.into(),
        job_status: status,
        job_error: None,
        job_failure: None,
        responses: (status == JobStatus::Succeeded).then(|| json!({"angle_deg": 41.5})),
        result: None,
    }
}

#[test]
fn design_heading_shows_rounded_named_factor_values() {
    let c = campaign(json!({"box_behnken": {
        "centre": [1.2, 0.39, 0.10999999999999999], "half_range": [0.6, 0.12, 0.020000000000000018]}}));
    let runs = vec![run(DoeStage::BoxBehnken, 0, "j-0", JobStatus::Queued)];
    let html = render(&c, &runs, &[]);
    let heading = html
        .split("<h2>Box–Behnken design</h2>")
        .nth(1)
        .and_then(|s| s.split("</p>").next())
        .expect("design heading");
    assert!(!heading.contains("0.10999999999999999"), "{heading}");
    assert!(!heading.contains("0.020000000000000018"), "{heading}");
    assert!(!heading.contains('['), "raw JSON array in {heading}");
    assert!(
        heading.contains("surface_energy_j_m2 = 1.2")
            && heading.contains("restitution = 0.39")
            && heading.contains("rolling_friction = 0.11"),
        "{heading}"
    );
    assert!(heading.contains("rolling_friction = ±0.02"), "{heading}");
}

/// Term names in the order the table shows them.
fn table_terms(section: &str) -> Vec<String> {
    section
        .split("<tr><td>")
        .skip(1)
        .map(|row| row.split("</td>").next().unwrap_or("").to_string())
        .collect()
}

#[test]
fn coefficient_and_anova_rows_follow_design_expert_order() {
    let terms = [
        "intercept",
        "X1",
        "X2",
        "X3",
        "X1X2",
        "X1X3",
        "X2X3",
        "X1^2",
        "X2^2",
        "X3^2",
    ];
    // Stored fits are JSON objects; serde_json gives their keys back sorted as strings.
    let coefficients: serde_json::Map<String, Value> = terms
        .iter()
        .enumerate()
        .map(|(i, t)| (t.to_string(), json!(i as f64 + 0.5)))
        .collect();
    let anova_terms: serde_json::Map<String, Value> = terms[1..]
        .iter()
        .map(|t| {
            (
                t.to_string(),
                json!({"ss": 1.0, "df": 1, "ms": 1.0, "f": 2.0, "p": 0.2}),
            )
        })
        .collect();
    assert_eq!(
        coefficients.keys().take(4).collect::<Vec<_>>(),
        ["X1", "X1X2", "X1X3", "X1^2"],
        "the premise: object keys come back in string order"
    );
    let fit = json!({
        "equation": "y = …", "coded_coefficients": coefficients, "coded_std_errors": coefficients,
        "actual_coefficients": coefficients, "anova_terms": anova_terms,
        "model": {"ss": 9.0, "df": 9, "ms": 1.0, "f": 2.0, "p": 0.1},
        "residual": {"ss": 1.0, "df": 5, "ms": 0.2}, "r2": 0.9
    });
    let c = campaign(json!({}));
    let html = render_body(&c, &[], &[("angle_deg".into(), fit)], Links::Api);
    let fit_part = html
        .split("<h3>Fit of angle_deg</h3>")
        .nth(1)
        .expect("fit section");
    let mut tables = fit_part.split("</table>");
    let coefficient_table = tables.next().expect("coefficient table");
    let anova_table = tables.next().expect("ANOVA table");
    assert_eq!(table_terms(coefficient_table), terms, "coefficient rows");
    let anova: Vec<String> = table_terms(anova_table);
    let expected: Vec<&str> = std::iter::once("model")
        .chain(terms[1..].iter().copied())
        .chain(["residual"])
        .collect();
    assert_eq!(anova, expected, "ANOVA rows");
}

/// `(x, text-anchor, font-size, textLength)` of the bold title of an SVG.
fn title_geometry(svg: &str) -> (f64, String, f64, Option<f64>) {
    let tag = svg
        .split("<text ")
        .find(|t| t.contains("font-weight=\"bold\""))
        .expect("a bold title")
        .split('>')
        .next()
        .unwrap();
    let attr = |name: &str| {
        tag.split(&format!(" {name}=\""))
            .nth(1)
            .or_else(|| tag.strip_prefix(&format!("{name}=\"")))
            .map(|v| v.split('"').next().unwrap().to_string())
    };
    (
        attr("x").unwrap().parse().unwrap(),
        attr("text-anchor").unwrap(),
        attr("font-size").unwrap().parse().unwrap(),
        attr("textLength").map(|v| v.parse().unwrap()),
    )
}

#[test]
fn long_contour_title_stays_inside_the_figure() {
    let title = "angle_deg over surface_energy_j_m2 and restitution (others at the optimum)";
    let contour = Contour::from_fn(title, (-1.0, 1.0), (-1.0, 1.0), 11, |x, y| x * y)
        .x_label("surface_energy_j_m2 (coded)")
        .y_label("restitution (coded)")
        .z_label("angle_deg")
        .marker("optimum", (0.2, 0.3));
    let width = contour.width();
    let svg = contour.to_svg();
    let (x, anchor, size, length) = title_geometry(&svg);
    assert_eq!(anchor, "middle");
    // Widest plausible rendering: 0.6 em per character, unless textLength pins the width.
    let drawn = length.unwrap_or(title.chars().count() as f64 * 0.6 * size);
    assert!(
        x - drawn / 2.0 >= 0.0 && x + drawn / 2.0 <= width,
        "title spans [{}, {}] in a {width} px figure",
        x - drawn / 2.0,
        x + drawn / 2.0
    );
    // A short title keeps its place over the plot area.
    let short = Contour::from_fn("y", (-1.0, 1.0), (-1.0, 1.0), 5, |x, _| x)
        .marker("m", (0.0, 0.0))
        .to_svg();
    let (x, _, size, length) = title_geometry(&short);
    assert_eq!((size, length), (15.0, None));
    assert!(
        x < width / 2.0,
        "centred over the plot area left of the legend"
    );
}

#[test]
fn run_rows_link_to_their_job_plot_and_result() {
    let c = campaign(
        json!({"box_behnken": {"centre": [1.2, 0.39, 0.11], "half_range": [0.6, 0.12, 0.02]}}),
    );
    let runs = vec![
        run(DoeStage::Steepest, 0, "job-done", JobStatus::Succeeded),
        run(DoeStage::Steepest, 1, "job-queued", JobStatus::Queued),
    ];
    let api = render_body(&c, &runs, &[], Links::Api);
    for link in [
        "href=\"/api/v1/jobs/job-done\"",
        "href=\"/api/v1/jobs/job-done/plot.svg\"",
        "href=\"/api/v1/jobs/job-done/result\"",
        "href=\"/api/v1/jobs/job-queued\"",
    ] {
        assert!(api.contains(link), "{link} missing");
    }
    assert!(
        !api.contains("/api/v1/jobs/job-queued/plot.svg"),
        "no plot link before the run has a result"
    );
    let dash = render_body(&c, &runs, &[], Links::Dashboard);
    assert!(dash.contains("href=\"/jobs/job-done\""));
    assert!(dash.contains("href=\"/api/v1/jobs/job-done/plot.svg\""));
}

/// Issue 29, dashboard flaws: a failed path point shows its reason in the run table and is named
/// under the path plot instead of silently dropping out of it; the links and status come right
/// after the run's label (a wide table scrolls, they stay on the page), inside a scroll box.
#[test]
fn a_failed_path_point_shows_its_reason_and_is_named_under_the_plot() {
    let c = campaign(json!({}));
    let mut failed = run(DoeStage::Steepest, 2, "job-failed", JobStatus::Failed);
    failed.job_error = Some("no heap formed <at all>".into());
    let runs = vec![
        run(DoeStage::Steepest, 0, "job-a", JobStatus::Succeeded),
        run(DoeStage::Steepest, 1, "job-b", JobStatus::Succeeded),
        failed,
        run(DoeStage::Steepest, 3, "job-d", JobStatus::Succeeded),
    ];
    let body = render_body(&c, &runs, &[], Links::Dashboard);
    let row = body
        .split("<tr")
        .find(|r| r.contains("job-failed"))
        .expect("the failed run's row");
    assert!(
        row.contains("no heap formed &lt;at all&gt;"),
        "the reason, escaped: {row}"
    );
    let cells: Vec<&str> = row.split("<td").skip(1).collect();
    assert!(
        cells[2].contains("href=\"/jobs/job-failed\""),
        "links third: {row}"
    );
    assert!(cells[3].contains("failed"), "status fourth: {row}");
    assert!(body.contains("<div class=\"scroll\"><table class=\"runs\">"));
    let after_plot = &body[body.find("along the path").expect("the path plot")..];
    assert!(
        after_plot.contains("path point 3 failed: no heap formed &lt;at all&gt;"),
        "named under the plot"
    );
    assert_eq!(
        body.matches("path point ").count(),
        1,
        "only the failed one"
    );
}
