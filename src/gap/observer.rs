//! What the analysis reports to whoever runs it, and asks of them: the fraction done with the
//! stage it is in, and whether to stop. gap knows no runner: the server's job context
//! implements [`Observer`] (`jobs::kinds::gap`), `demcal gap` draws a progress bar through
//! [`OnProgress`], and a caller that wants neither passes [`Unobserved`].
//!
//! Why a trait and not a flag: the analysis reads the runner's own state at each check, so a
//! cancelled job stops at the next simulation without any thread copying one flag into another.

/// The runner as the analysis sees it. `Sync`: the analysis checks it from its parallel
/// predictions.
pub trait Observer: Sync {
    /// `fraction` of the analysis done (in [0, 1]) as `stage` begins.
    fn progress(&self, _fraction: f64, _stage: &str) {}

    /// Whether to stop. Checked before every simulation that is not already cached; the analysis
    /// then returns [`super::GapError::Cancelled`].
    fn cancelled(&self) -> bool {
        false
    }
}

/// Reports nothing and never stops the analysis.
pub struct Unobserved;

impl Observer for Unobserved {}

/// Progress to a closure `(fraction, stage)`; never stops the analysis.
pub struct OnProgress<F>(pub F);

impl<F: Fn(f64, &str) + Sync> Observer for OnProgress<F> {
    fn progress(&self, fraction: f64, stage: &str) {
        (self.0)(fraction, stage)
    }
}
