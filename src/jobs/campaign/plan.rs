//! A campaign plan, checked: the experiment template, the factors (each a JSON pointer into the
//! template, e.g. `/interactions/0/surface_energy_j_m2`), the responses (named numeric fields of
//! the result, e.g. `angle_deg`) with their measured targets, and the stages — steepest path,
//! Box–Behnken design around the path point closest to the target, verification replicates.
//!
//! Invariants: a [`CampaignPlan`] only exists if every factor path resolves to a number in the
//! template, every stage has one value per factor, the run count stays under the server limit,
//! and the template with every known design point applied passes the experiment's validation.

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::jobs::registry::Registry;
use crate::jobs::submission::{FieldError, Limits, check_budget, check_spec, serde_field_error};

/// Offsets added to the campaign seed per stage, so every run of a campaign has a distinct seed.
pub const SEED_STRIDE: u64 = 1_000;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FactorPlan {
    /// Name used in fits and reports (`surface_energy_j_m2`).
    pub name: String,
    /// JSON pointer (RFC 6901) of the template field this factor sets.
    pub path: String,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ResponsePlan {
    /// A numeric field of the result (`angle_deg`), a JSON pointer into it (`/summary/mean`), or a
    /// field holding `{ "mean": … }`.
    pub name: String,
    /// The measured value the campaign calibrates to.
    pub target: f64,
    /// Desirability weight (Derringer–Suich), default 1.
    #[serde(default = "one")]
    pub weight: f64,
    /// Relative importance 1–5 when several responses compete, default 3.
    #[serde(default = "three")]
    pub importance: u8,
    /// Prediction within ± this of the target counts as meeting it (non-uniqueness report);
    /// default 1 % of |target|.
    #[serde(default)]
    pub tolerance: Option<f64>,
}

fn one() -> f64 {
    1.0
}
fn three() -> u8 {
    3
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SteepestPlan {
    /// Actual factor values of the first path point.
    pub start: Vec<f64>,
    /// Change of each factor per path step (actual units; negative for descent).
    pub step: Vec<f64>,
    /// Number of path points (the paper: 6).
    pub points: usize,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BoxBehnkenPlan {
    /// Centre points (replicated runs with distinct seeds; the paper: 5).
    #[serde(default = "five")]
    pub centre_points: usize,
    /// Centre of the design; default the chosen steepest-path point. Required without a path.
    #[serde(default)]
    pub centre: Option<Vec<f64>>,
    /// Half range of each factor (coded ±1); default |step| of the path (the neighbouring path
    /// points become the low and high levels, as in the paper). Required without a path.
    #[serde(default)]
    pub half_range: Option<Vec<f64>>,
}

fn five() -> usize {
    5
}

impl Default for BoxBehnkenPlan {
    fn default() -> Self {
        BoxBehnkenPlan {
            centre_points: 5,
            centre: None,
            half_range: None,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct VerificationPlan {
    /// Runs at the optimum, each with its own seed.
    pub replicates: usize,
    /// Confidence of the prediction interval the mean of the replicates is checked against.
    #[serde(default = "confidence")]
    pub confidence: f64,
}

fn confidence() -> f64 {
    0.95
}

impl Default for VerificationPlan {
    fn default() -> Self {
        VerificationPlan {
            replicates: 3,
            confidence: 0.95,
        }
    }
}

/// A checked campaign plan (the body of `POST /api/v1/campaigns`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CampaignPlan {
    pub name: String,
    pub template: Value,
    pub factors: Vec<FactorPlan>,
    pub responses: Vec<ResponsePlan>,
    #[serde(default)]
    pub steepest: Option<SteepestPlan>,
    #[serde(default)]
    pub box_behnken: BoxBehnkenPlan,
    #[serde(default)]
    pub verification: VerificationPlan,
    /// Base seed; run seeds are `seed + stage·1000 + run order`.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Free text stored with the campaign.
    #[serde(default)]
    pub note: Option<String>,
    /// What a run whose heap did not form does to the campaign (`lab::heap`).
    #[serde(default)]
    pub no_heap: NoHeapPolicy,
}

/// A repose run without a cone is a failed measurement, never an angle (docs/repose.md, "Heaps
/// that did not form"); the plan says whether the campaign stops on it or goes on without it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoHeapPolicy {
    /// The campaign fails, naming the run and the cause (default).
    #[default]
    Stop,
    /// The run is left out of its stage — a path point is not a candidate, a design run is not
    /// fitted, a verification replicate is not averaged — and listed in `state.no_heap_runs`.
    Skip,
}

fn default_seed() -> u64 {
    1
}

impl CampaignPlan {
    /// The experiment kind of the template (`experiment`, default `scene`).
    pub fn kind(&self) -> &str {
        self.template
            .get("experiment")
            .and_then(Value::as_str)
            .unwrap_or("scene")
    }

    pub fn factor_names(&self) -> Vec<&str> {
        self.factors.iter().map(|f| f.name.as_str()).collect()
    }

    /// The template with the factor values and the seed set.
    pub fn spec_at(&self, actual: &[f64], seed: u64) -> Value {
        let mut spec = self.template.clone();
        for (f, x) in self.factors.iter().zip(actual) {
            if let Some(slot) = spec.pointer_mut(&f.path) {
                *slot = Value::from(*x);
            }
        }
        if let Some(obj) = spec.as_object_mut() {
            obj.insert("seed".into(), Value::from(seed));
        }
        spec
    }

    /// The steepest-path points in actual units.
    pub fn path(&self) -> Option<Vec<Vec<f64>>> {
        let s = self.steepest.as_ref()?;
        crate::doe::design::steepest_path(&s.start, &s.step, s.points).ok()
    }

    /// Total runs the plan will create.
    /// Saturating, so that an unchecked plan can never wrap around to a small count.
    pub fn run_count(&self) -> usize {
        let k = self.factors.len();
        let bbd = (2 * k)
            .saturating_mul(k.saturating_sub(1))
            .saturating_add(self.box_behnken.centre_points);
        self.steepest
            .as_ref()
            .map_or(0, |s| s.points)
            .saturating_add(bbd)
            .saturating_add(self.verification.replicates)
    }
}

/// Parse and check a plan. Field names in errors are dotted paths from the plan's root.
pub fn check_plan(
    body: &Value,
    registry: &Registry,
    limits: &Limits,
) -> Result<CampaignPlan, Vec<FieldError>> {
    let plan: CampaignPlan =
        serde_path_to_error::deserialize(body).map_err(|e| vec![serde_field_error(&e, "")])?;
    let mut errors = Vec::new();
    let err =
        |errors: &mut Vec<FieldError>, f: String, m: String| errors.push(FieldError::new(f, m));
    if plan.name.trim().is_empty() || plan.name.chars().count() > 200 {
        err(
            &mut errors,
            "name".into(),
            "must be a non-empty string of at most 200 characters".into(),
        );
    }
    if !plan.template.is_object() {
        return Err(vec![FieldError::new(
            "template",
            "must be an experiment object (as `demcal run` reads)",
        )]);
    }
    let kind = plan.kind().to_string();
    match registry.get(&kind) {
        Some(k) if k.experiment_field() => {}
        _ => err(
            &mut errors,
            "template.experiment".into(),
            format!("{kind:?} is not an experiment this server runs"),
        ),
    }
    let k = plan.factors.len();
    if !(3..=7).contains(&k) {
        err(
            &mut errors,
            "factors".into(),
            format!("has {k} factors; a Box–Behnken design needs 3 to 7"),
        );
    }
    for (i, f) in plan.factors.iter().enumerate() {
        if f.name.trim().is_empty() {
            err(
                &mut errors,
                format!("factors[{i}].name"),
                "must not be empty".into(),
            );
        }
        if plan.factors[..i].iter().any(|g| g.name == f.name) {
            err(
                &mut errors,
                format!("factors[{i}].name"),
                format!("{:?} is used twice", f.name),
            );
        }
        if f.path == "/seed" {
            err(
                &mut errors,
                format!("factors[{i}].path"),
                "/seed cannot be a factor: every run's seed is set from the plan's seed (seed + stage·1000 + run order)".into(),
            );
            continue;
        }
        if let Some(j) = plan.factors[..i].iter().position(|g| g.path == f.path) {
            err(
                &mut errors,
                format!("factors[{i}].path"),
                format!(
                    "{:?} is already factors[{j}].path: two factors on one field would overwrite each other in every run",
                    f.path
                ),
            );
            continue;
        }
        match plan.template.pointer(&f.path) {
            Some(v) if v.is_number() => {}
            Some(_) => err(
                &mut errors,
                format!("factors[{i}].path"),
                format!("{} in the template is not a number", f.path),
            ),
            None => err(
                &mut errors,
                format!("factors[{i}].path"),
                format!(
                    "{:?} does not exist in the template (a JSON pointer such as /interactions/0/restitution; put a placeholder number there)",
                    f.path
                ),
            ),
        }
    }
    if plan.responses.is_empty() {
        err(
            &mut errors,
            "responses".into(),
            "at least one response with a target is needed".into(),
        );
    }
    for (i, r) in plan.responses.iter().enumerate() {
        if r.name.trim().is_empty() {
            err(
                &mut errors,
                format!("responses[{i}].name"),
                "must not be empty".into(),
            );
        }
        if !r.target.is_finite() {
            err(
                &mut errors,
                format!("responses[{i}].target"),
                "must be a finite number".into(),
            );
        }
        if !(r.weight > 0.0 && r.weight <= 10.0) {
            err(
                &mut errors,
                format!("responses[{i}].weight"),
                "must be in (0, 10]".into(),
            );
        }
        if !(1..=5).contains(&r.importance) {
            err(
                &mut errors,
                format!("responses[{i}].importance"),
                "must be an integer in [1, 5]".into(),
            );
        }
        if r.tolerance.is_some_and(|t| !(t > 0.0 && t.is_finite())) {
            err(
                &mut errors,
                format!("responses[{i}].tolerance"),
                "must be a positive number".into(),
            );
        }
    }
    let len_check = |errors: &mut Vec<FieldError>, field: &str, v: &[f64]| {
        if v.len() != k {
            errors.push(FieldError::new(
                field,
                format!("has {} values; needs one per factor ({k})", v.len()),
            ));
        } else if let Some(j) = v.iter().position(|x| !x.is_finite()) {
            errors.push(FieldError::new(
                format!("{field}[{j}]"),
                "must be a finite number",
            ));
        }
    };
    if let Some(s) = &plan.steepest {
        len_check(&mut errors, "steepest.start", &s.start);
        len_check(&mut errors, "steepest.step", &s.step);
        if !(2..=30).contains(&s.points) {
            err(
                &mut errors,
                "steepest.points".into(),
                "must be in [2, 30]".into(),
            );
        }
        if plan.box_behnken.half_range.is_none()
            && let Some(j) = s.step.iter().position(|d| *d == 0.0)
        {
            err(
                    &mut errors,
                    format!("steepest.step[{j}]"),
                    "is 0, so the Box–Behnken half range of this factor is undefined: give box_behnken.half_range".into(),
                );
        }
    } else {
        if plan.box_behnken.centre.is_none() {
            err(
                &mut errors,
                "box_behnken.centre".into(),
                "required when there is no steepest path".into(),
            );
        }
        if plan.box_behnken.half_range.is_none() {
            err(
                &mut errors,
                "box_behnken.half_range".into(),
                "required when there is no steepest path".into(),
            );
        }
    }
    if let Some(c) = &plan.box_behnken.centre {
        len_check(&mut errors, "box_behnken.centre", c);
    }
    if let Some(h) = &plan.box_behnken.half_range {
        len_check(&mut errors, "box_behnken.half_range", h);
        if let Some(j) = h.iter().position(|x| *x <= 0.0) {
            err(
                &mut errors,
                format!("box_behnken.half_range[{j}]"),
                "must be positive".into(),
            );
        }
    }
    if !(1..=20).contains(&plan.box_behnken.centre_points) {
        err(
            &mut errors,
            "box_behnken.centre_points".into(),
            "must be in [1, 20]".into(),
        );
    }
    if !(1..=50).contains(&plan.verification.replicates) {
        err(
            &mut errors,
            "verification.replicates".into(),
            "must be in [1, 50]".into(),
        );
    }
    if !(plan.verification.confidence > 0.5 && plan.verification.confidence < 1.0) {
        err(
            &mut errors,
            "verification.confidence".into(),
            "must be in (0.5, 1)".into(),
        );
    }
    if plan.seed > u64::MAX / 2 {
        err(
            &mut errors,
            "seed".into(),
            format!("must be at most {}", u64::MAX / 2),
        );
    }
    if !errors.is_empty() {
        return Err(errors);
    }
    if plan.run_count() > limits.max_campaign_runs {
        return Err(vec![FieldError::new(
            "verification.replicates",
            format!(
                "the plan makes {} runs; this server allows at most {} per campaign",
                plan.run_count(),
                limits.max_campaign_runs
            ),
        )]);
    }
    let Some(job_kind) = registry.get(&kind) else {
        return Err(vec![FieldError::new(
            "template.experiment",
            format!("{kind:?} is not an experiment this server runs"),
        )]);
    };
    // The points every run of the first stage uses (the path, or without one the design's
    // levels and centre) must pass the full check: budget first, then the experiment's own
    // validation.
    let mut certain: Vec<(String, Vec<f64>)> = Vec::new();
    match plan.path() {
        Some(path) => certain.extend(
            path.into_iter()
                .enumerate()
                .map(|(i, p)| (format!("steepest point {}", i + 1), p)),
        ),
        None => {
            let (c, h) = (
                plan.box_behnken.centre.clone().unwrap_or_default(),
                plan.box_behnken.half_range.clone().unwrap_or_default(),
            );
            for j in 0..k {
                for sign in [-1.0, 1.0] {
                    let mut p = c.clone();
                    p[j] += sign * h[j];
                    certain.push((
                        format!("box_behnken level {sign:+} of {}", plan.factors[j].name),
                        p,
                    ));
                }
            }
            certain.push(("box_behnken centre".into(), c));
        }
    }
    for (label, p) in &certain {
        let spec = plan.spec_at(p, plan.seed);
        if let Err(errors) = check_spec(&**job_kind, &spec, limits, "template") {
            return Err(errors
                .into_iter()
                .map(|fe| {
                    FieldError::new(
                        fe.field,
                        format!("at {label} ({}): {}", fmt_point(p), fe.message),
                    )
                })
                .collect());
        }
    }
    // Every point a later stage may run — the Box–Behnken design around any path point the
    // driver may choose, and the corners of that design's box, which hold the verification
    // optimum and bound any size that grows or shrinks with a factor — must fit the budget. A
    // point whose spec does not parse is left to the driver, which checks every point again
    // before making its job and passes over a path point whose design cannot run.
    for (centre_label, centre, half) in design_boxes(&plan) {
        let mut points: Vec<(String, Vec<f64>)> =
            match super::driver::box_behnken_points(&plan, &centre, &half) {
                Ok((_, pts)) => pts
                    .into_iter()
                    .map(|(_, coded, a)| (format!("box_behnken point {coded:?}"), a))
                    .collect(),
                Err(_) => Vec::new(),
            };
        for mask in 0..(1u32 << k) {
            let corner: Vec<f64> = (0..k)
                .map(|j| {
                    let s = if mask & (1 << j) == 0 { -1.0 } else { 1.0 };
                    centre[j] + s * half[j].abs()
                })
                .collect();
            points.push(("corner of the design box".into(), corner));
        }
        for (label, p) in points {
            let spec = plan.spec_at(&p, plan.seed);
            let Ok(budget) = job_kind.parse(&spec).and_then(|p| p.budget()) else {
                continue;
            };
            if let Err(fe) = check_budget(&budget, limits, "template") {
                return Err(vec![FieldError::new(
                    fe.field,
                    format!(
                        "at {label} around {centre_label} ({}): {}",
                        fmt_point(&p),
                        fe.message
                    ),
                )]);
            }
        }
    }
    Ok(plan)
}

/// The Box–Behnken boxes a checked plan may run: `(label, centre, half range)` around every
/// steepest-path point (any may turn out closest to the target), or the one stated box.
fn design_boxes(plan: &CampaignPlan) -> Vec<(String, Vec<f64>, Vec<f64>)> {
    match (plan.path(), &plan.steepest) {
        (Some(path), Some(s)) => {
            let half = plan
                .box_behnken
                .half_range
                .clone()
                .unwrap_or_else(|| s.step.iter().map(|d| d.abs()).collect());
            path.into_iter()
                .enumerate()
                .map(|(i, p)| (format!("steepest point {}", i + 1), p, half.clone()))
                .collect()
        }
        _ => match (&plan.box_behnken.centre, &plan.box_behnken.half_range) {
            (Some(c), Some(h)) => vec![("the design centre".into(), c.clone(), h.clone())],
            _ => Vec::new(),
        },
    }
}

pub fn fmt_point(p: &[f64]) -> String {
    p.iter()
        .map(|x| format!("{x:.6}"))
        .collect::<Vec<_>>()
        .join(", ")
}
