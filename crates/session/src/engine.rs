//! The engine: the trainer and the background analyses of its model,
//! driven by [`Command`]s and read through [`Snapshot`]s. The same engine
//! runs in the frame (tests, and the fallback when no worker starts), in
//! a native thread (`nidapbc gui`) and in a Web Worker; its results do not
//! depend on which (a step's slicing never changes it).

use web_time::Duration;

use nidapbc_core::design::ValidDesign;
use nidapbc_core::train::loss::LossTerms;
use nidapbc_core::train::trainer::Trainer;

use crate::analysis::Analysis;
use crate::protocol::{Command, Rebuild, Snapshot, TrainerStatus, WireModel};
use crate::slice::Slice;

/// How an engine off the UI thread (a worker, a thread) divides its time:
/// training in slices of [`Pace::TRAIN`], each followed by up to
/// [`Pace::ANALYSIS`] of analysis (more when nothing trains), and a
/// snapshot at least every [`Pace::SNAPSHOT`] (also a heartbeat).
pub struct Pace;

impl Pace {
    pub const TRAIN: Duration = Duration::from_millis(40);
    /// A quarter of the time while training: the live check stays a few
    /// seconds behind.
    pub const ANALYSIS: Duration = Duration::from_millis(13);
    pub const ANALYSIS_IDLE: Duration = Duration::from_millis(40);
    pub const SNAPSHOT: Duration = Duration::from_millis(150);
    /// How long to wait for commands when there is nothing to do.
    pub const IDLE_WAIT: Duration = Duration::from_millis(30);
}

/// A [`Command::TrainSteps`] under way.
#[derive(Clone, Copy, Debug)]
struct StepsRequest {
    id: u64,
    remaining: u64,
}

pub struct Engine {
    trainer: Option<Trainer>,
    first_terms: LossTerms,
    generation: u64,
    revision: u64,
    running: bool,
    steps_request: Option<StepsRequest>,
    analysis: Analysis,
    slice: Slice,
    /// History and events already sent.
    sent_history: usize,
    sent_events: usize,
    /// The map and check already sent (by the step they are of, and
    /// whether one was sent at all for the current revision).
    sent_map: Option<u64>,
    sent_metrics: Option<u64>,
    completed: Vec<u64>,
    error: Option<String>,
    /// Commands handled so far.
    handled: u64,
}

impl Default for Engine {
    fn default() -> Self {
        Self::new()
    }
}

impl Engine {
    pub fn new() -> Self {
        Self {
            trainer: None,
            first_terms: LossTerms::default(),
            generation: 0,
            revision: 0,
            running: false,
            steps_request: None,
            analysis: Analysis::default(),
            slice: Slice::Q1Q2,
            sent_history: 0,
            sent_events: 0,
            sent_map: None,
            sent_metrics: None,
            completed: Vec::new(),
            error: None,
            handled: 0,
        }
    }

    pub fn trainer(&self) -> Option<&Trainer> {
        self.trainer.as_ref()
    }

    /// Carries out one command. A command that cannot be carried out
    /// leaves the trainer as it was and says why in the next snapshot.
    pub fn handle(&mut self, command: Command) {
        self.handled += 1;
        match command {
            Command::Rebuild(rebuild) => {
                let Rebuild {
                    system,
                    design,
                    config,
                    warm,
                    running,
                } = *rebuild;
                match ValidDesign::new(system.0, design) {
                    Ok(design) => {
                        let trainer = match warm {
                            Some(WireModel(model)) => {
                                Trainer::with_weights(design, config, model.nets, model.theta)
                            }
                            None => Trainer::new(design, config),
                        };
                        self.first_terms = trainer.last_terms();
                        self.trainer = Some(trainer);
                        self.generation += 1;
                        self.sent_history = 0;
                        self.sent_events = 0;
                        self.running = running;
                        self.steps_request = None;
                        self.model_changed();
                    }
                    Err(e) => self.error = Some(e.to_string()),
                }
            }
            Command::SetDesign(design) => {
                if let Some(trainer) = self.trainer.as_mut() {
                    match trainer.set_design(design) {
                        Ok(()) => self.model_changed(),
                        Err(e) => self.error = Some(e.to_string()),
                    }
                }
            }
            Command::SetConfig(config) => {
                if let Some(trainer) = self.trainer.as_mut() {
                    if config.net == trainer.config().net {
                        trainer.set_config(config);
                        self.model_changed();
                    } else {
                        self.error =
                            Some("a new network shape needs a new trainer (a rebuild)".to_string());
                    }
                }
            }
            Command::SetRunning(running) => {
                self.running = running;
                if running {
                    self.steps_request = None;
                }
            }
            Command::Step => {
                self.running = false;
                self.steps_request = None;
                if let Some(trainer) = self.trainer.as_mut() {
                    let _: bool = trainer.step();
                }
            }
            Command::Polish => {
                if let Some(trainer) = self.trainer.as_mut() {
                    trainer.polish();
                    self.running = true;
                }
            }
            Command::TrainSteps { id, count } => {
                self.running = false;
                if let Some(previous) = self.steps_request.take() {
                    // A new request replaces an unfinished one, which ends.
                    self.completed.push(previous.id);
                }
                if count == 0 || self.trainer.is_none() {
                    self.completed.push(id);
                } else {
                    self.steps_request = Some(StepsRequest {
                        id,
                        remaining: count,
                    });
                }
            }
            Command::SetSlice(slice) => {
                if slice != self.slice {
                    self.slice = slice;
                    self.analysis.refresh_map();
                }
            }
            Command::SetLiveCheck(enabled) => self.analysis.metrics_enabled = enabled,
        }
    }

    /// The model's design or configuration changed: old analyses go.
    fn model_changed(&mut self) {
        self.revision += 1;
        self.analysis.invalidate();
        self.sent_map = None;
        self.sent_metrics = None;
    }

    /// Whether the trainer trains (running, or steps requested).
    pub fn is_training(&self) -> bool {
        let trainable = self.trainer.as_ref().is_some_and(|t| !t.is_done());
        trainable && (self.running || self.steps_request.is_some())
    }

    /// Whether [`Self::work`] has anything to do.
    pub fn has_work(&self) -> bool {
        let analysis_pending = self
            .trainer
            .as_ref()
            .is_some_and(|t| !self.analysis.is_idle(t.steps()));
        self.is_training() || analysis_pending
    }

    /// Trains for about `train` (nothing if paused), then advances the
    /// analyses for up to `analysis`. Returns the steps completed.
    pub fn work(&mut self, train: Duration, analysis: Duration) -> u64 {
        let Some(trainer) = self.trainer.as_mut() else {
            return 0;
        };
        let mut steps = 0;
        if train.is_zero() {
            // Nothing trains (a slice would run even on a zero budget).
        } else if let Some(mut request) = self.steps_request.take() {
            steps = trainer.run_for_at_most(train, request.remaining);
            request.remaining -= steps.min(request.remaining);
            if request.remaining == 0 || trainer.is_done() {
                self.completed.push(request.id);
            } else {
                self.steps_request = Some(request);
            }
        } else if self.running {
            if trainer.is_done() {
                self.running = false;
            } else {
                steps = trainer.run_for(train);
            }
        }
        if !analysis.is_zero() {
            let trainer = &*trainer;
            self.analysis
                .advance(|| trainer.model(), trainer.steps(), self.slice, analysis);
        }
        steps
    }

    /// One piece of work at [`Pace`]; `true` if it did something (else
    /// the caller waits [`Pace::IDLE_WAIT`] for commands).
    pub fn work_slice(&mut self) -> bool {
        if !self.has_work() {
            return false;
        }
        let start = web_time::Instant::now();
        let training = self.is_training();
        let analysis = if training {
            Pace::ANALYSIS
        } else {
            Pace::ANALYSIS_IDLE
        };
        let train = if training {
            Pace::TRAIN
        } else {
            Duration::ZERO
        };
        let steps = self.work(train, analysis);
        // An analysis waiting for its refresh time does nothing.
        steps > 0 || start.elapsed() >= Duration::from_millis(1)
    }

    /// What changed since the last snapshot, and the state as a whole.
    pub fn snapshot(&mut self) -> Snapshot {
        let trainer = self.trainer.as_ref();
        let (history_from, history, events_from, events) = match trainer {
            Some(t) => {
                let history_from = self.sent_history.min(t.history().len());
                let events_from = self.sent_events.min(t.events().len());
                (
                    history_from,
                    t.history()[history_from..].to_vec(),
                    events_from,
                    t.events()[events_from..].to_vec(),
                )
            }
            None => (0, vec![], 0, vec![]),
        };
        self.sent_history = history_from + history.len();
        self.sent_events = events_from + events.len();
        let map = self
            .analysis
            .map
            .as_ref()
            .filter(|m| self.sent_map != Some(m.at_step))
            .cloned();
        if let Some(m) = &map {
            self.sent_map = Some(m.at_step);
        }
        let metrics = self
            .analysis
            .metrics
            .as_ref()
            .filter(|m| self.sent_metrics != Some(m.at_step))
            .cloned();
        if let Some(m) = &metrics {
            self.sent_metrics = Some(m.at_step);
        }
        Snapshot {
            generation: self.generation,
            revision: self.revision,
            trainer: trainer.map(|t| TrainerStatus {
                model: WireModel(t.model()),
                config: t.config().clone(),
                phase: t.phase_kind(),
                steps: t.steps(),
                adam_steps: t.adam_steps(),
                lbfgs_iterations: t.lbfgs_iterations(),
                gn_iterations: t.gn_iterations(),
                elapsed_s: t.elapsed_s(),
                last_terms: t.last_terms(),
                first_terms: self.first_terms,
                warnings: t.warnings().to_vec(),
            }),
            running: self.running,
            training: self.is_training(),
            handled: self.handled,
            history_from,
            history,
            events_from,
            events,
            map,
            metrics,
            metrics_progress: self.analysis.metrics_progress(),
            completed: std::mem::take(&mut self.completed),
            error: self.error.take(),
        }
    }
}
