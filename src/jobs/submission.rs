//! Turning a submitted body into a checked job before anything is written: every problem is a
//! [`FieldError`] naming the field by dotted path (`spec.materials.soil.poisson`) and what is
//! allowed. A body that fails here never reaches the store.

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use super::registry::Registry;
use crate::lab::LabError;

/// One problem with a submission.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FieldError {
    pub field: String,
    pub message: String,
}

impl FieldError {
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        FieldError {
            field: field.into(),
            message: message.into(),
        }
    }
}

/// Server-side limits applied on top of each experiment's own validation.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Limits {
    /// Largest particle count a single job may ask for (sum over generators, fills and lists).
    pub max_particles: u64,
    /// Largest `replicates` of one job.
    pub max_replicates: u64,
    /// Largest request body in bytes (larger bodies get 413).
    pub max_body_bytes: usize,
    /// Largest page of `GET` listings.
    pub max_page_size: i64,
    /// Most design runs one campaign may create in total.
    pub max_campaign_runs: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_particles: 200_000,
            max_replicates: 32,
            max_body_bytes: 1 << 20,
            max_page_size: 500,
            max_campaign_runs: 200,
        }
    }
}

/// A job that passed every check, ready for the store.
#[derive(Debug, Clone)]
pub struct CheckedJob {
    pub kind: String,
    /// The spec as it will run (the `experiment` field filled in for lab kinds).
    pub spec: Value,
    pub input_hash: String,
    pub priority: i64,
    /// Hash of the normalised request, to tell a repeated idempotency key with a different body.
    pub request_hash: String,
}

pub const PRIORITY_RANGE: std::ops::RangeInclusive<i64> = -100..=100;

/// Check `{"kind", "spec", "priority"?}`.
pub fn check_job(
    body: &Value,
    registry: &Registry,
    limits: &Limits,
) -> Result<CheckedJob, Vec<FieldError>> {
    let Some(obj) = body.as_object() else {
        return Err(vec![FieldError::new(
            "body",
            "must be a JSON object with fields kind and spec",
        )]);
    };
    let mut errors: Vec<FieldError> = obj
        .keys()
        .filter(|k| !matches!(k.as_str(), "kind" | "spec" | "priority"))
        .map(|k| FieldError::new(k.clone(), "unknown field; allowed: kind, spec, priority"))
        .collect();
    let known = || registry.names().collect::<Vec<_>>().join(", ");
    let kind = match obj.get("kind") {
        None => {
            errors.push(FieldError::new(
                "kind",
                format!("required; one of {}, campaign", known()),
            ));
            None
        }
        Some(Value::String(k)) => match registry.get(k) {
            Some(kind) => Some(kind),
            None => {
                errors.push(FieldError::new(
                    "kind",
                    format!("unknown kind {k:?}; one of {}, campaign", known()),
                ));
                None
            }
        },
        Some(_) => {
            errors.push(FieldError::new("kind", "must be a string"));
            None
        }
    };
    let priority = match obj.get("priority") {
        None => 0,
        Some(v) => match v.as_i64().filter(|p| PRIORITY_RANGE.contains(p)) {
            Some(p) => p,
            None => {
                errors.push(FieldError::new(
                    "priority",
                    "must be an integer in [-100, 100]",
                ));
                0
            }
        },
    };
    let spec = match obj.get("spec") {
        None => {
            errors.push(FieldError::new(
                "spec",
                "required: the experiment object `demcal run` reads",
            ));
            None
        }
        Some(Value::Object(m)) => Some(m.clone()),
        Some(_) => {
            errors.push(FieldError::new("spec", "must be a JSON object"));
            None
        }
    };
    let (Some(kind), Some(mut spec)) = (kind, spec) else {
        return Err(errors);
    };
    if kind.experiment_field {
        match spec.get("experiment") {
            None => {
                spec.insert("experiment".into(), Value::String(kind.name.clone()));
            }
            Some(Value::String(e)) if *e == kind.name => {}
            Some(other) => errors.push(FieldError::new(
                "spec.experiment",
                format!(
                    "is {other} but kind is {:?}; leave it out or make them equal",
                    kind.name
                ),
            )),
        }
    }
    check_limits(&spec, limits, "spec", &mut errors);
    if !errors.is_empty() {
        return Err(errors);
    }
    let spec = Value::Object(spec);
    (kind.validate)(&spec).map_err(|e| vec![lab_field_error("spec", e)])?;
    check_implied_particles(&kind.name, &spec, limits, "spec").map_err(|e| vec![e])?;
    let input_hash = crate::provenance::input_hash(&spec);
    let request_hash = crate::provenance::input_hash(&serde_json::json!({
        "kind": kind.name, "spec": spec, "priority": priority,
    }));
    Ok(CheckedJob {
        kind: kind.name.clone(),
        spec,
        input_hash,
        priority,
        request_hash,
    })
}

/// A lab validation error as a field error under `prefix` (`spec`, `template`, …).
pub fn lab_field_error(prefix: &str, e: LabError) -> FieldError {
    match e {
        LabError::Invalid { field, message } if field.is_empty() => {
            FieldError::new(prefix, message)
        }
        LabError::Invalid { field, message } => {
            FieldError::new(format!("{prefix}.{field}"), message)
        }
        other => FieldError::new(prefix, other.to_string()),
    }
}

/// Particle-count and replicate limits of the server, checked on the raw spec.
pub fn check_limits(
    spec: &Map<String, Value>,
    limits: &Limits,
    prefix: &str,
    errors: &mut Vec<FieldError>,
) {
    if let Some(r) = spec.get("replicates") {
        match r.as_u64() {
            Some(n) if (1..=limits.max_replicates).contains(&n) => {}
            _ => errors.push(FieldError::new(
                format!("{prefix}.replicates"),
                format!(
                    "must be an integer in [1, {}] (server limit)",
                    limits.max_replicates
                ),
            )),
        }
    }
    let mut found = Vec::new();
    count_particles(&Value::Object(spec.clone()), prefix, &mut found);
    let total: u64 = found.iter().map(|(_, n)| n).sum();
    if total > limits.max_particles {
        let worst = found
            .iter()
            .max_by_key(|(_, n)| *n)
            .map(|(p, _)| p.clone())
            .unwrap_or_else(|| prefix.to_string());
        errors.push(FieldError::new(
            worst,
            format!(
                "asks for {total} particles in total; this server allows at most {}",
                limits.max_particles
            ),
        ));
    }
}

/// The particle count a valid lab spec implies without stating it (a repose sample mass, a film
/// strip at resolution `h`), checked against the server limit: `(field, count)`. `None` for
/// kinds whose size is stated explicitly (and caught by [`check_limits`]).
pub fn implied_particles(kind: &str, spec: &Value) -> Option<(&'static str, u64)> {
    match kind {
        "repose" => crate::lab::repose::ReposeConfig::from_spec(spec)
            .ok()
            .map(|c| {
                let per_seed = c.particles as u64;
                let field = if spec.get("particles").is_some() {
                    "particles"
                } else {
                    "sample_mass_g"
                };
                (field, per_seed.saturating_mul(c.replicates.max(1) as u64))
            }),
        "tensile" => {
            let c = crate::lab::tensile::parse_spec(spec).ok()?;
            let sheet = c.sheet_spec(c.seed).ok()?;
            let n: u64 = sheet.counts().iter().map(|&k| k as u64).product();
            Some(("h", n.saturating_mul(c.replicates.max(1) as u64)))
        }
        _ => None,
    }
}

/// [`implied_particles`] against `limits.max_particles` (replicates run side by side, so they count).
pub fn check_implied_particles(
    kind: &str,
    spec: &Value,
    limits: &Limits,
    prefix: &str,
) -> Result<(), FieldError> {
    match implied_particles(kind, spec) {
        Some((field, n)) if n > limits.max_particles => Err(FieldError::new(
            format!("{prefix}.{field}"),
            format!(
                "implies {n} particles (all replicates); this server allows at most {}",
                limits.max_particles
            ),
        )),
        _ => Ok(()),
    }
}

/// Keys whose value is a particle count (a number) or a particle list (an array).
const PARTICLE_KEYS: [&str; 4] = ["particles", "particle_count", "n_particles", "count"];

fn count_particles(v: &Value, path: &str, out: &mut Vec<(String, u64)>) {
    match v {
        Value::Object(m) => {
            for (k, child) in m {
                let p = format!("{path}.{k}");
                if PARTICLE_KEYS.contains(&k.as_str()) {
                    match child {
                        Value::Number(n) => {
                            out.push((
                                p,
                                n.as_f64()
                                    .filter(|x| *x > 0.0)
                                    .map_or(0, |x| x.min(u64::MAX as f64) as u64),
                            ));
                            continue;
                        }
                        Value::Array(a) if k == "particles" => {
                            out.push((p.clone(), a.len() as u64))
                        }
                        _ => {}
                    }
                }
                count_particles(child, &p, out);
            }
        }
        Value::Array(a) => {
            for (i, child) in a.iter().enumerate() {
                count_particles(child, &format!("{path}[{i}]"), out);
            }
        }
        _ => {}
    }
}
