//! The HTTP API: axum routes under `/api/v1` plus `/health` and `/metrics`, described by
//! `api/openapi.yaml`.
//!
//! Shape (after mini-redis): [`app`] builds the router from a [`ROUTES`] table (so tests can check
//! the table, the router and the OpenAPI file against each other), and [`server::run`] serves it
//! on a given listener until a shutdown future resolves, with the worker pool and the campaign
//! driver running beside it. Every handler validates its input into checked types before the store
//! is touched; every failure is an [`error::ApiError`].

pub mod admission;
pub mod auth;
pub mod campaigns;
pub mod config;
pub mod error;
pub mod events;
pub mod extract;
pub mod gap_report;
pub mod guard;
pub mod jobs;
pub mod ops;
pub mod records;
pub mod report;
pub mod server;
pub mod state;

use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::http::Method;
use axum::routing::{MethodRouter, delete, get, post};

pub use config::ServerConfig;
pub use error::ApiError;
pub use state::AppState;

/// Every route: method and path (axum syntax, which is also OpenAPI's).
pub const ROUTES: &[(&str, &str)] = &[
    ("GET", "/health"),
    ("GET", "/metrics"),
    ("POST", "/api/v1/jobs"),
    ("GET", "/api/v1/jobs"),
    ("GET", "/api/v1/jobs/{id}"),
    ("DELETE", "/api/v1/jobs/{id}"),
    ("GET", "/api/v1/jobs/{id}/result"),
    ("GET", "/api/v1/jobs/{id}/plot.svg"),
    ("GET", "/api/v1/jobs/{id}/report"),
    ("POST", "/api/v1/campaigns"),
    ("GET", "/api/v1/campaigns"),
    ("GET", "/api/v1/campaigns/{id}"),
    ("DELETE", "/api/v1/campaigns/{id}"),
    ("GET", "/api/v1/campaigns/{id}/report"),
    ("POST", "/api/v1/parameter-sets"),
    ("GET", "/api/v1/parameter-sets"),
    ("GET", "/api/v1/parameter-sets/{id}"),
    ("POST", "/api/v1/measurements"),
    ("GET", "/api/v1/measurements"),
    ("POST", "/api/v1/tokens"),
    ("GET", "/api/v1/tokens"),
    ("DELETE", "/api/v1/tokens/{id}"),
    ("GET", "/api/v1/events"),
];

fn handler(method: &str, path: &str) -> MethodRouter<AppState> {
    match (method, path) {
        ("GET", "/health") => get(ops::health),
        ("GET", "/metrics") => get(ops::metrics),
        ("POST", "/api/v1/jobs") => post(jobs::submit),
        ("GET", "/api/v1/jobs") => get(jobs::list),
        ("GET", "/api/v1/jobs/{id}") => get(jobs::get),
        ("DELETE", "/api/v1/jobs/{id}") => delete(jobs::cancel),
        ("GET", "/api/v1/jobs/{id}/result") => get(jobs::result),
        ("GET", "/api/v1/jobs/{id}/plot.svg") => get(jobs::plot),
        ("GET", "/api/v1/jobs/{id}/report") => get(jobs::report),
        ("POST", "/api/v1/campaigns") => post(campaigns::submit),
        ("GET", "/api/v1/campaigns") => get(campaigns::list),
        ("GET", "/api/v1/campaigns/{id}") => get(campaigns::get),
        ("DELETE", "/api/v1/campaigns/{id}") => delete(campaigns::cancel),
        ("GET", "/api/v1/campaigns/{id}/report") => get(campaigns::report),
        ("POST", "/api/v1/parameter-sets") => post(records::create_parameter_set),
        ("GET", "/api/v1/parameter-sets") => get(records::list_parameter_sets),
        ("GET", "/api/v1/parameter-sets/{id}") => get(records::get_parameter_set),
        ("POST", "/api/v1/measurements") => post(records::create_measurements),
        ("GET", "/api/v1/measurements") => get(records::list_measurements),
        ("POST", "/api/v1/tokens") => post(records::create_token),
        ("GET", "/api/v1/tokens") => get(records::list_tokens),
        ("DELETE", "/api/v1/tokens/{id}") => delete(records::revoke_token),
        ("GET", "/api/v1/events") => get(events::stream),
        _ => unreachable!("ROUTES and handler() list the same routes"),
    }
}

/// The router with all routes (and the dashboard's pages, [`crate::web`]), with an event feed
/// of its own; [`server::run_with`] uses [`app_with_events`] to close the feed's streams at
/// shutdown.
pub fn app(state: AppState) -> Router {
    let hub = events::Hub::new(state.store().clone());
    app_with_events(state, hub)
}

/// The router with all routes, the site guard ([`guard`]) in front of every one, auth on
/// `/api`, the body limit and request tracing.
///
/// Every answer the router gives itself uses the one error shape too: an unknown path is a 404
/// from the fallback, a known path with another method a 405 naming the allowed ones (each
/// path's method router gets that fallback once, after its methods are merged — axum refuses to
/// merge two method routers that both have one), and a panic in a handler a 500
/// ([`error::panic_response`]) that leaves the process and every other request alone.
pub fn app_with_events(state: AppState, hub: events::Hub) -> Router {
    let mut by_path: std::collections::BTreeMap<&str, MethodRouter<AppState>> =
        std::collections::BTreeMap::new();
    for (method, path) in ROUTES {
        debug_assert!(method.parse::<Method>().is_ok());
        let h = handler(method, path);
        let merged = match by_path.remove(path) {
            Some(r) => r.merge(h),
            None => h,
        };
        by_path.insert(path, merged);
    }
    let mut api = Router::new();
    let mut open = Router::new();
    for (path, methods) in by_path {
        let allow = ROUTES
            .iter()
            .filter(|(_, p)| *p == path)
            .map(|(m, _)| *m)
            .collect::<Vec<_>>()
            .join(", ");
        let methods = methods.fallback(move |method: Method, uri: axum::http::Uri| async move {
            ApiError::MethodNotAllowed {
                method: method.to_string(),
                path: uri.path().to_string(),
                allow,
            }
        });
        if path.starts_with("/api/") {
            api = api.route(path, methods);
        } else {
            open = open.route(path, methods);
        }
    }
    let api = api
        .route_layer(axum::middleware::from_fn_with_state(
            state.clone(),
            auth::require_token,
        ))
        .layer(axum::Extension(hub));
    let routed: Router = open.merge(api).with_state(state.clone());
    routed
        .merge(crate::web::router(state.clone()))
        .fallback(|uri: axum::http::Uri| async move {
            ApiError::NotFound(format!("route {}", uri.path()))
        })
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            guard::site_guard,
        ))
        .layer(DefaultBodyLimit::max(state.config.limits.max_body_bytes))
        .layer(tower_http::catch_panic::CatchPanicLayer::custom(
            error::panic_response,
        ))
        .layer(tower_http::trace::TraceLayer::new_for_http())
}
