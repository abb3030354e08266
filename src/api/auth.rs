//! Bearer-token access control for `/api`. The role a request needs follows from its method and
//! path: reading needs `read`, submitting and cancelling need `submit`, token management needs
//! `admin`. `/health` is open; `/metrics` needs `read` once tokens are on (unless
//! `auth.metrics_need_token = false`).

use axum::extract::{Request, State};
use axum::http::Method;
use axum::middleware::Next;
use axum::response::Response;

use super::error::ApiError;
use super::state::AppState;
use crate::store::Role;

pub fn required_role(method: &Method, path: &str) -> Role {
    if path.starts_with("/api/v1/tokens") {
        Role::Admin
    } else if method == Method::GET || method == Method::HEAD {
        Role::Read
    } else {
        Role::Submit
    }
}

/// The name of the dashboard's login cookie (HttpOnly, SameSite=Strict; set by `/login`). Its
/// value is a session id ([`crate::store::Store::create_session`]), never the bearer token: a
/// stolen cookie dies at logout, at expiry (`auth.session_hours`) or with its token.
pub const SESSION_COOKIE: &str = "demcal_session";

/// The role a request presents: its `Authorization: Bearer` token's, or — for reading (GET/HEAD)
/// only — its login session's, so that the browser can open the event feed (`EventSource`
/// cannot set headers), plots and results it links to. A state-changing API call never
/// authenticates by cookie: a cookie is sent by the browser on its own, a bearer header is not,
/// so a forged cross-site request cannot carry one. `None`: no valid credential.
pub async fn request_role(
    state: &AppState,
    method: &Method,
    headers: &axum::http::HeaderMap,
) -> Result<Option<Role>, ApiError> {
    if let Some(token) = bearer(headers) {
        return Ok(state.store().token_role(token).await?);
    }
    if method != Method::GET && method != Method::HEAD {
        return Ok(None);
    }
    match cookie(headers, SESSION_COOKIE) {
        Some(session) => Ok(state.store().session_role(session).await?),
        None => Ok(None),
    }
}

/// `Ok` if the request's credential has at least `need` (401 without one, 403 below it).
pub async fn require_role(
    state: &AppState,
    method: &Method,
    headers: &axum::http::HeaderMap,
    need: Role,
) -> Result<(), ApiError> {
    let role = request_role(state, method, headers)
        .await?
        .ok_or(ApiError::Unauthorized)?;
    if role < need {
        return Err(ApiError::Forbidden {
            have: role.as_str(),
            need: need.as_str(),
        });
    }
    Ok(())
}

/// The `Authorization: Bearer` token, if the request has one.
pub fn bearer(headers: &axum::http::HeaderMap) -> Option<&str> {
    headers
        .get(axum::http::header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| {
            v.strip_prefix("Bearer ")
                .or_else(|| v.strip_prefix("bearer "))
        })
        .map(str::trim)
}

/// The value of cookie `name` in the request's `Cookie` headers.
pub fn cookie<'a>(headers: &'a axum::http::HeaderMap, name: &str) -> Option<&'a str> {
    headers
        .get_all(axum::http::header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|pair| pair.trim().split_once('='))
        .find(|(k, _)| *k == name)
        .map(|(_, v)| v.trim())
        .filter(|v| !v.is_empty())
}

pub async fn require_token(
    State(state): State<AppState>,
    req: Request,
    next: Next,
) -> Result<Response, ApiError> {
    if !state.auth_enforced().await? {
        return Ok(next.run(req).await);
    }
    let need = required_role(req.method(), req.uri().path());
    require_role(&state, req.method(), req.headers(), need).await?;
    Ok(next.run(req).await)
}
