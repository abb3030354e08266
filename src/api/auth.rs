//! Bearer-token access control for `/api`. The role a request needs follows from its method and
//! path: reading needs `read`, submitting and cancelling need `submit`, token management needs
//! `admin`. `/health` and `/metrics` are open.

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

/// The name of the dashboard's login cookie (HttpOnly, SameSite=Strict; set by `/login`).
pub const TOKEN_COOKIE: &str = "demcal_token";

/// The token a request presents: the `Authorization: Bearer` header, or — for reading
/// (GET/HEAD) only — the dashboard's login cookie, so that the browser can open the event feed
/// (`EventSource` cannot set headers), plots and results it links to. A state-changing API call
/// never authenticates by cookie: a cookie is sent by the browser on its own, a bearer header is
/// not, so a forged cross-site request cannot carry one.
pub fn request_token<'a>(method: &Method, headers: &'a axum::http::HeaderMap) -> Option<&'a str> {
    let bearer = headers
        .get(axum::http::header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| {
            v.strip_prefix("Bearer ")
                .or_else(|| v.strip_prefix("bearer "))
        })
        .map(str::trim);
    if bearer.is_some() {
        return bearer;
    }
    if method != Method::GET && method != Method::HEAD {
        return None;
    }
    cookie(headers, TOKEN_COOKIE)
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
    let token = request_token(req.method(), req.headers()).ok_or(ApiError::Unauthorized)?;
    let role = state
        .store()
        .token_role(token)
        .await?
        .ok_or(ApiError::Unauthorized)?;
    let need = required_role(req.method(), req.uri().path());
    if role < need {
        return Err(ApiError::Forbidden {
            have: role.as_str(),
            need: need.as_str(),
        });
    }
    Ok(next.run(req).await)
}
