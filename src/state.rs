//! The explorer's state, apart from drawing: what the user chose
//! ([`Settings`], persisted), the live training session ([`Session`], not
//! persisted) and every action the panels can ask for; panels change the
//! state only through these. What it is made of lives beside it: the
//! paper's cases (`presets`), the landscape choices (`slice`), the
//! per-frame budget rules (`budget`), `meters`, `notices`, the file
//! `inbox`; the status JSON is in `status`.

use serde::{Deserialize, Serialize};
use web_time::{Duration, Instant};

use nidapbc_core::design::{Design, ValidDesign};
use nidapbc_core::model::TrainedModel;
use nidapbc_core::plant::System;
use nidapbc_core::train::loss::LossTerms;
use nidapbc_core::train::trainer::{Optimizer, TrainConfig, Trainer};
use nidapbc_core::weights;

use super::analysis::Analysis;
use super::animation::Animation;
use super::budget;
use super::inbox::{Dialogs, Inbox, IncomingFile};
use super::meters::Meters;
use super::notices::{Level, Notice};
use super::presets::{Preset, TrainingSize};
use super::slice::{MapKind, Slice};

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

/// The live part: trainer, analyses, animation. Rebuilt from [`Settings`].
#[derive(Default)]
pub struct Session {
    pub trainer: Option<Trainer>,
    /// Why the design in the settings is not the one being trained.
    pub design_error: Option<String>,
    pub notices: Vec<Notice>,
    pub analysis: Analysis,
    pub animation: Animation,
    pub meters: Meters,
    /// The last exported document (what the download or save wrote).
    pub last_export: Option<String>,
    pub inbox: Inbox,
    pub dialogs: Dialogs,
    /// Loss when the current run started, to show progress.
    pub first_terms: Option<LossTerms>,
    /// The guided lesson open, if one was started.
    pub lesson: Option<crate::lessons::LessonProgress>,
}

/// The explorer's state: settings plus session. Drawing is in the panels.
#[derive(Serialize, Deserialize)]
#[serde(default)]
pub struct ExplorerState {
    pub settings: Settings,
    /// The trained weights (SPEC §8 JSON) at the last save, so a reload
    /// continues where it stopped.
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
    /// A fresh session for these settings (training from the seed).
    pub fn new(settings: Settings) -> Self {
        let mut state = Self {
            settings,
            saved_weights: None,
            session: Session::default(),
        };
        state.rebuild_trainer(None);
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
            .and_then(|text| weights::from_json(&text).ok())
            .filter(|model| model.system == self.settings.system);
        self.rebuild_trainer(warm);
        self
    }

    pub fn dof(&self) -> usize {
        self.settings.system.dof()
    }

    /// (Re)creates the trainer; from `warm` weights if given, else from the
    /// seed. The design error, if any, is shown and the old trainer kept.
    pub fn rebuild_trainer(&mut self, warm: Option<TrainedModel>) {
        let settings = &self.settings;
        let result =
            ValidDesign::new(settings.system.clone(), settings.design.clone()).map(|design| {
                match warm {
                    Some(model) => Trainer::with_weights(
                        design,
                        settings.config.clone(),
                        model.nets,
                        model.theta,
                    ),
                    None => Trainer::new(design, settings.config.clone()),
                }
            });
        match result {
            Ok(trainer) => {
                self.session.first_terms = Some(trainer.last_terms());
                self.session.trainer = Some(trainer);
                self.session.design_error = None;
                self.model_changed(true);
            }
            Err(e) => self.session.design_error = Some(e.to_string()),
        }
    }

    /// Tells the analyses and the animation that the model changed.
    fn model_changed(&mut self, restart_animation: bool) {
        if let Some(trainer) = &self.session.trainer {
            let model = trainer.model();
            self.session.analysis.invalidate();
            if restart_animation {
                let x0 = self.settings.initial_state.clone();
                self.session.animation.restart(&model, &x0);
            } else {
                self.session.animation.set_model(&model);
            }
        }
    }

    /// Applies an edited design: warm retraining if it is valid, a message
    /// (and the old trainer untouched) if not.
    pub fn set_design(&mut self, design: Design) {
        self.settings.design = design.clone();
        let Some(trainer) = self.session.trainer.as_mut() else {
            self.rebuild_trainer(None);
            return;
        };
        if *trainer.system() != self.settings.system {
            self.rebuild_trainer(None);
            return;
        }
        match trainer.set_design(design) {
            Ok(()) => {
                self.session.design_error = None;
                self.model_changed(false);
            }
            Err(e) => self.session.design_error = Some(e.to_string()),
        }
    }

    /// Applies an edited training configuration (points, learning rate):
    /// warm, from the current weights.
    pub fn set_config(&mut self, config: TrainConfig) {
        let net_changed = config.net != self.settings.config.net;
        self.settings.config = config.clone();
        match self.session.trainer.as_mut() {
            Some(trainer) if !net_changed => trainer.set_config(config),
            _ => self.rebuild_trainer(None),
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
        let same_kind = system.dof() == self.settings.system.dof();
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
            self.session.design_error = Some(e.to_string());
            return;
        }
        self.settings.system = system;
        let warm = self.session.trainer.as_ref().map(Trainer::model);
        self.rebuild_trainer(warm);
    }

    /// One of the paper's cases, training from the seed.
    pub fn load_preset(&mut self, preset: &Preset) {
        let (system, design, config) = preset.settings();
        let initial_state = default_initial_state(&design);
        self.settings.system = system;
        self.settings.design = design;
        self.settings.config = config;
        self.settings.initial_state = initial_state;
        self.settings.running = true;
        self.rebuild_trainer(None);
        self.notice(Level::Info, format!("Preset: {}", preset.label));
    }

    /// Re-initialises the networks from the seed.
    pub fn reset(&mut self) {
        self.rebuild_trainer(None);
    }

    pub fn single_step(&mut self) {
        self.settings.running = false;
        if let Some(trainer) = self.session.trainer.as_mut() {
            trainer.step();
        }
    }

    pub fn polish(&mut self) {
        if let Some(trainer) = self.session.trainer.as_mut() {
            trainer.polish();
            self.settings.running = true;
        }
    }

    /// Starts (`true`) or pauses (`false`) training.
    pub fn set_running(&mut self, running: bool) {
        self.settings.running = running;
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
        self.settings.map_kind = kind;
    }

    /// Which slice the landscape view shows; a new one is computed soon.
    pub fn set_slice(&mut self, slice: Slice) {
        if slice != self.settings.slice {
            self.settings.slice = slice;
            self.session.analysis.refresh_map();
        }
    }

    /// Switches the live SPEC §7 check on or off.
    pub fn set_live_check(&mut self, enabled: bool) {
        self.session.analysis.metrics_enabled = enabled;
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
        self.session.trainer.as_ref().map(Trainer::model)
    }

    /// The SPEC §8 document of the current model.
    pub fn export_weights(&mut self) -> Option<String> {
        let text = self.model().map(|model| weights::to_json(&model))?;
        self.session.last_export = Some(text.clone());
        Some(text)
    }

    /// Imports a weights document; on any error the current model stays.
    pub fn import_weights(&mut self, name: &str, text: &str) -> Result<(), String> {
        let outcome = weights::from_json(text)
            .map_err(|e| e.to_string())
            .and_then(|model| {
                let mut config = self.settings.config.clone();
                if model.system.dof() != self.settings.system.dof() {
                    config = TrainConfig::default_for(&model.system);
                }
                config.seed = model.record.seed;
                ValidDesign::new(model.system.clone(), model.design.clone())
                    .map(|design| {
                        let trainer = Trainer::with_weights(
                            design,
                            config.clone(),
                            model.nets.clone(),
                            model.theta.clone(),
                        );
                        (model, config, trainer)
                    })
                    .map_err(|e| e.to_string())
            });
        match outcome {
            Ok((model, config, trainer)) => {
                if model.system.dof() != self.settings.system.dof() {
                    self.settings.initial_state = default_initial_state(&model.design);
                }
                self.settings.system = model.system;
                self.settings.design = model.design;
                self.settings.config = config;
                self.settings.running = false;
                self.session.first_terms = Some(trainer.last_terms());
                self.session.trainer = Some(trainer);
                self.session.design_error = None;
                self.model_changed(true);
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

    /// Takes files that arrived asynchronously and imports them.
    pub fn drain_inbox(&mut self) {
        let files: Vec<IncomingFile> = self.session.inbox.borrow_mut().drain(..).collect();
        for file in files {
            match file.contents {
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

    /// Per-frame work: train within the budget, advance the analyses and
    /// the animation. `frame_dt_s` is the wall time since the last frame.
    pub fn tick(&mut self, frame_dt_s: f64) {
        self.drain_inbox();
        let mut steps = 0;
        let budget = self.train_budget_ms(frame_dt_s);
        let analysis_budget = self.analysis_budget_ms(frame_dt_s);
        let start = Instant::now();
        if self.settings.running && self.session.design_error.is_none() {
            if let Some(trainer) = self.session.trainer.as_mut() {
                if trainer.is_done() {
                    self.settings.running = false;
                } else {
                    steps = trainer.run_for(Duration::from_secs_f64(budget / 1000.0));
                }
            }
        }
        self.session.meters.train_ms = start.elapsed().as_secs_f64() * 1000.0;
        self.session.meters.frame(steps);
        let analysis_start = Instant::now();
        if let Some(trainer) = &self.session.trainer {
            let model_source = || trainer.model();
            self.session.analysis.advance(
                model_source,
                trainer.steps(),
                self.settings.slice,
                Duration::from_secs_f64(analysis_budget / 1000.0),
            );
            if self.session.animation.wants_model() {
                self.session.animation.set_model(&trainer.model());
            }
        }
        self.session.meters.analysis_ms = analysis_start.elapsed().as_secs_f64() * 1000.0;
        self.session.animation.advance(
            frame_dt_s,
            self.settings.playback_rate,
            self.settings.loop_after_s,
            &self.settings.initial_state,
        );
    }

    /// Starts lesson `index` of `lessons::LESSONS` (past the end: nothing):
    /// its preset, its design change (refused like any other edit if
    /// infeasible), its landscape view, training on.
    pub fn start_lesson(&mut self, index: usize) {
        let Some(lesson) = crate::lessons::LESSONS.get(index) else {
            return;
        };
        self.load_preset(&lesson.preset);
        let design = lesson.design();
        if design != self.settings.design {
            self.set_design(design);
        }
        self.set_slice(lesson.slice);
        self.set_map_kind(lesson.map_kind);
        self.set_live_check(true);
        self.set_running(true);
        self.session.lesson = Some(crate::lessons::LessonProgress { index });
    }
}
