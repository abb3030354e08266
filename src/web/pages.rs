//! The page handlers. Each reads what it shows through [`crate::store::Store`] with bounded
//! queries (a page of rows, counts, or one item), so the time to render does not grow with the
//! store; measured times at 10 000 jobs: docs/perf/dashboard.md.

use std::collections::HashMap;

use axum::Form;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, HeaderValue, Uri, header};
use axum::response::{Html, IntoResponse, Redirect, Response};
use serde_json::{Value, json};

use super::templates;
use super::{Csrf, Viewer, Web, WebError, check_csrf};
use crate::api::auth::SESSION_COOKIE;
use crate::api::extract::ApiPath;
use crate::jobs::campaign::{Campaign, CampaignPlan};
use crate::store::{
    CampaignRow, DoeRunRow, JobFilter, JobRow, JobStatus, ParameterSetRow, Role, RunCounts, now_ms,
};

/// Rows per page of every list.
pub const PAGE_SIZE: i64 = 50;
/// Campaigns shown on the home page.
const HOME_CAMPAIGNS: i64 = 10;
/// Result JSON shown inline on a job's page (the download has all of it).
const RESULT_INLINE_BYTES: usize = 200_000;

/// What every page's template gets: who is looking, the CSRF token, where we are, and the time
/// the page's data was read (the live script asks the feed for changes from then on).
struct Ctx {
    viewer: Viewer,
    csrf: Csrf,
    token: String,
    here: String,
    since: i64,
}

async fn begin(web: &Web, headers: &HeaderMap, uri: &Uri, need: Role) -> Result<Ctx, WebError> {
    let since = now_ms();
    let viewer = Viewer::of(web, headers).await?;
    let here = uri
        .path_and_query()
        .map_or_else(|| uri.path().to_string(), |p| p.as_str().to_string());
    viewer.require(need, &here)?;
    let csrf = Csrf::of(headers);
    let token = csrf.token(web);
    Ok(Ctx {
        viewer,
        csrf,
        token,
        here,
        since,
    })
}

fn render(
    ctx: &Ctx,
    template: &str,
    title: &str,
    vars: minijinja::Value,
) -> Result<Response, WebError> {
    let base = minijinja::context! {
        title => title,
        since => ctx.since,
        auth_on => ctx.viewer.auth_on,
        role => ctx.viewer.role.map(|r| r.as_str()),
        csrf => &ctx.token,
        here => &ctx.here,
        can_cancel => ctx.viewer.can(Role::Submit),
    };
    let html = templates::render(template, minijinja::context! { ..vars, ..base })
        .map_err(|e| WebError::Internal(format!("template {template}: {e:#}")))?;
    let mut resp = Html(html).into_response();
    let h = resp.headers_mut();
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    if let Some(c) = &ctx.csrf.set_cookie {
        h.append(header::SET_COOKIE, c.clone());
    }
    Ok(resp)
}

/// Percent-encoding for a query value.
pub fn urlencode(s: &str) -> String {
    form_urlencoded::byte_serialize(s.as_bytes()).collect()
}

fn utc(ms: i64) -> String {
    chrono::DateTime::from_timestamp_millis(ms)
        .map(|t| t.format("%Y-%m-%d %H:%M:%S").to_string())
        .unwrap_or_default()
}

fn opt_utc(ms: Option<i64>) -> String {
    ms.map(utc).unwrap_or_else(|| "–".into())
}

fn short(id: &str) -> String {
    id.chars().take(8).collect()
}

fn pct(p: f64) -> String {
    format!("{} %", (p.clamp(0.0, 1.0) * 100.0).round())
}

fn job_item(j: &JobRow) -> Value {
    json!({
        "id": j.id, "short": short(&j.id), "kind": j.kind, "status": j.status.as_str(),
        "progress": j.progress, "pct": pct(j.progress), "campaign_id": j.campaign_id,
        "campaign_short": j.campaign_id.as_deref().map(short), "created": utc(j.created_at),
        "error": j.error, "terminal": j.status.is_terminal(),
    })
}

/// One campaign's row; `plan` is `None` when the stored plan no longer parses (the row still
/// shows, with what the store says).
fn campaign_item(c: &CampaignRow, plan: Option<&CampaignPlan>, n: RunCounts) -> Value {
    // The runs the plan makes in all (the later stages' runs are created as it gets there).
    let planned = plan.map_or(0, |p| p.run_count() as i64).max(n.runs_total);
    let note = plan.and_then(|p| p.note.as_deref());
    json!({
        "runs_planned": planned,
        "id": c.id, "name": c.name, "kind": c.kind, "status": c.status.as_str(), "stage": c.stage.as_str(),
        "runs_total": n.runs_total, "runs_succeeded": n.runs_succeeded, "created": utc(c.created_at),
        "finished": opt_utc(c.finished_at), "error": c.error,
        "note": note,
    })
}

/// The role of a parameter set in its lineage, from who made it.
fn set_role(p: &ParameterSetRow) -> &'static str {
    match p.source.as_str() {
        "campaign" => "calibrated",
        "gap" => "extended by gap analysis",
        "manual" => "baseline",
        _ => "stored",
    }
}

fn set_item(p: &ParameterSetRow) -> Value {
    json!({
        "id": p.id, "name": p.name, "version": p.version, "parent_id": p.parent_id, "source": p.source,
        "role": set_role(p), "campaign_id": p.campaign_id, "campaign_short": p.campaign_id.as_deref().map(short),
        "created": utc(p.created_at), "note": p.note,
    })
}

/// The 1-based `page` parameter.
fn page_number(q: &HashMap<String, String>) -> Result<i64, WebError> {
    match q.get("page").map(|s| s.trim()).filter(|s| !s.is_empty()) {
        None => Ok(1),
        Some(s) => s
            .parse::<i64>()
            .ok()
            .filter(|p| (1..=i64::MAX / PAGE_SIZE).contains(p))
            .ok_or_else(|| WebError::BadRequest(format!("page must be an integer ≥ 1, got {s:?}"))),
    }
}

/// Pagination links that keep the other query parameters.
fn pager(path: &str, q: &HashMap<String, String>, page: i64, total: i64) -> Value {
    let pages = ((total + PAGE_SIZE - 1) / PAGE_SIZE).max(1);
    let link = |p: i64| {
        let mut params: Vec<(&String, &String)> = q
            .iter()
            .filter(|(k, v)| *k != "page" && !v.is_empty())
            .collect();
        params.sort();
        let mut s = form_urlencoded::Serializer::new(String::new());
        for (k, v) in params {
            s.append_pair(k, v);
        }
        s.append_pair("page", &p.to_string());
        format!("{path}?{}", s.finish())
    };
    json!({
        "page": page, "pages": pages,
        "prev": (page > 1).then(|| link(page - 1)),
        "next": (page < pages).then(|| link(page + 1)),
    })
}

fn range(page: i64, shown: usize, total: i64) -> (i64, i64) {
    let first = (page - 1) * PAGE_SIZE + 1;
    (first.min(total), (first - 1 + shown as i64).min(total))
}

async fn campaign_items(web: &Web, rows: &[CampaignRow]) -> Result<Vec<Value>, WebError> {
    let ids: Vec<String> = rows.iter().map(|c| c.id.clone()).collect();
    let counts = web.app.store().campaign_run_counts(&ids).await?;
    Ok(rows
        .iter()
        .map(|c| {
            let plan = serde_json::from_value::<CampaignPlan>(c.plan.clone()).ok();
            campaign_item(
                c,
                plan.as_ref(),
                counts.get(&c.id).copied().unwrap_or_default(),
            )
        })
        .collect())
}

async fn jobs_page(
    web: &Web,
    headers: &HeaderMap,
    uri: &Uri,
    q: &HashMap<String, String>,
    home: bool,
) -> Result<Response, WebError> {
    let ctx = begin(web, headers, uri, Role::Read).await?;
    let page = page_number(q)?;
    let nonempty = |k: &str| {
        q.get(k)
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty())
    };
    let status = nonempty("status")
        .map(|s| {
            JobStatus::parse(&s).ok_or_else(|| {
                WebError::BadRequest(format!(
                    "status must be one of queued, running, succeeded, failed, cancelled; got {s:?}"
                ))
            })
        })
        .transpose()?;
    let filter = JobFilter {
        status,
        kind: nonempty("kind"),
        campaign_id: nonempty("campaign_id"),
    };
    let store = web.app.store();
    let (jobs, total) = store
        .list_jobs(&filter, PAGE_SIZE, (page - 1) * PAGE_SIZE)
        .await?;
    let campaigns = if home {
        let (rows, _) = store.list_campaigns(HOME_CAMPAIGNS, 0).await?;
        Some(campaign_items(web, &rows).await?)
    } else {
        None
    };
    let mut kinds: Vec<String> = web.app.queue.registry.names().map(str::to_string).collect();
    kinds.sort();
    let (first, last) = range(page, jobs.len(), total);
    let vars = minijinja::context! {
        jobs => jobs.iter().map(job_item).collect::<Vec<_>>(),
        total => total, first => first, last => last,
        campaigns => campaigns,
        statuses => JobStatus::ALL.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
        kinds => kinds,
        filter => json!({
            "status": filter.status.map(|s| s.as_str()).unwrap_or(""),
            "kind": filter.kind.as_deref().unwrap_or(""),
            "campaign_id": filter.campaign_id.as_deref().unwrap_or(""),
        }),
        pager => pager(if home { "/" } else { "/jobs" }, q, page, total),
    };
    render(
        &ctx,
        "jobs.html",
        if home { "Dashboard" } else { "Jobs" },
        vars,
    )
}

/// `/`: the latest campaigns and the jobs.
pub async fn home(
    State(web): State<Web>,
    headers: HeaderMap,
    uri: Uri,
    Query(q): Query<HashMap<String, String>>,
) -> Result<Response, WebError> {
    jobs_page(&web, &headers, &uri, &q, true).await
}

/// `/jobs?status=&kind=&campaign_id=&page=`.
pub async fn jobs(
    State(web): State<Web>,
    headers: HeaderMap,
    uri: Uri,
    Query(q): Query<HashMap<String, String>>,
) -> Result<Response, WebError> {
    jobs_page(&web, &headers, &uri, &q, false).await
}

async fn find_job(web: &Web, id: &str) -> Result<JobRow, WebError> {
    web.app
        .store()
        .job(id)
        .await?
        .ok_or_else(|| WebError::NotFound(format!("job {id}")))
}

/// Strip anything before `<svg` (an XML declaration) so the plot can be inlined.
fn inline_svg(svg: &str) -> String {
    svg.find("<svg")
        .map_or_else(|| svg.to_string(), |i| svg[i..].to_string())
}

/// The result's top-level numbers, strings and booleans (angle, force, …) for the summary table.
fn result_summary(result: &Value) -> Vec<(String, String)> {
    let Some(obj) = result.as_object() else {
        return Vec::new();
    };
    obj.iter()
        .filter_map(|(k, v)| match v {
            Value::Number(n) => Some((
                k.clone(),
                n.as_f64()
                    .map_or_else(|| n.to_string(), crate::plot::format_value),
            )),
            Value::String(s) if s.len() <= 200 => Some((k.clone(), s.clone())),
            Value::Bool(b) => Some((k.clone(), b.to_string())),
            _ => None,
        })
        .take(30)
        .collect()
}

/// `/jobs/{id}`: the job, its spec, and once it succeeded its result and plot.
pub async fn job(
    State(web): State<Web>,
    headers: HeaderMap,
    uri: Uri,
    Path(id): Path<String>,
) -> Result<Response, WebError> {
    let ctx = begin(&web, &headers, &uri, Role::Read).await?;
    let j = find_job(&web, &id).await?;
    let run = if j.status == JobStatus::Succeeded {
        web.app.store().run(&id).await?
    } else {
        None
    };
    let plot = run.as_ref().and_then(|r| {
        let kind = web.app.queue.registry.get(&j.kind)?;
        kind.plot(&r.result)
            .map(|svg| minijinja::Value::from_safe_string(inline_svg(&svg)))
    });
    let run_view = run.as_ref().map(|r| {
        let text = serde_json::to_string_pretty(&r.result).unwrap_or_default();
        let bytes = text.len();
        let mut cut = bytes.min(RESULT_INLINE_BYTES);
        while !text.is_char_boundary(cut) {
            cut -= 1;
        }
        json!({
            "json": &text[..cut], "truncated": cut < bytes, "shown": cut, "bytes": bytes,
            "wall_time": format!("{:.1} s", r.wall_time_s), "engine_version": r.engine_version,
            "seed": r.seed,
        })
    });
    let mut item = job_item(&j);
    item["attempt"] = json!(j.attempt);
    item["crash_count"] = json!(j.crash_count);
    item["started"] = json!(opt_utc(j.started_at));
    item["finished"] = json!(opt_utc(j.finished_at));
    item["input_hash"] = json!(j.input_hash);
    item["created"] = json!(utc(j.created_at));
    item["spec"] = json!(serde_json::to_string_pretty(&j.spec).unwrap_or_default());
    let vars = minijinja::context! {
        job => item,
        run => run_view,
        summary => run.as_ref().map(|r| result_summary(&r.result)),
        plot => plot,
    };
    render(&ctx, "job.html", &format!("job {}", short(&id)), vars)
}

/// A body the live view re-reads while a campaign runs: never served from a cache.
fn uncached(content_type: &'static str, body: String) -> Response {
    (
        [
            (header::CONTENT_TYPE, content_type),
            (header::CACHE_CONTROL, "no-store"),
        ],
        body,
    )
        .into_response()
}

fn attachment(content_type: &'static str, filename: &str, body: String) -> Response {
    let disposition = HeaderValue::from_str(&format!("attachment; filename=\"{filename}\""))
        .unwrap_or_else(|_| HeaderValue::from_static("attachment"));
    (
        [
            (header::CONTENT_TYPE, HeaderValue::from_static(content_type)),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        body,
    )
        .into_response()
}

/// A file name part made of the id's safe characters only.
fn file_part(id: &str) -> String {
    id.chars()
        .filter(|c| c.is_ascii_alphanumeric() || *c == '-' || *c == '_')
        .take(64)
        .collect()
}

/// `/jobs/{id}/result.json`: the stored result as a download.
pub async fn job_result(
    State(web): State<Web>,
    headers: HeaderMap,
    uri: Uri,
    Path(id): Path<String>,
) -> Result<Response, WebError> {
    begin(&web, &headers, &uri, Role::Read).await?;
    let j = find_job(&web, &id).await?;
    if j.status != JobStatus::Succeeded {
        return Err(WebError::Conflict(format!(
            "job {id} is {}; no result",
            j.status.as_str()
        )));
    }
    let run = web
        .app
        .store()
        .run(&id)
        .await?
        .ok_or_else(|| WebError::Internal(format!("succeeded job {id} has no run row")))?;
    Ok(attachment(
        "application/json",
        &format!("job-{}-result.json", file_part(&id)),
        serde_json::to_string_pretty(&run.result).unwrap_or_default(),
    ))
}

/// A redirect target from a form: a path on this site, else `fallback` (no open redirect).
fn safe_next(next: Option<&String>, fallback: &str) -> String {
    match next {
        Some(n)
            if n.starts_with('/')
                && !n.starts_with("//")
                && !n.starts_with("/\\")
                && !n.chars().any(char::is_control) =>
        {
            n.clone()
        }
        _ => fallback.to_string(),
    }
}

/// `POST /jobs/{id}/cancel` (form: `csrf`, `next`).
pub async fn cancel_job(
    State(web): State<Web>,
    headers: HeaderMap,
    Path(id): Path<String>,
    Form(form): Form<HashMap<String, String>>,
) -> Result<Response, WebError> {
    let here = format!("/jobs/{id}");
    let viewer = Viewer::of(&web, &headers).await?;
    viewer.require(Role::Submit, &here)?;
    check_csrf(&web, &headers, form.get("csrf").map(String::as_str))?;
    match crate::api::jobs::cancel(State(web.app.clone()), ApiPath(id.clone())).await {
        Ok(_) | Err(crate::api::ApiError::Conflict(_)) => {}
        Err(e) => return Err(e.into()),
    }
    Ok(Redirect::to(&safe_next(form.get("next"), &here)).into_response())
}

/// `POST /campaigns/{id}/cancel` (form: `csrf`, `next`): cancels the campaign's remaining runs.
pub async fn cancel_campaign(
    State(web): State<Web>,
    headers: HeaderMap,
    Path(id): Path<String>,
    Form(form): Form<HashMap<String, String>>,
) -> Result<Response, WebError> {
    let here = format!("/campaigns/{id}");
    let viewer = Viewer::of(&web, &headers).await?;
    viewer.require(Role::Submit, &here)?;
    check_csrf(&web, &headers, form.get("csrf").map(String::as_str))?;
    match crate::api::campaigns::cancel(State(web.app.clone()), ApiPath(id.clone())).await {
        Ok(_) | Err(crate::api::ApiError::Conflict(_)) => {}
        Err(e) => return Err(e.into()),
    }
    Ok(Redirect::to(&safe_next(form.get("next"), &here)).into_response())
}

/// `/campaigns?page=`.
pub async fn campaigns(
    State(web): State<Web>,
    headers: HeaderMap,
    uri: Uri,
    Query(q): Query<HashMap<String, String>>,
) -> Result<Response, WebError> {
    let ctx = begin(&web, &headers, &uri, Role::Read).await?;
    let page = page_number(&q)?;
    let (rows, total) = web
        .app
        .store()
        .list_campaigns(PAGE_SIZE, (page - 1) * PAGE_SIZE)
        .await?;
    let (first, last) = range(page, rows.len(), total);
    let vars = minijinja::context! {
        campaigns => campaign_items(&web, &rows).await?,
        total => total, first => first, last => last,
        pager => pager("/campaigns", &q, page, total),
    };
    render(&ctx, "campaigns.html", "Campaigns", vars)
}

async fn campaign_detail(
    web: &Web,
    id: &str,
) -> Result<(Campaign, Vec<DoeRunRow>, Vec<(String, Value)>), WebError> {
    Ok(crate::api::campaigns::detail(&web.app, id).await?)
}

/// `/campaigns/{id}`: the campaign's state and the report's sections, run rows linking to their
/// jobs' pages.
pub async fn campaign(
    State(web): State<Web>,
    headers: HeaderMap,
    uri: Uri,
    Path(id): Path<String>,
) -> Result<Response, WebError> {
    let ctx = begin(&web, &headers, &uri, Role::Read).await?;
    let (c, runs, fits) = campaign_detail(&web, &id).await?;
    let counts = RunCounts {
        runs_total: runs.len() as i64,
        runs_succeeded: runs
            .iter()
            .filter(|r| r.job_status == JobStatus::Succeeded)
            .count() as i64,
        runs_running: runs
            .iter()
            .filter(|r| r.job_status == JobStatus::Running)
            .count() as i64,
        runs_unsuccessful: runs
            .iter()
            .filter(|r| matches!(r.job_status, JobStatus::Failed | JobStatus::Cancelled))
            .count() as i64,
    };
    let store = web.app.store();
    let mut sets = Vec::new();
    for sid in store.parameter_sets_of_campaign(&id).await? {
        if let Some(p) = store.parameter_set(sid).await? {
            sets.push(set_item(&p));
        }
    }
    let body =
        crate::api::report::render_body(&c, &runs, &fits, crate::api::report::Links::Dashboard);
    let vars = minijinja::context! {
        c => campaign_item(&c.row, Some(&c.plan), counts),
        sets => sets,
        body => minijinja::Value::from_safe_string(body),
    };
    render(
        &ctx,
        "campaign.html",
        &format!("campaign {}", c.row.name),
        vars,
    )
}

/// The DOE runs as CSV: one row per run with coded and actual factors, seed, job and responses.
pub fn runs_csv(c: &Campaign, runs: &[DoeRunRow]) -> Result<String, WebError> {
    let factors: Vec<String> = c.plan.factors.iter().map(|f| f.name.clone()).collect();
    let responses: Vec<String> = c.plan.responses.iter().map(|r| r.name.clone()).collect();
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut head = vec!["stage".to_string(), "run".into(), "label".into()];
    head.extend(factors.iter().map(|f| format!("{f}_coded")));
    head.extend(factors.iter().cloned());
    head.extend(["seed".into(), "job_id".into(), "job_status".into()]);
    head.extend(responses.iter().cloned());
    let bad = |e: csv::Error| WebError::Internal(format!("writing CSV: {e}"));
    w.write_record(&head).map_err(bad)?;
    for r in runs {
        let mut rec = vec![
            r.stage.as_str().to_string(),
            (r.run_order + 1).to_string(),
            r.label.clone(),
        ];
        rec.extend(
            (0..factors.len()).map(|i| r.coded.get(i).map_or(String::new(), f64::to_string)),
        );
        rec.extend(
            (0..factors.len()).map(|i| r.actual.get(i).map_or(String::new(), f64::to_string)),
        );
        rec.extend([
            r.seed.to_string(),
            r.job_id.clone(),
            r.job_status.as_str().to_string(),
        ]);
        for name in &responses {
            rec.push(
                r.responses
                    .as_ref()
                    .and_then(|v| v.get(name))
                    .and_then(Value::as_f64)
                    .map_or(String::new(), |x| x.to_string()),
            );
        }
        w.write_record(&rec).map_err(bad)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| WebError::Internal(format!("writing CSV: {e}")))?;
    String::from_utf8(bytes).map_err(|e| WebError::Internal(format!("CSV not UTF-8: {e}")))
}

/// `/campaigns/{id}/runs.csv`.
pub async fn campaign_csv(
    State(web): State<Web>,
    headers: HeaderMap,
    uri: Uri,
    Path(id): Path<String>,
) -> Result<Response, WebError> {
    begin(&web, &headers, &uri, Role::Read).await?;
    let (c, runs, _) = campaign_detail(&web, &id).await?;
    Ok(attachment(
        "text/csv; charset=utf-8",
        &format!("campaign-{}-runs.csv", file_part(&id)),
        runs_csv(&c, &runs)?,
    ))
}

/// `/campaigns/{id}/campaign.json`: what `GET /api/v1/campaigns/{id}` answers, as a download.
pub async fn campaign_json(
    State(web): State<Web>,
    headers: HeaderMap,
    uri: Uri,
    Path(id): Path<String>,
) -> Result<Response, WebError> {
    begin(&web, &headers, &uri, Role::Read).await?;
    let axum::Json(v) =
        crate::api::campaigns::get(State(web.app.clone()), ApiPath(id.clone())).await?;
    Ok(attachment(
        "application/json",
        &format!("campaign-{}.json", file_part(&id)),
        serde_json::to_string_pretty(&v).unwrap_or_default(),
    ))
}

/// `/campaigns/{id}/sequential.json`: the sequential stage's table rows as the campaign page
/// draws them, for `live.js` to refresh in place while the searches run.
pub async fn campaign_sequential_json(
    State(web): State<Web>,
    headers: HeaderMap,
    uri: Uri,
    Path(id): Path<String>,
) -> Result<Response, WebError> {
    begin(&web, &headers, &uri, Role::Read).await?;
    let c = crate::api::campaigns::load(&web.app, &id).await?;
    let body = json!({
        "status": c.row.status.as_str(),
        "stage": c.row.stage,
        "rows": crate::api::report::sequential_rows(&c.state),
    });
    Ok(uncached("application/json", body.to_string()))
}

/// `/campaigns/{id}/sequential/{k}/plot.svg`: target `k`'s search as it stands (probes, local
/// line, bracket, next probe, verifications).
pub async fn campaign_sequential_plot(
    State(web): State<Web>,
    headers: HeaderMap,
    uri: Uri,
    Path((id, k)): Path<(String, usize)>,
) -> Result<Response, WebError> {
    begin(&web, &headers, &uri, Role::Read).await?;
    let c = crate::api::campaigns::load(&web.app, &id).await?;
    let svg = c
        .state
        .sequential
        .get(k)
        .and_then(|s| crate::api::report::sequential_chart(&c.plan, s))
        .ok_or_else(|| WebError::NotFound(format!("campaign {id}'s sequential plot {k}")))?;
    Ok(uncached("image/svg+xml", svg))
}

/// `/parameter-sets`: every set, grouped by name, versions in order.
pub async fn parameter_sets(
    State(web): State<Web>,
    headers: HeaderMap,
    uri: Uri,
) -> Result<Response, WebError> {
    let ctx = begin(&web, &headers, &uri, Role::Read).await?;
    let sets = web.app.store().list_parameter_sets(None).await?;
    let mut groups: Vec<Value> = Vec::new();
    for p in &sets {
        match groups.last_mut() {
            Some(g) if g["name"] == p.name => {
                if let Some(a) = g["sets"].as_array_mut() {
                    a.push(set_item(p));
                }
            }
            _ => groups.push(json!({"name": p.name, "sets": [set_item(p)]})),
        }
    }
    render(
        &ctx,
        "parameter_sets.html",
        "Parameter sets",
        minijinja::context! { groups => groups },
    )
}

/// Leaf values of a JSON object as `(JSON pointer, value)` rows.
fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, String)>) {
    match v {
        Value::Object(m) if !m.is_empty() => {
            for (k, x) in m {
                flatten(&format!("{prefix}/{k}"), x, out);
            }
        }
        other => out.push((
            if prefix.is_empty() {
                "/".into()
            } else {
                prefix.to_string()
            },
            other.to_string(),
        )),
    }
}

/// `/parameter-sets/{id}`: the set's values, its lineage (root first) and the sets derived from it.
pub async fn parameter_set(
    State(web): State<Web>,
    headers: HeaderMap,
    uri: Uri,
    Path(id): Path<String>,
) -> Result<Response, WebError> {
    let ctx = begin(&web, &headers, &uri, Role::Read).await?;
    let id: i64 = id.parse().map_err(|_| {
        WebError::BadRequest(format!("a parameter set id is an integer, got {id:?}"))
    })?;
    let store = web.app.store();
    let p = store
        .parameter_set(id)
        .await?
        .ok_or_else(|| WebError::NotFound(format!("parameter set {id}")))?;
    let mut lineage = store.lineage(id).await?;
    lineage.reverse();
    let mut children = Vec::new();
    for cid in store.parameter_set_children(id).await? {
        if let Some(ch) = store.parameter_set(cid).await? {
            children.push(set_item(&ch));
        }
    }
    let mut params = Vec::new();
    flatten("", &p.params, &mut params);
    let vars = minijinja::context! {
        p => set_item(&p),
        lineage => lineage.iter().map(set_item).collect::<Vec<_>>(),
        children => children,
        params => params,
    };
    render(
        &ctx,
        "parameter_set.html",
        &format!("{} v{}", p.name, p.version),
        vars,
    )
}

/// `/gap?page=`: the gap analyses (jobs of kind `gap`) with links to their reports.
pub async fn gap(
    State(web): State<Web>,
    headers: HeaderMap,
    uri: Uri,
    Query(q): Query<HashMap<String, String>>,
) -> Result<Response, WebError> {
    let ctx = begin(&web, &headers, &uri, Role::Read).await?;
    let page = page_number(&q)?;
    let filter = JobFilter {
        kind: Some("gap".into()),
        ..JobFilter::default()
    };
    let (jobs, total) = web
        .app
        .store()
        .list_jobs(&filter, PAGE_SIZE, (page - 1) * PAGE_SIZE)
        .await?;
    let (first, last) = range(page, jobs.len(), total);
    let vars = minijinja::context! {
        jobs => jobs.iter().map(job_item).collect::<Vec<_>>(),
        total => total, first => first, last => last,
        pager => pager("/gap", &q, page, total),
    };
    render(&ctx, "gap.html", "Gap reports", vars)
}

/// `/measurements`: the lab values campaigns and gap analyses target.
pub async fn measurements(
    State(web): State<Web>,
    headers: HeaderMap,
    uri: Uri,
) -> Result<Response, WebError> {
    let ctx = begin(&web, &headers, &uri, Role::Read).await?;
    let rows = web.app.store().list_measurements(None, None).await?;
    let items: Vec<Value> = rows
        .iter()
        .map(|m| {
            json!({
                "id": m.id, "experiment": m.experiment, "quantity": m.quantity,
                "value": crate::plot::format_value(m.value), "unit": m.unit,
                "sd": m.sd.map(crate::plot::format_value), "n": m.n,
                "condition": if m.condition.as_object().is_some_and(|o| o.is_empty()) { String::new() } else { m.condition.to_string() },
                "source": m.source, "created": utc(m.created_at),
            })
        })
        .collect();
    render(
        &ctx,
        "measurements.html",
        "Measurements",
        minijinja::context! { total => items.len(), items => items },
    )
}

/// `GET /login?next=`: the token form.
pub async fn login_form(
    State(web): State<Web>,
    headers: HeaderMap,
    uri: Uri,
    Query(q): Query<HashMap<String, String>>,
) -> Result<Response, WebError> {
    login_page(&web, &headers, &uri, &q, None).await
}

async fn login_page(
    web: &Web,
    headers: &HeaderMap,
    uri: &Uri,
    q: &HashMap<String, String>,
    error: Option<&str>,
) -> Result<Response, WebError> {
    let viewer = Viewer::of(web, headers).await?;
    let csrf = Csrf::of(headers);
    let token = csrf.token(web);
    let ctx = Ctx {
        viewer: Viewer {
            role: None,
            ..viewer
        },
        csrf,
        token,
        here: uri.path().to_string(),
        since: now_ms(),
    };
    let vars = minijinja::context! {
        next => safe_next(q.get("next"), "/"),
        error => error,
    };
    let mut resp = render(&ctx, "login.html", "Log in", vars)?;
    if error.is_some() {
        *resp.status_mut() = axum::http::StatusCode::UNAUTHORIZED;
    }
    Ok(resp)
}

/// `POST /login` (form: `token`, `csrf`, `next`): a valid token starts a session
/// ([`crate::store::Store::create_session`]) whose id — not the token — is kept in the HttpOnly,
/// SameSite=Strict cookie the pages and the event feed read; the CSRF nonce is drawn anew, so
/// the forms of the logged-in pages carry tokens bound to this login.
pub async fn login(
    State(web): State<Web>,
    headers: HeaderMap,
    uri: Uri,
    Form(form): Form<HashMap<String, String>>,
) -> Result<Response, WebError> {
    check_csrf(&web, &headers, form.get("csrf").map(String::as_str))?;
    let token = form.get("token").map(|t| t.trim()).unwrap_or("");
    let plausible = !token.is_empty() && token.len() <= 200;
    let ttl_ms = web.app.config.auth.session_hours as i64 * 3_600_000;
    let session = if plausible {
        web.app.store().create_session(token, ttl_ms).await?
    } else {
        None
    };
    let Some((session, _)) = session else {
        let mut q = HashMap::new();
        if let Some(n) = form.get("next") {
            q.insert("next".to_string(), n.clone());
        }
        return login_page(
            &web,
            &headers,
            &uri,
            &q,
            Some("That token is not valid (unknown or revoked)."),
        )
        .await;
    };
    let mut resp = Redirect::to(&safe_next(form.get("next"), "/")).into_response();
    let cookie = HeaderValue::from_str(&format!(
        "{SESSION_COOKIE}={session}; Path=/; HttpOnly; SameSite=Strict; Max-Age={}",
        ttl_ms / 1000
    ))
    .map_err(|e| WebError::Internal(format!("cookie: {e}")))?;
    let h = resp.headers_mut();
    h.append(header::SET_COOKIE, cookie);
    if let Some(c) = Csrf::fresh(Some(session)).set_cookie {
        h.append(header::SET_COOKIE, c);
    }
    Ok(resp)
}

/// `POST /logout` (form: `csrf`): end the session (in the store: the old cookie is worth
/// nothing after), forget the cookie and draw a new CSRF nonce.
pub async fn logout(
    State(web): State<Web>,
    headers: HeaderMap,
    Form(form): Form<HashMap<String, String>>,
) -> Result<Response, WebError> {
    check_csrf(&web, &headers, form.get("csrf").map(String::as_str))?;
    if let Some(session) = crate::api::auth::cookie(&headers, SESSION_COOKIE) {
        web.app.store().end_session(session).await?;
    }
    let mut resp = Redirect::to("/login").into_response();
    let h = resp.headers_mut();
    h.append(
        header::SET_COOKIE,
        HeaderValue::from_static("demcal_session=; Path=/; HttpOnly; SameSite=Strict; Max-Age=0"),
    );
    if let Some(c) = Csrf::fresh(None).set_cookie {
        h.append(header::SET_COOKIE, c);
    }
    Ok(resp)
}
