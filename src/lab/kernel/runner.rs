//! The one runner loop of the lab: a phase of a simulation run on [`World::run_for`] with an
//! observer, progress and cancellation, ending with a [`PhaseEnd`].
//!
//! A phase is a number of steps fixed before it starts ([`Span`]) and an observer called every
//! `every_steps` steps and after the last; the observer ends the phase early by returning
//! [`Control::Stop`] (the heap is at rest, the strip broke). Between observer calls the engine
//! runs undisturbed, so splitting a run into phases or observer calls never changes its numbers.

use std::time::Instant;

use crate::dem::{self, Control, StopReason, World};
use crate::lab::{LabError, RunContext};

/// How long a phase runs and how often its observer looks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Span {
    /// At most `max_s` (rounded up to whole steps), looking every `check_every_s` (rounded to
    /// whole steps, at least one).
    UpTo { max_s: f64, check_every_s: f64 },
    /// `duration_s` rounded to whole steps, looking every `every_steps` steps.
    Exactly { duration_s: f64, every_steps: u64 },
}

/// Where a phase's progress goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Progress {
    /// The runner reports the fraction of the phase's steps, mapped into `[from, to]` of the
    /// caller's progress (at most every 0.25 s of wall time).
    Range(f64, f64),
    /// The observer reports progress itself.
    Observer,
}

/// Why a phase ended (a cancelled or diverged run is an error, never an end).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PhaseEnd {
    /// The observer stopped it.
    Stopped,
    /// All its steps ran.
    Completed,
}

/// A diverged engine's error as the lab's: an invalid engine input names its field.
pub fn engine_err(e: dem::DemError) -> LabError {
    match e {
        dem::DemError::Invalid { field, message } => LabError::Invalid { field, message },
        other => LabError::Engine(other),
    }
}

/// Run one phase. Cancellation is checked before the first step and after every observer call;
/// a cancelled phase returns [`LabError::Cancelled`], a diverged one the engine error.
pub fn run_phase(
    world: &mut World,
    span: Span,
    ctx: &RunContext,
    progress: Progress,
    mut observer: impl FnMut(&World) -> Control,
) -> Result<PhaseEnd, LabError> {
    world.prepare()?;
    let dt = world
        .time_step_s()
        .ok_or_else(|| LabError::Other("the engine chose no time step".into()))?;
    let (total_steps, every_steps) = match span {
        Span::UpTo {
            max_s,
            check_every_s,
        } => (
            ((max_s / dt).ceil() as u64).max(1),
            ((check_every_s / dt).round() as u64).max(1),
        ),
        Span::Exactly {
            duration_s,
            every_steps,
        } => ((duration_s / dt).round() as u64, every_steps.max(1)),
    };
    if ctx.cancelled() {
        return Err(LabError::Cancelled);
    }
    let start_step = world.step_count();
    let mut last_report = Instant::now();
    let (mut cancelled, mut stopped) = (false, false);
    let reason = world.run_for(total_steps as f64 * dt, every_steps, |w| {
        if let Progress::Range(from, to) = progress
            && last_report.elapsed().as_secs_f64() > 0.25
        {
            let done = (w.step_count() - start_step) as f64 / total_steps.max(1) as f64;
            ctx.progress(from + (to - from) * done);
            last_report = Instant::now();
        }
        if observer(w) == Control::Stop {
            stopped = true;
            return Control::Stop;
        }
        if ctx.cancelled() {
            cancelled = true;
            return Control::Stop;
        }
        Control::Continue
    });
    match reason.map_err(engine_err)? {
        StopReason::Diverged { error, .. } => Err(LabError::Engine(error)),
        _ if stopped => Ok(PhaseEnd::Stopped),
        _ if cancelled => Err(LabError::Cancelled),
        _ => Ok(PhaseEnd::Completed),
    }
}

/// Run at most `max_s`, checking `done` every `check_every_s`; true when `done` ended the phase.
/// The settling, lifting and resting phases of the heap experiments.
pub fn run_until(
    world: &mut World,
    max_s: f64,
    check_every_s: f64,
    ctx: &RunContext,
    (from, to): (f64, f64),
    mut done: impl FnMut(&World) -> bool,
) -> Result<bool, LabError> {
    let end = run_phase(
        world,
        Span::UpTo {
            max_s,
            check_every_s,
        },
        ctx,
        Progress::Range(from, to),
        |w| {
            tracing::debug!(
                t_s = w.time_s(),
                ke_translational_per_particle_j =
                    super::rest::Watch::translational_ke_per_particle(w),
                contacts = w.contact_count(),
                "lab phase"
            );
            if done(w) {
                Control::Stop
            } else {
                Control::Continue
            }
        },
    )?;
    Ok(end == PhaseEnd::Stopped)
}
