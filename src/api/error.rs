//! The one error type of the HTTP layer and its mapping to status codes. Internal details (store
//! and I/O errors) are logged with a reference and never sent; clients get a code, a message and,
//! for invalid input, one entry per offending field.

use axum::Json;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde_json::json;

use crate::jobs::FieldError;
use crate::store::StoreError;

#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// The body is not JSON (400).
    #[error("malformed JSON: {0}")]
    MalformedJson(String),
    /// The body parsed but some fields are wrong (422).
    #[error("invalid request")]
    Invalid(Vec<FieldError>),
    /// A query parameter or header is wrong (400).
    #[error("{field}: {message}")]
    BadParameter { field: String, message: String },
    #[error("{0} not found")]
    NotFound(String),
    /// The path exists but not with this method (405); `allow` lists the methods it has.
    #[error("method {method} is not allowed on {path}; allowed: {allow}")]
    MethodNotAllowed {
        method: String,
        path: String,
        allow: String,
    },
    /// The request conflicts with the resource's state (409).
    #[error("{0}")]
    Conflict(String),
    #[error("request body larger than {limit} bytes")]
    PayloadTooLarge { limit: usize },
    #[error("missing or unknown bearer token")]
    Unauthorized,
    #[error("this token's role ({have}) cannot do this; needs {need}")]
    Forbidden {
        have: &'static str,
        need: &'static str,
    },
    /// The body's `Content-Type` is not one this route reads (415). Only types a browser cannot
    /// send cross-site without a CORS preflight are accepted.
    #[error("Content-Type {got:?} is not accepted here; send {allowed}")]
    UnsupportedMediaType { got: String, allowed: &'static str },
    /// `POST /tokens` while no token exists, without the bootstrap secret (403).
    #[error(
        "the first token is created on the server's machine: `demcal token create --role admin` \
         (or send auth.bootstrap_secret as the bearer token)"
    )]
    BootstrapRequired,
    /// A state-changing request from a page of another site, without a bearer token (403).
    #[error("refused: {0}")]
    CrossSite(String),
    /// The `Host` header names a host this loopback server does not answer to (403).
    #[error(
        "refused: Host {0:?} is not this server's name (localhost, its bound address or server.allowed_hosts)"
    )]
    HostNotAllowed(String),
    /// Too many jobs are queued (429, with `Retry-After`).
    #[error("{queued} jobs are queued (admission.max_queued_jobs = {cap}); retry later")]
    QueueFull {
        queued: i64,
        cap: i64,
        retry_after_s: u64,
    },
    /// The server is at its configured capacity for this work (503, with `Retry-After`).
    #[error("{message}; retry later")]
    Busy { message: String, retry_after_s: u64 },
    /// Anything else: logged, answered with 500 and no detail.
    #[error("internal error")]
    Internal(String),
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::IdempotencyConflict => ApiError::Conflict(
                "Idempotency-Key was already used with a different request body".into(),
            ),
            other => ApiError::Internal(other.to_string()),
        }
    }
}

impl ApiError {
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        ApiError::Invalid(vec![FieldError::new(field, message)])
    }

    fn status(&self) -> StatusCode {
        match self {
            ApiError::MalformedJson(_) | ApiError::BadParameter { .. } => StatusCode::BAD_REQUEST,
            ApiError::Invalid(_) => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::MethodNotAllowed { .. } => StatusCode::METHOD_NOT_ALLOWED,
            ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::PayloadTooLarge { .. } => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::Unauthorized => StatusCode::UNAUTHORIZED,
            ApiError::Forbidden { .. } => StatusCode::FORBIDDEN,
            ApiError::UnsupportedMediaType { .. } => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::CrossSite(_) | ApiError::HostNotAllowed(_) | ApiError::BootstrapRequired => {
                StatusCode::FORBIDDEN
            }
            ApiError::QueueFull { .. } => StatusCode::TOO_MANY_REQUESTS,
            ApiError::Busy { .. } => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    fn code(&self) -> &'static str {
        match self {
            ApiError::MalformedJson(_) => "malformed_json",
            ApiError::Invalid(_) => "invalid",
            ApiError::BadParameter { .. } => "bad_parameter",
            ApiError::NotFound(_) => "not_found",
            ApiError::MethodNotAllowed { .. } => "method_not_allowed",
            ApiError::Conflict(_) => "conflict",
            ApiError::PayloadTooLarge { .. } => "payload_too_large",
            ApiError::Unauthorized => "unauthorized",
            ApiError::Forbidden { .. } => "forbidden",
            ApiError::UnsupportedMediaType { .. } => "unsupported_media_type",
            ApiError::CrossSite(_) => "cross_site",
            ApiError::BootstrapRequired => "bootstrap_required",
            ApiError::HostNotAllowed(_) => "host_not_allowed",
            ApiError::QueueFull { .. } => "queue_full",
            ApiError::Busy { .. } => "busy",
            ApiError::Internal(_) => "internal",
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let status = self.status();
        let (message, fields) = match &self {
            ApiError::Internal(detail) => {
                let reference = uuid::Uuid::new_v4().simple().to_string();
                tracing::error!(reference = %reference, detail = %detail, "internal error");
                (
                    format!("internal error (reference {reference})"),
                    Vec::new(),
                )
            }
            ApiError::Invalid(fields) => {
                let summary = fields
                    .iter()
                    .map(|f| format!("{}: {}", f.field, f.message))
                    .collect::<Vec<_>>()
                    .join("; ");
                (summary, fields.clone())
            }
            ApiError::BadParameter { field, message } => (
                self.to_string(),
                vec![FieldError::new(field.clone(), message.clone())],
            ),
            other => (other.to_string(), Vec::new()),
        };
        let mut body = json!({ "error": { "code": self.code(), "message": message } });
        if !fields.is_empty() {
            body["error"]["fields"] = json!(fields);
        }
        let mut resp = (status, Json(body)).into_response();
        if status == StatusCode::UNAUTHORIZED {
            resp.headers_mut().insert(
                "www-authenticate",
                axum::http::HeaderValue::from_static("Bearer"),
            );
        }
        if let ApiError::QueueFull { retry_after_s, .. } | ApiError::Busy { retry_after_s, .. } =
            &self
        {
            resp.headers_mut().insert(
                axum::http::header::RETRY_AFTER,
                axum::http::HeaderValue::from(*retry_after_s),
            );
        }
        if let ApiError::MethodNotAllowed { allow, .. } = &self
            && let Ok(v) = axum::http::HeaderValue::from_str(allow)
        {
            resp.headers_mut().insert(axum::http::header::ALLOW, v);
        }
        resp
    }
}

/// The answer to a panic in a handler (tower-http's `CatchPanicLayer`): 500 in the one error
/// shape, the panic message logged with the reference and never sent. The process and every
/// other request carry on.
pub fn panic_response(payload: Box<dyn std::any::Any + Send + 'static>) -> Response {
    let detail = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic payload".into());
    ApiError::Internal(format!("handler panicked: {detail}")).into_response()
}
