//! What every request passes before it is routed: the `Host` check of a loopback server and the
//! refusal of state-changing requests sent by another site's page (docs/server.md, "Threat
//! model").
//!
//! - **DNS rebinding.** A page at `http://evil.example:8080` can make its own name resolve to
//!   127.0.0.1 and then talk to a loopback server as *its own origin*: no cross-site rule applies.
//!   What gives it away is the `Host` header, which names the page's host. A server bound to a
//!   loopback address therefore answers only requests whose `Host` is `localhost`, its bound
//!   address or one of `server.allowed_hosts` (any port: an SSH tunnel changes it).
//! - **Cross-site writes.** A page of another origin can send a POST without asking (a "simple"
//!   request: form, `text/plain` or `no-cors` fetch). Such bodies are refused by type already
//!   ([`super::extract`], 415); on top, a state-changing request whose `Sec-Fetch-Site` says it
//!   came from another origin (`cross-site`, or `same-site` — another port of 127.0.0.1 is the
//!   same *site*), or whose `Origin` is not the `Host` it was sent to, is refused (403) — unless
//!   it carries `Authorization: Bearer`, which a page cannot add to a cross-origin request
//!   without a CORS preflight this server never grants.
//!
//! curl, scripts and the dashboard's own forms send neither a foreign `Origin` nor a cross-site
//! `Sec-Fetch-Site`, so they pass unchanged.

use std::net::IpAddr;

use axum::extract::{Request, State};
use axum::http::{HeaderMap, Method, header};
use axum::middleware::Next;
use axum::response::Response;

use super::error::ApiError;
use super::state::AppState;

pub async fn site_guard(
    State(state): State<AppState>,
    req: Request,
    next: Next,
) -> Result<Response, ApiError> {
    let bind = state.config.server.bind.ip();
    if bind.is_loopback() {
        let host = request_host(&req);
        if let Some(host) = host
            && !host_allowed(&host, bind, &state.config.server.allowed_hosts)
        {
            return Err(ApiError::HostNotAllowed(host));
        }
    }
    if changes_state(req.method())
        && !has_bearer(req.headers())
        && let Some(why) = foreign_site(req.headers())
    {
        return Err(ApiError::CrossSite(why));
    }
    Ok(next.run(req).await)
}

fn changes_state(method: &Method) -> bool {
    !matches!(
        *method,
        Method::GET | Method::HEAD | Method::OPTIONS | Method::TRACE
    )
}

fn has_bearer(headers: &HeaderMap) -> bool {
    headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.get(..7))
        .is_some_and(|p| p.eq_ignore_ascii_case("bearer "))
}

/// The `Host` header (or an HTTP/2 request's authority), as sent.
fn request_host(req: &Request) -> Option<String> {
    req.headers()
        .get(header::HOST)
        .map(|v| String::from_utf8_lossy(v.as_bytes()).to_string())
        .or_else(|| req.uri().authority().map(|a| a.as_str().to_string()))
}

/// The host name of a `Host` value without its port (`[::1]:8080` → `::1`), lower-case, without
/// a trailing dot.
fn host_name(host: &str) -> String {
    let h = host.trim();
    let name = if let Some(rest) = h.strip_prefix('[') {
        rest.split(']').next().unwrap_or("")
    } else {
        match h.rsplit_once(':') {
            Some((name, port)) if port.bytes().all(|b| b.is_ascii_digit()) => name,
            _ => h,
        }
    };
    name.trim_end_matches('.').to_ascii_lowercase()
}

/// Whether a loopback server bound to `bind` answers to `host`.
pub fn host_allowed(host: &str, bind: IpAddr, extra: &[String]) -> bool {
    let name = host_name(host);
    if name == "localhost" {
        return true;
    }
    if let Ok(ip) = name.parse::<IpAddr>() {
        return ip == bind;
    }
    extra.iter().any(|e| host_name(e) == name)
}

/// Why the request came from another origin's page, if it did.
pub fn foreign_site(headers: &HeaderMap) -> Option<String> {
    if let Some(site) = headers.get("sec-fetch-site") {
        let site = String::from_utf8_lossy(site.as_bytes()).to_ascii_lowercase();
        if !matches!(site.trim(), "same-origin" | "none") {
            return Some(format!(
                "a state-changing request from a page of another origin (Sec-Fetch-Site: {site}); \
                 send it from the command line or with a bearer token"
            ));
        }
    }
    let origin = headers.get(header::ORIGIN)?;
    let origin = String::from_utf8_lossy(origin.as_bytes())
        .trim()
        .to_string();
    let host = headers
        .get(header::HOST)
        .map(|v| {
            String::from_utf8_lossy(v.as_bytes())
                .trim()
                .to_ascii_lowercase()
        })
        .unwrap_or_default();
    let origin_host = origin
        .split_once("://")
        .map_or("", |(_, rest)| rest)
        .trim_end_matches('/')
        .to_ascii_lowercase();
    if origin_host.is_empty() || origin_host != host {
        return Some(format!(
            "a state-changing request from the page of another origin (Origin: {origin}, this \
             server: {host}); send it from the command line or with a bearer token"
        ));
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn host_names_of_a_loopback_server() {
        let v4: IpAddr = "127.0.0.1".parse().unwrap();
        let v6: IpAddr = "::1".parse().unwrap();
        for ok in [
            "127.0.0.1:8080",
            "localhost",
            "LOCALHOST:9",
            "localhost.:1",
            "127.0.0.1",
        ] {
            assert!(host_allowed(ok, v4, &[]), "{ok}");
        }
        for bad in [
            "evil.example",
            "evil.example:8080",
            "127.0.0.2:8080",
            "[::1]:8080",
            "",
            "0",
        ] {
            assert!(!host_allowed(bad, v4, &[]), "{bad}");
        }
        assert!(host_allowed("[::1]:8080", v6, &[]));
        assert!(host_allowed("Lab.Example:443", v4, &["lab.example".into()]));
    }

    #[test]
    fn foreign_origins_and_fetch_sites() {
        let h = |pairs: &[(&'static str, &'static str)]| {
            let mut m = HeaderMap::new();
            for (k, v) in pairs {
                m.insert(*k, v.parse().unwrap());
            }
            m
        };
        let host = ("host", "127.0.0.1:8080");
        assert!(foreign_site(&h(&[host])).is_none());
        assert!(foreign_site(&h(&[host, ("origin", "http://127.0.0.1:8080")])).is_none());
        assert!(foreign_site(&h(&[host, ("sec-fetch-site", "same-origin")])).is_none());
        assert!(foreign_site(&h(&[host, ("sec-fetch-site", "none")])).is_none());
        for bad in [
            &[host, ("origin", "http://evil.example")][..],
            &[host, ("origin", "http://127.0.0.1:9999")],
            &[host, ("origin", "null")],
            &[host, ("sec-fetch-site", "cross-site")],
            &[host, ("sec-fetch-site", "same-site")],
        ] {
            assert!(foreign_site(&h(bad)).is_some(), "{bad:?}");
        }
    }
}
