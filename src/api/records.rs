//! `/api/v1/parameter-sets`, `/api/v1/measurements` and `/api/v1/tokens`: the stored records
//! around calibration (versioned parameter sets with lineage, lab measurements) and token
//! management (admin).

use axum::Json;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{Path, Query, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::{Value, json};

use super::error::ApiError;
use super::extract::json_body;
use super::state::AppState;
use crate::jobs::FieldError;
use crate::store::{NewMeasurement, NewParameterSet, Role};

fn allowed_keys(
    obj: &serde_json::Map<String, Value>,
    allowed: &[&str],
    prefix: &str,
    errors: &mut Vec<FieldError>,
) {
    for k in obj.keys().filter(|k| !allowed.contains(&k.as_str())) {
        errors.push(FieldError::new(
            format!("{prefix}{k}"),
            format!("unknown field; allowed: {}", allowed.join(", ")),
        ));
    }
}

fn name_field(
    obj: &serde_json::Map<String, Value>,
    key: &str,
    field: String,
    errors: &mut Vec<FieldError>,
) -> Option<String> {
    match obj.get(key).and_then(Value::as_str) {
        Some(s) if !s.trim().is_empty() && s.len() <= 200 => Some(s.to_string()),
        _ => {
            errors.push(FieldError::new(
                field,
                "required: a non-empty string of at most 200 characters",
            ));
            None
        }
    }
}

pub async fn create_parameter_set(
    State(state): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let body = json_body(body, state.config.limits.max_body_bytes)?;
    let obj = body
        .as_object()
        .ok_or_else(|| ApiError::invalid("body", "must be a JSON object"))?;
    let mut errors = Vec::new();
    allowed_keys(
        obj,
        &["name", "params", "parent_id", "source", "note"],
        "",
        &mut errors,
    );
    let name = name_field(obj, "name", "name".into(), &mut errors);
    let params = match obj.get("params") {
        Some(p @ Value::Object(_)) => Some(p.clone()),
        _ => {
            errors.push(FieldError::new("params", "required: a JSON object"));
            None
        }
    };
    let parent_id = match obj.get("parent_id") {
        None | Some(Value::Null) => None,
        Some(v) => match v.as_i64() {
            Some(id) => match state.store().parameter_set(id).await? {
                Some(_) => Some(id),
                None => {
                    errors.push(FieldError::new(
                        "parent_id",
                        format!("no parameter set with id {id}"),
                    ));
                    None
                }
            },
            None => {
                errors.push(FieldError::new("parent_id", "must be an integer id"));
                None
            }
        },
    };
    let source = obj
        .get("source")
        .and_then(Value::as_str)
        .unwrap_or("manual")
        .to_string();
    let note = obj.get("note").and_then(Value::as_str).map(str::to_string);
    let (Some(name), Some(params), true) = (name, params, errors.is_empty()) else {
        return Err(ApiError::Invalid(errors));
    };
    let row = state
        .store()
        .insert_parameter_set(&NewParameterSet {
            name,
            parent_id,
            source,
            campaign_id: None,
            params,
            note,
        })
        .await?;
    Ok((StatusCode::CREATED, Json(json!(row))).into_response())
}

#[derive(Debug, Deserialize)]
pub struct NameQuery {
    name: Option<String>,
}

pub async fn list_parameter_sets(
    State(state): State<AppState>,
    Query(q): Query<NameQuery>,
) -> Result<Json<Value>, ApiError> {
    Ok(Json(
        json!({ "items": state.store().list_parameter_sets(q.name.as_deref()).await? }),
    ))
}

pub async fn get_parameter_set(
    State(state): State<AppState>,
    Path(id): Path<i64>,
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

pub async fn create_measurements(
    State(state): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let body = json_body(body, state.config.limits.max_body_bytes)?;
    let items = body
        .get("items")
        .and_then(Value::as_array)
        .filter(|a| !a.is_empty())
        .ok_or_else(|| ApiError::invalid("items", "required: a non-empty array of measurements"))?;
    let mut errors = Vec::new();
    let mut ms = Vec::new();
    for (i, item) in items.iter().enumerate() {
        let p = format!("items[{i}].");
        let Some(obj) = item.as_object() else {
            errors.push(FieldError::new(format!("items[{i}]"), "must be an object"));
            continue;
        };
        allowed_keys(
            obj,
            &[
                "experiment",
                "quantity",
                "value",
                "unit",
                "sd",
                "n",
                "condition",
                "source",
            ],
            &p,
            &mut errors,
        );
        let experiment = name_field(obj, "experiment", format!("{p}experiment"), &mut errors);
        let quantity = name_field(obj, "quantity", format!("{p}quantity"), &mut errors);
        let unit = name_field(obj, "unit", format!("{p}unit"), &mut errors);
        let value = obj
            .get("value")
            .and_then(Value::as_f64)
            .filter(|v| v.is_finite());
        if value.is_none() {
            errors.push(FieldError::new(
                format!("{p}value"),
                "required: a finite number",
            ));
        }
        let sd = obj.get("sd").and_then(Value::as_f64);
        if sd.is_some_and(|s| !(s >= 0.0 && s.is_finite())) {
            errors.push(FieldError::new(
                format!("{p}sd"),
                "must be a finite number ≥ 0",
            ));
        }
        let n = obj.get("n").and_then(Value::as_i64);
        if n.is_some_and(|n| n < 1) {
            errors.push(FieldError::new(format!("{p}n"), "must be an integer ≥ 1"));
        }
        let condition = obj.get("condition").cloned().unwrap_or_else(|| json!({}));
        if !condition.is_object() {
            errors.push(FieldError::new(
                format!("{p}condition"),
                "must be an object",
            ));
        }
        if let (Some(experiment), Some(quantity), Some(unit), Some(value)) =
            (experiment, quantity, unit, value)
        {
            let source = obj
                .get("source")
                .and_then(Value::as_str)
                .map(str::to_string);
            ms.push(NewMeasurement {
                experiment,
                quantity,
                value,
                unit,
                sd,
                n,
                condition,
                source,
            });
        }
    }
    if !errors.is_empty() {
        return Err(ApiError::Invalid(errors));
    }
    let ids = state.store().insert_measurements(&ms).await?;
    Ok((
        StatusCode::CREATED,
        Json(json!({ "ids": ids })).into_response(),
    )
        .into_response())
}

#[derive(Debug, Deserialize)]
pub struct MeasurementQuery {
    experiment: Option<String>,
    quantity: Option<String>,
}

pub async fn list_measurements(
    State(state): State<AppState>,
    Query(q): Query<MeasurementQuery>,
) -> Result<Json<Value>, ApiError> {
    Ok(Json(
        json!({ "items": state.store().list_measurements(q.experiment.as_deref(), q.quantity.as_deref()).await? }),
    ))
}

pub async fn create_token(
    State(state): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let body = json_body(body, state.config.limits.max_body_bytes)?;
    let obj = body
        .as_object()
        .ok_or_else(|| ApiError::invalid("body", "must be a JSON object"))?;
    let mut errors = Vec::new();
    allowed_keys(obj, &["name", "role"], "", &mut errors);
    let name = name_field(obj, "name", "name".into(), &mut errors);
    let role = obj
        .get("role")
        .and_then(Value::as_str)
        .and_then(Role::parse);
    if role.is_none() {
        errors.push(FieldError::new(
            "role",
            "required: one of read, submit, admin",
        ));
    }
    let (Some(name), Some(role), true) = (name, role, errors.is_empty()) else {
        return Err(ApiError::Invalid(errors));
    };
    let (token, row) = state.store().create_token(&name, role).await?;
    Ok((
        StatusCode::CREATED,
        Json(json!({ "token": token, "id": row.id, "name": row.name, "role": row.role })),
    )
        .into_response())
}

pub async fn list_tokens(State(state): State<AppState>) -> Result<Json<Value>, ApiError> {
    Ok(Json(json!({ "items": state.store().list_tokens().await? })))
}

pub async fn revoke_token(
    State(state): State<AppState>,
    Path(id): Path<i64>,
) -> Result<StatusCode, ApiError> {
    if state.store().revoke_token(id).await? {
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(ApiError::NotFound(format!("active token {id}")))
    }
}
