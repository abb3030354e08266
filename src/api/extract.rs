//! Request helpers shared by the handlers: the JSON body (parsed by hand so that malformed JSON,
//! oversized bodies and any content type get the API's own error shape), the `Idempotency-Key`
//! header, paging parameters and timestamp formatting.

use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, PathRejection};
use axum::extract::{FromRequestParts, Path};
use axum::http::request::Parts;
use axum::http::{HeaderMap, StatusCode};
use serde::Deserialize;
use serde::de::DeserializeOwned;
use serde_json::Value;

use super::error::ApiError;
use crate::jobs::FieldError;

/// The body's media type (`application/json`), lower-case and without parameters; empty when
/// the request names none.
fn media_type(headers: &HeaderMap) -> String {
    headers
        .get(axum::http::header::CONTENT_TYPE)
        .map(|v| String::from_utf8_lossy(v.as_bytes()).to_string())
        .unwrap_or_default()
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase()
}

/// Refuse (415) a body whose declared type is not one of `allowed`. Browsers send
/// `text/plain`, form and multipart bodies across sites without asking; a JSON or TOML type makes
/// them ask first (a CORS preflight, which this server never grants), so accepting only those
/// keeps other sites' pages from writing here.
fn require_media_type(
    headers: &HeaderMap,
    allowed: &'static [&'static str],
) -> Result<(), ApiError> {
    let got = media_type(headers);
    if allowed.contains(&got.as_str()) {
        return Ok(());
    }
    Err(ApiError::UnsupportedMediaType {
        got: if got.is_empty() { "(none)".into() } else { got },
        allowed: if allowed.len() == 1 {
            "Content-Type: application/json"
        } else {
            "Content-Type: application/json or application/toml"
        },
    })
}

fn body_bytes(body: Result<Bytes, BytesRejection>, limit: usize) -> Result<Bytes, ApiError> {
    body.map_err(|r| {
        if r.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::PayloadTooLarge { limit }
        } else {
            ApiError::MalformedJson(r.body_text())
        }
    })
}

/// The body as JSON, declared `application/json` (415 otherwise). `limit` is the configured
/// body limit, named in the 413 message.
pub fn json_body(
    headers: &HeaderMap,
    body: Result<Bytes, BytesRejection>,
    limit: usize,
) -> Result<Value, ApiError> {
    require_media_type(headers, &["application/json"])?;
    parse_json(&body_bytes(body, limit)?)
}

fn parse_json(bytes: &[u8]) -> Result<Value, ApiError> {
    if bytes.iter().all(u8::is_ascii_whitespace) {
        return Err(ApiError::MalformedJson(
            "the body is empty; send a JSON object".into(),
        ));
    }
    serde_json::from_slice(bytes).map_err(|e| ApiError::MalformedJson(e.to_string()))
}

/// The body of a submission as JSON: a JSON object (`application/json`), or — with
/// `Content-Type: application/toml` — a TOML document (so `curl --data-binary
/// @configs/campaign_demo.toml` posts a campaign file as it is); any other type is a 415. TOML
/// errors are answered like malformed JSON (400).
pub fn submission_body(
    headers: &HeaderMap,
    body: Result<Bytes, BytesRejection>,
    limit: usize,
) -> Result<Value, ApiError> {
    require_media_type(headers, &["application/json", "application/toml"])?;
    let bytes = body_bytes(body, limit)?;
    if media_type(headers) == "application/json" {
        return parse_json(&bytes);
    }
    let text = std::str::from_utf8(&bytes)
        .map_err(|e| ApiError::MalformedJson(format!("TOML body is not UTF-8: {e}")))?;
    let table: toml::Table = toml::from_str(text)
        .map_err(|e| ApiError::MalformedJson(format!("malformed TOML: {e}")))?;
    let mut bad = Vec::new();
    non_finite(&toml::Value::Table(table.clone()), "", &mut bad);
    if !bad.is_empty() {
        return Err(ApiError::Invalid(bad));
    }
    serde_json::to_value(table).map_err(|e| ApiError::MalformedJson(format!("TOML body: {e}")))
}

/// Every `nan` / `inf` in a TOML document, by dotted path. TOML has them and JSON does not:
/// converted, they would become `null` and the experiment would silently run its default.
fn non_finite(v: &toml::Value, path: &str, out: &mut Vec<FieldError>) {
    match v {
        toml::Value::Float(x) if !x.is_finite() => out.push(FieldError::new(
            if path.is_empty() { "body" } else { path },
            format!("must be a finite number, got {x}"),
        )),
        toml::Value::Table(t) => {
            for (k, child) in t {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                non_finite(child, &p, out);
            }
        }
        toml::Value::Array(a) => {
            for (i, child) in a.iter().enumerate() {
                non_finite(child, &format!("{path}[{i}]"), out);
            }
        }
        _ => {}
    }
}

/// Query parameters deserialised into `T`; a rejection is a 400 in the API's error shape
/// naming the parameter (axum's own `Query` answers text/plain).
pub struct ApiQuery<T>(pub T);

impl<T: DeserializeOwned, S: Send + Sync> FromRequestParts<S> for ApiQuery<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, ApiError> {
        let query = parts.uri.query().unwrap_or("");
        let de = serde_urlencoded::Deserializer::new(form_urlencoded::parse(query.as_bytes()));
        serde_path_to_error::deserialize(de)
            .map(ApiQuery)
            .map_err(|e| {
                let msg = e.inner().to_string();
                let mut field = e.path().to_string();
                if field.is_empty() || field == "." {
                    field = msg
                        .split('`')
                        .nth(1)
                        .filter(|f| !f.is_empty())
                        .unwrap_or("query")
                        .to_string();
                }
                ApiError::BadParameter {
                    field,
                    message: msg,
                }
            })
    }
}

/// Path parameters deserialised into `T`; a rejection (a non-numeric id, invalid UTF-8) is a
/// 400 in the API's error shape naming the parameter.
pub struct ApiPath<T>(pub T);

impl<T: DeserializeOwned + Send, S: Send + Sync> FromRequestParts<S> for ApiPath<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, ApiError> {
        use axum::extract::path::ErrorKind;
        match Path::<T>::from_request_parts(parts, state).await {
            Ok(Path(v)) => Ok(ApiPath(v)),
            Err(PathRejection::FailedToDeserializePathParams(e)) => {
                let (field, message) = match e.kind() {
                    ErrorKind::ParseErrorAtKey {
                        key,
                        value,
                        expected_type,
                    } => (
                        key.clone(),
                        format!("must be {}, got {value:?}", plain_type(expected_type)),
                    ),
                    ErrorKind::ParseError {
                        value,
                        expected_type,
                    }
                    | ErrorKind::ParseErrorAtIndex {
                        value,
                        expected_type,
                        ..
                    } => (
                        "id".to_string(),
                        format!("must be {}, got {value:?}", plain_type(expected_type)),
                    ),
                    ErrorKind::InvalidUtf8InPathParam { key } => {
                        (key.clone(), "is not valid UTF-8".to_string())
                    }
                    _ => ("path".to_string(), e.body_text()),
                };
                Err(ApiError::BadParameter { field, message })
            }
            Err(other) => Err(ApiError::BadParameter {
                field: "path".into(),
                message: other.body_text(),
            }),
        }
    }
}

fn plain_type(rust: &str) -> &'static str {
    match rust {
        "i64" | "i32" | "u64" | "u32" | "usize" => "an integer id",
        _ => "a valid id",
    }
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

/// `limit` and `offset` as given (strings, so that `limit=abc` or `limit=1.5` gets a message
/// stating the range rather than a parser's).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Page {
    pub limit: Option<String>,
    pub offset: Option<String>,
}

impl Page {
    /// `(limit, offset)` checked against the configured largest page.
    pub fn checked(&self, max: i64) -> Result<(i64, i64), ApiError> {
        let limit = match self.limit.as_deref() {
            None => 50.min(max),
            Some(v) => match v.trim().parse::<i64>() {
                Ok(n) if (1..=max).contains(&n) => n,
                _ => {
                    return Err(ApiError::BadParameter {
                        field: "limit".into(),
                        message: format!("must be an integer in [1, {max}], got {v:?}"),
                    });
                }
            },
        };
        let offset = match self.offset.as_deref() {
            None => 0,
            Some(v) => match v.trim().parse::<i64>() {
                Ok(n) if n >= 0 => n,
                // A non-negative integer past i64: a page past the end (empty), not an error.
                _ if !v.trim().is_empty() && v.trim().bytes().all(|b| b.is_ascii_digit()) => {
                    i64::MAX
                }
                _ => {
                    return Err(ApiError::BadParameter {
                        field: "offset".into(),
                        message: format!("must be an integer ≥ 0, got {v:?}"),
                    });
                }
            },
        };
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

/// An integer-valued JSON number (`4` or `4.0`, as JSON Schema's `integer` allows) as i64;
/// `None` for a fraction or a value outside i64.
pub fn integral(n: &serde_json::Number) -> Option<i64> {
    n.as_i64().or_else(|| {
        n.as_f64()
            .filter(|x| x.fract() == 0.0 && x.abs() < 9.0e18)
            .map(|x| x as i64)
    })
}
