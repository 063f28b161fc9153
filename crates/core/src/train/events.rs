//! What a training run reports as it goes: which optimiser runs, the loss
//! history, and the events the user should be told about (a reverted
//! step, the switch to L-BFGS or Gauss–Newton, the end).

use serde::{Deserialize, Serialize};

use crate::train::loss::LossTerms;
use crate::train::optim::LbfgsError;

/// Which optimiser runs (a cheap copy of the trainer's phase).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PhaseKind {
    Adam,
    Lbfgs,
    /// Levenberg–Marquardt on the H_a weights.
    GaussNewton,
    /// Training has ended (converged or the step limit reached).
    Done,
}

impl PhaseKind {
    /// Machine-readable: "adam", "lbfgs", "done" (CLI progress, status JSON).
    pub fn label(self) -> &'static str {
        match self {
            PhaseKind::Adam => "adam",
            PhaseKind::Lbfgs => "lbfgs",
            PhaseKind::GaussNewton => "gn",
            PhaseKind::Done => "done",
        }
    }
    /// For people: "Adam", "L-BFGS", "done" (the explorer's controls).
    pub fn title(self) -> &'static str {
        match self {
            PhaseKind::Adam => "Adam",
            PhaseKind::Lbfgs => "L-BFGS",
            PhaseKind::GaussNewton => "Gauss-Newton",
            PhaseKind::Done => "done",
        }
    }
}

impl std::fmt::Display for PhaseKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.label())
    }
}

/// One point of the loss history.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HistoryPoint {
    pub step: u64,
    pub elapsed_s: f64,
    pub terms: LossTerms,
}

/// Why L-BFGS (re)started.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum LbfgsCause {
    /// Adam's best loss improved by less than the switch tolerance over a
    /// window of steps (`improvement` ≥ 0).
    AdamStalled { improvement: f64, window: u64 },
    /// Adam reached its step limit.
    AdamLimit,
    /// The user asked for it ([`crate::train::trainer::Trainer::polish`]).
    Polish,
    /// Fresh collocation points (`lbfgs_resample_every`).
    Resample,
    /// The line search ended (argmin's reason); fresh curvature memory.
    LineSearchRestart { reason: String },
    /// Gauss–Newton stalled (the reason): L-BFGS takes over the H_a
    /// weights. Measured on the pendulum with `J1 = -0.5`: LM stalls where
    /// the Lyapunov hinge sits at its kink (it switches on at every trial).
    GaussNewtonStalled { reason: String },
    /// Warm from weights that were trained already (a design change, a
    /// file given with `--init`): no Adam warm-up.
    WarmStart,
}

impl LbfgsCause {
    /// Whether this starts L-BFGS from Adam (or from a finished run), as
    /// opposed to restarting a running L-BFGS.
    pub fn leaves_adam(&self) -> bool {
        matches!(
            self,
            LbfgsCause::AdamStalled { .. }
                | LbfgsCause::AdamLimit
                | LbfgsCause::Polish
                | LbfgsCause::WarmStart
        )
    }
}

impl std::fmt::Display for LbfgsCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LbfgsCause::AdamStalled {
                improvement,
                window,
            } => write!(f, "Adam improved by {improvement:.2e} over {window} steps"),
            LbfgsCause::AdamLimit => f.write_str("Adam step limit"),
            LbfgsCause::Polish => f.write_str("polish requested"),
            LbfgsCause::Resample => f.write_str("fresh collocation points"),
            LbfgsCause::LineSearchRestart { reason } => write!(f, "restart after: {reason}"),
            LbfgsCause::GaussNewtonStalled { reason } => write!(f, "after {reason}"),
            LbfgsCause::WarmStart => f.write_str("warm start from trained weights"),
        }
    }
}

/// Why training ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum FinishReason {
    /// `max_lbfgs_iterations` reached.
    IterationLimit,
    /// `max_gn_iterations` reached.
    GaussNewtonLimit,
    /// Three line-search restarts in a row without progress (argmin's
    /// reason for the last).
    Stalled { reason: String },
}

/// What happened.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum TrainEventKind {
    /// L-BFGS started (from Adam, or restarted).
    LbfgsStarted(LbfgsCause),
    /// Levenberg–Marquardt started on the H_a weights.
    GaussNewtonStarted(LbfgsCause),
    /// L-BFGS could not start; training ended.
    LbfgsFailed(LbfgsError),
    /// A non-finite loss or gradient: the weights were reverted and the
    /// learning rate halved to `learning_rate`.
    RevertedNonFinite { learning_rate: f64 },
    /// Training ended.
    Finished(FinishReason),
}

impl std::fmt::Display for TrainEventKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TrainEventKind::LbfgsStarted(cause) => {
                write!(f, "L-BFGS on the H_a weights, Adam on R2 ({cause})")
            }
            TrainEventKind::GaussNewtonStarted(cause) => {
                write!(f, "Gauss-Newton (Levenberg-Marquardt) on the H_a weights, Adam on R2 ({cause})")
            }
            TrainEventKind::LbfgsFailed(e) => write!(f, "{e}"),
            TrainEventKind::RevertedNonFinite { learning_rate } => write!(
                f,
                "non-finite loss or gradient: reverted to the last finite weights, learning rate halved to {learning_rate:.2e}"
            ),
            TrainEventKind::Finished(FinishReason::IterationLimit) => {
                f.write_str("training finished: L-BFGS iteration limit")
            }
            TrainEventKind::Finished(FinishReason::GaussNewtonLimit) => {
                f.write_str("training finished: Gauss-Newton iteration limit")
            }
            TrainEventKind::Finished(FinishReason::Stalled { reason }) => {
                write!(f, "training finished: {reason}")
            }
        }
    }
}

/// Something the user should be told about (a reverted step, the switch).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainEvent {
    pub step: u64,
    pub kind: TrainEventKind,
}

impl TrainEvent {
    /// The text shown to the user.
    pub fn message(&self) -> String {
        self.kind.to_string()
    }
    /// Whether L-BFGS takes over from Adam here (where the explorer's loss
    /// plot marks "L-BFGS from here").
    pub fn leaves_adam(&self) -> bool {
        matches!(&self.kind,
            TrainEventKind::LbfgsStarted(cause) | TrainEventKind::GaussNewtonStarted(cause)
                if cause.leaves_adam())
    }
}

impl std::fmt::Display for TrainEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.kind.fmt(f)
    }
}
