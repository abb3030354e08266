//! Every figure of `tests/data/paper/reference_fits.json` (an independent least-squares refit of
//! the paper's Tables 3 and 7) is reproduced by `demcal::doe` to 1e-4 relative, field by field,
//! and the report has exactly the reference's field names and nesting.

use std::path::PathBuf;

use demcal::doe::{self, Dataset, FitReport};
use serde_json::Value;

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/paper")
}

fn reference() -> Vec<Value> {
    let text =
        std::fs::read_to_string(data_dir().join("reference_fits.json")).expect("reference file");
    serde_json::from_str::<Value>(&text)
        .expect("json")
        .as_array()
        .expect("array")
        .clone()
}

/// Fit every response named in a reference entry and return our report as JSON.
fn our_report(entry: &Value) -> Value {
    let file = entry["file"].as_str().expect("file");
    let factors: Vec<&str> = entry["coding"]
        .as_object()
        .expect("coding")
        .keys()
        .map(String::as_str)
        .collect();
    // serde_json sorts keys; restore the CSV's column order for factor numbering.
    let csv = std::fs::read_to_string(data_dir().join(file)).expect("csv");
    let header: Vec<&str> = csv.lines().next().expect("header").split(',').collect();
    let mut ordered: Vec<&str> = header
        .iter()
        .copied()
        .filter(|h| factors.contains(h))
        .collect();
    ordered.dedup();
    let responses: Vec<&str> = entry["responses"]
        .as_object()
        .expect("responses")
        .keys()
        .map(String::as_str)
        .collect();
    let data =
        Dataset::from_csv_path(&data_dir().join(file), &ordered, &responses).expect("dataset");
    let fits: Vec<doe::Fit> = responses
        .iter()
        .map(|r| doe::fit_quadratic(&data, r).expect("fit"))
        .collect();
    serde_json::to_value(FitReport::new(file, &data.factors, &fits)).expect("serialise")
}

/// Compare every leaf of `reference` with `ours` at the same path; return the number of numbers checked.
fn compare(path: &str, reference: &Value, ours: &Value, failures: &mut Vec<String>) -> usize {
    match (reference, ours) {
        (Value::Object(r), Value::Object(o)) => r
            .iter()
            .map(|(k, v)| match o.get(k) {
                Some(ov) => compare(&format!("{path}.{k}"), v, ov, failures),
                None => {
                    failures.push(format!("{path}.{k} missing"));
                    0
                }
            })
            .sum(),
        (Value::Number(r), Value::Number(o)) => {
            let (r, o) = (
                r.as_f64().unwrap_or(f64::NAN),
                o.as_f64().unwrap_or(f64::NAN),
            );
            let tol = 1e-4 * r.abs().max(1e-12);
            if (r - o).abs() > tol {
                failures.push(format!("{path}: reference {r}, ours {o}"));
            }
            1
        }
        (Value::String(r), Value::String(o)) => {
            if r != o {
                failures.push(format!("{path}: reference {r:?}, ours {o:?}"));
            }
            0
        }
        _ => {
            failures.push(format!("{path}: reference {reference}, ours {ours}"));
            0
        }
    }
}

#[test]
fn every_reference_figure_to_1e_4_relative() {
    let mut failures = Vec::new();
    let mut checked = 0;
    for entry in reference() {
        let ours = our_report(&entry);
        checked += compare(
            entry["file"].as_str().unwrap_or("?"),
            &entry,
            &ours,
            &mut failures,
        );
    }
    assert!(
        failures.is_empty(),
        "{} mismatches:\n{}",
        failures.len(),
        failures.join("\n")
    );
    // 2 files × 3 codings × 2 numbers + 3 responses × (10 coefficients + 9 terms × 4 + model 4 +
    // residual 2 + LoF 4 + PE 2 + total 2 + 5 statistics) = 12 + 3 × 65.
    assert_eq!(checked, 12 + 3 * 65);
}

#[test]
fn report_keys_are_the_reference_keys_plus_documented_extras() {
    let extras = [
        "ms",
        "adeq_precision",
        "std_dev",
        "mean",
        "coded_std_errors",
        "actual_coefficients",
        "equation",
        "weighting",
    ];
    fn keys(v: &Value, path: &str, out: &mut Vec<String>) {
        if let Value::Object(m) = v {
            for (k, x) in m {
                let p = format!("{path}.{k}");
                out.push(p.clone());
                keys(x, &p, out);
            }
        }
    }
    for entry in reference() {
        let ours = our_report(&entry);
        let (mut rk, mut ok) = (Vec::new(), Vec::new());
        keys(&entry, "", &mut rk);
        keys(&ours, "", &mut ok);
        for k in &rk {
            assert!(ok.contains(k), "missing {k}");
        }
        for k in &ok {
            let last = k.rsplit('.').next().unwrap_or("");
            let under_extra = extras
                .iter()
                .any(|e| k.contains(&format!(".{e}.")) || last == *e);
            assert!(rk.contains(k) || under_extra, "unexpected key {k}");
        }
    }
}
