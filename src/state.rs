//! The explorer's state, apart from drawing: what the user chose
//! ([`Settings`], persisted), the live training session ([`Session`], not
//! persisted) and every action the panels can ask for.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use web_time::{Duration, Instant};

use nidapbc_core::weights;
use nidapbc_core::design::{Design, ValidDesign};
use nidapbc_core::model::TrainedModel;
use nidapbc_core::plant::System;
use nidapbc_core::train::loss::{LossTerms, Residual};
use nidapbc_core::train::trainer::{TrainConfig, Trainer};

use super::analysis::Analysis;
use super::animation::Animation;

/// One of the paper's four cases (SPEC §2 and §4 notes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Preset {
    /// The name `load_preset` accepts.
    pub id: &'static str,
    /// Button text.
    pub label: &'static str,
    double: bool,
    j1_diagonal: f64,
}

pub const PRESETS: [Preset; 4] = [
    Preset {
        id: "pendulum_j1_neg0.5",
        label: "Pendulum, J1 = -0.5",
        double: false,
        j1_diagonal: -0.5,
    },
    Preset {
        id: "pendulum_j1_1.0",
        label: "Pendulum, J1 = 1.0",
        double: false,
        j1_diagonal: 1.0,
    },
    Preset {
        id: "double_pendulum_j1_neg0.5",
        label: "Double pendulum, J1 = diag(-0.5)",
        double: true,
        j1_diagonal: -0.5,
    },
    Preset {
        id: "double_pendulum_j1_1.0",
        label: "Double pendulum, J1 = diag(1.0), c = 0.15",
        double: true,
        j1_diagonal: 1.0,
    },
];

/// How big the networks and the collocation set are: the shipped defaults
/// (which pass SPEC §7, see README), or small enough to watch it learn in a
/// browser (a double-pendulum step at the defaults takes ~55 ms in wasm).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrainingSize {
    Full,
    Quick,
}

impl TrainingSize {
    pub const QUICK_POINTS: usize = 256;
    pub const QUICK_HIDDEN: [usize; 3] = [20, 20, 20];

    /// `config` with this size's points and network widths.
    pub fn apply(self, system: &System, config: &TrainConfig) -> TrainConfig {
        let mut sized = config.clone();
        match self {
            TrainingSize::Full => {
                let full = TrainConfig::default_for(system);
                sized.points = full.points;
                sized.net.hidden = full.net.hidden;
            }
            TrainingSize::Quick => {
                sized.points = Self::QUICK_POINTS;
                sized.net.hidden = Self::QUICK_HIDDEN.to_vec();
            }
        }
        sized
    }

    /// Which size `config` is, if either.
    pub fn of(system: &System, config: &TrainConfig) -> Option<Self> {
        [TrainingSize::Full, TrainingSize::Quick]
            .into_iter()
            .find(|size| {
                let sized = size.apply(system, config);
                sized.points == config.points && sized.net.hidden == config.net.hidden
            })
    }
}

impl Preset {
    pub fn find(name: &str) -> Option<Preset> {
        PRESETS
            .iter()
            .find(|p| p.id.eq_ignore_ascii_case(name.trim()) || p.label == name)
            .copied()
    }

    /// System, design and training configuration of this case.
    pub fn settings(&self) -> (System, Design, TrainConfig) {
        let system = if self.double {
            System::double_pendulum()
        } else {
            System::pendulum()
        };
        let design = Design::paper_case(&system, self.j1_diagonal);
        let config = TrainConfig::default_for(&system);
        (system, design, config)
    }
}

/// What is drawn in the landscape view for the double pendulum.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Slice {
    /// `(q1, q2)` at `p = 0`.
    Q1Q2,
    /// `(q1, p1)` with `q2 = q2*`, `p2 = 0`.
    Q1P1,
    /// `(q2, p2)` with `q1 = q1*`, `p1 = 0`.
    Q2P2,
}

impl Slice {
    /// Indices into the state `(q, p)` of the two axes shown.
    pub fn axes(&self, n: usize) -> (usize, usize) {
        if n == 1 {
            return (0, 1);
        }
        match self {
            Slice::Q1Q2 => (0, 1),
            Slice::Q1P1 => (0, n),
            Slice::Q2P2 => (1, n + 1),
        }
    }
    pub fn label(&self) -> &'static str {
        match self {
            Slice::Q1Q2 => "(q1, q2) at p = 0",
            Slice::Q1P1 => "(q1, p1) at q2 = q2*, p2 = 0",
            Slice::Q2P2 => "(q2, p2) at q1 = q1*, p1 = 0",
        }
    }
}

/// Which map the landscape view shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum MapKind {
    /// The desired energy `H_d`.
    Energy,
    /// `|(I + J1) ∂H_d/∂p - ∂H/∂p|`, where matching fails.
    Matching,
    /// `λ_min(∇²H_d)`, where the Lyapunov (convexity) condition fails.
    Lyapunov,
}

/// Frames slower than this (below 40 fps) count as slow.
pub const SLOW_FRAME_S: f64 = 0.025;
/// Training time per frame at most on slow frames, ms.
pub const SLOW_FRAME_BUDGET_MS: f64 = 40.0;
/// On fast frames, training gets what the rest of the frame leaves of this
/// (60 fps with room for the browser's compositing), ms.
pub const FRAME_TARGET_MS: f64 = 15.0;
/// Training time per frame at least, ms.
pub const MIN_TRAIN_MS: f64 = 1.0;
/// Background analysis (maps, live check) per frame, ms.
pub const ANALYSIS_MS: f64 = 3.0;
/// The same on slow frames and when nothing trains, ms.
pub const SLOW_FRAME_ANALYSIS_MS: f64 = 10.0;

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
    /// (see [`SLOW_FRAME_BUDGET_MS`]).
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

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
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

/// How serious a message is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    Info,
    Error,
}

/// A message for the user (an import error, a refused design).
#[derive(Clone, Debug, PartialEq)]
pub struct Notice {
    pub level: Level,
    pub text: String,
}

/// Frame-rate and training-rate meters.
#[derive(Debug)]
pub struct Meters {
    last_frame: Option<Instant>,
    /// Frames per second (smoothed).
    pub fps: f64,
    window_start: Option<Instant>,
    window_steps: u64,
    /// Training steps per second of wall time (last second).
    pub steps_per_s: f64,
    /// Milliseconds spent training in the last frame.
    pub train_ms: f64,
    /// Milliseconds spent on background analyses in the last frame.
    pub analysis_ms: f64,
    /// Milliseconds the whole last frame's logic and layout took (training
    /// included; rendering not).
    pub ui_ms: f64,
    /// CPU milliseconds of the whole previous frame, rendering included,
    /// as eframe measures it (`None` before the first frame and in tests).
    pub frame_cpu_ms: Option<f64>,
}

impl Default for Meters {
    fn default() -> Self {
        Self {
            last_frame: None,
            fps: 0.0,
            window_start: None,
            window_steps: 0,
            steps_per_s: 0.0,
            train_ms: 0.0,
            analysis_ms: 0.0,
            ui_ms: 0.0,
            frame_cpu_ms: None,
        }
    }
}

impl Meters {
    fn frame(&mut self, steps: u64) {
        let now = Instant::now();
        if let Some(last) = self.last_frame {
            let dt = now.duration_since(last).as_secs_f64();
            if dt > 0.0 {
                let instant_fps = 1.0 / dt;
                self.fps = if self.fps == 0.0 {
                    instant_fps
                } else {
                    0.9 * self.fps + 0.1 * instant_fps
                };
            }
        }
        self.last_frame = Some(now);
        let start = *self.window_start.get_or_insert(now);
        self.window_steps += steps;
        let window = now.duration_since(start).as_secs_f64();
        if window >= 1.0 {
            self.steps_per_s = self.window_steps as f64 / window;
            self.window_steps = 0;
            self.window_start = Some(now);
        }
    }
}

/// Open native dialogs (a path to save to or load from).
#[derive(Debug, Default)]
pub struct Dialogs {
    pub save_path: Option<String>,
    pub open_path: Option<String>,
}

/// Files that arrived asynchronously (browser file picker, dropped files).
pub type Inbox = std::rc::Rc<std::cell::RefCell<Vec<IncomingFile>>>;

#[derive(Clone, Debug)]
pub struct IncomingFile {
    pub name: String,
    pub contents: Result<String, String>,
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

    /// This frame's training time, ms: the speed setting, adapted (unless
    /// switched off) to how long the rest of the frame takes.
    ///
    /// - Fast frames: training gets what the rest of the frame's CPU time
    ///   leaves of [`FRAME_TARGET_MS`] (at most the setting), so the frame
    ///   rate holds at 60 fps wherever drawing fits in a frame.
    /// - Slow frames, where drawing itself is slow (software WebGL: 150 ms
    ///   a frame measured in headless Chromium): a fixed 8 ms would leave
    ///   training 5 % of the wall time, so training may take as long as
    ///   the rest of the frame took, up to [`SLOW_FRAME_BUDGET_MS`]. A frame
    ///   that is long only because it waited for the display (vsync) does
    ///   not count as slow: that would lock the app at 30 fps.
    pub fn train_budget_ms(&self, frame_dt_s: f64) -> f64 {
        let base = self.settings.train_budget_ms.clamp(0.5, 100.0);
        if !self.settings.adapt_to_slow_frames {
            return base;
        }
        let (wall_rest_ms, cpu_rest_ms) = self.frame_rest_ms(frame_dt_s);
        if self.drawing_is_slow(frame_dt_s) {
            return base.max(wall_rest_ms.min(SLOW_FRAME_BUDGET_MS));
        }
        match cpu_rest_ms {
            Some(cpu) => base.min((FRAME_TARGET_MS - cpu).max(MIN_TRAIN_MS)),
            None => base,
        }
    }

    /// The last frame without its training: wall time, and CPU time where
    /// eframe measured it, ms.
    fn frame_rest_ms(&self, frame_dt_s: f64) -> (f64, Option<f64>) {
        let meters = &self.session.meters;
        let wall_rest_ms = (frame_dt_s * 1000.0 - meters.train_ms).max(0.0);
        let cpu_rest_ms = meters
            .frame_cpu_ms
            .map(|cpu| (cpu - meters.train_ms).max(0.0));
        (wall_rest_ms, cpu_rest_ms)
    }

    /// Whether the last frame was slow for reasons other than training
    /// and waiting for the display (see `train_budget_ms`).
    fn drawing_is_slow(&self, frame_dt_s: f64) -> bool {
        let slow_ms = SLOW_FRAME_S * 1000.0;
        let (wall_rest_ms, cpu_rest_ms) = self.frame_rest_ms(frame_dt_s);
        wall_rest_ms >= slow_ms
            && cpu_rest_ms.is_none_or(|cpu| cpu >= slow_ms || wall_rest_ms - cpu >= slow_ms)
    }

    /// Background analysis time this frame, ms: more where frames are slow
    /// anyway, so that the live check stays a few seconds behind training.
    /// Also more when nothing trains (paused or finished): the training
    /// time is free then, and the verdict on the final model is what the
    /// user waits for.
    pub fn analysis_budget_ms(&self, frame_dt_s: f64) -> f64 {
        let training = self.settings.running
            && self.session.design_error.is_none()
            && self.session.trainer.as_ref().is_some_and(|t| !t.is_done());
        let slow = self.settings.adapt_to_slow_frames && self.drawing_is_slow(frame_dt_s);
        if slow || !training {
            SLOW_FRAME_ANALYSIS_MS
        } else {
            ANALYSIS_MS
        }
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
                &self.settings,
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

    /// Training status for automation (the JS `status()`).
    pub fn status_json(&self) -> String {
        let trainer = self.session.trainer.as_ref();
        let terms = trainer.map(Trainer::last_terms).unwrap_or_default();
        let phase = trainer.map(|t| t.phase_kind().label());
        let mut loss: serde_json::Map<String, serde_json::Value> = Residual::ALL
            .iter()
            .map(|r| (r.name().to_string(), serde_json::json!(r.of(&terms))))
            .collect();
        loss.insert("transient".into(), serde_json::json!(terms.transient));
        loss.insert("total".into(), serde_json::json!(terms.total));
        let metrics = self.session.analysis.metrics.as_ref().map(|live| {
            let m = &live.report;
            serde_json::json!({
                "at_step": live.at_step,
                "matching_relative_rms": m.matching_relative_rms,
                "grad_norm_at_star": m.grad_norm_at_star,
                "lyapunov_ok": m.lyapunov_ok,
                "closed_loop_ok": m.closed_loop_ok,
                "passed": m.passed,
            })
        });
        let value = serde_json::json!({
            "steps": trainer.map_or(0, Trainer::steps),
            "adam_steps": trainer.map_or(0, Trainer::adam_steps),
            "lbfgs_iterations": trainer.map_or(0, Trainer::lbfgs_iterations),
            "phase": phase,
            "running": self.settings.running,
            "elapsed_s": trainer.map_or(0.0, Trainer::elapsed_s),
            "fps": self.session.meters.fps,
            "steps_per_s": self.session.meters.steps_per_s,
            "frame_ms": {
                "train": self.session.meters.train_ms,
                "analysis": self.session.meters.analysis_ms,
                "logic_and_layout": self.session.meters.ui_ms,
                "cpu_total": self.session.meters.frame_cpu_ms,
            },
            "system": self.settings.system.name(),
            "design": self.settings.design,
            "j1": rows(&self.settings.design.j1),
            "design_error": self.session.design_error,
            "warnings": trainer.map(|t| t.warnings().iter().map(|w| w.message.clone()).collect::<Vec<_>>()),
            "loss": loss,
            "check": metrics,
            "notices": self.session.notices.iter().map(|n| n.text.clone()).collect::<Vec<_>>(),
        });
        value.to_string()
    }
}
