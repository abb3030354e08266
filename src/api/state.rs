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
    /// Turns true once a token was ever created (or `auth.required`); never turns back.
    auth_on: Arc<AtomicBool>,
    pub started: Instant,
    /// Validation slots and the queue-depth cap ([`super::admission`]).
    pub admission: Arc<super::admission::Admission>,
}

impl AppState {
    pub fn new(queue: Arc<Queue>, config: ServerConfig) -> AppState {
        let required = config.auth.required;
        let admission = Arc::new(super::admission::Admission::new(&config.admission));
        AppState {
            admission,
            queue,
            config: Arc::new(config),
            auth_on: Arc::new(AtomicBool::new(required)),
            started: Instant::now(),
        }
    }

    pub fn store(&self) -> &Store {
        &self.queue.store
    }

    /// Whether `/api` calls need a token: once any token was created they do, for good — the
    /// state is the `api_tokens` table itself, so a restart after every token was revoked keeps
    /// the API closed (a new token comes from `demcal token create`).
    pub async fn auth_enforced(&self) -> Result<bool, StoreError> {
        if self.auth_on.load(Ordering::Relaxed) {
            return Ok(true);
        }
        let on = self.store().tokens_ever_created().await?;
        if on {
            self.auth_on.store(true, Ordering::Relaxed);
        }
        Ok(on)
    }
}
