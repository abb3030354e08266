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
}

fn default_campaign_poll_ms() -> u64 {
    1_000
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AuthSection {
    /// Require a token on every `/api` call even before any token exists.
    pub required: bool,
    /// Allow binding a non-loopback address while no token exists (anyone on the network could
    /// submit jobs). Off by default: the server refuses to start.
    pub allow_unauthenticated_remote: bool,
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
