//! The job kinds one server can run, by name. Each kind is a type implementing [`Kind`], which
//! owns its hooks (parse, budget, validate, run, plot, on_success); the registry holds them
//! erased, so the queue and the submission check never name a kind.
//!
//! Adding a kind: write its type in `src/jobs/kinds/` (a module beside `lab.rs` and `gap.rs`),
//! then add one line to [`Registry::standard_cached`]:
//!
//! ```ignore
//! r.register(MyKind::new());
//! ```
//!
//! Tests and one-off tools can register a kind made of closures, [`FnKind`](super::FnKind).

use std::collections::BTreeMap;
use std::sync::Arc;

use super::kinds::{ErasedKind, GapKind, Kind, LabKind, erase};
use crate::gap::SimCache;
use crate::lab::ExperimentKind;

/// The kinds one server knows, by name.
#[derive(Clone, Default)]
pub struct Registry {
    kinds: BTreeMap<String, Arc<dyn ErasedKind>>,
}

impl Registry {
    pub fn empty() -> Self {
        Registry::default()
    }

    /// Every kind of this build: the lab experiments and `gap` (model-gap analysis).
    pub fn standard() -> Self {
        Registry::standard_cached(None)
    }

    /// [`Registry::standard`] with the `gap` kind's lab simulations kept in `cache`
    /// (`server.sim_cache_dir`; see [`crate::gap::sim_cache`]).
    pub fn standard_cached(cache: Option<SimCache>) -> Self {
        let mut r = Registry::empty();
        for experiment in ExperimentKind::ALL {
            r.register(LabKind(experiment));
        }
        r.register(GapKind::lab(cache));
        r
    }

    /// Add (or replace) a kind, under its [`Kind::name`].
    pub fn register(&mut self, kind: impl Kind) -> &mut Self {
        let kind = erase(kind);
        self.kinds.insert(kind.name().to_string(), kind);
        self
    }

    pub fn with(mut self, kind: impl Kind) -> Self {
        self.register(kind);
        self
    }

    pub fn get(&self, name: &str) -> Option<&Arc<dyn ErasedKind>> {
        self.kinds.get(name)
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.kinds.keys().map(String::as_str)
    }
}
