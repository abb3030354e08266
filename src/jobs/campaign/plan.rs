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
    /// Runs per design point, each on its own seed (1 = the paper's design). Replicates measure
    /// the seed noise the fit's ANOVA compares the lack of fit with.
    #[serde(default = "one_usize")]
    pub replicates: usize,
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
fn one_usize() -> usize {
    1
}

impl Default for BoxBehnkenPlan {
    fn default() -> Self {
        BoxBehnkenPlan {
            centre_points: 5,
            replicates: 1,
            centre: None,
            half_range: None,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct VerificationPlan {
    /// Runs at the optimum, each with its own fresh seed (default 10: with a seed sd of 2° the
    /// mean of 10 is known to ±1.4°, 95 %).
    #[serde(default = "ten")]
    pub replicates: usize,
    /// Confidence of the prediction interval the mean of the replicates is checked against.
    #[serde(default = "confidence")]
    pub confidence: f64,
}

fn confidence() -> f64 {
    0.95
}
fn ten() -> usize {
    10
}

impl Default for VerificationPlan {
    fn default() -> Self {
        VerificationPlan {
            replicates: 10,
            confidence: 0.95,
        }
    }
}

/// The sequential stage (docs/doe.md, "Sequential stage"): after the one-shot design, a noisy root
/// search along one factor for the setting whose mean response meets the target, verified on
/// fresh seeds, repeated until a verification passes or the run budget is spent.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SequentialPlan {
    /// `false` ends the campaign after the one-shot verification (the paper's method). Default:
    /// on for a plan with one response (the stage calibrates one response), off otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub enabled: Option<bool>,
    /// The factor the search moves; default the one with the largest effect on the first
    /// response at the one-shot optimum. The others stay at the optimum.
    #[serde(default)]
    pub factor: Option<String>,
    /// Seeds per probe point.
    #[serde(default = "four")]
    pub replicates: usize,
    /// Runs the stage may make per target, verifications and replacement pours included.
    #[serde(default = "forty")]
    pub max_runs: usize,
    /// The range the searched factor may take (actual units); default the design box widened to
    /// twice its half range on each side (and whatever the experiment's validation allows).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bounds: Option<[f64; 2]>,
}

fn four() -> usize {
    4
}
fn forty() -> usize {
    40
}

impl Default for SequentialPlan {
    fn default() -> Self {
        SequentialPlan {
            enabled: None,
            factor: None,
            replicates: 4,
            max_runs: 40,
            bounds: None,
        }
    }
}

/// One more measured value of the first response, calibrated on the same path and design: the
/// Korla layers share one soil model and differ only in their measured angle, so one campaign
/// calibrates all four (`configs/campaign_korla.toml`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TargetPlan {
    /// Name of the target (`0-50`); its parameter set is `<campaign name>-<target name>`.
    pub name: String,
    /// The measured value.
    pub value: f64,
    /// Verification tolerance; default the response's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tolerance: Option<f64>,
    /// Template fields this target's own runs and parameter set carry (JSON pointer → value),
    /// e.g. `{"/layer" = "50-100"}`. They label the target; they must not change the physics
    /// the shared design measured.
    #[serde(default, skip_serializing_if = "serde_json::Map::is_empty")]
    pub set: serde_json::Map<String, Value>,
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
    #[serde(default)]
    pub sequential: SequentialPlan,
    /// Several targets of the first response (one calibration each, sharing path and design);
    /// empty = the response's own target.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub targets: Vec<TargetPlan>,
    /// Base seed; run seeds are `seed + stage·1000 + run order`.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Free text stored with the campaign.
    #[serde(default)]
    pub note: Option<String>,
    /// What a run whose heap did not form does to the campaign (`lab::heap`).
    #[serde(default)]
    pub no_heap: NoHeapPolicy,
    /// Replacement pours of a run whose heap did not form, under `no_heap = "replace"`.
    #[serde(default = "three_usize")]
    pub no_heap_replacements: usize,
}

fn three_usize() -> usize {
    3
}

/// A repose run without a cone is a failed measurement, never an angle (docs/repose.md, "Heaps
/// that did not form"); the plan says whether the campaign stops on it or goes on without it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoHeapPolicy {
    /// The run is poured again on a replacement seed, up to `no_heap_replacements` times; a
    /// point where every pour fails is recorded as infeasible with its causes and kept out of
    /// the analysis (default).
    #[default]
    Replace,
    /// The campaign fails, naming the run and the cause.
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

    /// The spec of a run of one target: [`Self::spec_at`] with the target's `set` fields.
    pub fn target_spec_at(&self, target: Option<&TargetPlan>, actual: &[f64], seed: u64) -> Value {
        let mut spec = self.spec_at(actual, seed);
        for (pointer, v) in target.map(|t| &t.set).into_iter().flatten() {
            if let Some(slot) = spec.pointer_mut(pointer) {
                *slot = v.clone();
            }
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
        let last = if self.sequential_enabled() {
            self.sequential
                .max_runs
                .saturating_mul(self.calibration_targets().len())
        } else {
            self.verification.replicates
        };
        self.steepest
            .as_ref()
            .map_or(0, |s| s.points)
            .saturating_add(bbd.saturating_mul(self.box_behnken.replicates))
            .saturating_add(last)
    }

    /// Whether the sequential stage runs (see [`SequentialPlan::enabled`]).
    pub fn sequential_enabled(&self) -> bool {
        self.sequential.enabled.unwrap_or(self.responses.len() == 1)
    }

    /// The calibrations this plan runs: each `targets` entry, or the first response's own target
    /// (named after the campaign).
    pub fn calibration_targets(&self) -> Vec<TargetPlan> {
        let first = &self.responses[..self.responses.len().min(1)];
        if self.targets.is_empty() {
            first
                .iter()
                .map(|r| TargetPlan {
                    name: self.name.clone(),
                    value: r.target,
                    tolerance: r.tolerance,
                    set: serde_json::Map::new(),
                })
                .collect()
        } else {
            self.targets.clone()
        }
    }

    /// The verification tolerance of a target: its own, the first response's, or 1 % of it.
    pub fn tolerance_of(&self, t: &TargetPlan) -> f64 {
        t.tolerance
            .or_else(|| self.responses.first().and_then(|r| r.tolerance))
            .unwrap_or(0.01 * t.value.abs().max(1e-12))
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
    if !(1..=5).contains(&plan.box_behnken.replicates) {
        err(
            &mut errors,
            "box_behnken.replicates".into(),
            "must be in [1, 5]".into(),
        );
    }
    check_sequential(&plan, &mut errors);
    if !(0..=10).contains(&plan.no_heap_replacements) {
        err(
            &mut errors,
            "no_heap_replacements".into(),
            "must be in [0, 10]".into(),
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
        // The field that sets most of the count: the search budget when there is a search.
        let field = if plan.sequential_enabled() {
            "sequential.max_runs"
        } else {
            "verification.replicates"
        };
        return Err(vec![FieldError::new(
            field,
            format!(
                "the plan makes up to {} runs; this server allows at most {} per campaign (limits.max_campaign_runs)",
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

/// The sequential stage and the targets: a known factor, sizes in range, one response when
/// several targets share the design, distinct finite targets.
fn check_sequential(plan: &CampaignPlan, errors: &mut Vec<FieldError>) {
    let q = &plan.sequential;
    if let Some(f) = &q.factor
        && !plan.factors.iter().any(|g| &g.name == f)
    {
        errors.push(FieldError::new(
            "sequential.factor",
            format!(
                "{f:?} is not a factor of this plan (one of: {})",
                plan.factor_names().join(", ")
            ),
        ));
    }
    if !(2..=20).contains(&q.replicates) {
        errors.push(FieldError::new(
            "sequential.replicates",
            "must be in [2, 20]: the seed noise is measured from the replicates",
        ));
    }
    let least = q.replicates + plan.verification.replicates;
    if q.max_runs < least || q.max_runs > 500 {
        errors.push(FieldError::new(
            "sequential.max_runs",
            format!(
                "must be in [{least}, 500]: at least one probe ({}) and one verification ({})",
                q.replicates, plan.verification.replicates
            ),
        ));
    }
    if let Some([lo, hi]) = q.bounds
        && !(lo.is_finite() && hi.is_finite() && lo < hi)
    {
        errors.push(FieldError::new(
            "sequential.bounds",
            "must be [low, high] with finite low < high",
        ));
    }
    if q.enabled == Some(true) && plan.responses.len() != 1 {
        errors.push(FieldError::new(
            "sequential.enabled",
            format!(
                "the sequential stage calibrates one response; this plan has {} (set it false for the one-shot method)",
                plan.responses.len()
            ),
        ));
    }
    if !plan.targets.is_empty() && !plan.sequential_enabled() {
        errors.push(FieldError::new(
            "targets",
            "several targets need the sequential stage (sequential.enabled)",
        ));
    }
    if !plan.targets.is_empty() && plan.responses.len() != 1 {
        errors.push(FieldError::new(
            "targets",
            format!(
                "several targets calibrate one response; this plan has {} responses",
                plan.responses.len()
            ),
        ));
    }
    if plan.targets.len() > 8 {
        errors.push(FieldError::new("targets", "at most 8 targets per campaign"));
    }
    for (i, t) in plan.targets.iter().enumerate() {
        if t.name.trim().is_empty() || t.name.chars().count() > 100 {
            errors.push(FieldError::new(
                format!("targets[{i}].name"),
                "must be a non-empty string of at most 100 characters",
            ));
        }
        if plan.targets[..i].iter().any(|u| u.name == t.name) {
            errors.push(FieldError::new(
                format!("targets[{i}].name"),
                format!("{:?} is used twice", t.name),
            ));
        }
        if !t.value.is_finite() {
            errors.push(FieldError::new(
                format!("targets[{i}].value"),
                "must be a finite number",
            ));
        }
        if t.tolerance.is_some_and(|x| !(x > 0.0 && x.is_finite())) {
            errors.push(FieldError::new(
                format!("targets[{i}].tolerance"),
                "must be a positive number",
            ));
        }
        for (pointer, v) in &t.set {
            let field = format!("targets[{i}].set.{pointer}");
            match plan.template.pointer(pointer) {
                None => errors.push(FieldError::new(
                    field,
                    "does not exist in the template (a JSON pointer such as /layer)",
                )),
                Some(old) if std::mem::discriminant(old) != std::mem::discriminant(v) => errors
                    .push(FieldError::new(
                        field,
                        "must have the template value's type",
                    )),
                Some(_) => {}
            }
            if plan.factors.iter().any(|f| &f.path == pointer) || pointer == "/seed" {
                errors.push(FieldError::new(
                    format!("targets[{i}].set.{pointer}"),
                    "is a factor or the seed, which the campaign sets itself",
                ));
            }
        }
    }
}
