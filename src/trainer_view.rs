//! What the UI knows of the trainer: the latest snapshot of the engine
//! (wherever it runs) with the history accumulated, read through the
//! same names as the trainer's own accessors.

use nidapbc_core::design::{Design, DesignWarning};
use nidapbc_core::model::TrainedModel;
use nidapbc_core::plant::System;
use nidapbc_core::train::config::TrainConfig;
use nidapbc_core::train::events::{HistoryPoint, PhaseKind, TrainEvent};
use nidapbc_core::train::loss::LossTerms;
use nidapbc_session::protocol::{Snapshot, TrainerStatus};

/// Which run a snapshot belongs to: the engine (a restarted worker is a
/// new one) and its generation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RunId {
    pub engine: u64,
    pub generation: u64,
}

pub struct TrainerView {
    pub run: RunId,
    pub revision: u64,
    status: TrainerStatus,
    history: Vec<HistoryPoint>,
    events: Vec<TrainEvent>,
}

/// What applying a snapshot changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewChange {
    /// A new run (rebuilt trainer): the history starts again.
    NewRun,
    /// The same run on a new design or configuration.
    NewRevision,
    Progress,
}

impl TrainerView {
    /// The view of `snapshot`'s trainer, or `None` if it has none.
    pub fn from_snapshot(run: RunId, snapshot: &Snapshot) -> Option<Self> {
        let status = snapshot.trainer.clone()?;
        let mut view = Self {
            run,
            revision: snapshot.revision,
            status,
            history: Vec::new(),
            events: Vec::new(),
        };
        view.append(snapshot);
        Some(view)
    }

    /// Takes in a later snapshot of the same run.
    pub fn update(&mut self, snapshot: &Snapshot) -> ViewChange {
        if let Some(status) = &snapshot.trainer {
            self.status = status.clone();
        }
        self.append(snapshot);
        if snapshot.revision != self.revision {
            self.revision = snapshot.revision;
            ViewChange::NewRevision
        } else {
            ViewChange::Progress
        }
    }

    fn append(&mut self, snapshot: &Snapshot) {
        // Snapshots arrive in order; the cut only matters if one was lost.
        self.history.truncate(snapshot.history_from);
        self.history.extend_from_slice(&snapshot.history);
        self.events.truncate(snapshot.events_from);
        self.events.extend_from_slice(&snapshot.events);
    }

    pub fn system(&self) -> &System {
        &self.status.model.0.system
    }
    pub fn design(&self) -> &Design {
        &self.status.model.0.design
    }
    pub fn config(&self) -> &TrainConfig {
        &self.status.config
    }
    pub fn warnings(&self) -> &[DesignWarning] {
        &self.status.warnings
    }
    pub fn phase_kind(&self) -> PhaseKind {
        self.status.phase
    }
    pub fn steps(&self) -> u64 {
        self.status.steps
    }
    pub fn adam_steps(&self) -> u64 {
        self.status.adam_steps
    }
    pub fn lbfgs_iterations(&self) -> u64 {
        self.status.lbfgs_iterations
    }
    pub fn gn_iterations(&self) -> u64 {
        self.status.gn_iterations
    }
    /// Training time, s.
    pub fn elapsed_s(&self) -> f64 {
        self.status.elapsed_s
    }
    pub fn last_terms(&self) -> LossTerms {
        self.status.last_terms
    }
    /// The loss when this run started.
    pub fn first_terms(&self) -> LossTerms {
        self.status.first_terms
    }
    pub fn history(&self) -> &[HistoryPoint] {
        &self.history
    }
    pub fn events(&self) -> &[TrainEvent] {
        &self.events
    }
    pub fn is_done(&self) -> bool {
        self.status.phase == PhaseKind::Done
    }
    /// The model at the snapshot.
    pub fn model_ref(&self) -> &TrainedModel {
        &self.status.model.0
    }
    pub fn model(&self) -> TrainedModel {
        self.status.model.0.clone()
    }
    /// The model with the weights `theta` of a live check's snapshot
    /// (`None` if they do not fit its networks: a check of another run).
    pub fn model_with(&self, theta: &[f64]) -> Option<TrainedModel> {
        (theta.len() == self.model_ref().theta.len()).then(|| {
            let mut model = self.model();
            model.theta = theta.to_vec();
            model
        })
    }
}
