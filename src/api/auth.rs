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

pub async fn require_token(
    State(state): State<AppState>,
    req: Request,
    next: Next,
) -> Result<Response, ApiError> {
    if !state.auth_enforced().await? {
        return Ok(next.run(req).await);
    }
    let token = req
        .headers()
        .get(axum::http::header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| {
            v.strip_prefix("Bearer ")
                .or_else(|| v.strip_prefix("bearer "))
        })
        .map(str::trim)
        .ok_or(ApiError::Unauthorized)?;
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
