//! Running the server: open the store, recover jobs a crash left running, start the worker pool
//! and the campaign driver, serve HTTP until `shutdown` resolves, then stop claiming, hand running
//! jobs back to the queue and close the store.

use std::future::Future;

use tokio::net::TcpListener;
use tokio::sync::watch;
use tracing::info;

use super::config::ServerConfig;
use super::state::AppState;
use crate::gap::SimCache;
use crate::jobs::{Queue, QueueError, Registry};
use crate::store::{Store, StoreError, StoreOptions};

#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Queue(#[from] QueueError),
    #[error(
        "refusing to serve {addr} (not a loopback address) without API tokens: create one with \
         `demcal token create --role admin`, or set auth.allow_unauthenticated_remote = true"
    )]
    InsecureBind { addr: std::net::SocketAddr },
    #[error("I/O: {0}")]
    Io(#[from] std::io::Error),
    #[error("server.sim_cache_dir: {0}")]
    SimCache(String),
}

/// Serve with the standard job kinds.
pub async fn run(
    config: ServerConfig,
    listener: TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServerError> {
    let registry = standard_registry(&config)?;
    run_with(config, registry, listener, shutdown).await
}

/// The standard job kinds, the `gap` kind keeping its lab simulations in
/// `server.sim_cache_dir` when that is set (the directory is created if needed).
pub fn standard_registry(config: &ServerConfig) -> Result<Registry, ServerError> {
    let cache = match config.server.sim_cache_dir.trim() {
        "" => None,
        dir => Some(SimCache::open(dir).map_err(|e| ServerError::SimCache(e.to_string()))?),
    };
    Ok(Registry::standard_cached(cache))
}

/// The handlers' state on `config`'s store, with no worker, campaign driver or listener
/// started: what [`super::app`] needs to answer requests in-process (the `oneshot` tests). Jobs
/// submitted through it stay queued.
pub async fn open_state(config: ServerConfig, registry: Registry) -> Result<AppState, ServerError> {
    let store = Store::open(&StoreOptions::new(config.server.database_url.clone())).await?;
    let queue = Queue::new(store, registry, config.queue.clone())?;
    Ok(AppState::new(queue, config))
}

/// Serve with a given registry of job kinds (tests add their own).
pub async fn run_with(
    mut config: ServerConfig,
    registry: Registry,
    listener: TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServerError> {
    let addr = listener.local_addr()?;
    // The address actually bound (port 0 resolved): the Host check compares against it.
    config.server.bind = addr;
    let store = Store::open(&StoreOptions::new(config.server.database_url.clone())).await?;
    if !addr.ip().is_loopback()
        && !config.auth.allow_unauthenticated_remote
        && !config.auth.required
        && !store.tokens_ever_created().await?
    {
        store.close().await;
        return Err(ServerError::InsecureBind { addr });
    }
    let queue = Queue::new(store.clone(), registry, config.queue.clone())?;
    queue.recover().await?;
    let state = AppState::new(queue.clone(), config);
    let (stop_tx, stop_rx) = watch::channel(false);
    let mut tasks = queue.spawn(stop_rx.clone());
    tasks.push(crate::jobs::campaign::spawn_driver(
        queue.clone(),
        state.config.limits.clone(),
        state.config.server.campaign_poll_ms,
        stop_rx,
    ));
    info!(%addr, workers = queue.config.worker_count(), "demcal server listening");
    // Event streams never end by themselves; closing the feed when shutdown begins lets the
    // graceful shutdown finish instead of waiting for every open dashboard.
    let hub = super::events::Hub::new(store.clone());
    let feed = hub.clone();
    let shutdown = async move {
        shutdown.await;
        feed.close();
    };
    let served = axum::serve(listener, super::app_with_events(state, hub))
        .with_graceful_shutdown(shutdown)
        .await;
    info!("shutting down: stopping workers");
    let _ = stop_tx.send(true);
    for t in tasks {
        let _ = t.await;
    }
    store.close().await;
    served?;
    Ok(())
}
