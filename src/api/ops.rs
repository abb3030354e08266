//! `/health` and `/metrics` (Prometheus text format 0.0.4): jobs by kind and state, queue depth,
//! running campaigns, submissions, and run durations per kind and outcome.

use std::fmt::Write;

use axum::Json;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde_json::json;

use super::error::ApiError;
use super::state::AppState;
use crate::jobs::metrics::DURATION_BUCKETS_S;
use crate::store::JobStatus;

/// How long `/health` waits for the database before it answers that it timed out: a probe with
/// a 1 s timeout always gets an answer.
pub const HEALTH_DB_TIMEOUT: std::time::Duration = std::time::Duration::from_millis(700);

/// `/health`: 200 when the database answers a trivial query within [`HEALTH_DB_TIMEOUT`], else
/// 503; either way within about that time, with the database's state named (`ok`, `unreachable`:
/// it answered with an error, `timeout`: it did not answer) and `workers`, the simulation slots
/// of *this* process (0 under `--no-local-workers`).
pub async fn health(State(state): State<AppState>) -> Response {
    let db = match tokio::time::timeout(HEALTH_DB_TIMEOUT, state.store().ping()).await {
        Ok(Ok(())) => "ok",
        Ok(Err(e)) => {
            tracing::error!(error = %e, "health check: store unreachable");
            "unreachable"
        }
        Err(_) => {
            tracing::error!(
                timeout_ms = HEALTH_DB_TIMEOUT.as_millis() as u64,
                "health check: store did not answer"
            );
            "timeout"
        }
    };
    let ok = db == "ok";
    let body = Json(json!({
        "status": if ok { "ok" } else { "unavailable" },
        "database": { "state": db, "backend": state.store().backend().as_str() },
        "engine_version": crate::provenance::ENGINE_VERSION,
        "uptime_s": state.started.elapsed().as_secs_f64(),
        "workers": state.queue.local_slots(),
    }));
    if ok {
        body.into_response()
    } else {
        (StatusCode::SERVICE_UNAVAILABLE, body).into_response()
    }
}

pub async fn metrics(
    State(state): State<AppState>,
    headers: axum::http::HeaderMap,
) -> Result<Response, ApiError> {
    if state.config.auth.metrics_need_token && state.auth_enforced().await? {
        super::auth::require_role(
            &state,
            &axum::http::Method::GET,
            &headers,
            crate::store::Role::Read,
        )
        .await?;
    }
    let counts = state.store().job_counts().await?;
    let campaigns = state.store().running_campaign_ids().await?.len();
    let m = &state.queue.metrics;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# HELP demcal_jobs Jobs in the store by kind and state.\n# TYPE demcal_jobs gauge"
    );
    for (kind, status, n) in &counts {
        let _ = writeln!(
            out,
            "demcal_jobs{{kind=\"{kind}\",state=\"{}\"}} {n}",
            status.as_str()
        );
    }
    let depth: i64 = counts
        .iter()
        .filter(|(_, s, _)| *s == JobStatus::Queued)
        .map(|(_, _, n)| n)
        .sum();
    let running: i64 = counts
        .iter()
        .filter(|(_, s, _)| *s == JobStatus::Running)
        .map(|(_, _, n)| n)
        .sum();
    let _ = writeln!(
        out,
        "# HELP demcal_queue_depth Jobs waiting for a worker.\n# TYPE demcal_queue_depth gauge\ndemcal_queue_depth {depth}"
    );
    let _ = writeln!(
        out,
        "# HELP demcal_jobs_running Jobs running now.\n# TYPE demcal_jobs_running gauge\ndemcal_jobs_running {running}"
    );
    let _ = writeln!(
        out,
        "# HELP demcal_workers Simulation worker slots of this process.\n# TYPE demcal_workers gauge\ndemcal_workers {}",
        state.queue.local_slots()
    );
    let _ = writeln!(
        out,
        "# HELP demcal_campaigns_running Campaigns still running.\n# TYPE demcal_campaigns_running gauge\ndemcal_campaigns_running {campaigns}"
    );
    let _ = writeln!(
        out,
        "# HELP demcal_submissions_total Job submissions since start, by outcome.\n# TYPE demcal_submissions_total counter\n\
         demcal_submissions_total{{outcome=\"accepted\"}} {}\ndemcal_submissions_total{{outcome=\"rejected\"}} {}",
        m.submissions.load(std::sync::atomic::Ordering::Relaxed),
        m.rejected_submissions
            .load(std::sync::atomic::Ordering::Relaxed)
    );
    let _ = writeln!(
        out,
        "# HELP demcal_run_duration_seconds Wall time of finished runs since start.\n# TYPE demcal_run_duration_seconds histogram"
    );
    for ((kind, outcome), h) in m.durations() {
        let labels = format!("kind=\"{kind}\",outcome=\"{outcome}\"");
        for (le, n) in DURATION_BUCKETS_S.iter().zip(h.buckets) {
            let _ = writeln!(
                out,
                "demcal_run_duration_seconds_bucket{{{labels},le=\"{le}\"}} {n}"
            );
        }
        let _ = writeln!(
            out,
            "demcal_run_duration_seconds_bucket{{{labels},le=\"+Inf\"}} {}",
            h.count
        );
        let _ = writeln!(out, "demcal_run_duration_seconds_sum{{{labels}}} {}", h.sum);
        let _ = writeln!(
            out,
            "demcal_run_duration_seconds_count{{{labels}}} {}",
            h.count
        );
    }
    Ok((
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        out,
    )
        .into_response())
}
