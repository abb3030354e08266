//! `/api/v1/parameter-sets`, `/api/v1/measurements` and `/api/v1/tokens`: the stored records
//! around calibration (versioned parameter sets with lineage, lab measurements) and token
//! management (admin).

use axum::Json;
use axum::body::Bytes;
use axum::extract::State;
use axum::extract::rejection::BytesRejection;
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde::de::DeserializeOwned;
use serde_json::{Value, json};

use super::error::ApiError;
use super::extract::{ApiPath, ApiQuery, integral, json_body};
use super::state::AppState;
use crate::jobs::FieldError;
use crate::jobs::submission::serde_field_error;
use crate::store::{NewMeasurement, NewParameterSet, Role};

/// `body` as `T`, every type error a 422 naming its field as a dotted path (`items[0].sd`).
fn typed<T: DeserializeOwned>(body: &Value) -> Result<T, ApiError> {
    serde_path_to_error::deserialize(body)
        .map_err(|e| ApiError::Invalid(vec![serde_field_error(&e, "")]))
}

/// A name-like string: non-empty, at most 200 characters.
fn check_name(v: &str, field: String, errors: &mut Vec<FieldError>) {
    if v.trim().is_empty() || v.chars().count() > 200 {
        errors.push(FieldError::new(
            field,
            "must be a non-empty string of at most 200 characters",
        ));
    }
}

/// `POST /parameter-sets`. Typed, so a mistyped field (`"source": 42`) is a 422 and never a
/// silently stored default.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ParameterSetBody {
    name: String,
    params: serde_json::Map<String, Value>,
    #[serde(default)]
    parent_id: Option<serde_json::Number>,
    #[serde(default)]
    source: Option<String>,
    #[serde(default)]
    note: Option<String>,
}

pub async fn create_parameter_set(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let body = json_body(&headers, body, state.config.limits.max_body_bytes)?;
    let b: ParameterSetBody = typed(&body)?;
    let mut errors = Vec::new();
    check_name(&b.name, "name".into(), &mut errors);
    if let Some(src) = &b.source {
        check_name(src, "source".into(), &mut errors);
    }
    if b.note.as_ref().is_some_and(|n| n.chars().count() > 10_000) {
        errors.push(FieldError::new("note", "must be at most 10000 characters"));
    }
    let parent_id = match &b.parent_id {
        None => None,
        Some(n) => match integral(n) {
            Some(id) if state.store().parameter_set(id).await?.is_some() => Some(id),
            Some(id) => {
                errors.push(FieldError::new(
                    "parent_id",
                    format!("no parameter set with id {id}"),
                ));
                None
            }
            None => {
                errors.push(FieldError::new(
                    "parent_id",
                    format!("must be an integer id, got {n}"),
                ));
                None
            }
        },
    };
    if !errors.is_empty() {
        return Err(ApiError::Invalid(errors));
    }
    let row = state
        .store()
        .insert_parameter_set(&NewParameterSet {
            name: b.name,
            parent_id,
            source: b.source.unwrap_or_else(|| "manual".into()),
            campaign_id: None,
            params: Value::Object(b.params),
            note: b.note,
        })
        .await?;
    Ok((StatusCode::CREATED, Json(json!(row))).into_response())
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NameQuery {
    name: Option<String>,
}

pub async fn list_parameter_sets(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<NameQuery>,
) -> Result<Json<Value>, ApiError> {
    Ok(Json(
        json!({ "items": state.store().list_parameter_sets(q.name.as_deref()).await? }),
    ))
}

pub async fn get_parameter_set(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<Value>, ApiError> {
    let set = state
        .store()
        .parameter_set(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("parameter set {id}")))?;
    let lineage: Vec<Value> = state
        .store()
        .lineage(id)
        .await?
        .iter()
        .map(|s| json!({"id": s.id, "name": s.name, "version": s.version, "source": s.source}))
        .collect();
    let mut v = json!(set);
    v["lineage"] = json!(lineage);
    Ok(Json(v))
}

/// `POST /measurements`: `{"items": [...]}`, each item typed (a mistyped `sd`, `n` or `source`
/// is a 422 naming `items[i].<field>`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MeasurementsBody {
    items: Vec<MeasurementBody>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MeasurementBody {
    experiment: String,
    quantity: String,
    value: f64,
    unit: String,
    #[serde(default)]
    sd: Option<f64>,
    #[serde(default)]
    n: Option<serde_json::Number>,
    #[serde(default)]
    condition: Option<serde_json::Map<String, Value>>,
    #[serde(default)]
    source: Option<String>,
}

/// Largest replicate count `n` of one measurement (a lab sample size, not a data set size).
const MAX_SAMPLE_SIZE: i64 = 1_000_000_000;

pub async fn create_measurements(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let body = json_body(&headers, body, state.config.limits.max_body_bytes)?;
    let b: MeasurementsBody = typed(&body)?;
    if b.items.is_empty() {
        return Err(ApiError::invalid(
            "items",
            "required: a non-empty array of measurements",
        ));
    }
    let mut errors = Vec::new();
    let mut ms = Vec::with_capacity(b.items.len());
    for (i, m) in b.items.into_iter().enumerate() {
        let p = format!("items[{i}].");
        check_name(&m.experiment, format!("{p}experiment"), &mut errors);
        check_name(&m.quantity, format!("{p}quantity"), &mut errors);
        check_name(&m.unit, format!("{p}unit"), &mut errors);
        if let Some(src) = &m.source {
            check_name(src, format!("{p}source"), &mut errors);
        }
        if !m.value.is_finite() {
            errors.push(FieldError::new(
                format!("{p}value"),
                "must be a finite number",
            ));
        }
        if m.sd.is_some_and(|s| !(s >= 0.0 && s.is_finite())) {
            errors.push(FieldError::new(
                format!("{p}sd"),
                "must be a finite number ≥ 0",
            ));
        }
        let n = match &m.n {
            None => None,
            Some(x) => match integral(x) {
                Some(n) if (1..=MAX_SAMPLE_SIZE).contains(&n) => Some(n),
                _ => {
                    errors.push(FieldError::new(
                        format!("{p}n"),
                        format!("must be an integer in [1, {MAX_SAMPLE_SIZE}], got {x}"),
                    ));
                    None
                }
            },
        };
        ms.push(NewMeasurement {
            experiment: m.experiment,
            quantity: m.quantity,
            value: m.value,
            unit: m.unit,
            sd: m.sd,
            n,
            condition: Value::Object(m.condition.unwrap_or_default()),
            source: m.source,
        });
    }
    if !errors.is_empty() {
        return Err(ApiError::Invalid(errors));
    }
    let ids = state.store().insert_measurements(&ms).await?;
    Ok((StatusCode::CREATED, Json(json!({ "ids": ids }))).into_response())
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasurementQuery {
    experiment: Option<String>,
    quantity: Option<String>,
}

pub async fn list_measurements(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<MeasurementQuery>,
) -> Result<Json<Value>, ApiError> {
    Ok(Json(
        json!({ "items": state.store().list_measurements(q.experiment.as_deref(), q.quantity.as_deref()).await? }),
    ))
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TokenBody {
    name: String,
    role: String,
}

pub async fn create_token(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let body = json_body(&headers, body, state.config.limits.max_body_bytes)?;
    let b: TokenBody = typed(&body)?;
    let mut errors = Vec::new();
    check_name(&b.name, "name".into(), &mut errors);
    let role = Role::parse(&b.role);
    if role.is_none() {
        errors.push(FieldError::new(
            "role",
            "must be one of read, submit, admin",
        ));
    }
    let (Some(role), true) = (role, errors.is_empty()) else {
        return Err(ApiError::Invalid(errors));
    };
    if !state.auth_enforced().await? {
        check_bootstrap(&state, &headers)?;
    }
    let (token, row) = state.store().create_token(&b.name, role).await?;
    Ok((
        StatusCode::CREATED,
        Json(json!({ "token": token, "id": row.id, "name": row.name, "role": row.role })),
    )
        .into_response())
}

/// The first token: while no token was ever created the API is open, so creating one over HTTP
/// would let any caller — or any page that got a request through — take the server. It needs the
/// configured `auth.bootstrap_secret` as bearer token; without one, the first token comes from
/// `demcal token create` on the server's machine.
fn check_bootstrap(state: &AppState, headers: &HeaderMap) -> Result<(), ApiError> {
    let secret = state.config.auth.bootstrap_secret.as_bytes();
    let presented = super::auth::bearer(headers).unwrap_or("").as_bytes();
    let matches = !secret.is_empty()
        && presented.len() == secret.len()
        && presented
            .iter()
            .zip(secret)
            .fold(0u8, |acc, (a, b)| acc | (a ^ b))
            == 0;
    if matches {
        Ok(())
    } else {
        Err(ApiError::BootstrapRequired)
    }
}

pub async fn list_tokens(State(state): State<AppState>) -> Result<Json<Value>, ApiError> {
    Ok(Json(json!({ "items": state.store().list_tokens().await? })))
}

pub async fn revoke_token(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
) -> Result<StatusCode, ApiError> {
    if state.store().revoke_token(id).await? {
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(ApiError::NotFound(format!("active token {id}")))
    }
}
