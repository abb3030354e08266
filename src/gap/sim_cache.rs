//! A directory of finished lab simulations, keyed by what determines them: the engine version and
//! the full experiment spec (seed included). A gap analysis runs thousands of simulations; when
//! one is rerun with other analysis options (a different held-out method, another candidate, a
//! larger fit budget), every case it has already simulated is read back instead of rerun, and a
//! run that crashes or is cancelled keeps what it finished.
//!
//! A thin wrapper of the lab's one disk cache ([`crate::lab::kernel::cache`]: atomic writes,
//! content-hash keys). Entry: `<dir>/<key>.json` = `{engine_version, engine_source, spec,
//! result}`, the key hashing the engine version and the spec, so readers never see half an entry
//! and parallel writers of the same case are harmless (both write the same numbers: a simulation
//! is a pure function of its spec). An entry is used only if its stored version, engine source
//! fingerprint
//! ([`ENGINE_SOURCE`]: a rebuilt, edited engine of the same version) and spec equal the request's,
//! so neither an engine change, a hash collision nor an edited file can hand back another
//! case's result; a stale entry is simply overwritten by the new run.

use std::path::PathBuf;

use serde_json::{Value, json};

use super::GapError;
use crate::lab::kernel::cache::{DiskCache, key};
use crate::provenance::{ENGINE_SOURCE, ENGINE_VERSION};

#[derive(Debug, Clone)]
pub struct SimCache {
    cache: DiskCache,
}

impl SimCache {
    /// Opens (creating if needed) a cache directory.
    pub fn open(dir: impl Into<PathBuf>) -> Result<SimCache, GapError> {
        let cache = DiskCache::open(dir).map_err(|e| GapError::invalid("cache", e.to_string()))?;
        Ok(SimCache { cache })
    }

    fn name(spec: &Value) -> String {
        format!("{}.json", key(&json!([ENGINE_VERSION, spec])))
    }

    #[cfg(test)]
    fn path(&self, spec: &Value) -> PathBuf {
        self.cache.path(&Self::name(spec))
    }

    /// The stored lab result of `spec`, if this engine version has simulated it.
    pub fn get(&self, spec: &Value) -> Option<Value> {
        let mut entry: Value = self.cache.read(&Self::name(spec))?;
        (entry.get("engine_version")?.as_str()? == ENGINE_VERSION
            && entry.get("engine_source")?.as_str()? == ENGINE_SOURCE
            && entry.get("spec")? == spec)
            .then(|| entry["result"].take())
    }

    /// Stores the lab result of `spec`. A failure to write only costs a rerun later, so it is
    /// logged, not returned.
    pub fn put(&self, spec: &Value, result: &Value) {
        let entry = json!({
            "engine_version": ENGINE_VERSION,
            "engine_source": ENGINE_SOURCE,
            "spec": spec,
            "result": result,
        });
        if let Err(e) = self.cache.write(&Self::name(spec), &entry) {
            tracing::warn!("simulation cache: cannot write: {e}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn returns_only_the_entry_of_the_same_spec_and_version() {
        let dir = tempfile::tempdir().unwrap();
        let cache = SimCache::open(dir.path().join("sims")).unwrap();
        let a = json!({"experiment": "repose", "seed": 1});
        let b = json!({"experiment": "repose", "seed": 2});
        assert_eq!(cache.get(&a), None);
        cache.put(&a, &json!({"angle_deg": 31.5}));
        assert_eq!(cache.get(&a), Some(json!({"angle_deg": 31.5})));
        assert_eq!(cache.get(&b), None, "another seed is another case");

        // An entry whose stored spec is not the request's (a collision, an edited file) is not used.
        std::fs::copy(cache.path(&a), cache.path(&b)).unwrap();
        assert_eq!(cache.get(&b), None);
        // Nor one written by another engine version, or another build of this one.
        let other = |version: &str, source: &str| {
            json!({"engine_version": version, "engine_source": source, "spec": a, "result": {}})
                .to_string()
        };
        std::fs::write(cache.path(&a), other(ENGINE_VERSION, ENGINE_SOURCE)).unwrap();
        assert_eq!(
            cache.get(&a),
            Some(json!({})),
            "the test's own entry format is right"
        );
        std::fs::write(cache.path(&a), other("demcal 0.0.0", ENGINE_SOURCE)).unwrap();
        assert_eq!(cache.get(&a), None);
        std::fs::write(cache.path(&a), other(ENGINE_VERSION, "0000000000000000")).unwrap();
        assert_eq!(cache.get(&a), None);
        // A truncated file reads as a miss.
        std::fs::write(cache.path(&a), "{\"engine_version\": ").unwrap();
        assert_eq!(cache.get(&a), None);
    }
}
