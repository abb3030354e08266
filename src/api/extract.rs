//! Request helpers shared by the handlers: the JSON body (parsed by hand so that malformed JSON,
//! oversized bodies and any content type get the API's own error shape), the `Idempotency-Key`
//! header, paging parameters and timestamp formatting.

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::http::{HeaderMap, StatusCode};
use serde::Deserialize;
use serde_json::Value;

use super::error::ApiError;

/// The body as JSON. `limit` is the configured body limit, named in the 413 message.
pub fn json_body(body: Result<Bytes, BytesRejection>, limit: usize) -> Result<Value, ApiError> {
    let bytes = body.map_err(|r| {
        if r.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::PayloadTooLarge { limit }
        } else {
            ApiError::MalformedJson(r.body_text())
        }
    })?;
    if bytes.iter().all(u8::is_ascii_whitespace) {
        return Err(ApiError::MalformedJson(
            "the body is empty; send a JSON object".into(),
        ));
    }
    serde_json::from_slice(&bytes).map_err(|e| ApiError::MalformedJson(e.to_string()))
}

/// The body of a submission as JSON: a JSON object, or — with `Content-Type: application/toml`
/// (or `text/toml`) — a TOML document (so `curl --data-binary @configs/campaign_demo.toml` posts a
/// campaign file as it is). TOML errors are answered like malformed JSON (400).
pub fn submission_body(
    headers: &HeaderMap,
    body: Result<Bytes, BytesRejection>,
    limit: usize,
) -> Result<Value, ApiError> {
    let is_toml = headers
        .get(axum::http::header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|ct| ct.to_ascii_lowercase().contains("toml"));
    if !is_toml {
        return json_body(body, limit);
    }
    let bytes = body.map_err(|r| {
        if r.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::PayloadTooLarge { limit }
        } else {
            ApiError::MalformedJson(r.body_text())
        }
    })?;
    let text = std::str::from_utf8(&bytes)
        .map_err(|e| ApiError::MalformedJson(format!("TOML body is not UTF-8: {e}")))?;
    let table: toml::Table = toml::from_str(text)
        .map_err(|e| ApiError::MalformedJson(format!("malformed TOML: {e}")))?;
    serde_json::to_value(table).map_err(|e| ApiError::MalformedJson(format!("TOML body: {e}")))
}

/// The optional `Idempotency-Key` header: 1–200 visible ASCII characters.
pub fn idempotency_key(headers: &HeaderMap) -> Result<Option<String>, ApiError> {
    let Some(v) = headers.get("idempotency-key") else {
        return Ok(None);
    };
    let bad = || ApiError::BadParameter {
        field: "Idempotency-Key".into(),
        message: "must be 1 to 200 visible ASCII characters".into(),
    };
    let s = v.to_str().map_err(|_| bad())?;
    if s.is_empty() || s.len() > 200 || !s.bytes().all(|b| b.is_ascii_graphic()) {
        return Err(bad());
    }
    Ok(Some(s.to_string()))
}

#[derive(Debug, Deserialize)]
pub struct Page {
    pub limit: Option<i64>,
    pub offset: Option<i64>,
}

impl Page {
    /// `(limit, offset)` checked against the configured largest page.
    pub fn checked(&self, max: i64) -> Result<(i64, i64), ApiError> {
        let limit = self.limit.unwrap_or(50.min(max));
        if !(1..=max).contains(&limit) {
            return Err(ApiError::BadParameter {
                field: "limit".into(),
                message: format!("must be in [1, {max}]"),
            });
        }
        let offset = self.offset.unwrap_or(0);
        if offset < 0 {
            return Err(ApiError::BadParameter {
                field: "offset".into(),
                message: "must be ≥ 0".into(),
            });
        }
        Ok((limit, offset))
    }
}

/// RFC 3339 UTC with milliseconds, from epoch milliseconds.
pub fn timestamp(ms: i64) -> Value {
    chrono::DateTime::from_timestamp_millis(ms)
        .map(|t| Value::String(t.to_rfc3339_opts(chrono::SecondsFormat::Millis, true)))
        .unwrap_or(Value::Null)
}

pub fn opt_timestamp(ms: Option<i64>) -> Value {
    ms.map_or(Value::Null, timestamp)
}
