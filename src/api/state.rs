//! What every handler shares: the queue (and through it the store and the registry), the settings,
//! and whether bearer tokens are being enforced.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use super::config::ServerConfig;
use crate::jobs::Queue;
use crate::store::{Store, StoreError};

#[derive(Clone)]
pub struct AppState {
    pub queue: Arc<Queue>,
    pub config: Arc<ServerConfig>,
    /// Turns true once a token exists (or `auth.required`); never turns back while running.
    auth_on: Arc<AtomicBool>,
    pub started: Instant,
}

impl AppState {
    pub fn new(queue: Arc<Queue>, config: ServerConfig) -> AppState {
        let required = config.auth.required;
        AppState {
            queue,
            config: Arc::new(config),
            auth_on: Arc::new(AtomicBool::new(required)),
            started: Instant::now(),
        }
    }

    pub fn store(&self) -> &Store {
        &self.queue.store
    }

    /// Whether `/api` calls need a token: once any token exists they do, for the rest of the run
    /// (revoking every token does not silently open the server).
    pub async fn auth_enforced(&self) -> Result<bool, StoreError> {
        if self.auth_on.load(Ordering::Relaxed) {
            return Ok(true);
        }
        let on = self.store().active_token_count().await? > 0;
        if on {
            self.auth_on.store(true, Ordering::Relaxed);
        }
        Ok(on)
    }
}
