//! `/api/v1/campaigns`: create (also reachable as `POST /jobs` with `kind = "campaign"`), list,
//! inspect (stage, runs, fits, optimum, verification), cancel, and the HTML report.

use axum::Json;
use axum::body::Bytes;
use axum::extract::State;
use axum::extract::rejection::BytesRejection;
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use serde_json::{Value, json};

use super::error::ApiError;
use super::extract::{
    ApiPath, ApiQuery, Page, idempotency_key, opt_timestamp, submission_body, timestamp,
};
use super::state::AppState;
use crate::jobs::campaign::{Campaign, check_plan, new_campaign};
use crate::store::{CampaignRow, DoeRunRow, JobStatus};

fn summary(c: &CampaignRow) -> Value {
    let base = format!("/api/v1/campaigns/{}", c.id);
    json!({
        "id": c.id, "name": c.name, "kind": c.kind, "status": c.status, "stage": c.stage, "error": c.error,
        "created_at": timestamp(c.created_at), "updated_at": timestamp(c.updated_at), "finished_at": opt_timestamp(c.finished_at),
        "links": { "self": base, "report": format!("{base}/report"), "jobs": format!("/api/v1/jobs?campaign_id={}", c.id) },
    })
}

pub fn run_view(r: &DoeRunRow) -> Value {
    json!({
        "stage": r.stage, "run_order": r.run_order + 1, "label": r.label, "coded": r.coded, "actual": r.actual,
        "seed": r.seed, "job_id": r.job_id, "job_status": r.job_status, "job_error": r.job_error, "responses": r.responses,
    })
}

async fn create(
    state: &AppState,
    key: Option<String>,
    plan_body: &Value,
) -> Result<Response, ApiError> {
    // Off the runtime's threads and in a validation slot (every design point's spec is checked,
    // and may be built), and a panic in the check is this request's 500.
    let (registry, limits, body) = (
        state.queue.registry.clone(),
        state.config.limits.clone(),
        plan_body.clone(),
    );
    state.admission.check_queue_depth(state.store()).await?;
    let slot = state.admission.validation_slot().await?;
    let plan = tokio::task::spawn_blocking(move || check_plan(&body, &registry, &limits))
        .await
        .map_err(|e| ApiError::Internal(format!("checking a plan failed: {e}")))?
        .map_err(ApiError::Invalid)?;
    drop(slot);
    let request_hash =
        crate::provenance::input_hash(&serde_json::to_value(&plan).unwrap_or(Value::Null));
    let (c, runs) =
        new_campaign(&plan, key, request_hash).map_err(|e| ApiError::invalid("box_behnken", e))?;
    let (row, created) = state.store().create_campaign(&c, &runs).await?;
    if created {
        state.queue.wake_workers();
    }
    let mut body = summary(&row);
    body["runs_planned"] = json!(plan.run_count());
    let status = if created {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    };
    Ok((
        status,
        [(header::LOCATION, format!("/api/v1/campaigns/{}", row.id))],
        Json(body),
    )
        .into_response())
}

pub async fn submit(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let key = idempotency_key(&headers)?;
    let body = submission_body(&headers, body, state.config.limits.max_body_bytes)?;
    create(&state, key, &body).await
}

/// `POST /jobs` with `{"kind": "campaign", "spec": <plan>}`.
pub async fn create_from_job_body(
    state: &AppState,
    key: Option<String>,
    body: &Value,
) -> Result<Response, ApiError> {
    let Some(obj) = body.as_object() else {
        return Err(ApiError::invalid("body", "must be a JSON object"));
    };
    if let Some(k) = obj.keys().find(|k| !matches!(k.as_str(), "kind" | "spec")) {
        return Err(ApiError::invalid(
            k.clone(),
            "unknown field; allowed: kind, spec",
        ));
    }
    let plan = obj
        .get("spec")
        .ok_or_else(|| ApiError::invalid("spec", "required: the campaign plan"))?;
    create(state, key, plan).await.map_err(|e| match e {
        ApiError::Invalid(fields) => ApiError::Invalid(
            fields
                .into_iter()
                .map(|f| crate::jobs::FieldError::new(format!("spec.{}", f.field), f.message))
                .collect(),
        ),
        other => other,
    })
}

pub async fn list(
    State(state): State<AppState>,
    ApiQuery(page): ApiQuery<Page>,
) -> Result<Json<Value>, ApiError> {
    let (limit, offset) = page.checked(state.config.limits.max_page_size)?;
    let (rows, total) = state.store().list_campaigns(limit, offset).await?;
    Ok(Json(
        json!({ "items": rows.iter().map(summary).collect::<Vec<_>>(), "total": total, "limit": limit, "offset": offset }),
    ))
}

/// The stored campaign, plan and state decoded.
pub async fn load(state: &AppState, id: &str) -> Result<Campaign, ApiError> {
    let c = state
        .store()
        .campaign(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("campaign {id}")))?;
    Campaign::parse(c).map_err(|e| ApiError::Internal(e.to_string()))
}

/// Everything stored about a campaign.
pub async fn detail(
    state: &AppState,
    id: &str,
) -> Result<(Campaign, Vec<DoeRunRow>, Vec<(String, Value)>), ApiError> {
    let c = load(state, id).await?;
    let runs = state.store().doe_runs(id).await?;
    let fits = state.store().fits(id).await?;
    Ok((c, runs, fits))
}

pub async fn get(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<Value>, ApiError> {
    let (c, runs, fits) = detail(&state, &id).await?;
    let mut v = summary(&c.row);
    let done = runs
        .iter()
        .filter(|r| r.job_status == JobStatus::Succeeded)
        .count();
    v["progress"] = json!({ "runs_total": runs.len(), "runs_succeeded": done });
    v["plan"] = c.row.plan.clone();
    let st = &c.state;
    v["steepest"] = json!(st.steepest);
    v["box_behnken"] = json!(st.box_behnken);
    v["optimum"] = json!(st.optimum);
    v["target_set"] = json!(st.target_set);
    v["verification"] = json!(st.verification);
    v["no_heap_runs"] = json!(st.no_heap_runs);
    v["infeasible"] = json!(st.infeasible);
    v["replacements"] = json!(st.replacements);
    v["sequential"] = json!(st.sequential);
    v["runs"] = json!(runs.iter().map(run_view).collect::<Vec<_>>());
    v["fits"] = Value::Object(fits.into_iter().collect());
    Ok(Json(v))
}

pub async fn cancel(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, ApiError> {
    let Some(c) = state.store().campaign(&id).await? else {
        return Err(ApiError::NotFound(format!("campaign {id}")));
    };
    match state.store().cancel_campaign(&id).await? {
        Some(running) => {
            state.queue.flag_running(&running);
            let c = state.store().campaign(&id).await?.unwrap_or(c);
            let mut v = summary(&c);
            v["running_jobs_stopping"] = json!(running);
            Ok((StatusCode::OK, Json(v)).into_response())
        }
        None => Err(ApiError::Conflict(format!(
            "campaign {id} already finished ({})",
            c.status.as_str()
        ))),
    }
}

pub async fn report(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Html<String>, ApiError> {
    let (c, runs, fits) = detail(&state, &id).await?;
    Ok(Html(super::report::render(&c, &runs, &fits)))
}
