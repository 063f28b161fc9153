//! The explorer's state, apart from drawing: what the user chose
//! ([`Settings`], persisted), the live training session ([`Session`], not
//! persisted) and every action the panels can ask for; panels change the
//! state only through these. Training and the analyses run in an engine
//! (`nidapbc_session`) behind a [`Driver`]: in the frame, on a thread or in
//! a Web Worker; the state sends it commands and draws from its snapshots
//! ([`TrainerView`], [`AnalysisView`]). What the state is made of lives
//! beside it: the paper's cases (`presets`), the per-frame budget rules
//! (`budget`), `meters`, `notices`, the file `inbox`; the status JSON is in
//! `status`.

use serde::{Deserialize, Serialize};
use web_time::{Duration, Instant};

use nidapbc_core::design::{Design, ValidDesign};
use nidapbc_core::export::{c_export, CExport, CExportOptions, Precision};
use nidapbc_core::family::AnyModel;
use nidapbc_core::model::TrainedModel;
use nidapbc_core::plant::System;
use nidapbc_core::plant_file::FilePlant;
use nidapbc_core::train::config::{Optimizer, TrainConfig};
use nidapbc_core::weights;
use nidapbc_session::engine::Engine;
use nidapbc_session::protocol::{Command, Rebuild, Snapshot, WireModel, WireSystem};

use super::analysis::AnalysisView;
use super::animation::Animation;
use super::budget;
use super::driver::{Driver, Place};
use super::inbox::{Dialogs, Inbox, IncomingFile};
use super::meters::Meters;
use super::mode::{ActiveMode, Arrangement};
use super::notices::{Level, Notice};
use super::presets::{Preset, TrainingSize, UnderPreset};
use super::real_plant::RealPlantSettings;
use super::trainer_view::{RunId, TrainerView, ViewChange};
use super::under::UnderExplorer;
use nidapbc_core::under::plant::UnderPlant;
use nidapbc_session::slice::{MapKind, Slice};

/// Everything the user chose; persisted by eframe and shared in the URL.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Settings {
    pub system: System,
    pub design: Design,
    pub config: TrainConfig,
    /// Training time per frame, ms.
    pub train_budget_ms: f64,
    /// On slow frames, let training take as long as the rest of the frame
    /// (see [`budget::SLOW_FRAME_BUDGET_MS`]).
    pub adapt_to_slow_frames: bool,
    /// Whether training runs every frame.
    pub running: bool,
    pub slice: Slice,
    pub map_kind: MapKind,
    /// Animation speed relative to real time.
    pub playback_rate: f64,
    /// Restart the animation by itself after this long, s (0: never).
    pub loop_after_s: f64,
    /// Initial state of the animation, `(q, p)`.
    pub initial_state: Vec<f64>,
    /// Web Workers that train in the browser (the trainer and its
    /// helpers); 0: one per core but one, at most [`MAX_AUTO_WORKERS`].
    pub workers: u32,
    /// The motors' limit on every torque, N·m (`None`: no limit): it
    /// saturates both controllers in the animation and the map's runs.
    pub torque_limit: Option<f64>,
    /// The real plant the closed loop runs on (`None`: the model's plant);
    /// the robustness sweep is of its loop.
    pub real_plant: Option<RealPlantSettings>,
}

impl Default for Settings {
    fn default() -> Self {
        Self::for_system(System::pendulum())
    }
}

impl Settings {
    pub fn for_system(system: System) -> Self {
        let design = Design::default_for(&system);
        let config = TrainConfig::default_for(&system);
        let initial_state = default_initial_state(&design);
        Self {
            system,
            design,
            config,
            train_budget_ms: 8.0,
            adapt_to_slow_frames: true,
            running: true,
            slice: Slice::Q1Q2,
            map_kind: MapKind::Energy,
            playback_rate: 1.0,
            loop_after_s: 12.0,
            initial_state,
            workers: 0,
            torque_limit: None,
            real_plant: None,
        }
    }

    /// Settings that belong together (a design of the right size).
    pub fn is_consistent(&self) -> bool {
        let n = self.system.dof();
        self.design.dof() == n && self.design.j1.nrows() == n && self.initial_state.len() == 2 * n
    }
}

/// The animation's default start: SPEC §7's first offset, mirrored.
pub fn default_initial_state(design: &Design) -> Vec<f64> {
    let n = design.dof();
    let mut offset = vec![0.0; 2 * n];
    offset[0] = -0.8;
    if n > 1 {
        offset[1] = -0.5;
    }
    design.state_from_offset(&offset)
}

/// Workers chosen by themselves at most (the factorisation of a
/// Gauss–Newton step is not shared, so more gain little).
pub const MAX_AUTO_WORKERS: u32 = 4;
/// Workers that may be asked for.
pub const MAX_WORKERS: u32 = 16;

/// Restarts of a stopped thread or worker allowed per minute; after that,
/// training falls back to the frame.
const RESTARTS_PER_MINUTE: usize = 3;

/// The live part: the engine's driver and what the UI knows of it, the
/// animation. Rebuilt from [`Settings`].
#[derive(Default)]
pub struct Session {
    pub driver: Driver<Engine>,
    /// Engines started so far (a restarted worker is a new engine).
    pub engine_count: u64,
    /// Commands sent to the current engine.
    pub commands_sent: u64,
    /// The analyses of snapshots taken before the engine handled this
    /// many commands are of a model the UI has replaced (a rebuild sent
    /// since): they are not shown.
    pub analysis_from: u64,
    /// The trainer as of the engine's last snapshot.
    pub trainer: Option<TrainerView>,
    /// Why the design in the settings is not the one being trained.
    pub design_error: Option<String>,
    pub notices: Vec<Notice>,
    pub analysis: AnalysisView,
    pub animation: Animation,
    pub meters: Meters,
    /// The last exported document (what the download or save wrote).
    pub last_export: Option<String>,
    /// The last exported C controller (what "Export C" offered).
    pub last_c_export: Option<CExport>,
    /// The last map picture (what "PNG" offered).
    pub last_png: Option<Vec<u8>>,
    pub inbox: Inbox,
    pub dialogs: Dialogs,
    /// `train_steps` requests sent and not finished.
    pub pending_requests: Vec<u64>,
    /// Finished requests, for the JS surface to settle.
    pub completed_requests: Vec<u64>,
    next_request_id: u64,
    /// When the thread or worker was restarted lately.
    restarts: Vec<Instant>,
    /// Workers the engine trains on (as it last said).
    pub engine_workers: u32,
    /// The guided lesson open, if one was started.
    pub lesson: Option<crate::lessons::LessonProgress>,
    /// When the session started (the clock of `design_changed_at_s`).
    pub started: Option<Instant>,
    /// The engine was told to train quietly (the live check passed); a
    /// new design or run resets it there and here.
    pub quiet_sent: bool,
    /// The last design change and how soon the live check passed after it.
    pub design_change: Option<DesignChange>,
    /// The plant of the last `Rebuild` sent: the engine's once it has read
    /// its commands (the trainer view lags behind until its next snapshot).
    engine_system: Option<System>,
    /// Which plants are on screen: the paper's, or an underactuated one
    /// (the paper's session then waits, paused, as it was).
    pub mode: ActiveMode,
    /// How the layout arranged the panels in the last frame.
    pub arrangement: Arrangement,
    /// The side columns' widths (controls, check) in the last side-by-side
    /// frame, points.
    pub column_widths: Option<(f32, f32)>,
    /// The plant editor's fields, while it is open.
    pub plant_editor: Option<crate::plant_draft::PlantDraft>,
}

/// A design change, timed: from the change to the first passing live check
/// of the new design (a warm re-solve, measured where it happens).
#[derive(Clone, Copy, Debug)]
pub struct DesignChange {
    pub at: Instant,
    /// Seconds from the session's start to the change.
    pub at_s: f64,
    /// Seconds from the change to the first passing live check, once one
    /// has.
    pub solved_after_s: Option<f64>,
}

/// The explorer's state: settings plus session. Drawing is in the panels.
#[derive(Serialize, Deserialize)]
#[serde(default)]
pub struct ExplorerState {
    pub settings: Settings,
    /// The trained weights (the weights file's JSON) at the last save, so
    /// a reload continues where it stopped.
    pub saved_weights: Option<String>,
    #[serde(skip)]
    pub session: Session,
}

impl Default for ExplorerState {
    fn default() -> Self {
        Self::new(Settings::default())
    }
}

impl ExplorerState {
    /// A fresh session for these settings (training from the seed), the
    /// engine in the frame.
    pub fn new(settings: Settings) -> Self {
        let mut state = Self {
            settings,
            saved_weights: None,
            session: Session {
                // `design_changed_at_s` counts from here.
                started: Some(Instant::now()),
                ..Session::default()
            },
        };
        state.rebuild_trainer(None);
        state.set_torque_limit(state.settings.torque_limit);
        state.set_real_plant(state.settings.real_plant.clone());
        state
    }

    /// After deserialising: rebuild the session, warm from the saved weights
    /// when they fit the settings.
    pub fn restore(mut self) -> Self {
        if !self.settings.is_consistent() {
            self.settings = Settings::for_system(self.settings.system.clone());
        }
        let warm = self
            .saved_weights
            .take()
            .and_then(|text| weights::full::from_json(&text).ok())
            .filter(|model| model.system == self.settings.system);
        self.session.started.get_or_insert_with(Instant::now);
        self.rebuild_trainer(warm);
        self.set_torque_limit(self.settings.torque_limit);
        self.set_real_plant(self.settings.real_plant.clone());
        self
    }

    pub fn dof(&self) -> usize {
        self.settings.system.dof()
    }

    /// Where training runs now.
    pub fn training_place(&self) -> Place {
        self.session.driver.place()
    }

    /// Moves the engine off the UI thread: a Web Worker in the browser, a
    /// thread natively. If that fails, training stays in the frame and a
    /// notice says why.
    pub fn train_off_ui_thread(&mut self) {
        self.set_training_place(Place::off_ui_thread());
        // An underactuated plant opened before (from a link) follows.
        if let Some(under) = self.session.mode.under_mut() {
            if under.driver.place() == Place::Frame && self.session.driver.place() != Place::Frame {
                under.move_off_ui_thread();
            }
        }
    }

    /// Moves the engine to `place` (nothing if it is there), continuing
    /// from the model on screen. If `place` cannot start, training stays
    /// where it is and a notice says why.
    pub fn set_training_place(&mut self, place: Place) {
        if place == self.training_place() {
            return;
        }
        match Driver::start(place) {
            Ok(driver) => self.install_driver(driver),
            Err(reason) => self.notice(
                Level::Error,
                format!(
                    "Training stays on the {}: the training {} could not start: {reason}",
                    self.training_place().label(),
                    place.label()
                ),
            ),
        }
    }

    /// Replaces the engine's driver and gives the new engine the state:
    /// the model on screen (warm) and the choices.
    pub fn install_driver(&mut self, driver: Driver<Engine>) {
        self.session.driver = driver;
        self.session.engine_count += 1;
        self.session.commands_sent = 0;
        self.session.analysis_from = 0;
        match self.session.trainer.as_ref() {
            Some(view) => {
                self.session.engine_system = Some(view.system().clone());
                let command = Command::Rebuild(Box::new(Rebuild {
                    system: WireSystem(view.system().clone()),
                    design: view.design().clone(),
                    config: view.config().clone(),
                    warm: Some(WireModel(view.model())),
                    running: self.settings.running,
                }));
                self.send(command);
            }
            None => self.rebuild_trainer(None),
        }
        self.send(Command::SetSlice(self.settings.slice));
        self.send(Command::SetLiveCheck(self.session.analysis.metrics_enabled));
        self.send(Command::SetTorqueLimit(self.settings.torque_limit));
        self.send(Command::SetBasin(self.settings.map_kind == MapKind::Basin));
        self.send_robustness();
        self.send_worker_count();
    }

    /// Web Workers to train on: the setting, or if it is 0, one per core
    /// but one for the page (at least 1, at most [`MAX_AUTO_WORKERS`]).
    pub fn worker_count(&self) -> u32 {
        if self.settings.workers > 0 {
            return self.settings.workers.min(MAX_WORKERS);
        }
        let cores = hardware_concurrency();
        cores.saturating_sub(1).clamp(1, MAX_AUTO_WORKERS)
    }

    /// Sets the number of Web Workers that train (0: automatic).
    pub fn set_worker_count(&mut self, count: u32) {
        self.settings.workers = count.min(MAX_WORKERS);
        self.send_worker_count();
    }

    fn send_worker_count(&mut self) {
        if let Some(script) = self.session.driver.helper_script() {
            let count = self.worker_count();
            self.send(Command::SetWorkers { count, script });
        }
    }

    /// Sends a command to the engine; in the frame, its outcome is read at
    /// once.
    fn send(&mut self, command: Command) {
        self.session.commands_sent += 1;
        self.session.driver.send(command);
        if self.session.driver.place() == Place::Frame {
            self.sync();
        }
    }

    /// Reads what the engine sent: snapshots, or that it stopped (then it
    /// is restarted from the model on screen).
    pub fn sync(&mut self) {
        let polled = self.session.driver.poll();
        for snapshot in polled.snapshots {
            self.apply(snapshot);
        }
        if let Some(reason) = polled.stopped {
            self.engine_stopped(&reason);
        }
    }

    /// Takes in one snapshot.
    fn apply(&mut self, snapshot: Snapshot) {
        // The engine's play/pause state, once it has seen every command
        // (else a snapshot in flight would undo a click).
        if snapshot.handled == self.session.commands_sent {
            self.settings.running = snapshot.running;
        }
        let run = RunId {
            engine: self.session.engine_count,
            generation: snapshot.generation,
        };
        let change = match self.session.trainer.as_mut() {
            Some(view) if view.run == run => Some(view.update(&snapshot)),
            _ => TrainerView::from_snapshot(run, &snapshot).map(|view| {
                self.session.trainer = Some(view);
                ViewChange::NewRun
            }),
        };
        if let (Some(change), Some(view)) = (change, self.session.trainer.as_ref()) {
            match change {
                // Old checks judged another model: the neural pendulum
                // waits for this one's.
                ViewChange::NewRun | ViewChange::NewRevision => {
                    self.session.analysis.clear();
                    // The engine is at full pace again for a new solve.
                    self.session.quiet_sent = false;
                    let x0 = self.settings.initial_state.clone();
                    self.session.animation.wait_for_check(view.model_ref(), &x0);
                }
                ViewChange::Progress => {}
            }
        }
        let revision_matches = self
            .session
            .trainer
            .as_ref()
            .is_some_and(|view| view.revision == snapshot.revision);
        let passed = snapshot
            .metrics
            .as_ref()
            .is_some_and(|check| check.report.passed);
        // A snapshot from before the last model change carries analyses
        // of the old model (a check finished just before the change).
        let current = snapshot.handled >= self.session.analysis_from;
        if current {
            self.session.analysis.take(&snapshot);
        }
        if passed && revision_matches && current {
            self.live_check_passed();
        }
        self.session.engine_workers = snapshot.workers;
        for id in &snapshot.completed {
            self.session
                .pending_requests
                .retain(|pending| pending != id);
        }
        self.session.completed_requests.extend(snapshot.completed);
        if let Some(error) = snapshot.error {
            self.notice(Level::Error, error);
        }
    }

    /// The thread or worker stopped: a new one continues from the model
    /// on screen, up to [`RESTARTS_PER_MINUTE`]; then the frame trains.
    fn engine_stopped(&mut self, reason: &str) {
        let place = self.session.driver.place();
        // Requests the old engine took with it end here.
        let pending = std::mem::take(&mut self.session.pending_requests);
        self.session.completed_requests.extend(pending);
        self.session
            .restarts
            .retain(|t| t.elapsed() < Duration::from_secs(60));
        let restarted = if self.session.restarts.len() < RESTARTS_PER_MINUTE {
            Driver::start(place)
        } else {
            Err(format!(
                "it stopped {RESTARTS_PER_MINUTE} times within a minute"
            ))
        };
        match restarted {
            Ok(driver) => {
                self.session.restarts.push(Instant::now());
                self.notice(
                    Level::Error,
                    format!(
                        "The training {} stopped ({reason}); a new one continues from the last model.",
                        place.label()
                    ),
                );
                self.install_driver(driver);
            }
            Err(why) => {
                self.notice(
                    Level::Error,
                    format!(
                        "The training {} stopped ({reason}) and is not restarted ({why}): training runs on the page's main thread now, from the last model.",
                        place.label()
                    ),
                );
                self.install_driver(Driver::default());
            }
        }
    }

    /// Shows (or clears) why the design in the settings is not trained;
    /// training holds while one is shown, as the old design's model stays.
    fn set_design_error(&mut self, error: Option<String>) {
        let changed = error.is_some() != self.session.design_error.is_some();
        self.session.design_error = error;
        if changed {
            let hold = self.session.design_error.is_some();
            self.send(Command::Hold(hold));
        }
    }

    /// (Re)creates the trainer; from `warm` weights if given, else from the
    /// seed. The design error, if any, is shown and the old trainer kept.
    pub fn rebuild_trainer(&mut self, warm: Option<TrainedModel>) {
        let checked = ValidDesign::new(self.settings.system.clone(), self.settings.design.clone());
        match checked {
            Ok(_) => {
                self.set_design_error(None);
                // A new run: a change timed before it, and a check of the
                // old model, do not apply to it.
                self.session.design_change = None;
                self.session.analysis.clear();
                self.session.engine_system = Some(self.settings.system.clone());
                let settings = &self.settings;
                let command = Command::Rebuild(Box::new(Rebuild {
                    system: WireSystem(settings.system.clone()),
                    design: settings.design.clone(),
                    config: settings.config.clone(),
                    warm: warm.map(WireModel),
                    running: settings.running,
                }));
                self.send(command);
                self.session.analysis_from = self.session.commands_sent;
            }
            Err(e) => self.set_design_error(Some(e.to_string())),
        }
    }

    /// Applies an edited design: warm retraining if it is valid, a message
    /// (and the old trainer untouched) if not.
    pub fn set_design(&mut self, design: Design) {
        self.settings.design = design.clone();
        // Compared with what the engine was last given, not the view's: a
        // design set right after an import retrains the imported model.
        let same_system = self.session.engine_system.as_ref() == Some(&self.settings.system);
        if !same_system {
            self.rebuild_trainer(None);
            return;
        }
        match ValidDesign::new(self.settings.system.clone(), design.clone()) {
            Ok(_) => {
                self.set_design_error(None);
                let now = Instant::now();
                let started = *self.session.started.get_or_insert(now);
                self.session.design_change = Some(DesignChange {
                    at: now,
                    at_s: now.duration_since(started).as_secs_f64(),
                    solved_after_s: None,
                });
                self.send(Command::SetDesign(design));
                self.session.analysis_from = self.session.commands_sent;
            }
            Err(e) => self.set_design_error(Some(e.to_string())),
        }
    }

    /// Applies an edited training configuration (points, learning rate):
    /// warm, from the current weights.
    pub fn set_config(&mut self, config: TrainConfig) {
        let net_changed = config.net != self.settings.config.net;
        self.settings.config = config.clone();
        if self.session.trainer.is_some() && !net_changed {
            self.send(Command::SetConfig(config));
            self.session.analysis_from = self.session.commands_sent;
        } else {
            self.rebuild_trainer(None);
        }
    }

    /// The optimiser after Adam. At the full training size it loads that
    /// optimiser's full size (the double pendulum's network differs, which
    /// restarts training); otherwise training goes on from the weights.
    pub fn set_optimizer(&mut self, optimizer: Optimizer) {
        let mut config = self.settings.config.clone();
        config.schedule.optimizer = optimizer;
        let system = &self.settings.system;
        if TrainingSize::of(system, &self.settings.config) == Some(TrainingSize::Full) {
            config = TrainingSize::Full.apply(system, &config);
        }
        if config != self.settings.config {
            self.set_config(config);
        }
    }

    /// Applies edited physical parameters: warm from the current weights.
    pub fn set_system(&mut self, system: System) {
        let same_kind = same_plant_kind(&system, &self.settings.system);
        if !same_kind {
            self.settings = Settings {
                running: self.settings.running,
                train_budget_ms: self.settings.train_budget_ms,
                ..Settings::for_system(system)
            };
            self.rebuild_trainer(None);
            return;
        }
        if let Err(e) = system.validate() {
            self.set_design_error(Some(e.to_string()));
            return;
        }
        self.settings.system = system;
        let warm = self.session.trainer.as_ref().map(TrainerView::model);
        self.rebuild_trainer(warm);
    }

    /// One of the paper's cases, training from the seed.
    pub fn load_preset(&mut self, preset: &Preset) {
        self.load_preset_running(preset, true);
    }

    /// One of the paper's cases from the seed, training (`running`) or
    /// paused (for automation that then asks for exact steps).
    pub fn load_preset_running(&mut self, preset: &Preset, running: bool) {
        let (system, design, config) = preset.settings();
        let initial_state = default_initial_state(&design);
        self.settings.system = system;
        self.settings.design = design;
        self.settings.config = config;
        self.settings.initial_state = initial_state;
        self.settings.running = running;
        self.rebuild_trainer(None);
        self.notice(Level::Info, format!("Preset: {}", preset.label));
    }

    /// Re-initialises the networks from the seed.
    pub fn reset(&mut self) {
        self.rebuild_trainer(None);
    }

    /// Pauses, then one training step.
    pub fn single_step(&mut self) {
        self.settings.running = false;
        self.send(Command::Step);
    }

    /// Leaves Adam for the optimiser after it now, and trains.
    pub fn polish(&mut self) {
        if self.session.trainer.is_some() {
            self.settings.running = true;
            self.send(Command::Polish);
        }
    }

    /// Starts (`true`) or pauses (`false`) training.
    pub fn set_running(&mut self, running: bool) {
        self.settings.running = running;
        self.send(Command::SetRunning(running));
    }

    /// Pauses, then exactly `count` training steps (for automation: the JS
    /// `train_steps`). Returns the request's id, listed in
    /// `session.completed_requests` when the steps are done.
    pub fn train_steps(&mut self, count: u64) -> u64 {
        self.session.next_request_id += 1;
        let id = self.session.next_request_id;
        self.settings.running = false;
        self.session.pending_requests.push(id);
        self.send(Command::TrainSteps { id, count });
        id
    }

    /// The speed setting: training time per frame, ms.
    pub fn set_train_budget_ms(&mut self, ms: f64) {
        self.settings.train_budget_ms = ms;
    }

    /// Whether the training time follows the frame rate (see
    /// [`Self::train_budget_ms`]).
    pub fn set_adapt_to_slow_frames(&mut self, adapt: bool) {
        self.settings.adapt_to_slow_frames = adapt;
    }

    /// Which map the landscape view shows.
    pub fn set_map_kind(&mut self, kind: MapKind) {
        let basin = kind == MapKind::Basin;
        if basin != (self.settings.map_kind == MapKind::Basin) {
            self.send(Command::SetBasin(basin));
        }
        self.settings.map_kind = kind;
    }

    /// Which slice the landscape view shows; a new one is computed soon.
    pub fn set_slice(&mut self, slice: Slice) {
        if slice != self.settings.slice {
            self.settings.slice = slice;
            self.send(Command::SetSlice(slice));
        }
    }

    /// Switches the live solved check on or off.
    pub fn set_live_check(&mut self, enabled: bool) {
        self.session.analysis.metrics_enabled = enabled;
        self.send(Command::SetLiveCheck(enabled));
    }

    /// The motors' torque limit, N·m (`None`: none); a negative or
    /// non-finite limit counts as none.
    pub fn set_torque_limit(&mut self, limit: Option<f64>) {
        let limit = limit.filter(|l| l.is_finite() && *l > 0.0);
        self.settings.torque_limit = limit;
        self.session.animation.torque_limit = limit;
        self.send(Command::SetTorqueLimit(limit));
        self.send_robustness();
    }

    /// Runs the closed loop on a real plant (`Some`) or on the model's
    /// plant; the robustness sweep follows the loop's settings.
    pub fn set_real_plant(&mut self, settings: Option<RealPlantSettings>) {
        self.settings.real_plant = settings.clone();
        self.session.animation.set_real_plant(settings);
        self.send_robustness();
    }

    fn send_robustness(&mut self) {
        let request = self
            .settings
            .real_plant
            .as_ref()
            .map(|real| real.robustness_request(self.settings.torque_limit));
        self.send(Command::SetRobustness(request));
    }

    /// Animation speed relative to real time.
    pub fn set_playback_rate(&mut self, rate: f64) {
        self.settings.playback_rate = rate;
    }

    /// Restarts both animated runs from the initial state.
    pub fn restart_animation(&mut self) {
        let x0 = self.settings.initial_state.clone();
        self.session.animation.restart_from(&x0);
    }

    /// Adds momentum `dp` to both animated runs.
    pub fn push_animation(&mut self, dp: &[f64]) {
        self.session.animation.push(dp);
    }

    /// Holds both animated runs at `x` (a pendulum being dragged), which
    /// becomes the initial state.
    pub fn hold_animation_at(&mut self, x: Vec<f64>) {
        self.session.animation.hold_at(&x);
        self.settings.initial_state = x;
    }

    /// Lets the held runs go: both restart from the initial state.
    pub fn release_animation(&mut self) {
        self.session.animation.held = false;
        self.restart_animation();
    }

    /// Opens the native save dialog with this path filled in (`None`:
    /// closes it).
    pub fn set_save_dialog(&mut self, path: Option<String>) {
        self.session.dialogs.save_path = path;
    }

    /// Opens the native import dialog with this path filled in (`None`:
    /// closes it).
    pub fn set_import_dialog(&mut self, path: Option<String>) {
        self.session.dialogs.open_path = path;
    }

    /// Replaces the settings (a shared link); training from the seed.
    pub fn load_settings(&mut self, settings: Settings) {
        self.settings = settings;
        self.rebuild_trainer(None);
        self.send(Command::SetSlice(self.settings.slice));
        self.send(Command::SetBasin(self.settings.map_kind == MapKind::Basin));
        self.set_torque_limit(self.settings.torque_limit);
        self.set_real_plant(self.settings.real_plant.clone());
    }

    /// Queues a file for import; the next frame imports it.
    pub fn receive_file(&mut self, file: IncomingFile) {
        self.session.inbox.borrow_mut().push(file);
    }

    pub fn clear_notices(&mut self) {
        self.session.notices.clear();
    }

    pub fn notice(&mut self, level: Level, text: String) {
        self.session.notices.push(Notice { level, text });
        let excess = self.session.notices.len().saturating_sub(4);
        self.session.notices.drain(..excess);
    }

    /// The current model, if a trainer exists.
    pub fn model(&self) -> Option<TrainedModel> {
        self.session.trainer.as_ref().map(TrainerView::model)
    }

    /// The model on screen, of either family: the underactuated mode's
    /// when it is open, else the paper's.
    pub fn any_model(&self) -> Option<AnyModel> {
        match self.session.mode.under() {
            Some(under) => under
                .model
                .clone()
                .map(|model| AnyModel::Under(Box::new(model))),
            None => self.model().map(|model| AnyModel::Full(Box::new(model))),
        }
    }

    /// The model the exports write: while training goes on after a live
    /// check of this design has passed, the model it judged (the one
    /// animated): the polish may cross a criterion's bound and back
    /// (docs/METHOD.md §7), and the latest could fail `nidapbc check`
    /// beside "solved". Paused (after `train_steps` too), or before a
    /// pass, the latest model.
    pub fn export_model(&self) -> Option<AnyModel> {
        if self.session.mode.under().is_none() && self.settings.running {
            let passed = self
                .session
                .analysis
                .metrics
                .as_ref()
                .filter(|check| check.report.passed);
            let checked = passed.zip(self.session.trainer.as_ref());
            if let Some(model) = checked.and_then(|(check, view)| view.model_with(&check.theta)) {
                return Some(AnyModel::Full(Box::new(model)));
            }
        }
        self.any_model()
    }

    /// The weights file of [`Self::export_model`].
    pub fn export_weights(&mut self) -> Option<String> {
        let text = self
            .export_model()
            .map(|model| weights::to_json_any(&model))?;
        self.session.last_export = Some(text.clone());
        Some(text)
    }

    /// [`Self::export_model`] as a C controller (`controller.c` with the
    /// interface in it, and `controller.h`); its header records the hash
    /// of the weights file "Export weights" gives for the same model, and
    /// the torque limit set for the closed loop (or the plant file's).
    pub fn export_c(&mut self) -> Result<CExport, String> {
        let model = self
            .export_model()
            .ok_or("Nothing to export: no model yet")?;
        let input_limit = match model {
            AnyModel::Full(_) => self.settings.torque_limit,
            AnyModel::Under(_) => None,
        };
        let options = CExportOptions {
            precision: Precision::F64,
            generator: format!("Neural IDA-PBC Explorer {}", env!("CARGO_PKG_VERSION")),
            weights_file: weights::to_json_any(&model).into_bytes(),
            input_limit,
            f32_error: None,
        };
        let export = c_export(&model, &options).map_err(|e| e.to_string())?;
        self.session.last_c_export = Some(export.clone());
        Ok(export)
    }

    /// Imports a weights document; on any error the current model stays.
    pub fn import_weights(&mut self, name: &str, text: &str) -> Result<(), String> {
        let outcome = weights::full::from_json(text)
            .map_err(|e| e.to_string())
            .and_then(|model| {
                ValidDesign::new(model.system.clone(), model.design.clone())
                    .map(|_| model)
                    .map_err(|e| e.to_string())
            });
        match outcome {
            Ok(model) => {
                let mut config = self.settings.config.clone();
                if model.system.dof() != self.settings.system.dof() {
                    config = TrainConfig::default_for(&model.system);
                    self.settings.initial_state = default_initial_state(&model.design);
                }
                config.seed = model.record.seed;
                self.settings.system = model.system.clone();
                self.settings.design = model.design.clone();
                self.settings.config = config;
                self.settings.running = false;
                self.set_design_error(None);
                self.rebuild_trainer(Some(model));
                self.notice(Level::Info, format!("Imported {name}"));
                Ok(())
            }
            Err(message) => {
                let text =
                    format!("Could not import {name}: {message}. The current model is unchanged.");
                self.notice(Level::Error, text.clone());
                Err(text)
            }
        }
    }

    /// Opens the plant editor on the current plant (a plant file's own
    /// fields; the paper's plants as their shipped files).
    pub fn open_plant_editor(&mut self) {
        let file = match (self.session.mode.under(), &self.settings.system) {
            (Some(under), _) => Some(under.plant.file_plant().file().clone()),
            (None, system) => Some(system.file_plant().file().clone()),
        };
        if let Some(file) = file {
            self.session.plant_editor = Some(crate::plant_draft::PlantDraft::of(&file));
        }
    }

    /// Trains on a plant file's plant, from the seed with its own `q*`,
    /// `Ω` and the default design: a fully actuated one in the paper's
    /// mode, an underactuated one in the underactuated mode. `Err` (also
    /// shown as a notice) says why the plant's method cannot take it;
    /// nothing changes then.
    pub fn use_plant(&mut self, plant: FilePlant) -> Result<(), String> {
        let name = plant.name().to_owned();
        let taken = if plant.is_underactuated() {
            UnderPlant::from_file(plant).map(|under| {
                self.open_underactuated_plant(under, &format!("Plant: {name} (underactuated)"));
            })
        } else {
            System::from_file(plant).map(|system| {
                self.close_underactuated();
                self.set_system(system);
                self.notice(Level::Info, format!("Plant: {name}"));
            })
        };
        taken.map_err(|e| {
            let text = format!("Could not use the plant {name}: {e}. Nothing changed.");
            self.notice(Level::Error, text.clone());
            text
        })
    }

    /// A plant file's text (a `.toml` dropped or picked): into the editor,
    /// which opens; a bad file is refused with its message, nothing else
    /// changes.
    pub fn receive_plant_file(&mut self, name: &str, text: &str) -> Result<(), String> {
        match FilePlant::from_toml(text) {
            // An underactuated file goes straight to the underactuated
            // method (or is refused there); the editor opens on it from
            // the underactuated mode's controls.
            Ok(plant) if plant.is_underactuated() => {
                let title = plant.name().to_owned();
                match UnderPlant::from_file(plant) {
                    Ok(under) => {
                        self.open_underactuated_plant(
                            under,
                            &format!("Plant: {title} (underactuated)"),
                        );
                        Ok(())
                    }
                    Err(e) => {
                        let text =
                            format!("Could not use the plant file {name}: {e}. Nothing changed.");
                        self.notice(Level::Error, text.clone());
                        Err(text)
                    }
                }
            }
            Ok(plant) => {
                self.session.plant_editor = Some(crate::plant_draft::PlantDraft::of(plant.file()));
                self.notice(
                    Level::Info,
                    format!(
                        "Read the plant {} from {name}: check it in the plant editor, then use it",
                        plant.name()
                    ),
                );
                Ok(())
            }
            Err(e) => {
                let text = format!("Could not read the plant file {name}: {e}. Nothing changed.");
                self.notice(Level::Error, text.clone());
                Err(text)
            }
        }
    }

    /// Takes files that arrived asynchronously and imports them (a plant
    /// file goes to the plant editor, anything else is a weights file).
    pub fn drain_inbox(&mut self) {
        let files: Vec<IncomingFile> = self.session.inbox.borrow_mut().drain(..).collect();
        for file in files {
            match file.contents {
                Ok(text) if is_plant_file(&file.name, &text) => {
                    let _: Result<(), String> = self.receive_plant_file(&file.name, &text);
                }
                Ok(text) => {
                    // It reports its own outcome as a notice.
                    let _: Result<(), String> = self.import_weights(&file.name, &text);
                }
                Err(message) => self.notice(
                    Level::Error,
                    format!("Could not read {}: {message}", file.name),
                ),
            }
        }
    }

    /// This frame's training time, ms: the speed setting, adapted to the
    /// last frame's cost (see [`budget::train_budget_ms`]).
    pub fn train_budget_ms(&self, frame_dt_s: f64) -> f64 {
        budget::train_budget_ms(
            self.settings.train_budget_ms,
            self.settings.adapt_to_slow_frames,
            &self.session.meters.frame_cost(frame_dt_s),
        )
    }

    /// Background analysis time this frame, ms (see
    /// [`budget::analysis_budget_ms`]).
    pub fn analysis_budget_ms(&self, frame_dt_s: f64) -> f64 {
        let training = self.settings.running
            && self.session.design_error.is_none()
            && self.session.trainer.as_ref().is_some_and(|t| !t.is_done());
        budget::analysis_budget_ms(
            training,
            self.settings.adapt_to_slow_frames,
            &self.session.meters.frame_cost(frame_dt_s),
        )
    }

    /// Per-frame work: in the frame, train within the budget and advance
    /// the analyses; everywhere, take in the engine's snapshots and
    /// advance the animation. `frame_dt_s` is the wall time since the last
    /// frame.
    pub fn tick(&mut self, frame_dt_s: f64) {
        if let Some(under) = self.session.mode.under_mut() {
            under.tick(frame_dt_s);
            // The paper's engine is paused; its messages are still read.
            self.sync();
            return;
        }
        self.drain_inbox();
        let before = self.session.trainer.as_ref().map(|v| (v.run, v.steps()));
        let (mut train_ms, mut analysis_ms) = (0.0, 0.0);
        if self.session.driver.place() == Place::Frame {
            let budget_ms = if self.session.design_error.is_none() {
                self.train_budget_ms(frame_dt_s)
            } else {
                0.0
            };
            let analysis_budget_ms = self.analysis_budget_ms(frame_dt_s);
            let start = Instant::now();
            self.session
                .driver
                .work_in_frame(Duration::from_secs_f64(budget_ms / 1000.0), Duration::ZERO);
            train_ms = start.elapsed().as_secs_f64() * 1000.0;
            let analysis_start = Instant::now();
            self.session.driver.work_in_frame(
                Duration::ZERO,
                Duration::from_secs_f64(analysis_budget_ms / 1000.0),
            );
            analysis_ms = analysis_start.elapsed().as_secs_f64() * 1000.0;
        }
        self.sync();
        let steps = match (before, self.session.trainer.as_ref()) {
            (Some((run, steps)), Some(view)) if view.run == run => {
                view.steps().saturating_sub(steps)
            }
            _ => 0,
        };
        self.session.meters.train_ms = train_ms;
        self.session.meters.analysis_ms = analysis_ms;
        self.session.meters.frame(steps);
        self.follow_checked_model();
        self.session.animation.advance(
            frame_dt_s,
            self.settings.playback_rate,
            self.settings.loop_after_s,
            &self.settings.initial_state,
        );
    }

    /// Opens the underactuated mode on `preset`'s plant. The paper's
    /// session pauses and stays as it is for [`Self::close_underactuated`].
    pub fn open_underactuated(&mut self, preset: &UnderPreset) {
        self.open_underactuated_plant(preset.plant(), &format!("Preset: {}", preset.label));
    }

    /// Opens the underactuated mode on `plant` (a preset's or a plant
    /// file's), saying `message`.
    pub fn open_underactuated_plant(&mut self, plant: UnderPlant, message: &str) {
        let paper_was_running = match self.session.mode.under() {
            Some(under) => under.paper_was_running,
            None => self.settings.running,
        };
        if self.settings.running {
            self.set_running(false);
        }
        // The engine runs where the paper's does: a worker or a thread
        // once the app runs them, the frame in the UI tests. Switching
        // plants keeps the one already started.
        let previous = std::mem::take(&mut self.session.mode);
        let (driver, notice) = match previous {
            ActiveMode::Under(old) => (old.driver, None),
            ActiveMode::Paper if self.session.driver.place() != Place::Frame => {
                match Driver::start(Place::off_ui_thread()) {
                    Ok(driver) => (driver, None),
                    Err(reason) => (Driver::default(), Some(reason)),
                }
            }
            ActiveMode::Paper => (Driver::default(), None),
        };
        let mut under = UnderExplorer::with_driver(plant, driver);
        under.paper_was_running = paper_was_running;
        if let Some(reason) = notice {
            self.notice(
                Level::Error,
                format!("The underactuated engine runs on the main thread: {reason}"),
            );
        }
        self.session.mode = ActiveMode::Under(Box::new(under));
        self.notice(Level::Info, message.to_owned());
    }

    /// Back to the paper's plants, training again if they were.
    pub fn close_underactuated(&mut self) {
        if let ActiveMode::Under(under) = std::mem::take(&mut self.session.mode) {
            if under.paper_was_running {
                self.set_running(true);
            }
        }
    }

    /// A live check of the current design passed: the time from the last
    /// design change is recorded (once), and training goes on quietly.
    fn live_check_passed(&mut self) {
        if let Some(change) = self.session.design_change.as_mut() {
            if change.solved_after_s.is_none() {
                change.solved_after_s = Some(change.at.elapsed().as_secs_f64());
            }
        }
        if !self.session.quiet_sent {
            self.session.quiet_sent = true;
            self.send(Command::SetQuiet(true));
        }
    }

    /// The animation runs the model the live check judged: a newer check
    /// restarts it with that check's weights (the first passing one at
    /// once, others once the run on screen has played a few seconds); with
    /// the live check off, the latest model runs, unchecked.
    fn follow_checked_model(&mut self) {
        /// Animated seconds a checked model plays before a newer check's
        /// replaces it (the first passing one replaces it at once).
        const NEWER_CHECK_AFTER_S: f64 = 4.0;
        let Some(view) = &self.session.trainer else {
            return;
        };
        let animation = &mut self.session.animation;
        animation.unchecked = !self.session.analysis.metrics_enabled;
        if animation.unchecked {
            if animation.wants_model() {
                animation.set_model(view.model_ref());
            }
            return;
        }
        let Some(check) = &self.session.analysis.metrics else {
            return;
        };
        // A newer check takes over once the run on screen has played a
        // while: checks that fail on their grid come a few tenths of a
        // second apart, and so do passing ones while a solved model is
        // polished; the pendulum would restart before it moved. The first
        // pass takes over at once.
        let takes_over = (check.report.passed && !animation.checked_passed)
            || animation.checked_at_step.is_none()
            || animation.t_s >= NEWER_CHECK_AFTER_S;
        if animation.checked_at_step != Some(check.at_step) && takes_over {
            if let Some(model) = view.model_with(&check.theta) {
                let x0 = self.settings.initial_state.clone();
                animation.show_checked(&model, check.at_step, check.report.passed, &x0);
            }
        }
    }

    /// Starts lesson `index` of `lessons::LESSONS` (past the end: nothing):
    /// its preset, its design change (refused like any other edit if
    /// infeasible), its landscape view, training on.
    pub fn start_lesson(&mut self, index: usize) {
        let Some(lesson) = crate::lessons::LESSONS.get(index) else {
            return;
        };
        // Every lesson starts from the paper's mode (an underactuated one
        // opens it again below, from the seed).
        self.close_underactuated();
        match lesson.plant_system() {
            Some(system) => {
                // Its own plant, from the seed, shown in the plant editor.
                self.load_preset(&lesson.preset);
                self.session.plant_editor = Some(crate::plant_draft::PlantDraft::of(
                    system.file_plant().file(),
                ));
                self.set_system(system);
            }
            None => self.load_preset(&lesson.preset),
        }
        let design = lesson.design();
        if design != self.settings.design {
            self.set_design(design);
        }
        self.set_slice(lesson.slice);
        self.set_map_kind(lesson.map_kind);
        self.set_real_plant(lesson.real_plant.map(|delta| RealPlantSettings {
            delta,
            ..RealPlantSettings::default()
        }));
        self.set_live_check(true);
        self.set_running(true);
        if let Some(preset) = &lesson.under {
            self.open_underactuated(preset);
        }
        self.session.lesson = Some(crate::lessons::LessonProgress { index });
    }
}

/// The browser's `navigator.hardwareConcurrency` (1 natively: natively
/// the engine shares its work over rayon's threads, not workers).
fn hardware_concurrency() -> u32 {
    #[cfg(target_arch = "wasm32")]
    {
        web_sys::window().map_or(1, |w| w.navigator().hardware_concurrency() as u32)
    }
    #[cfg(not(target_arch = "wasm32"))]
    {
        1
    }
}

/// Whether `name`/`text` is a plant file (TOML) rather than a weights file
/// (JSON).
fn is_plant_file(name: &str, text: &str) -> bool {
    name.to_ascii_lowercase().ends_with(".toml")
        || (!text.trim_start().starts_with('{') && text.contains("[energy]"))
}

/// Whether a change from `old` to `new` keeps the design and the weights
/// (a parameter or the damping changed): the same plant with other
/// numbers. Another plant, or a file with other coordinates or another
/// domain, starts from its own defaults.
pub(crate) fn same_plant_kind(new: &System, old: &System) -> bool {
    match (new.paper_plant(), old.paper_plant()) {
        (Some(a), Some(b)) => a == b,
        (None, None) => {
            let (a, b) = (new.file_plant(), old.file_plant());
            a.name() == b.name()
                && a.coordinates() == b.coordinates()
                && a.q_star() == b.q_star()
                && a.q_range() == b.q_range()
                && a.p_max() == b.p_max()
        }
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nidapbc_session::slice::Slice;
    use nidapbc_session::stepped::Stepped;

    /// An engine's snapshot carrying a finished live check, after the
    /// engine has handled `commands` commands.
    fn snapshot_with_a_check(commands: u64) -> Snapshot {
        let mut engine = Engine::new();
        let system = System::pendulum();
        let mut config = TrainConfig::default_for(&system);
        config.points = 64;
        engine.handle(Command::Rebuild(Box::new(Rebuild {
            design: Design::default_for(&system),
            system: WireSystem(system),
            config,
            warm: None,
            running: false,
        })));
        for _ in 1..commands {
            engine.handle(Command::SetSlice(Slice::Q1Q2));
        }
        let start = Instant::now();
        loop {
            engine.work(Duration::ZERO, Duration::from_millis(20));
            let snapshot = engine.snapshot();
            if snapshot.metrics.is_some() {
                return snapshot;
            }
            assert!(start.elapsed() < Duration::from_secs(60), "a check");
        }
    }

    /// A check that finished just before a rebuild reached the engine is
    /// of the old model: it is not shown; one from after it is.
    #[test]
    fn a_check_from_before_a_rebuild_is_not_shown() {
        let mut state = ExplorerState::new(Settings {
            running: false,
            ..Settings::default()
        });
        state.rebuild_trainer(None);
        let from = state.session.analysis_from;
        assert!(from > 1, "the rebuild is command {from}");
        state.apply(snapshot_with_a_check(from - 1));
        assert!(
            state.session.analysis.metrics.is_none(),
            "a stale check is not shown"
        );
        state.apply(snapshot_with_a_check(from));
        assert!(
            state.session.analysis.metrics.is_some(),
            "a check of the new model is"
        );
    }
}
