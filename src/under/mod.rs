//! The explorer's underactuated mode (SPEC §9, beyond the paper): the
//! inertia-wheel pendulum and the ball and beam, trained live with the
//! core's `under` module and shown beside their analytic IDA-PBC
//! baselines. [`UnderExplorer`] is the state and its actions (no drawing);
//! the panels are `controls`, `loss`, `landscape`, `animation`,
//! `diagnostics`, laid out by `layout`.
//!
//! Training runs in the frame, on the UI thread, within a time budget: the
//! core's `UnderTrainer` is not wired into the session's worker/thread
//! protocol (`nidapbc_session`), which speaks the paper's plants only.

pub mod animation;
pub mod check_run;
pub mod closed_loop;
pub mod controls;
pub mod diagnostics;
pub mod landscape;
pub mod layout;
pub mod loss;
pub mod maps;

use web_time::{Duration, Instant};

use nidapbc_core::under::check::{UnderCheckConfig, UnderCheckReport};
use nidapbc_core::under::design::{InertiaDesign, UnderDesign};
use nidapbc_core::under::model::UnderModel;
use nidapbc_core::under::plant::UnderPlant;
use nidapbc_core::under::train::{UnderTrainConfig, UnderTrainer};

use self::check_run::CheckJob;
use self::closed_loop::UnderClosedLoop;
use self::maps::UnderMaps;
use super::notices::Level;
use super::presets::UnderPreset;
use super::state::ExplorerState;

/// Training time per frame, ms (at least one iteration runs).
pub const TRAIN_BUDGET_MS: f64 = 6.0;
/// Check time per frame, ms (the job runs in pieces until it is spent).
const CHECK_BUDGET_MS: f64 = 8.0;
/// RK4 steps (of every run of a batch: up to 81 runs) per call of the
/// job's `advance`: small, so that the budget is kept.
const CHECK_STEPS_PER_CALL: usize = 20;
/// How often the views pick up the model while it trains, s.
const MODEL_REFRESH_S: f64 = 0.5;
/// How often the check runs while training goes on, s.
const CHECK_EVERY_S: f64 = 5.0;
/// The animation restarts by itself after this long, s.
const LOOP_AFTER_S: f64 = 30.0;

/// A finished check and the training iteration it checked.
pub struct CheckedReport {
    pub report: UnderCheckReport,
    pub at_iteration: u64,
}

/// A check under way.
pub struct RunningCheck {
    pub job: CheckJob,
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
    pub trainer: Option<UnderTrainer>,
    pub running: bool,
    /// The model the views draw, refreshed every [`MODEL_REFRESH_S`] while
    /// training and when training stops.
    pub model: Option<UnderModel>,
    /// Bumped whenever `model` changes: the views redraw on it.
    pub model_version: u64,
    pub maps: Option<UnderMaps>,
    pub check: Option<RunningCheck>,
    pub report: Option<CheckedReport>,
    pub closed_loop: UnderClosedLoop,
    /// Wall time from the start of this training run to its first passed
    /// check, s.
    pub seconds_to_pass: Option<f64>,
    /// This frame's training and check time, ms.
    pub train_ms: f64,
    pub check_ms: f64,
    /// Whether the paper's session was training when this mode opened.
    pub paper_was_running: bool,
    run_started: Instant,
    model_taken: Option<Instant>,
    last_check_started: Option<Instant>,
}

/// The core's messages for the default fonts, which lack `ᵀ` and `⊥`
/// besides what [`super::widgets::plain`] replaces.
pub fn display_text(text: &str) -> String {
    super::widgets::plain(text)
        .replace('ᵀ', "^T")
        .replace('⊥', "_perp")
}

/// The animation's start for each plant: a wide swing of the pendulum, the
/// ball off centre.
pub fn default_start(plant: &UnderPlant) -> Vec<f64> {
    match plant {
        UnderPlant::InertiaWheel(_) => vec![1.5, 0.0, 0.0, 0.0],
        UnderPlant::BallBeam(_) => vec![2.0, 0.0, 0.0, 0.0],
    }
}

/// The learned-`M_d` choice for the ball and beam, scaled like the
/// analytic `M_d`: its `M_d11(q*) = √2 L`.
pub fn learned_inertia(plant: &UnderPlant) -> InertiaDesign {
    let l = match plant {
        UnderPlant::BallBeam(b) => b.l,
        UnderPlant::InertiaWheel(_) => 1.0,
    };
    InertiaDesign::Learned {
        m_d11_star: std::f64::consts::SQRT_2 * l,
    }
}

impl UnderExplorer {
    /// A plant at its default design, training from the seed.
    pub fn new(plant: UnderPlant) -> Self {
        let design = UnderDesign::default_for(&plant);
        let mut explorer = Self {
            draft_plant: plant.clone(),
            draft_design: design.clone(),
            closed_loop: UnderClosedLoop::new(default_start(&plant), LOOP_AFTER_S),
            plant,
            design,
            design_error: None,
            trainer: None,
            running: true,
            model: None,
            model_version: 0,
            maps: None,
            check: None,
            report: None,
            seconds_to_pass: None,
            train_ms: 0.0,
            check_ms: 0.0,
            paper_was_running: false,
            run_started: Instant::now(),
            model_taken: None,
            last_check_started: None,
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
        let config = UnderTrainConfig::default_for(&self.design);
        match UnderTrainer::new(self.plant.clone(), self.design.clone(), config) {
            Ok(trainer) => {
                self.trainer = Some(trainer);
                self.design_error = None;
            }
            Err(error) => {
                // Only a design that validated reaches here; keep the old
                // trainer rather than none.
                self.design_error = Some(error.to_string());
                return;
            }
        }
        self.check = None;
        self.report = None;
        self.seconds_to_pass = None;
        self.run_started = Instant::now();
        self.last_check_started = None;
        self.take_model();
        self.closed_loop.restart();
    }

    pub fn set_running(&mut self, running: bool) {
        self.running = running;
    }

    /// One iteration, then pause.
    pub fn single_step(&mut self) {
        self.running = false;
        if let Some(trainer) = self.trainer.as_mut() {
            trainer.step();
        }
        self.take_model();
    }

    pub fn iterations(&self) -> u64 {
        self.trainer.as_ref().map_or(0, UnderTrainer::iterations)
    }

    /// The last total loss (NaN without a trainer).
    pub fn loss(&self) -> f64 {
        self.trainer
            .as_ref()
            .map_or(f64::NAN, |t| t.last_terms().total)
    }

    /// The loss at the start of this run.
    pub fn first_loss(&self) -> f64 {
        self.trainer
            .as_ref()
            .and_then(|t| t.history().first())
            .map_or(f64::NAN, |h| h.terms.total)
    }

    pub fn is_done(&self) -> bool {
        self.trainer.as_ref().is_some_and(UnderTrainer::is_done)
    }

    /// Whether the last finished check passed (`None`: none yet).
    pub fn check_passed(&self) -> Option<bool> {
        self.report.as_ref().map(|r| r.report.passed)
    }

    /// The trainer's model becomes what the views show.
    fn take_model(&mut self) {
        let Some(trainer) = &self.trainer else {
            return;
        };
        let model = trainer.model();
        self.model_version += 1;
        self.maps = Some(UnderMaps::compute(&model, self.model_version));
        self.closed_loop.set_model(model.clone());
        self.model = Some(model);
        self.model_taken = Some(Instant::now());
    }

    /// The frame's work: train within the budget, refresh the views'
    /// model, advance the check and the animation.
    pub fn tick(&mut self, frame_dt_s: f64) {
        let start = Instant::now();
        let mut trained = false;
        if self.running {
            if let Some(trainer) = self.trainer.as_mut().filter(|t| !t.is_done()) {
                trainer.run_for(Duration::from_secs_f64(TRAIN_BUDGET_MS / 1000.0));
                trained = true;
            }
        }
        self.train_ms = start.elapsed().as_secs_f64() * 1000.0;
        let due = self
            .model_taken
            .is_none_or(|t| t.elapsed().as_secs_f64() >= MODEL_REFRESH_S);
        if trained && (due || self.is_done()) {
            self.take_model();
        }
        let check_start = Instant::now();
        self.advance_check();
        self.check_ms = check_start.elapsed().as_secs_f64() * 1000.0;
        self.closed_loop.advance(frame_dt_s);
    }

    /// Whether a check should start now: training has stopped and this
    /// model is unchecked, or it goes on and the last check is old.
    fn check_due(&self) -> bool {
        let Some(trainer) = &self.trainer else {
            return false;
        };
        let iteration = trainer.iterations();
        let checked = self.report.as_ref().map(|r| r.at_iteration);
        if checked == Some(iteration) || iteration == 0 {
            return false;
        }
        trainer.is_done()
            || (self.running
                && self
                    .last_check_started
                    .unwrap_or(self.run_started)
                    .elapsed()
                    .as_secs_f64()
                    >= CHECK_EVERY_S)
    }

    fn advance_check(&mut self) {
        if self.check.is_none() && self.check_due() {
            if let Some(trainer) = &self.trainer {
                let model = trainer.model();
                let config = UnderCheckConfig::default_for(&model.plant);
                self.check = Some(RunningCheck {
                    at_iteration: trainer.iterations(),
                    job: CheckJob::new(model, config),
                });
                self.last_check_started = Some(Instant::now());
            }
        }
        let Some(running) = self.check.as_mut() else {
            return;
        };
        let start = Instant::now();
        let mut finished = false;
        while !finished && start.elapsed().as_secs_f64() * 1000.0 < CHECK_BUDGET_MS {
            finished = running.job.advance(CHECK_STEPS_PER_CALL);
        }
        if !finished {
            return;
        }
        if let Some(done) = self.check.take() {
            let report = done.job.finish();
            if report.passed && self.seconds_to_pass.is_none() {
                self.seconds_to_pass = Some(self.run_started.elapsed().as_secs_f64());
            }
            self.report = Some(CheckedReport {
                report,
                at_iteration: done.at_iteration,
            });
        }
    }

    /// The check's progress, 0 to 1, while one runs.
    pub fn check_progress(&self) -> Option<f64> {
        self.check.as_ref().map(|c| c.job.progress())
    }

    /// The mode's part of the status JSON.
    pub fn status(&self) -> serde_json::Value {
        serde_json::json!({
            "plant": self.plant.name(),
            "iterations": self.iterations(),
            "loss": self.loss(),
            "first_loss": self.first_loss(),
            "running": self.running,
            "done": self.is_done(),
            "design_error": self.design_error,
            "check_running": self.check.is_some(),
            "check_passed": self.check_passed(),
            "checked_at_iteration": self.report.as_ref().map(|r| r.at_iteration),
            "seconds_to_pass": self.seconds_to_pass,
            "animation_message": self.closed_loop.message,
        })
    }
}

impl ExplorerState {
    /// Opens the underactuated mode on `preset`'s plant. The paper's
    /// session pauses and stays as it is for [`Self::close_underactuated`].
    pub fn open_underactuated(&mut self, preset: &UnderPreset) {
        let paper_was_running = match &self.session.under {
            Some(under) => under.paper_was_running,
            None => self.settings.running,
        };
        if self.settings.running {
            self.set_running(false);
        }
        let mut under = UnderExplorer::new(preset.plant());
        under.paper_was_running = paper_was_running;
        self.session.under = Some(under);
        self.notice(Level::Info, format!("Preset: {}", preset.label));
    }

    /// Back to the paper's plants, training again if they were.
    pub fn close_underactuated(&mut self) {
        if let Some(under) = self.session.under.take() {
            if under.paper_was_running {
                self.set_running(true);
            }
        }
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
            include_str!("layout.rs"),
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
            UnderDesignError::NoMinimum { sum: 0.5 },
            UnderDesignError::WheelUncoupled,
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
