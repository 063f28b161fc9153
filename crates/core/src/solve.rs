//! Train until the solved check holds: the trainer runs, and the check
//! runs between steps on a cadence of trainer steps, so "time to a working
//! controller" is measured the same way by `nidapbc train` (which stops
//! there by default), the solve rows of `nidapbc bench` and the tests. A
//! check that fails on its grid skips its closed-loop runs ([`passes`]).
//!
//! Checks are not training: their cost is in the wall time, not in
//! [`SolveOutcome::training_s`]. The cadence counts the running phase's
//! own steps (Adam steps, L-BFGS or Gauss–Newton iterations), never
//! seconds, so a seed stops at the same step, with the same weights, on
//! any machine and under any load (a cadence in training time made the
//! same `nidapbc train` stop at steps 148–152 over three runs). A check
//! runs once the phase's step count has grown by [`CheckCadence::growth`]
//! since the last one (at least [`CheckCadence::min_steps`] later), so
//! the steps taken are at most that factor above the first passing step
//! of the phase, and the checks are a logarithmic number. The Adam
//! warm-up of Gauss–Newton is not checked: it is a fixed start for the
//! iterations, not a solver.

use web_time::Instant;

use crate::check::full::{check, passes, CheckConfig, CheckReport};
use crate::train::config::Optimizer;
use crate::train::events::PhaseKind;
use crate::train::trainer::Trainer;

/// When [`train_until_solved`] runs the check.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CheckCadence {
    /// Steps of a second-order phase (L-BFGS, Gauss–Newton) between two
    /// checks, at least.
    pub min_steps: u64,
    /// Adam steps between two checks, at least (an Adam step costs a small
    /// fraction of an iteration).
    pub min_adam_steps: u64,
    /// The next check when the phase's step count has grown by this factor.
    pub growth: f64,
}

impl Default for CheckCadence {
    fn default() -> Self {
        Self {
            min_steps: 1,
            min_adam_steps: 25,
            growth: 1.15,
        }
    }
}

impl CheckCadence {
    /// The phase step count of the check after one at `steps` (steps of
    /// the phase `kind`).
    pub fn next_after(&self, kind: PhaseKind, steps: u64) -> u64 {
        let min = match kind {
            PhaseKind::Adam => self.min_adam_steps,
            _ => self.min_steps,
        }
        .max(1);
        let grown = (steps as f64 * self.growth.max(1.0)).ceil() as u64;
        grown.max(steps.saturating_add(min))
    }
}

/// The running phase and its own step count, or `None` where no check
/// runs: the Adam warm-up of Gauss–Newton, and a robust run before
/// Adam and Gauss–Newton are over (its goal is the rest-point residual's
/// optimum, not the first weights that pass: the pendulum passes after
/// about 40 Gauss–Newton iterations, before that residual has stiffened
/// `H_d` at all).
fn checked_phase(trainer: &Trainer) -> Option<(PhaseKind, u64)> {
    let kind = trainer.phase_kind();
    let robust = trainer.config().robust.is_some();
    match kind {
        PhaseKind::Adam
            if robust || trainer.config().schedule.optimizer == Optimizer::GaussNewton =>
        {
            None
        }
        PhaseKind::GaussNewton if robust => None,
        PhaseKind::Adam => Some((kind, trainer.adam_steps())),
        PhaseKind::Lbfgs => Some((kind, trainer.lbfgs_iterations())),
        PhaseKind::GaussNewton => Some((kind, trainer.gn_iterations())),
        PhaseKind::Done => Some((kind, trainer.steps())),
    }
}

/// How a run ended.
#[derive(Clone, Debug)]
pub struct SolveOutcome {
    /// SPEC §7 held at the last check.
    pub passed: bool,
    /// Training time (checks excluded) at the last check, s.
    pub training_s: f64,
    /// Wall time, checks included, s.
    pub wall_s: f64,
    /// Trainer steps (Adam + L-BFGS + Gauss–Newton) at the last check.
    pub steps: u64,
    /// Checks run.
    pub checks: u32,
    /// The last check's report.
    pub report: CheckReport,
}

/// Steps `trainer` until [`check`] passes (a robust run: once it has
/// stalled Gauss–Newton), training ends, or the training time reaches `training_cap_s`; `after_step` sees the trainer after every
/// step (progress output) and returns `false` to stop there. The trainer is left at the weights of the last
/// check, so its model is the one the outcome describes.
pub fn train_until_solved(
    trainer: &mut Trainer,
    check_config: &CheckConfig,
    cadence: CheckCadence,
    training_cap_s: f64,
    mut after_step: impl FnMut(&Trainer) -> bool,
) -> SolveOutcome {
    let start = Instant::now();
    let mut checks = 0;
    // The phase and its step count at which the next check runs.
    let mut next_check: Option<(PhaseKind, u64)> = None;
    loop {
        let more = trainer.step() && after_step(trainer);
        let training_s = trainer.elapsed_s();
        let capped = training_s >= training_cap_s;
        let phase = checked_phase(trainer);
        // A new phase's schedule starts at its first step.
        let due = phase.is_some_and(|(kind, steps)| {
            let next = match next_check {
                Some((next_kind, next_steps)) if next_kind == kind => next_steps,
                _ => cadence.next_after(kind, 0),
            };
            steps >= next
        });
        if !due && more && !capped {
            continue;
        }
        if let Some((kind, steps)) = phase {
            next_check = Some((kind, cadence.next_after(kind, steps)));
        }
        let model = trainer.model();
        let passed = passes(&model, check_config);
        checks += 1;
        if passed.is_some() || !more || capped {
            // A failed run ends with its whole report.
            let report = passed.unwrap_or_else(|| check(&model, check_config));
            return SolveOutcome {
                passed: report.passed,
                training_s,
                wall_s: start.elapsed().as_secs_f64(),
                steps: trainer.steps(),
                checks,
                report,
            };
        }
    }
}
