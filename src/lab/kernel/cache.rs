//! The lab's one disk cache: JSON entries in a directory, named by the SHA-256 of what determines
//! them ([`key`]), written to a temporary file and renamed into place, so a reader never sees half
//! an entry and parallel writers of one entry are harmless (a simulation is a pure function of
//! its key, so both write the same bytes).
//!
//! Used for the settled layer blocks of `mixture_repose` (`block-<key>.json`) and for the
//! finished simulations of a gap analysis ([`crate::gap::SimCache`], `<key>.json`). An entry
//! that does not parse as the type asked for reads as a miss.

use std::path::{Path, PathBuf};

use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;

/// A cache write that failed: the entry's path and the I/O or encoding error.
#[derive(Debug, thiserror::Error)]
#[error("cache {path}: {message}")]
pub struct CacheError {
    pub path: PathBuf,
    pub message: String,
}

/// The cache key of everything an entry depends on: the SHA-256 (hex) of its canonical JSON
/// (object keys sorted, [`crate::provenance::input_hash`]).
pub fn key(parts: &Value) -> String {
    crate::provenance::input_hash(parts)
}

/// A cache directory (created at the first write).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DiskCache {
    dir: PathBuf,
}

impl DiskCache {
    pub fn new(dir: impl Into<PathBuf>) -> DiskCache {
        DiskCache { dir: dir.into() }
    }

    /// A cache whose directory exists now (created if needed).
    pub fn open(dir: impl Into<PathBuf>) -> Result<DiskCache, CacheError> {
        let cache = DiskCache::new(dir);
        cache.create_dir()?;
        Ok(cache)
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The file of entry `name` (`block-<key>.json`, `<key>.json`).
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// The entry `name`, if it exists and parses as `T`.
    pub fn read<T: DeserializeOwned>(&self, name: &str) -> Option<T> {
        let text = std::fs::read_to_string(self.path(name)).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// Write entry `name` atomically (temporary file in the directory, then rename).
    pub fn write<T: Serialize>(&self, name: &str, entry: &T) -> Result<PathBuf, CacheError> {
        let path = self.path(name);
        let fail = |message: String| CacheError {
            path: path.clone(),
            message,
        };
        self.create_dir()?;
        let text = serde_json::to_string(entry).map_err(|e| fail(e.to_string()))?;
        tempfile::NamedTempFile::new_in(&self.dir)
            .and_then(|mut f| {
                std::io::Write::write_all(&mut f, text.as_bytes())?;
                f.persist(&path).map_err(|e| e.error)?;
                Ok(())
            })
            .map_err(|e| fail(e.to_string()))?;
        Ok(path)
    }

    fn create_dir(&self) -> Result<(), CacheError> {
        std::fs::create_dir_all(&self.dir).map_err(|e| CacheError {
            path: self.dir.clone(),
            message: format!("cannot create the cache directory: {e}"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn write_then_read_and_misses() {
        let dir = tempfile::tempdir().unwrap();
        let cache = DiskCache::new(dir.path().join("c"));
        let k = key(&json!({"b": 1, "a": 2}));
        assert_eq!(k, key(&json!({"a": 2, "b": 1})));
        let name = format!("{k}.json");
        assert_eq!(cache.read::<Value>(&name), None);
        cache.write(&name, &json!({"x": 1.5})).unwrap();
        assert_eq!(cache.read::<Value>(&name), Some(json!({"x": 1.5})));
        std::fs::write(cache.path(&name), "{\"x\": ").unwrap();
        assert_eq!(cache.read::<Value>(&name), None);
    }
}
