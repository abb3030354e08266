//! The settled layer blocks of a mixture, through the lab's disk cache
//! ([`crate::lab::kernel::cache`]): a block is generated once per key and reused by every later
//! run with the same key. A run always continues from the saved representation, so a fresh and a
//! cached run give identical numbers.

use std::path::PathBuf;

use serde::Serialize;

use crate::lab::kernel::cache::{DiskCache, key};
use crate::lab::{LabError, RunContext};

use super::build::{Block, generate_block};
use super::spec::MixtureConfig;

/// The directory blocks are cached in: `cache_dir`, else `$DEMCAL_CACHE_DIR/mixture_blocks`, else
/// `<system temp>/demcal/mixture_blocks`.
pub fn cache_dir(cfg: &MixtureConfig) -> PathBuf {
    cfg.cache_dir.clone().unwrap_or_else(|| {
        std::env::var_os("DEMCAL_CACHE_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| std::env::temp_dir().join("demcal"))
            .join("mixture_blocks")
    })
}

/// Where and how a block came from.
#[derive(Debug, Clone, Serialize)]
pub struct BlockSource {
    pub layer: String,
    pub key: String,
    pub file: Option<String>,
    pub reused: bool,
}

/// Load the block of layer `k` from the cache or generate (and save) it. The returned block is
/// always the saved representation, so cached and fresh runs continue from identical states.
pub fn block(
    cfg: &MixtureConfig,
    k: usize,
    seed: u64,
    ctx: &RunContext,
) -> Result<(Block, BlockSource), LabError> {
    let key = key(&cfg.block_key(k, seed));
    let layer = cfg.layers[k].layer.clone();
    let source = |file: Option<PathBuf>, reused: bool| BlockSource {
        layer: layer.clone(),
        key: key.clone(),
        file: file.map(|f| f.display().to_string()),
        reused,
    };
    if !cfg.use_cache {
        return Ok((generate_block(cfg, k, seed, ctx)?, source(None, false)));
    }
    let cache = DiskCache::new(cache_dir(cfg));
    let name = format!("block-{key}.json");
    if let Some(b) = cache.read::<Block>(&name) {
        return Ok((b, source(Some(cache.path(&name)), true)));
    }
    let b = generate_block(cfg, k, seed, ctx)?;
    let path = cache
        .write(&name, &b)
        .map_err(|e| LabError::Other(e.to_string()))?;
    Ok((b, source(Some(path), false)))
}
