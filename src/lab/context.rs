//! What a running experiment may ask of its caller: report progress, notice cancellation, and how
//! many threads the engine may use inside one simulation.

use std::sync::atomic::{AtomicBool, Ordering};

/// Handed to every experiment. Experiments call [`RunContext::progress`] at least every ~0.5 s of
/// wall time and stop with [`crate::lab::LabError::Cancelled`] once [`RunContext::cancelled`]
/// turns true.
pub struct RunContext<'a> {
    /// Threads for contact evaluation inside one simulation (1 = serial).
    pub threads: usize,
    progress: Option<&'a (dyn Fn(f64) + Sync)>,
    cancel: Option<&'a AtomicBool>,
}

impl<'a> RunContext<'a> {
    /// Serial, no progress reporting, never cancelled.
    pub fn serial() -> Self {
        RunContext {
            threads: 1,
            progress: None,
            cancel: None,
        }
    }

    pub fn new(
        threads: usize,
        progress: Option<&'a (dyn Fn(f64) + Sync)>,
        cancel: Option<&'a AtomicBool>,
    ) -> Self {
        RunContext {
            threads: threads.max(1),
            progress,
            cancel,
        }
    }

    /// Report the completed fraction, clamped to [0, 1].
    pub fn progress(&self, fraction: f64) {
        if let Some(p) = self.progress {
            p(fraction.clamp(0.0, 1.0));
        }
    }

    pub fn cancelled(&self) -> bool {
        self.cancel.is_some_and(|c| c.load(Ordering::Relaxed))
    }

    /// A context for a sub-run that maps its progress into `[start, start + width]` of this one.
    pub fn with_progress<'b>(&'b self, progress: &'b (dyn Fn(f64) + Sync)) -> RunContext<'b> {
        RunContext {
            threads: self.threads,
            progress: Some(progress),
            cancel: self.cancel,
        }
    }
}
