//! The engine: the trainer and the background analyses of its model,
//! driven by [`Command`]s and read through [`Snapshot`]s. The same engine
//! runs in the frame (tests, and the fallback when no worker starts), in
//! a native thread (`nidapbc gui`) and in a Web Worker; its results do not
//! depend on which (a step's slicing never changes it).

use web_time::Duration;

use nidapbc_core::design::ValidDesign;
use nidapbc_core::train::loss::LossTerms;
use nidapbc_core::train::parts::Work;
use nidapbc_core::train::trainer::Trainer;

use crate::analysis::Analysis;
use crate::helper::HelperPool;
use crate::protocol::{
    Command, HelperCommand, HelperReply, Rebuild, Snapshot, TrainerStatus, WireLossSetup, WireModel,
};
use crate::slice::Slice;
use crate::stepped::{Outcome, Stepped};

/// How the engine divides a slice's time off the UI thread (a worker, a
/// thread): training in slices of [`EnginePace::TRAIN`], and
/// [`EnginePace::ANALYSIS`] of analysis every [`EnginePace::ANALYSIS_EVERY`]
/// (more when nothing trains).
pub struct EnginePace;

impl EnginePace {
    pub const TRAIN: Duration = Duration::from_millis(40);
    /// A quarter of the time while training: the live check stays a few
    /// seconds behind.
    pub const ANALYSIS: Duration = Duration::from_millis(13);
    pub const ANALYSIS_IDLE: Duration = Duration::from_millis(40);
    /// While training, an analysis slice at most this often (a quarter of
    /// the time with [`EnginePace::ANALYSIS`]).
    pub const ANALYSIS_EVERY: Duration = Duration::from_millis(52);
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
    /// The map (by the count of maps finished) and the check (by the step
    /// it is of) already sent.
    sent_map: Option<u64>,
    sent_metrics: Option<u64>,
    sent_region: Option<u64>,
    sent_robustness: Option<u64>,
    completed: Vec<u64>,
    error: Option<String>,
    /// Commands handled so far.
    handled: u64,
    /// Training holds (the UI shows a design it cannot train).
    held: bool,
    /// Polishing a solved model: training takes a quarter of the time.
    quiet: bool,
    /// When an analysis slice last ran (at [`EnginePace`]).
    last_analysis: Option<web_time::Instant>,
    helpers: Option<Box<dyn HelperPool>>,
    /// The (generation, loss version) the helpers' copy of the loss is of.
    helper_setup: Option<(u64, u64)>,
    setup_id: u64,
    work_id: u64,
    dispatch: Option<Dispatch>,
}

/// A pending work shared out: the parts this engine computes itself.
struct Dispatch {
    work: Work,
    work_id: u64,
    own: std::collections::VecDeque<usize>,
    /// When its own parts were done (the wait for the helpers starts).
    own_done_at: Option<web_time::Instant>,
}

/// Helpers that have not answered for this long are given up.
const HELPER_TIMEOUT: Duration = Duration::from_secs(10);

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
            sent_region: None,
            sent_robustness: None,
            completed: Vec::new(),
            error: None,
            handled: 0,
            held: false,
            quiet: false,
            last_analysis: None,
            helpers: None,
            helper_setup: None,
            setup_id: 0,
            work_id: 0,
            dispatch: None,
        }
    }

    pub fn trainer(&self) -> Option<&Trainer> {
        self.trainer.as_ref()
    }

    /// Carries out one command. A command that cannot be carried out
    /// leaves the trainer as it was and says why in the next snapshot.
    fn handle_command(&mut self, command: Command) {
        self.handled += 1;
        match command {
            Command::Rebuild(rebuild) => self.rebuild(*rebuild),
            Command::SetDesign(design) => {
                if let Some(trainer) = self.trainer.as_mut() {
                    match trainer.set_design(design) {
                        Ok(()) => {
                            let step = trainer.steps();
                            self.model_changed();
                            // The weights on screen are the old design's: while
                            // training, the first check is of a step past them.
                            if self.is_training() {
                                self.analysis.check_from_step = Some(step);
                            }
                        }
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
                } else {
                    // Paused: no newer step comes; check the one there is.
                    self.analysis.check_from_step = None;
                }
            }
            Command::Hold(hold) => self.held = hold,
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
            Command::SetTorqueLimit(limit) => {
                if limit != self.analysis.torque_limit {
                    self.analysis.torque_limit = limit;
                    self.analysis.refresh_map();
                }
            }
            Command::SetBasin(wanted) => {
                if wanted != self.analysis.basin_wanted {
                    self.analysis.basin_wanted = wanted;
                    self.analysis.refresh_map();
                }
            }
            Command::SetRobustness(request) => self.analysis.robustness.set(request),
            Command::SetQuiet(quiet) => self.set_quiet(quiet),
            // The trainer worker starts its helpers itself (worker.rs).
            Command::SetWorkers { .. } => {}
        }
    }

    /// A new trainer for a new system, design or network (warm from
    /// `rebuild.warm`, if given).
    fn rebuild(&mut self, rebuild: Rebuild) {
        let Rebuild {
            system,
            design,
            config,
            warm,
            running,
        } = rebuild;
        match ValidDesign::new(system.0, design) {
            Ok(design) => {
                let trainer = match warm {
                    Some(WireModel(model)) => {
                        // Weights trained past the Adam warm-up (an
                        // imported file, a restarted worker's model) go on
                        // with the optimiser after it.
                        let trained = model.record.gauss_newton_iterations > 0
                            || model.record.lbfgs_iterations > 0;
                        let mut trainer =
                            Trainer::with_weights(design, config, model.nets, model.theta);
                        if trained {
                            trainer.warm_start();
                        }
                        trainer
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

    /// Solved, or not: a solved model's training only polishes, so it
    /// takes a quarter slice now and then, and the analyses of the view
    /// on screen come first.
    fn set_quiet(&mut self, quiet: bool) {
        self.quiet = quiet;
        if quiet {
            self.analysis.view_solved();
        } else {
            self.analysis.view_first = false;
        }
    }

    /// The model's design or configuration changed: old analyses go, and
    /// training is at full pace again (a new solve).
    fn model_changed(&mut self) {
        self.revision += 1;
        self.set_quiet(false);
        self.dispatch = None;
        self.analysis.invalidate();
        self.sent_map = None;
        self.sent_metrics = None;
        self.sent_region = None;
        self.sent_robustness = None;
    }

    /// Whether the trainer trains (running, or steps requested).
    pub fn is_training(&self) -> bool {
        let trainable = self.trainer.as_ref().is_some_and(|t| !t.is_done());
        trainable && !self.held && (self.running || self.steps_request.is_some())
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
        self.work_outcome(train, analysis).0
    }

    /// [`Self::work`], and whether training now waits for helpers.
    fn work_outcome(&mut self, train: Duration, analysis: Duration) -> (u64, bool) {
        let mut steps = 0;
        let mut waiting = false;
        let request = self.steps_request.take();
        let trainable = self.trainer.as_ref().is_some_and(|t| !t.is_done());
        if train.is_zero() || self.trainer.is_none() || self.held {
            // Nothing trains (a slice would run even on a zero budget).
            self.steps_request = request;
        } else if let Some(mut request) = request {
            (steps, waiting) = self.train_for(train, request.remaining);
            request.remaining -= steps.min(request.remaining);
            let done = self.trainer.as_ref().is_none_or(Trainer::is_done);
            if request.remaining == 0 || done {
                self.completed.push(request.id);
            } else {
                self.steps_request = Some(request);
            }
        } else if self.running {
            if trainable {
                (steps, waiting) = self.train_for(train, u64::MAX);
            } else {
                self.running = false;
            }
        }
        self.analysis.training = self.is_training();
        if let (false, Some(trainer)) = (analysis.is_zero(), self.trainer.as_ref()) {
            self.analysis
                .advance(|| trainer.model(), trainer.steps(), self.slice, analysis);
        }
        (steps, waiting)
    }

    /// Trains for about `budget`, at most `max_steps` steps: by itself, or
    /// with the helpers. Returns the steps and whether it waits for
    /// helpers.
    fn train_for(&mut self, budget: Duration, max_steps: u64) -> (u64, bool) {
        if self.helpers.is_none() {
            let steps = self
                .trainer
                .as_mut()
                .map_or(0, |t| t.run_for_at_most(budget, max_steps));
            return (steps, false);
        }
        let start = web_time::Instant::now();
        let mut steps = 0;
        while steps < max_steps {
            let Some(trainer) = self.trainer.as_mut() else {
                break;
            };
            if trainer.pending_work().is_some() {
                if !self.share_work() {
                    return (steps, true);
                }
            } else {
                match trainer.slice_shared() {
                    Some(done) => {
                        steps += u64::from(done.completed_step);
                        if !done.more {
                            break;
                        }
                    }
                    None => continue,
                }
            }
            if start.elapsed() >= budget {
                break;
            }
        }
        (steps, false)
    }

    /// Shares the pending work among this engine and its helpers, computes
    /// one part of its own, or takes in what the helpers sent. `false`
    /// when only the helpers' parts are missing (the caller waits).
    fn share_work(&mut self) -> bool {
        self.dispatch_work();
        let (Some(trainer), Some(helpers)) = (self.trainer.as_mut(), self.helpers.as_mut()) else {
            return true;
        };
        let Some(dispatch) = self.dispatch.as_mut() else {
            return true;
        };
        if let Some(part) = dispatch.own.pop_front() {
            trainer.compute_part(part);
            return true;
        }
        let own_done_at = *dispatch
            .own_done_at
            .get_or_insert_with(web_time::Instant::now);
        for (_, reply) in helpers.replies() {
            match reply {
                HelperReply::Part {
                    work_id,
                    part,
                    result,
                } if work_id == dispatch.work_id => {
                    if let Err(message) = trainer.supply(part, result) {
                        self.error = Some(format!("a helper's part was refused: {message}"));
                    }
                }
                HelperReply::Refused { work_id, reason } if work_id == dispatch.work_id => {
                    self.error = Some(format!("a helper refused its work: {reason}"));
                }
                _ => {}
            }
        }
        let failure = helpers.failure();
        let late = own_done_at.elapsed() > HELPER_TIMEOUT;
        if failure.is_some() || late {
            // Without its helpers the engine does the rest itself.
            let why = failure
                .unwrap_or_else(|| format!("no answer within {} s", HELPER_TIMEOUT.as_secs()));
            self.error = Some(format!(
                "a training helper stopped ({why}); training goes on in one worker"
            ));
            self.helpers = None;
            if let Some((_, missing)) = trainer.pending_work() {
                for part in missing {
                    trainer.compute_part(part);
                }
            }
        }
        if trainer.pending_work().is_none() {
            trainer.add_elapsed(own_done_at.elapsed());
            self.dispatch = None;
            return true;
        }
        false
    }

    /// Shares out the pending work (unless it is shared already): the
    /// helpers get their copy of the loss if it changed, and their parts.
    fn dispatch_work(&mut self) {
        let (Some(trainer), Some(helpers)) = (self.trainer.as_mut(), self.helpers.as_mut()) else {
            return;
        };
        let stale = match (&self.dispatch, trainer.pending_work()) {
            (Some(dispatch), Some((work, _))) => dispatch.work != *work,
            _ => false,
        };
        if stale {
            // The step it was for was dropped (a polish, a single step).
            self.dispatch = None;
        }
        if self.dispatch.is_none() {
            let Some((work, missing)) = trainer.pending_work() else {
                return;
            };
            let work = work.clone();
            let key = (self.generation, trainer.loss_version());
            if self.helper_setup != Some(key) {
                self.setup_id += 1;
                let setup = HelperCommand::Setup {
                    id: self.setup_id,
                    setup: Box::new(WireLossSetup::of(trainer.loss_setup())),
                };
                for helper in 0..helpers.count() {
                    helpers.send(helper, &setup);
                }
                self.helper_setup = Some(key);
            }
            self.work_id += 1;
            // Contiguous shares, this engine's first.
            let lanes = helpers.count() + 1;
            let share = |lane: usize| {
                missing[lane * missing.len() / lanes..(lane + 1) * missing.len() / lanes].to_vec()
            };
            for helper in 0..helpers.count() {
                let parts = share(helper + 1);
                if !parts.is_empty() {
                    helpers.send(
                        helper,
                        &HelperCommand::Compute {
                            setup_id: self.setup_id,
                            work_id: self.work_id,
                            work: work.clone(),
                            parts,
                        },
                    );
                }
            }
            self.dispatch = Some(Dispatch {
                work,
                work_id: self.work_id,
                own: share(0).into(),
                own_done_at: None,
            });
        }
    }

    /// Trains with `helpers` from now on (`None`: alone).
    fn use_helpers(&mut self, helpers: Option<Box<dyn HelperPool>>) {
        self.helpers = helpers;
        self.helper_setup = None;
        self.dispatch = None;
    }

    /// Workers training: this one and its helpers.
    pub fn workers(&self) -> u32 {
        1 + self.helpers.as_ref().map_or(0, |h| h.count() as u32)
    }

    /// One piece of work at [`EnginePace`], and what the caller should do
    /// next.
    fn slice(&mut self) -> Outcome {
        if !self.has_work() {
            return Outcome::Idle;
        }
        let start = web_time::Instant::now();
        let (train, analysis) = self.slice_budgets(start);
        let (steps, waiting) = self.work_outcome(train, analysis);
        if waiting {
            Outcome::Waiting
        } else if steps > 0 || start.elapsed() >= Duration::from_millis(1) {
            Outcome::Busy
        } else {
            // An analysis waiting for its refresh time does nothing, nor
            // does a quiet trainer between its slices: a pause.
            Outcome::Idle
        }
    }

    /// This slice's (training, analysis) budgets. Training at full pace:
    /// [`EnginePace::TRAIN`], and the analyses [`EnginePace::ANALYSIS`] at
    /// most every [`EnginePace::ANALYSIS_EVERY`] (not one per slice, which
    /// would delay every answer of the helpers: a step may be a few
    /// milliseconds). Quiet (solved, polishing): the analyses get every
    /// slice and training a quarter slice every `ANALYSIS_EVERY`, so that the
    /// map, its basins and the region estimate of a solved model arrive at
    /// the pace of an idle engine.
    fn slice_budgets(&mut self, start: web_time::Instant) -> (Duration, Duration) {
        if !self.is_training() {
            return (Duration::ZERO, EnginePace::ANALYSIS_IDLE);
        }
        let due = self
            .last_analysis
            .is_none_or(|t| t.elapsed() >= EnginePace::ANALYSIS_EVERY);
        if due {
            self.last_analysis = Some(start);
        }
        // A live check that passed its grid decides whether the design is
        // solved: training waits for its runs (a second or so in wasm), so
        // the page says "solved" at once rather than a few steps later.
        if self.analysis.check_deciding() {
            return (Duration::ZERO, EnginePace::ANALYSIS_IDLE);
        }
        // Steps asked for (`train_steps`) run at full pace, solved or not.
        let polishing = self.quiet && self.steps_request.is_none();
        match (polishing, due) {
            (false, false) => (EnginePace::TRAIN, Duration::ZERO),
            (false, true) => (EnginePace::TRAIN, EnginePace::ANALYSIS),
            (true, false) => (Duration::ZERO, EnginePace::ANALYSIS_IDLE),
            (true, true) => (EnginePace::TRAIN / 4, EnginePace::ANALYSIS_IDLE),
        }
    }

    /// What changed since the last snapshot, and the state as a whole.
    fn take_snapshot(&mut self) -> Snapshot {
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
        let maps_finished = self.analysis.maps_finished;
        let map = self
            .analysis
            .map
            .as_ref()
            .filter(|_| self.sent_map != Some(maps_finished))
            .cloned();
        if map.is_some() {
            self.sent_map = Some(maps_finished);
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
        let regions_finished = self.analysis.regions_finished;
        let region = self
            .analysis
            .region
            .as_ref()
            .filter(|_| self.sent_region != Some(regions_finished))
            .cloned();
        if region.is_some() {
            self.sent_region = Some(regions_finished);
        }
        let robustness_finished = self.analysis.robustness.finished;
        let robustness = self
            .analysis
            .robustness
            .latest
            .as_ref()
            .filter(|_| self.sent_robustness != Some(robustness_finished))
            .cloned();
        if robustness.is_some() {
            self.sent_robustness = Some(robustness_finished);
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
            checked_step: self.analysis.checked_step(),
            pending_step: self.analysis.pending_step(),
            region,
            region_progress: self.analysis.region_progress(),
            robustness,
            robustness_progress: self.analysis.robustness.progress(),
            completed: std::mem::take(&mut self.completed),
            error: self.error.take(),
            workers: self.workers(),
        }
    }
}

impl Stepped for Engine {
    type Command = Command;
    type Snapshot = Snapshot;
    const NAME: &'static str = "trainer";

    fn handle(&mut self, command: Command) {
        self.handle_command(command);
    }

    fn work_slice(&mut self) -> Outcome {
        self.slice()
    }

    fn work_in_frame(&mut self, train: Duration, analysis: Duration) -> u64 {
        let train = if self.quiet { train / 4 } else { train };
        self.work(train, analysis)
    }

    fn snapshot(&mut self) -> Snapshot {
        self.take_snapshot()
    }

    fn helpers_wanted(command: &Command) -> Option<(u32, String)> {
        match command {
            Command::SetWorkers { count, script } => Some((*count, script.clone())),
            _ => None,
        }
    }

    fn set_helpers(&mut self, helpers: Option<Box<dyn HelperPool>>) {
        self.use_helpers(helpers);
    }
}
