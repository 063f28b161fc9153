//! What the UI and the engine say to each other, whichever runs the engine
//! (the frame, a native thread or a Web Worker): [`Command`]s one way,
//! [`Snapshot`]s the other (as `crate::stepped::Reply`).
//!
//! On the wire (a Web Worker) a message is postcard bytes in a
//! transferable `ArrayBuffer`: compact, and every `f64` crosses bit for
//! bit, NaN and infinities included (a diverging run must arrive as it is;
//! JSON has no NaN). The one type postcard cannot read back is the
//! internally tagged `System`, which crosses as its JSON ([`WireSystem`]).

use serde::{Deserialize, Serialize};

use nidapbc_core::design::{Design, DesignWarning};
use nidapbc_core::model::{TrainedModel, TrainingRecord};
use nidapbc_core::nn::networks::Networks;
use nidapbc_core::plant::System;
use nidapbc_core::train::config::TrainConfig;
use nidapbc_core::train::events::{HistoryPoint, PhaseKind, TrainEvent};
use nidapbc_core::train::loss::{LossTerms, TermWeights};
use nidapbc_core::train::parts::{LossSetup, PartResult, Work};

use crate::analysis::{LandscapeMap, LiveCheck, LiveRegion};
use crate::robustness::{LiveRobustness, RobustnessRequest};
use crate::slice::Slice;

/// What the UI asks of the engine.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Command {
    /// A new trainer (a new generation).
    Rebuild(Box<Rebuild>),
    /// Keeps training from the current weights on a new design.
    SetDesign(Design),
    /// Keeps training from the current weights with a new configuration
    /// (same network shape).
    SetConfig(TrainConfig),
    SetRunning(bool),
    /// Holds training (`true`) while the UI shows a design it cannot
    /// train, and lets it go on (`false`); the play state stays.
    Hold(bool),
    /// Pauses, then one step.
    Step,
    /// Leaves Adam for the optimiser after it now.
    Polish,
    /// Pauses, then exactly `count` steps; the snapshot after the last one
    /// lists `id` in [`Snapshot::completed`].
    TrainSteps {
        id: u64,
        count: u64,
    },
    /// The landscape's slice (a new map is computed soon).
    SetSlice(Slice),
    /// Whether the live solved check runs.
    SetLiveCheck(bool),
    /// The torque limit of the runs drawn over the landscape, N·m.
    SetTorqueLimit(Option<f64>),
    /// Whether the maps include the basins of attraction (the basin view
    /// is shown).
    SetBasin(bool),
    /// The robustness sweep of the current model on the real plant's
    /// loop (`None`: none is computed).
    SetRobustness(Option<RobustnessRequest>),
    /// Trains at a quarter of the pace (`true`: the live check has passed,
    /// the rest is polish) or at full pace; a new design or run goes back
    /// to full pace by itself.
    SetQuiet(bool),
    /// Trains on `count` workers (this one and `count - 1` helpers
    /// started from `script`, the module that loads the worker). Only the
    /// trainer worker acts on it; elsewhere it is ignored.
    SetWorkers {
        count: u32,
        script: String,
    },
}

/// What the trainer worker asks of a helper: build the loss (a setup),
/// then compute parts of [`Work`] on it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum HelperCommand {
    Setup {
        id: u64,
        setup: Box<WireLossSetup>,
    },
    Compute {
        setup_id: u64,
        work_id: u64,
        work: Work,
        parts: Vec<usize>,
    },
}

/// What a helper answers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum HelperReply {
    Ready,
    Part {
        work_id: u64,
        part: usize,
        result: PartResult,
    },
    /// A compute order on a setup the helper does not have, or a message
    /// it could not read.
    Refused {
        work_id: u64,
        reason: String,
    },
}

/// A loss setup on the wire (the system as its JSON).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WireLossSetup {
    pub system: WireSystem,
    #[serde(default)]
    pub variants: Vec<WireSystem>,
    pub design: Design,
    pub nets: Networks,
    pub term_weights: TermWeights,
    pub points: Vec<f64>,
}

impl WireLossSetup {
    pub fn of(setup: LossSetup) -> Self {
        Self {
            system: WireSystem(setup.system),
            variants: setup.variants.into_iter().map(WireSystem).collect(),
            design: setup.design,
            nets: setup.nets,
            term_weights: setup.term_weights,
            points: setup.points,
        }
    }

    pub fn into_setup(self) -> LossSetup {
        LossSetup {
            system: self.system.0,
            variants: self.variants.into_iter().map(|wire| wire.0).collect(),
            design: self.design,
            nets: self.nets,
            term_weights: self.term_weights,
            points: self.points,
        }
    }
}

/// A new trainer: from the seed, or from `warm`. The UI has validated
/// the design.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rebuild {
    pub system: WireSystem,
    pub design: Design,
    pub config: TrainConfig,
    pub warm: Option<WireModel>,
    /// Whether it trains by itself from the start.
    pub running: bool,
}

/// The engine's state, for drawing: everything but the history is whole;
/// the history and the events are what was added since the last snapshot.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// Counts rebuilds: a new generation is a new run (history restarts).
    pub generation: u64,
    /// Counts every change of the model's design or configuration.
    pub revision: u64,
    pub trainer: Option<TrainerStatus>,
    /// Whether training runs by itself (the play/pause state).
    pub running: bool,
    /// Whether the trainer is training (running, or steps requested, and
    /// not finished).
    pub training: bool,
    /// Commands handled so far: the UI knows which of its own the
    /// snapshot has seen.
    pub handled: u64,
    /// Index in the run's history of `history[0]`.
    pub history_from: usize,
    pub history: Vec<HistoryPoint>,
    /// Index in the run's events of `events[0]`.
    pub events_from: usize,
    pub events: Vec<TrainEvent>,
    /// A map finished since the last snapshot.
    pub map: Option<LandscapeMap>,
    /// A live check finished since the last snapshot.
    pub metrics: Option<LiveCheck>,
    /// Progress of the running live check in [0, 1].
    pub metrics_progress: Option<f64>,
    /// The step of the last live check finished: newer than `metrics`'
    /// when a passing check stayed and a newer one failed.
    pub checked_step: Option<u64>,
    /// The step of a newer passing check waiting for its view (maps,
    /// region estimate) before it replaces `metrics`.
    #[serde(default)]
    pub pending_step: Option<u64>,
    /// A Lyapunov region estimate finished since the last snapshot.
    #[serde(default)]
    pub region: Option<LiveRegion>,
    /// Progress of the running region estimate in [0, 1].
    #[serde(default)]
    pub region_progress: Option<f64>,
    /// A robustness sweep finished since the last snapshot.
    pub robustness: Option<LiveRobustness>,
    /// Progress of the running robustness sweep in [0, 1].
    pub robustness_progress: Option<f64>,
    /// [`Command::TrainSteps`] requests finished.
    pub completed: Vec<u64>,
    /// A command the engine could not carry out, in words.
    pub error: Option<String>,
    /// Workers training (this one and its helpers; 1 without helpers).
    pub workers: u32,
}

/// The trainer's state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainerStatus {
    pub model: WireModel,
    pub config: TrainConfig,
    pub phase: PhaseKind,
    pub steps: u64,
    pub adam_steps: u64,
    pub lbfgs_iterations: u64,
    pub gn_iterations: u64,
    /// Training time (not wall time), s.
    pub elapsed_s: f64,
    pub last_terms: LossTerms,
    /// The loss when this generation started.
    pub first_terms: LossTerms,
    pub warnings: Vec<DesignWarning>,
}

/// A system that crosses as its JSON (`System` is internally tagged,
/// which a format that does not describe itself cannot read).
#[derive(Clone, Debug, PartialEq)]
pub struct WireSystem(pub System);

impl Serialize for WireSystem {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let text = serde_json::to_string(&self.0).map_err(serde::ser::Error::custom)?;
        serializer.serialize_str(&text)
    }
}

impl<'de> Deserialize<'de> for WireSystem {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        serde_json::from_str(&text)
            .map(WireSystem)
            .map_err(serde::de::Error::custom)
    }
}

/// A trained model on the wire: its parts, the system as [`WireSystem`].
#[derive(Clone, Debug, PartialEq)]
pub struct WireModel(pub TrainedModel);

#[derive(Serialize, Deserialize)]
struct ModelParts {
    system: WireSystem,
    design: Design,
    nets: Networks,
    theta: Vec<f64>,
    record: TrainingRecord,
}

impl Serialize for WireModel {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let model = &self.0;
        ModelParts {
            system: WireSystem(model.system.clone()),
            design: model.design.clone(),
            nets: model.nets.clone(),
            theta: model.theta.clone(),
            record: model.record.clone(),
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for WireModel {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let parts = ModelParts::deserialize(deserializer)?;
        Ok(WireModel(TrainedModel {
            system: parts.system.0,
            design: parts.design,
            nets: parts.nets,
            theta: parts.theta,
            record: parts.record,
        }))
    }
}

/// A message as the bytes that cross to or from a worker.
pub fn encode<T: Serialize>(message: &T) -> Result<Vec<u8>, String> {
    postcard::to_allocvec(message).map_err(|e| format!("could not encode a message: {e}"))
}

/// The message in `bytes`, or what is wrong with it.
pub fn decode<T: for<'de> Deserialize<'de>>(bytes: &[u8]) -> Result<T, String> {
    postcard::from_bytes(bytes).map_err(|e| format!("unreadable message: {e}"))
}
