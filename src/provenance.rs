//! Reproducibility metadata recorded with every result: engine version and a hash of the full
//! input, so that the same input and seed can be shown to give the same numbers.

use sha2::{Digest, Sha256};

/// Version string stored with every result (`engine_version`).
pub const ENGINE_VERSION: &str = concat!("demcal ", env!("CARGO_PKG_VERSION"));

/// Fingerprint (FNV-1a, hex) of the sources a simulation's numbers depend on — `src/dem`,
/// `src/lab` and `Cargo.lock` at build time (`build.rs`). [`ENGINE_VERSION`] names a release;
/// this tells two builds of one version apart, so stored simulations of an edited engine are not
/// reused (`gap::sim_cache`).
pub const ENGINE_SOURCE: &str = env!("DEMCAL_ENGINE_SOURCE");

/// The same fingerprint with `src/gap` added: what a gap estimate's numbers depend on. A study
/// that is resumed from its records (`tests/gap_coverage.rs`) reuses only records of this build.
pub const ANALYSIS_SOURCE: &str = env!("DEMCAL_ANALYSIS_SOURCE");

/// SHA-256 (hex) of the canonical JSON form of `value`.
///
/// Canonical means object keys sorted recursively, so that a TOML file and the equivalent JSON
/// file give the same hash.
pub fn input_hash(value: &serde_json::Value) -> String {
    let canonical = canonicalize(value);
    let bytes = serde_json::to_vec(&canonical).unwrap_or_default();
    hex::encode(Sha256::digest(&bytes))
}

fn canonicalize(value: &serde_json::Value) -> serde_json::Value {
    match value {
        serde_json::Value::Object(map) => {
            let mut keys: Vec<&String> = map.keys().collect();
            keys.sort();
            let mut out = serde_json::Map::new();
            for k in keys {
                out.insert(k.clone(), canonicalize(&map[k]));
            }
            serde_json::Value::Object(out)
        }
        serde_json::Value::Array(items) => {
            serde_json::Value::Array(items.iter().map(canonicalize).collect())
        }
        other => other.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hash_ignores_key_order() {
        let a = serde_json::json!({"b": 1, "a": {"y": 2.5, "x": [1, 2]}});
        let b = serde_json::json!({"a": {"x": [1, 2], "y": 2.5}, "b": 1});
        assert_eq!(input_hash(&a), input_hash(&b));
        let c = serde_json::json!({"a": {"x": [1, 2], "y": 2.6}, "b": 1});
        assert_ne!(input_hash(&a), input_hash(&c));
    }
}
