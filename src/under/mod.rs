//! The explorer's underactuated mode (SPEC §9, beyond the paper): the
//! inertia-wheel pendulum and the ball and beam, trained live with the
//! core's `under` module and shown beside their analytic IDA-PBC
//! baselines. [`UnderExplorer`] is the state and its actions (no drawing);
//! the panels are `controls`, `loss`, `landscape`, `animation`,
//! `diagnostics`, laid out by `layout`.
//!
//! Training runs where the paper's does, behind the same driver
//! (`crate::driver`): in a Web Worker in the browser, on a thread natively,
//! in the frame in the UI tests; the engine (`nidapbc_session::under`)
//! trains, then runs the solved check in pieces, and the views read its
//! snapshots. The animation runs the model the check judged.

pub mod animation;
pub mod closed_loop;
pub mod controls;
pub mod diagnostics;
pub mod landscape;
pub mod loss;
pub mod maps;

use web_time::{Duration, Instant};

use nidapbc_core::check::under::{UnderCheckConfig, UnderCheckReport};
use nidapbc_core::under::design::UnderDesign;
use nidapbc_core::under::model::UnderModel;
use nidapbc_core::under::plant::UnderPlant;
use nidapbc_core::under::train::{UnderHistoryPoint, UnderTrainConfig};
use nidapbc_core::weights::under as file;
use nidapbc_session::under::{UnderCommand, UnderEngine, UnderSnapshot};

use self::closed_loop::UnderClosedLoop;
use self::maps::UnderMaps;
use crate::driver::{Driver, Place};

/// The engine's work per frame when it runs in the frame, ms (at least one
/// iteration runs).
pub const TRAIN_BUDGET_MS: f64 = 6.0;

/// A finished check and the training iteration it checked.
pub struct CheckedReport {
    pub report: UnderCheckReport,
    pub at_iteration: u64,
}

/// The underactuated mode's state.
pub struct UnderExplorer {
    /// The plant and design being trained: the last valid ones.
    pub plant: UnderPlant,
    pub design: UnderDesign,
    /// What the controls show, possibly invalid (`design_error` says why).
    pub draft_plant: UnderPlant,
    pub draft_design: UnderDesign,
    /// Why the draft is not what trains.
    pub design_error: Option<String>,
    /// Where the engine runs.
    pub driver: Driver<UnderEngine>,
    /// The run the engine is on (snapshots of older ones are dropped).
    pub generation: u64,
    /// The engine's last snapshot of this run (its model taken out).
    pub snapshot: UnderSnapshot,
    pub running: bool,
    /// The model the views draw, as the engine last sent it (about every
    /// 0.4 s while training, and when training stops).
    pub model: Option<UnderModel>,
    /// Bumped whenever `model` changes: the views redraw on it.
    pub model_version: u64,
    pub maps: Option<UnderMaps>,
    pub report: Option<CheckedReport>,
    pub closed_loop: UnderClosedLoop,
    /// Wall time from the start of this training run to its first passed
    /// check, s.
    pub seconds_to_pass: Option<f64>,
    /// This frame's engine time in the frame (0 off the UI thread), ms.
    pub train_ms: f64,
    /// Whether the paper's session was training when this mode opened.
    pub paper_was_running: bool,
    /// Why the engine left its thread or worker for the frame, if it did.
    pub driver_notice: Option<String>,
    run_started: Instant,
}

/// The core's messages for the default fonts, which lack `ᵀ` and `⊥`
/// besides what [`super::widgets::plain`] replaces.
pub fn display_text(text: &str) -> String {
    super::widgets::plain(text)
        .replace('ᵀ', "^T")
        .replace('⊥', "_perp")
}

/// The animation's start: the plant file's first check state (the
/// wheel's a wide swing of the pendulum, the ball and beam's the ball well
/// off centre).
pub fn default_start(plant: &UnderPlant) -> Vec<f64> {
    plant
        .file_plant()
        .check_states()
        .into_iter()
        .next()
        .unwrap_or_else(|| vec![0.0; 4])
}

impl UnderExplorer {
    /// A plant at its default design, training from the seed in the frame.
    pub fn new(plant: UnderPlant) -> Self {
        Self::with_driver(plant, Driver::default())
    }

    /// The same, the engine in `driver`. The animation loops over the
    /// check's horizon, so that it shows what the check judged.
    pub fn with_driver(plant: UnderPlant, driver: Driver<UnderEngine>) -> Self {
        let design = UnderDesign::default_for(&plant);
        let horizon_s = UnderCheckConfig::default_for(&plant).sim.t_end_s;
        let mut explorer = Self {
            draft_plant: plant.clone(),
            draft_design: design.clone(),
            closed_loop: UnderClosedLoop::new(default_start(&plant), horizon_s),
            plant,
            design,
            design_error: None,
            driver,
            generation: 0,
            snapshot: UnderSnapshot::default(),
            running: true,
            model: None,
            model_version: 0,
            maps: None,
            report: None,
            seconds_to_pass: None,
            train_ms: 0.0,
            paper_was_running: false,
            driver_notice: None,
            run_started: Instant::now(),
        };
        explorer.restart_training();
        explorer
    }

    /// The controls' edit: validated, it restarts training from the seed;
    /// refused, its message shows and the last valid design trains on.
    pub fn set_draft(&mut self, plant: UnderPlant, design: UnderDesign) {
        self.draft_plant = plant;
        self.draft_design = design;
        match self.draft_design.validate(&self.draft_plant) {
            Ok(()) => {
                self.design_error = None;
                if self.draft_plant != self.plant || self.draft_design != self.design {
                    self.plant = self.draft_plant.clone();
                    self.design = self.draft_design.clone();
                    self.restart_training();
                }
            }
            Err(error) => self.design_error = Some(error.to_string()),
        }
    }

    /// Training from the seed with the current (valid) plant and design.
    pub fn restart_training(&mut self) {
        if let Err(error) = self.design.validate(&self.plant) {
            // Only a design that validated reaches here; keep the old run.
            self.design_error = Some(error.to_string());
            return;
        }
        self.generation += 1;
        let config = UnderTrainConfig::default_for(&self.design);
        self.driver.send(UnderCommand::start(
            self.generation,
            &self.plant,
            &self.design,
            config,
        ));
        self.running = true;
        self.snapshot = UnderSnapshot {
            generation: self.generation,
            ..UnderSnapshot::default()
        };
        self.report = None;
        self.seconds_to_pass = None;
        self.run_started = Instant::now();
        self.closed_loop.forget_models();
        self.closed_loop.loop_after_s = UnderCheckConfig::default_for(&self.plant).sim.t_end_s;
    }

    pub fn set_running(&mut self, running: bool) {
        self.running = running;
        self.driver.send(UnderCommand::SetRunning(running));
    }

    /// One iteration, then pause.
    pub fn single_step(&mut self) {
        self.running = false;
        self.driver.send(UnderCommand::Step);
    }

    pub fn iterations(&self) -> u64 {
        self.snapshot.iterations
    }

    /// The last total loss (NaN before the first snapshot).
    pub fn loss(&self) -> f64 {
        self.snapshot
            .history
            .last()
            .map_or(f64::NAN, |h| h.terms.total)
    }

    /// The loss at the start of this run.
    pub fn first_loss(&self) -> f64 {
        self.snapshot
            .history
            .first()
            .map_or(f64::NAN, |h| h.terms.total)
    }

    /// The loss curve of this run.
    pub fn history(&self) -> &[UnderHistoryPoint] {
        &self.snapshot.history
    }

    pub fn is_done(&self) -> bool {
        self.snapshot.finish.is_some()
    }

    /// Whether the last finished check passed (`None`: none yet).
    pub fn check_passed(&self) -> Option<bool> {
        self.report.as_ref().map(|r| r.report.passed)
    }

    /// The check's progress, 0 to 1, while one runs.
    pub fn check_progress(&self) -> Option<f64> {
        self.snapshot.check_progress
    }

    /// A model from the engine becomes what the maps and the loss show
    /// (the animation waits for the check's).
    fn take_model(&mut self, model: UnderModel, maps: Option<UnderMaps>) {
        self.model_version += 1;
        self.maps = maps.map(|maps| UnderMaps {
            version: self.model_version,
            ..maps
        });
        self.closed_loop.set_baseline_model(&model);
        self.model = Some(model);
    }

    /// The frame's work: the engine's snapshots (in the frame: its work
    /// within the budget first), then the animation.
    pub fn tick(&mut self, frame_dt_s: f64) {
        let start = Instant::now();
        let budget = Duration::from_secs_f64(TRAIN_BUDGET_MS / 1000.0);
        self.driver.work_in_frame(budget, Duration::ZERO);
        let polled = self.driver.poll();
        if self.driver.place() == Place::Frame {
            self.train_ms = start.elapsed().as_secs_f64() * 1000.0;
        }
        for snapshot in polled.snapshots {
            self.receive(snapshot);
        }
        if let Some(reason) = polled.stopped {
            // The thread or worker is gone: the frame takes over, from the
            // seed (deterministic: the same run again).
            self.driver_notice = Some(format!(
                "Training moved to the main thread: the underactuated engine stopped ({reason})"
            ));
            self.driver = Driver::default();
            self.restart_training();
        }
        self.closed_loop.advance(frame_dt_s);
    }

    fn receive(&mut self, mut snapshot: UnderSnapshot) {
        if snapshot.generation != self.generation {
            return;
        }
        if let Some(json) = snapshot.model_json.take() {
            match file::from_json(&json) {
                Ok(model) => self.take_model(model, snapshot.maps.take()),
                Err(error) => {
                    self.driver_notice =
                        Some(format!("a model from the engine did not read: {error}"))
                }
            }
        }
        if let Some(report) = snapshot.check.clone() {
            if self.report.is_none() {
                if report.passed && self.seconds_to_pass.is_none() {
                    self.seconds_to_pass = Some(self.run_started.elapsed().as_secs_f64());
                }
                self.report = Some(CheckedReport {
                    report,
                    at_iteration: snapshot.iterations,
                });
                // The check judged the final model, the one on screen.
                if let Some(model) = &self.model {
                    self.closed_loop.show_checked(model);
                }
            }
        }
        if let Some(error) = &snapshot.error {
            self.design_error = Some(error.clone());
        }
        self.snapshot = snapshot;
    }

    /// Whether a check is under way.
    pub fn check_running(&self) -> bool {
        self.snapshot.check_progress.is_some()
    }

    /// The engine moves to a thread or worker and trains this design again
    /// from the seed (the same run: training is deterministic).
    pub fn move_off_ui_thread(&mut self) {
        match Driver::start(Place::off_ui_thread()) {
            Ok(driver) => {
                self.driver = driver;
                self.driver_notice = None;
            }
            Err(reason) => {
                self.driver_notice = Some(format!(
                    "Training stays on the main thread: the underactuated engine could not start ({reason})"
                ));
            }
        }
        self.restart_training();
    }

    /// Where training runs, in words.
    pub fn place_label(&self) -> &'static str {
        self.driver.place().label()
    }

    /// The mode's part of the status JSON.
    pub fn status(&self) -> serde_json::Value {
        serde_json::json!({
            "plant": self.plant.title(),
            "iterations": self.iterations(),
            "loss": self.loss(),
            "first_loss": self.first_loss(),
            "running": self.running,
            "done": self.is_done(),
            "design_error": self.design_error,
            "check_running": self.check_running(),
            "training_on": self.place_label(),
            "check_passed": self.check_passed(),
            "checked_at_iteration": self.report.as_ref().map(|r| r.at_iteration),
            "seconds_to_pass": self.seconds_to_pass,
            "animation_message": self.closed_loop.message,
            "animation": {
                "checked": self.closed_loop.checked,
                "t_s": self.closed_loop.t_s,
                "x0": self.closed_loop.x0,
                "neural_x": self.closed_loop.neural.x,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use nidapbc_core::under::design::UnderDesignError;

    use super::display_text;
    use crate::widgets::missing_glyphs;

    /// Every text the panels draw or hover has glyphs in the default
    /// fonts (a missing one panics in the UI tests' font setup).
    #[test]
    fn the_panels_texts_have_glyphs() {
        let sources = [
            include_str!("controls.rs"),
            include_str!("loss.rs"),
            include_str!("landscape.rs"),
            include_str!("animation.rs"),
            include_str!("diagnostics.rs"),
            include_str!("../layout.rs"),
            include_str!("../mode.rs"),
        ];
        let code: Vec<&str> = sources
            .iter()
            .flat_map(|s| s.lines())
            .filter(|l| !l.trim_start().starts_with("//"))
            .collect();
        let missing = missing_glyphs(&code, &egui::FontId::proportional(13.0));
        assert!(missing.is_empty(), "no glyph for {missing:?}");
        let errors = [
            UnderDesignError::NotPositiveDefinite { a1: 1.0, det: -1.0 },
            UnderDesignError::NoLinearisedMinimum { margin: -0.5 },
            UnderDesignError::NotFinite,
            UnderDesignError::Positive {
                name: "K_v",
                value: 0.0,
            },
        ];
        let texts: Vec<String> = errors
            .iter()
            .map(|e| display_text(&e.to_string()))
            .collect();
        let texts: Vec<&str> = texts.iter().map(String::as_str).collect();
        let missing = missing_glyphs(&texts, &egui::FontId::proportional(13.0));
        assert!(
            missing.is_empty(),
            "no glyph for {missing:?} in the design errors"
        );
    }
}
