//! The measurements file: what was measured, under which conditions, with which replicates.
//!
//! JSON (or TOML) of the form
//! `{"measurements": [{"id", "experiment", "conditions", "responses", "curve"}]}` where
//! `responses` maps a response name to its replicate values (`[44.1, 44.6, 44.5]`) or to a
//! reported summary (`{"mean": 44.42, "n": 3, "sd": 0.4}`, `sd` optional), and `curve` holds
//! measured `(x, y)` points (`x` = jaw displacement in mm, `y` = force in N by default).
//! Invariants after [`MeasurementsFile::validate`]: ids unique and non-empty, every value finite,
//! at least one response or a curve per measurement, curve x strictly increasing.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use super::GapError;

/// Experiments a measurement may name.
pub const EXPERIMENTS: [&str; 3] = ["repose", "tensile", "mixture_repose"];

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasurementsFile {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    pub measurements: Vec<Measurement>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Measurement {
    /// Unique name; defaults to `m<index>`.
    #[serde(default)]
    pub id: String,
    pub experiment: String,
    /// Spec overrides (`speed_mm_s`, `film_pieces`, `direction`, …) and covariates
    /// (`moisture`, `layer`, `depth_mm`, …).
    #[serde(default)]
    pub conditions: Map<String, Value>,
    #[serde(default)]
    pub responses: BTreeMap<String, ResponseData>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub curve: Option<MeasuredCurve>,
}

/// Replicate values, or a reported summary when only the mean is published.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ResponseData {
    Replicates(Vec<f64>),
    Summary {
        mean: f64,
        #[serde(default = "one")]
        n: usize,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        sd: Option<f64>,
    },
}

fn one() -> usize {
    1
}

impl ResponseData {
    pub fn mean(&self) -> f64 {
        match self {
            ResponseData::Replicates(v) => v.iter().sum::<f64>() / v.len().max(1) as f64,
            ResponseData::Summary { mean, .. } => *mean,
        }
    }
    pub fn n(&self) -> usize {
        match self {
            ResponseData::Replicates(v) => v.len(),
            ResponseData::Summary { n, .. } => *n,
        }
    }
    /// Sum of squared deviations from the mean and its degrees of freedom (pure error), if known.
    pub fn pure_error(&self) -> Option<(f64, usize)> {
        match self {
            ResponseData::Replicates(v) if v.len() >= 2 => {
                let m = self.mean();
                Some((v.iter().map(|x| (x - m).powi(2)).sum(), v.len() - 1))
            }
            ResponseData::Summary {
                n, sd: Some(sd), ..
            } if *n >= 2 => Some((sd * sd * (*n - 1) as f64, n - 1)),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredCurve {
    #[serde(default = "default_x")]
    pub x: String,
    #[serde(default = "default_y")]
    pub y: String,
    pub points: Vec<[f64; 2]>,
}

fn default_x() -> String {
    "displacement_mm".into()
}
fn default_y() -> String {
    "force_n".into()
}

impl MeasurementsFile {
    /// Parse JSON or TOML text (by content: TOML when it does not start with `{`), then validate.
    /// A Korla-style data file (`[measured.*]` tables, see `super::korla`) is converted.
    pub fn parse(text: &str) -> Result<Self, GapError> {
        let value: Value = if text.trim_start().starts_with('{') {
            serde_json::from_str(text)
                .map_err(|e| GapError::invalid("measurements", format!("not valid JSON: {e}")))?
        } else {
            let t: toml::Value = toml::from_str(text)
                .map_err(|e| GapError::invalid("measurements", format!("not valid TOML: {e}")))?;
            serde_json::to_value(t).map_err(|e| GapError::invalid("measurements", e.to_string()))?
        };
        if value.get("measured").is_some() && value.get("measurements").is_none() {
            return super::korla::measurements_from_korla(&value);
        }
        let mut file: MeasurementsFile = serde_json::from_value(value)
            .map_err(|e| GapError::invalid("measurements", e.to_string()))?;
        file.validate()?;
        Ok(file)
    }

    /// Fill default ids and check every invariant of the module header.
    pub fn validate(&mut self) -> Result<(), GapError> {
        if self.measurements.is_empty() {
            return Err(GapError::invalid(
                "measurements",
                "at least one measurement is required",
            ));
        }
        let mut seen = std::collections::BTreeSet::new();
        for (i, m) in self.measurements.iter_mut().enumerate() {
            let f = format!("measurements[{i}]");
            if m.id.is_empty() {
                m.id = format!("m{i}");
            }
            if !seen.insert(m.id.clone()) {
                return Err(GapError::invalid(
                    format!("{f}.id"),
                    format!("duplicate id {:?}", m.id),
                ));
            }
            if !EXPERIMENTS.contains(&m.experiment.as_str()) {
                return Err(GapError::invalid(
                    format!("{f}.experiment"),
                    format!(
                        "{:?} is not one of {}",
                        m.experiment,
                        EXPERIMENTS.join(", ")
                    ),
                ));
            }
            if m.responses.is_empty() && m.curve.is_none() {
                return Err(GapError::invalid(
                    &f,
                    "needs at least one response or a curve",
                ));
            }
            for (name, r) in &m.responses {
                let rf = format!("{f}.responses.{name}");
                match r {
                    ResponseData::Replicates(v) => {
                        if v.is_empty() {
                            return Err(GapError::invalid(
                                rf,
                                "needs at least one replicate value",
                            ));
                        }
                        if v.iter().any(|x| !x.is_finite()) {
                            return Err(GapError::invalid(rf, "values must be finite numbers"));
                        }
                    }
                    ResponseData::Summary { mean, n, sd } => {
                        if !mean.is_finite() {
                            return Err(GapError::invalid(
                                format!("{rf}.mean"),
                                "must be a finite number",
                            ));
                        }
                        if *n == 0 {
                            return Err(GapError::invalid(format!("{rf}.n"), "must be >= 1"));
                        }
                        if let Some(s) = sd
                            && !(s.is_finite() && *s >= 0.0)
                        {
                            return Err(GapError::invalid(
                                format!("{rf}.sd"),
                                "must be finite and >= 0",
                            ));
                        }
                    }
                }
            }
            if let Some(c) = &m.curve {
                let cf = format!("{f}.curve.points");
                if c.points.len() < 3 {
                    return Err(GapError::invalid(cf, "needs at least 3 points"));
                }
                if c.points
                    .iter()
                    .any(|p| !p[0].is_finite() || !p[1].is_finite())
                {
                    return Err(GapError::invalid(cf, "values must be finite numbers"));
                }
                if c.points.windows(2).any(|w| w[1][0] <= w[0][0]) {
                    return Err(GapError::invalid(cf, "x must be strictly increasing"));
                }
            }
        }
        Ok(())
    }
}

/// A covariate's numeric value: numbers as they are; a layer name `"a-b"` (depth range in mm) as
/// its midpoint; an object of numbers (e.g. `film_pieces` per class) as its sum. `None` for other
/// strings (treated as categorical).
pub fn numeric_covariate(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        Value::String(s) => {
            let (a, b) = s.split_once('-')?;
            Some(0.5 * (a.trim().parse::<f64>().ok()? + b.trim().parse::<f64>().ok()?))
        }
        Value::Object(o) if !o.is_empty() => o.values().map(|x| x.as_f64()).sum(),
        Value::Array(a) if !a.is_empty() => a.iter().map(|x| x.as_f64()).sum(),
        _ => None,
    }
}

/// The order of two measured conditions for reports and plots: key by key in name order, a
/// numeric value ([`numeric_covariate`]: numbers, `"a-b"` layer names as midpoints) by its
/// number, anything else by its text, a missing key first. Layers then read by depth
/// (0–50, 50–100, 100–150, 150–200 mm) and pulls by speed, where sorting names put
/// "100-150" before "50-100".
pub fn condition_order(a: &Map<String, Value>, b: &Map<String, Value>) -> std::cmp::Ordering {
    use std::cmp::Ordering;
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    for k in keys {
        let o = match (a.get(k), b.get(k)) {
            (None, None) => Ordering::Equal,
            (None, Some(_)) => Ordering::Less,
            (Some(_), None) => Ordering::Greater,
            (Some(x), Some(y)) => match (numeric_covariate(x), numeric_covariate(y)) {
                (Some(u), Some(v)) => u.total_cmp(&v),
                (Some(_), None) => Ordering::Less,
                (None, Some(_)) => Ordering::Greater,
                (None, None) => x.to_string().cmp(&y.to_string()),
            },
        };
        if o != Ordering::Equal {
            return o;
        }
    }
    Ordering::Equal
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_fields_by_path() {
        let bad = r#"{"measurements": [{"experiment": "repose", "responses": {"angle_deg": []}}]}"#;
        let e = MeasurementsFile::parse(bad).unwrap_err().to_string();
        assert!(e.contains("measurements[0].responses.angle_deg"), "{e}");
        let bad = r#"{"measurements": [{"experiment": "shear", "responses": {"a": [1]}}]}"#;
        let e = MeasurementsFile::parse(bad).unwrap_err().to_string();
        assert!(e.contains("measurements[0].experiment"), "{e}");
        let ok = r#"{"measurements": [{"experiment": "repose", "responses": {"angle_deg": {"mean": 44.4, "n": 3}}}]}"#;
        let f = MeasurementsFile::parse(ok).unwrap();
        assert_eq!(f.measurements[0].id, "m0");
        assert_eq!(f.measurements[0].responses["angle_deg"].n(), 3);
    }

    #[test]
    fn covariates_become_numbers() {
        assert_eq!(numeric_covariate(&serde_json::json!("50-100")), Some(75.0));
        assert_eq!(
            numeric_covariate(&serde_json::json!({"small": 3, "large": 1})),
            Some(4.0)
        );
        assert_eq!(numeric_covariate(&serde_json::json!("md")), None);
    }
}
