//! `/api/v1/jobs`: submit, list, inspect, cancel, fetch the result and its plot.

use axum::Json;
use axum::body::Bytes;
use axum::extract::State;
use axum::extract::rejection::BytesRejection;
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use serde::Deserialize;
use serde_json::{Value, json};

use super::error::ApiError;
use super::extract::{
    ApiPath, ApiQuery, Page, idempotency_key, opt_timestamp, submission_body, timestamp,
};
use super::state::AppState;
use crate::jobs::check_job;
use crate::store::{CancelOutcome, JobFilter, JobRow, JobStatus, RunRow};

/// The public view of a job (`spec` only when `with_spec`).
pub fn job_view(job: &JobRow, with_spec: bool) -> Value {
    let base = format!("/api/v1/jobs/{}", job.id);
    let mut v = json!({
        "id": job.id,
        "kind": job.kind,
        "status": job.status,
        "progress": job.progress,
        "priority": job.priority,
        "attempt": job.attempt,
        "crash_count": job.crash_count,
        "cancel_requested": job.cancel_requested,
        "campaign_id": job.campaign_id,
        "input_hash": job.input_hash,
        "error": job.error,
        "created_at": timestamp(job.created_at),
        "started_at": opt_timestamp(job.started_at),
        "finished_at": opt_timestamp(job.finished_at),
        "updated_at": timestamp(job.updated_at),
        "links": { "self": base, "result": format!("{base}/result"), "plot": format!("{base}/plot.svg"), "report": format!("{base}/report") },
    });
    if with_spec {
        v["spec"] = job.spec.clone();
    }
    v
}

pub async fn submit(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let key = idempotency_key(&headers)?;
    let body = submission_body(&headers, body, state.config.limits.max_body_bytes)?;
    if body.get("kind").and_then(Value::as_str) == Some(crate::jobs::campaign::KIND) {
        return super::campaigns::create_from_job_body(&state, key, &body).await;
    }
    state.admission.check_queue_depth(state.store()).await?;
    let checked = match checked_off_runtime(&state, body).await? {
        Ok(c) => c,
        Err(fields) => {
            state.queue.metrics.count_submission(false);
            return Err(ApiError::Invalid(fields));
        }
    };
    let (job, created) = state.queue.submit(checked, key).await?;
    state.queue.metrics.count_submission(true);
    let status = if created {
        state.admission.note_queued(1);
        StatusCode::CREATED
    } else {
        StatusCode::OK
    };
    Ok((
        status,
        [(header::LOCATION, format!("/api/v1/jobs/{}", job.id))],
        Json(job_view(&job, false)),
    )
        .into_response())
}

type Checked = Result<crate::jobs::CheckedJob, Vec<crate::jobs::FieldError>>;

/// [`check_job`] on a blocking thread: validation may build an experiment (a scene's spheres,
/// bounded by the budget), which must not hold up the runtime's threads that answer requests.
/// A job whose kind states a heavy budget ([`super::admission::HEAVY_PARTICLES`]) — or whose
/// budget cannot be read before the full check — is checked only in a validation slot
/// ([`super::admission`]); a light one right away. A panic in it is this request's 500, nothing
/// more.
async fn checked_off_runtime(state: &AppState, body: Value) -> Result<Checked, ApiError> {
    let registry = state.queue.registry.clone();
    let limits = state.config.limits.clone();
    let failed =
        |e: tokio::task::JoinError| ApiError::Internal(format!("checking a job failed: {e}"));
    let light = tokio::task::spawn_blocking(move || {
        if is_light(&body, &registry) {
            Ok(check_job(&body, &registry, &limits))
        } else {
            Err((body, registry, limits))
        }
    })
    .await
    .map_err(failed)?;
    match light {
        Ok(checked) => Ok(checked),
        Err((body, registry, limits)) => {
            let _slot = state.admission.validation_slot().await?;
            tokio::task::spawn_blocking(move || check_job(&body, &registry, &limits))
                .await
                .map_err(failed)
        }
    }
}

/// Whether the job's kind states a budget below [`super::admission::HEAVY_PARTICLES`]: its parse
/// (which builds nothing) and budget, on the spec as [`check_job`] will see it.
fn is_light(body: &Value, registry: &crate::jobs::Registry) -> bool {
    let Some(kind) = body
        .get("kind")
        .and_then(Value::as_str)
        .and_then(|k| registry.get(k))
    else {
        return true;
    };
    let Some(Value::Object(spec)) = body.get("spec") else {
        return true;
    };
    let mut spec = spec.clone();
    if kind.experiment_field() && !spec.contains_key("experiment") {
        spec.insert("experiment".into(), Value::String(kind.name().to_string()));
    }
    kind.parse(&Value::Object(spec))
        .and_then(|p| p.budget())
        .is_ok_and(|b| b.particles < super::admission::HEAVY_PARTICLES)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ListQuery {
    status: Option<String>,
    kind: Option<String>,
    campaign_id: Option<String>,
    limit: Option<String>,
    offset: Option<String>,
}

pub async fn list(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<ListQuery>,
) -> Result<Json<Value>, ApiError> {
    let (limit, offset) = Page {
        limit: q.limit,
        offset: q.offset,
    }
    .checked(state.config.limits.max_page_size)?;
    let status = q
        .status
        .as_deref()
        .map(|s| {
            JobStatus::parse(s).ok_or_else(|| ApiError::BadParameter {
                field: "status".into(),
                message: "one of queued, running, succeeded, failed, cancelled".into(),
            })
        })
        .transpose()?;
    let filter = JobFilter {
        status,
        kind: q.kind,
        campaign_id: q.campaign_id,
    };
    let (jobs, total) = state.store().list_jobs(&filter, limit, offset).await?;
    Ok(Json(json!({
        "items": jobs.iter().map(|j| job_view(j, false)).collect::<Vec<_>>(),
        "total": total, "limit": limit, "offset": offset,
    })))
}

async fn find(state: &AppState, id: &str) -> Result<JobRow, ApiError> {
    state
        .store()
        .job(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("job {id}")))
}

/// The stored run of a succeeded job; 409 with `not_yet` (e.g. "no result") while it is not.
async fn succeeded_run(
    state: &AppState,
    id: &str,
    job: &JobRow,
    not_yet: &str,
) -> Result<RunRow, ApiError> {
    if job.status != JobStatus::Succeeded {
        return Err(ApiError::Conflict(format!(
            "job {id} is {}; {not_yet}",
            job.status.as_str()
        )));
    }
    state
        .store()
        .run(id)
        .await?
        .ok_or_else(|| ApiError::Internal(format!("succeeded job {id} has no run row")))
}

pub async fn get(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<Value>, ApiError> {
    Ok(Json(job_view(&find(&state, &id).await?, true)))
}

pub async fn cancel(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, ApiError> {
    match state.queue.cancel(&id).await? {
        None => Err(ApiError::NotFound(format!("job {id}"))),
        Some(CancelOutcome::Cancelled(job)) => {
            Ok((StatusCode::OK, Json(job_view(&job, false))).into_response())
        }
        Some(CancelOutcome::Requested(job)) => {
            Ok((StatusCode::ACCEPTED, Json(job_view(&job, false))).into_response())
        }
        Some(CancelOutcome::AlreadyFinished(job)) => Err(ApiError::Conflict(format!(
            "job {id} already finished ({})",
            job.status.as_str()
        ))),
    }
}

/// The stored result of a succeeded job, exactly as `demcal run` prints it.
pub async fn result(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<Value>, ApiError> {
    let job = find(&state, &id).await?;
    let why = job
        .error
        .as_deref()
        .map(|e| format!(": {e}"))
        .unwrap_or_default();
    let run = succeeded_run(&state, &id, &job, &format!("no result{why}")).await?;
    Ok(Json(run.result))
}

pub async fn plot(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, ApiError> {
    let job = find(&state, &id).await?;
    let run = succeeded_run(&state, &id, &job, "nothing to plot yet").await?;
    let kind = state
        .queue
        .registry
        .get(&job.kind)
        .ok_or_else(|| ApiError::NotFound(format!("plot for kind {}", job.kind)))?;
    let svg = kind
        .plot(&run.result)
        .ok_or_else(|| ApiError::NotFound(format!("plot for job {id} (its kind draws none)")))?;
    Ok(([(header::CONTENT_TYPE, "image/svg+xml")], svg).into_response())
}

/// The HTML report page of a succeeded `gap` job ([`super::gap_report`]); other kinds have none
/// (404), a gap job that has not succeeded has none yet (409).
pub async fn report(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Html<String>, ApiError> {
    let job = find(&state, &id).await?;
    if job.kind != "gap" {
        return Err(ApiError::NotFound(format!(
            "report for job {id} (a {} job; report pages exist for gap jobs)",
            job.kind
        )));
    }
    let run = succeeded_run(&state, &id, &job, "no report yet").await?;
    Ok(Html(super::gap_report::render(&id, &run.result)))
}
