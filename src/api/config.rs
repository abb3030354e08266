//! Server settings: `configs/default.toml` (compiled in), then an optional `--config FILE`, then
//! environment variables and flags (applied by `demcal serve`). Validated once into
//! [`ServerConfig`] before the server starts.

use std::net::SocketAddr;

use serde::{Deserialize, Serialize};

use crate::jobs::{Limits, QueueConfig};

/// The settings file shipped with the server; every key is documented there.
pub const DEFAULT_CONFIG_TOML: &str = include_str!("../../configs/default.toml");

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServerConfig {
    pub server: ServerSection,
    #[serde(default)]
    pub queue: QueueConfig,
    #[serde(default)]
    pub limits: Limits,
    #[serde(default)]
    pub auth: AuthSection,
    #[serde(default)]
    pub admission: AdmissionSection,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServerSection {
    pub bind: SocketAddr,
    /// A plain file path or a sqlx URL (`sqlite://…`).
    pub database_url: String,
    #[serde(default)]
    pub json_logs: bool,
    /// How often the campaign driver looks at running campaigns without a wake-up.
    #[serde(default = "default_campaign_poll_ms")]
    pub campaign_poll_ms: u64,
    /// Directory keeping every lab simulation a `gap` job finished, reused by later jobs
    /// (`gap::sim_cache`); empty = no cache.
    #[serde(default)]
    pub sim_cache_dir: String,
    /// Host names a loopback server answers to besides `localhost` and its bound address (a
    /// reverse proxy on this machine that forwards its own `Host`). Any other `Host` is refused
    /// (403): a DNS-rebinding page reaches a loopback server under its own host name.
    #[serde(default)]
    pub allowed_hosts: Vec<String>,
}

fn default_campaign_poll_ms() -> u64 {
    1_000
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AuthSection {
    /// Require a token on every `/api` call even before any token exists.
    pub required: bool,
    /// Allow binding a non-loopback address while no token exists (anyone on the network could
    /// submit jobs). Off by default: the server refuses to start.
    pub allow_unauthenticated_remote: bool,
    /// A secret of at least 32 characters that lets an HTTP caller create the *first* token
    /// (`POST /api/v1/tokens` with `Authorization: Bearer <secret>` while no token was ever
    /// created). Empty (the default): the first token comes from `demcal token create` only.
    pub bootstrap_secret: String,
    /// `/metrics` needs a `read` token once tokens are on (false: it stays open).
    pub metrics_need_token: bool,
    /// Lifetime of a dashboard login (the session cookie), in hours.
    pub session_hours: u64,
}

impl Default for AuthSection {
    fn default() -> Self {
        AuthSection {
            required: false,
            allow_unauthenticated_remote: false,
            bootstrap_secret: String::new(),
            metrics_need_token: true,
            session_hours: 12,
        }
    }
}

/// Admission control (`[admission]`): how much submission work the server takes on at once, so
/// that a burst of heavy submissions is answered 429/503 instead of exhausting memory and
/// starving `/health` (docs/server.md, "Back-pressure").
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdmissionSection {
    /// Validations (which may build a whole experiment) running at once; 0 = one per core.
    pub validation_slots: usize,
    /// Submissions waiting for a validation slot at once; 0 = 4 per slot. Beyond: 503.
    pub validation_waiters: usize,
    /// Longest wait of one submission for a validation slot (ms); past it: 503.
    pub validation_wait_ms: u64,
    /// Most queued jobs in the store; a submission past it is answered 429. 0 = no cap.
    pub max_queued_jobs: i64,
    /// The `Retry-After` (s) of a 429 or 503.
    pub retry_after_s: u64,
}

impl Default for AdmissionSection {
    fn default() -> Self {
        AdmissionSection {
            validation_slots: 0,
            validation_waiters: 0,
            validation_wait_ms: 5_000,
            max_queued_jobs: 10_000,
            retry_after_s: 5,
        }
    }
}

impl AdmissionSection {
    pub fn slots(&self) -> usize {
        if self.validation_slots == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            self.validation_slots
        }
    }

    pub fn waiters(&self) -> usize {
        if self.validation_waiters == 0 {
            4 * self.slots()
        } else {
            self.validation_waiters
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("configuration {origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("configuration: {field}: {message}")]
    Invalid {
        field: &'static str,
        message: String,
    },
}

impl ServerConfig {
    /// The built-in defaults (`configs/default.toml`).
    pub fn defaults() -> ServerConfig {
        ServerConfig::from_toml(DEFAULT_CONFIG_TOML, "configs/default.toml")
            .expect("configs/default.toml is valid")
    }

    /// Parse a complete settings file.
    pub fn from_toml(text: &str, origin: &str) -> Result<ServerConfig, ConfigError> {
        let c: ServerConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_string(),
            message: e.to_string(),
        })?;
        c.validate()?;
        Ok(c)
    }

    /// Merge a partial settings file over these settings (keys not in `text` keep their value).
    pub fn overlay_toml(&self, text: &str, origin: &str) -> Result<ServerConfig, ConfigError> {
        let parse = |e: toml::de::Error| ConfigError::Parse {
            origin: origin.to_string(),
            message: e.to_string(),
        };
        let mut base = toml::Value::try_from(self).map_err(|e| ConfigError::Parse {
            origin: origin.into(),
            message: e.to_string(),
        })?;
        let over: toml::Value = toml::from_str(text).map_err(parse)?;
        merge(&mut base, over);
        let c: ServerConfig = base.try_into().map_err(parse)?;
        c.validate()?;
        Ok(c)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let q = &self.queue;
        let bad = |field, message: String| Err(ConfigError::Invalid { field, message });
        if !(10..=2_000).contains(&q.heartbeat_ms) {
            return bad(
                "queue.heartbeat_ms",
                format!(
                    "{} is outside [10, 2000] (progress must reach the store every 2 s)",
                    q.heartbeat_ms
                ),
            );
        }
        if q.lease_ms < 3 * q.heartbeat_ms {
            return bad(
                "queue.lease_ms",
                format!("{} must be at least 3 × queue.heartbeat_ms", q.lease_ms),
            );
        }
        if q.max_crashes < 1 {
            return bad("queue.max_crashes", "must be at least 1".into());
        }
        if !(0..=19).contains(&q.sim_nice) {
            return bad(
                "queue.sim_nice",
                format!("{} is outside [0, 19]", q.sim_nice),
            );
        }
        if q.threads_per_job == 0 {
            return bad("queue.threads_per_job", "must be at least 1".into());
        }
        if self.limits.max_body_bytes < 1024 {
            return bad("limits.max_body_bytes", "must be at least 1024".into());
        }
        if self.limits.max_page_size < 1 {
            return bad("limits.max_page_size", "must be at least 1".into());
        }
        let secret = &self.auth.bootstrap_secret;
        if !secret.is_empty() && (secret.chars().count() < 32 || secret.trim() != secret) {
            return bad(
                "auth.bootstrap_secret",
                "must be empty or at least 32 characters without surrounding spaces".into(),
            );
        }
        if !(1..=24 * 90).contains(&self.auth.session_hours) {
            return bad(
                "auth.session_hours",
                format!("{} is outside [1, 2160]", self.auth.session_hours),
            );
        }
        let a = &self.admission;
        if !(1..=600_000).contains(&a.validation_wait_ms) {
            return bad(
                "admission.validation_wait_ms",
                format!("{} is outside [1, 600000]", a.validation_wait_ms),
            );
        }
        if a.max_queued_jobs < 0 {
            return bad(
                "admission.max_queued_jobs",
                "must be ≥ 0 (0 = no cap)".into(),
            );
        }
        if !(1..=3_600).contains(&a.retry_after_s) {
            return bad(
                "admission.retry_after_s",
                format!("{} is outside [1, 3600]", a.retry_after_s),
            );
        }
        if self.server.database_url.trim().is_empty() {
            return bad("server.database_url", "must not be empty".into());
        }
        Ok(())
    }
}

fn merge(base: &mut toml::Value, over: toml::Value) {
    match (base, over) {
        (toml::Value::Table(b), toml::Value::Table(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_parse_and_overlay_keeps_other_keys() {
        let d = ServerConfig::defaults();
        assert_eq!(d.server.bind.to_string(), "127.0.0.1:8080");
        let c = d.overlay_toml("[queue]\nworkers = 3\n", "test").unwrap();
        assert_eq!(c.queue.workers, 3);
        assert_eq!(c.queue.lease_ms, d.queue.lease_ms);
        assert!(
            d.overlay_toml("[queue]\nheartbeat_ms = 5000\n", "test")
                .is_err()
        );
        assert!(d.overlay_toml("[queue]\nbogus = 1\n", "test").is_err());
    }
}
