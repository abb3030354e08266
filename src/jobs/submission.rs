//! Turning a submitted body into a checked job before anything is written: every problem is a
//! [`FieldError`] naming the field by dotted path (`spec.materials.soil.poisson`) and what is
//! allowed. A body that fails here never reaches the store.

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use super::campaign::KIND as CAMPAIGN;
use super::kinds::{Budget, ErasedKind, LabError};
use super::registry::Registry;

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
    /// Largest particle count a single job may hold at once, as its kind states it
    /// ([`Budget::particles`]: all replicates, every generator, fill and list, saturating).
    pub max_particles: u64,
    /// Longest simulated time of one run (s), as its kind states it ([`Budget::simulated_s`]).
    pub max_simulated_s: f64,
    /// Most time steps of one run where the spec fixes the step (`time_step_s`).
    pub max_steps: u64,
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
            max_simulated_s: 600.0,
            max_steps: 100_000_000,
            max_replicates: 32,
            max_body_bytes: 1 << 20,
            max_page_size: 500,
            max_campaign_runs: 400,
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
                format!("required; one of {}, {CAMPAIGN}", known()),
            ));
            None
        }
        Some(Value::String(k)) => match registry.get(k) {
            Some(kind) => Some(kind),
            None => {
                errors.push(FieldError::new(
                    "kind",
                    format!("unknown kind {k:?}; one of {}, {CAMPAIGN}", known()),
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
    if kind.experiment_field() {
        match spec.get("experiment") {
            None => {
                spec.insert("experiment".into(), Value::String(kind.name().to_string()));
            }
            Some(Value::String(e)) if e == kind.name() => {}
            Some(other) => errors.push(FieldError::new(
                "spec.experiment",
                format!(
                    "is {other} but kind is {:?}; leave it out or make them equal",
                    kind.name()
                ),
            )),
        }
    }
    if !errors.is_empty() {
        return Err(errors);
    }
    let spec = Value::Object(spec);
    check_spec(&**kind, &spec, limits, "spec")?;
    let input_hash = crate::provenance::input_hash(&spec);
    let request_hash = crate::provenance::input_hash(&serde_json::json!({
        "kind": kind.name(), "spec": spec, "priority": priority,
    }));
    Ok(CheckedJob {
        kind: kind.name().to_string(),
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

/// Check a spec of `kind` completely, in the order that keeps the server safe: the replicate
/// limit on the raw spec, then the kind's parse (once) and its own [`Budget`] against the server
/// limits, and only then the kind's validation — which may build the experiment (its
/// spheres), so it must never see a spec whose size was not checked first. Field names are
/// prefixed with `prefix`.
pub fn check_spec(
    kind: &dyn ErasedKind,
    spec: &Value,
    limits: &Limits,
    prefix: &str,
) -> Result<(), Vec<FieldError>> {
    if let Some(obj) = spec.as_object() {
        let mut errors = Vec::new();
        check_replicates(obj, limits, prefix, &mut errors);
        if !errors.is_empty() {
            return Err(errors);
        }
    }
    let field_errors = |e| vec![lab_field_error(prefix, e)];
    let parsed = kind.parse(spec).map_err(field_errors)?;
    let budget = parsed.budget().map_err(field_errors)?;
    check_budget(&budget, limits, prefix).map_err(|e| vec![e])?;
    parsed.validate().map_err(field_errors)
}

/// The server's `max_replicates`, on the raw spec (every lab kind reads `replicates` the same way).
fn check_replicates(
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
}

/// A kind's [`Budget`] against `limits.max_particles`, `max_simulated_s` and `max_steps`,
/// naming the field that sets the exceeded quantity.
pub fn check_budget(b: &Budget, limits: &Limits, prefix: &str) -> Result<(), FieldError> {
    let field = |f: &str| {
        if f.is_empty() {
            prefix.to_string()
        } else {
            format!("{prefix}.{f}")
        }
    };
    if b.particles > limits.max_particles {
        return Err(FieldError::new(
            field(&b.particles_field),
            format!(
                "implies {} particles (all replicates, which run side by side); this server allows at most {} (limits.max_particles)",
                b.particles, limits.max_particles
            ),
        ));
    }
    if !(b.simulated_s.is_finite() && b.simulated_s <= limits.max_simulated_s) {
        return Err(FieldError::new(
            field(&b.simulated_field),
            format!(
                "implies up to {} s of simulated time per run; this server allows at most {} s (limits.max_simulated_s)",
                b.simulated_s, limits.max_simulated_s
            ),
        ));
    }
    if let Some(steps) = b.steps
        && steps > limits.max_steps
    {
        return Err(FieldError::new(
            field("time_step_s"),
            format!(
                "implies {steps} time steps per run; this server allows at most {} (limits.max_steps)",
                limits.max_steps
            ),
        ));
    }
    Ok(())
}

/// A typed-body error as a field error: the dotted path from [`serde_path_to_error`]
/// (`verification.replicates`, `items[2].sd`) under `prefix`, with the missing or unknown key
/// appended where serde names one, and serde's type message made plain.
pub fn serde_field_error(
    e: &serde_path_to_error::Error<serde_json::Error>,
    prefix: &str,
) -> FieldError {
    let msg = e.inner().to_string();
    let mut path = e.path().to_string();
    if path == "." {
        path.clear();
    }
    let named = ["missing field `", "unknown field `"]
        .iter()
        .find_map(|p| msg.strip_prefix(p))
        .and_then(|rest| rest.split('`').next());
    if let Some(key) = named
        && !path.ends_with(key)
    {
        path = if path.is_empty() {
            key.to_string()
        } else {
            format!("{path}.{key}")
        };
    }
    let field = match (prefix.is_empty(), path.is_empty()) {
        (true, true) => "body".to_string(),
        (true, false) => path,
        (false, true) => prefix.to_string(),
        (false, false) => format!("{prefix}.{path}"),
    };
    FieldError::new(field, plain_serde_message(&msg))
}

/// serde's "invalid type: string \"wide\", expected f64" in the API's words.
fn plain_serde_message(msg: &str) -> String {
    if msg.starts_with("missing field") {
        return "required".into();
    }
    if let Some(rest) = msg.strip_prefix("unknown field `") {
        let allowed = rest.split_once(", expected ").map_or("", |(_, a)| a);
        return format!("unknown field; expected {allowed}");
    }
    let Some((got, expected)) = msg.split_once(", expected ") else {
        return msg.to_string();
    };
    let want = match expected.trim() {
        "u8" | "u16" | "u32" | "u64" | "usize" => "a non-negative integer",
        "i8" | "i16" | "i32" | "i64" | "isize" => "an integer",
        "f32" | "f64" => "a number",
        "a string" => "a string",
        "a boolean" => "true or false",
        other => return format!("must be {other} ({got})"),
    };
    let got = got
        .trim_start_matches("invalid type: ")
        .trim_start_matches("invalid value: ");
    format!("must be {want}, got {got}")
}
