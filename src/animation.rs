//! The live closed loop: the real plant under the neural controller and
//! under the analytical baseline, from the same initial state, stepped in
//! real time with the check's RK4 step and restarted together. The neural
//! controller is the model the live check judged (what the diagnostics
//! say about it holds for what moves on screen): it restarts when a newer
//! check arrives, and waits, standing, until the first one. With the live
//! check off, the latest model runs instead, said to be unchecked.
//!
//! On a real plant (`set_real_plant`) both run through the digital loop of
//! `nidapbc robust` instead ([`LiveLoop`]): the plant's parameters drawn
//! within ±δ, the controllers' model nominal, sampled, held, quantised.

use nalgebra::DVector;
use web_time::Instant;

use nidapbc_core::design::Design;
use nidapbc_core::model::{baseline_control, baseline_energy, Evaluator, TrainedModel};
use nidapbc_core::plant::System;
use nidapbc_core::robust::digital::LiveLoop;
use nidapbc_core::sim::{is_blown_up, rk4_step, saturate};

use crate::real_plant::{RealLoop, RealPlantSettings};

/// Integration step, s: the solved check's.
pub const DT_S: f64 = 0.01;
/// With the live check off, how often the neural controller picks up the
/// latest weights, s.
const MODEL_REFRESH_S: f64 = 0.3;
/// Most RK4 steps per frame (a slow frame does not stall the next).
const MAX_STEPS_PER_FRAME: usize = 20;
/// Most samples kept per run (older ones are dropped).
const MAX_SAMPLES: usize = 4000;

/// One recorded sample of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    pub t_s: f64,
    pub x: Vec<f64>,
    pub u: Vec<f64>,
    pub h_d: f64,
}

/// One controlled pendulum.
#[derive(Clone, Debug, Default)]
pub struct Run {
    pub x: Vec<f64>,
    pub samples: Vec<Sample>,
    /// Set when the state blew up or became non-finite.
    pub failed: bool,
    /// On a real plant: the digital loop (the state is its plant's).
    live: Option<LiveLoop>,
}

enum Controller<'a> {
    Neural(&'a mut Evaluator),
    Baseline(&'a System, &'a Design),
}

impl Controller<'_> {
    fn control(&mut self, x: &[f64]) -> DVector<f64> {
        match self {
            Controller::Neural(e) => e.control(x),
            Controller::Baseline(system, design) => baseline_control(system, design, x),
        }
    }
    fn energy(&mut self, x: &[f64]) -> f64 {
        match self {
            Controller::Neural(e) => e.h_d_values(x).first().copied().unwrap_or(f64::NAN),
            Controller::Baseline(system, design) => baseline_energy(system, design, x),
        }
    }
}

impl Run {
    /// A run at `x0`; on a real plant of `inputs` inputs (`Some`), through
    /// a digital loop.
    fn start(x0: &[f64], inputs: Option<usize>) -> Self {
        Self {
            x: x0.to_vec(),
            samples: vec![],
            failed: false,
            live: inputs.map(|m| LiveLoop::new(x0, m)),
        }
    }

    fn record(&mut self, t_s: f64, torque_limit: Option<f64>, controller: &mut Controller<'_>) {
        // On a real plant, the input held over the period.
        let u = match &self.live {
            Some(live) => DVector::from_column_slice(live.input()),
            None => saturate(controller.control(&self.x), torque_limit),
        };
        let h_d = controller.energy(&self.x);
        self.samples.push(Sample {
            t_s,
            x: self.x.clone(),
            u: u.as_slice().to_vec(),
            h_d,
        });
        if self.samples.len() > MAX_SAMPLES {
            self.samples.drain(..MAX_SAMPLES / 4);
        }
    }

    fn step(
        &mut self,
        system: &System,
        torque_limit: Option<f64>,
        real: Option<&RealLoop>,
        controller: &mut Controller<'_>,
    ) {
        if self.failed {
            return;
        }
        if let (Some(live), Some(real)) = (self.live.as_mut(), real) {
            live.advance(DT_S, system.plant(), real.plant.plant(), &real.setup, |x| {
                controller.control(x)
            });
            self.failed = live.blew_up();
            self.x = live.state().to_vec();
            return;
        }
        let x = DVector::from_column_slice(&self.x);
        let mut input = |x: &[f64]| saturate(controller.control(x), torque_limit);
        let u = input(x.as_slice());
        let next = rk4_step(system, &x, &u, DT_S, &mut input);
        if is_blown_up(next.as_slice()) {
            self.failed = true;
            return;
        }
        self.x = next.as_slice().to_vec();
    }
}

/// Both runs, the model driving the neural one, and the clock.
#[derive(Default)]
pub struct Animation {
    /// Where the animation was drawn last frame (points; "Record" crops
    /// to it).
    pub stage: Option<egui::Rect>,
    pub neural: Run,
    pub baseline: Run,
    pub t_s: f64,
    /// While the user drags a pendulum the clock stands still.
    pub held: bool,
    /// When the user let go or asked for a restart: a nudge for the views.
    pub restarts: u64,
    /// Symmetric limit on each torque, N·m (none: unlimited), as in
    /// `nidapbc simulate --torque-limit`.
    pub torque_limit: Option<f64>,
    /// The training step of the live check whose model the neural run
    /// is (`None`: no check yet; the neural pendulum waits).
    pub checked_at_step: Option<u64>,
    /// Whether that check passed.
    pub checked_passed: bool,
    /// The live check is off: the latest model runs, unchecked.
    pub unchecked: bool,
    /// Where both runs started, `(q, p)`.
    pub x0: Vec<f64>,
    /// The real plant asked for (`None`: the model's own plant).
    pub real_plant: Option<RealPlantSettings>,
    /// Its loop for the model's system, or why it could not be made.
    real: Option<Result<RealLoop, String>>,
    evaluator: Option<Evaluator>,
    refreshed: Option<Instant>,
    sample_accumulator: usize,
    step_accumulator_s: f64,
}

impl Animation {
    /// A new run or design: the baseline starts from `x0` with `model`'s
    /// plant and design; the neural pendulum waits for a check.
    pub fn wait_for_check(&mut self, model: &TrainedModel, x0: &[f64]) {
        self.set_model(model);
        self.checked_at_step = None;
        self.checked_passed = false;
        self.restart_from(x0);
    }

    /// The model the live check of step `at_step` judged: both restart
    /// from `x0` with it.
    pub fn show_checked(&mut self, model: &TrainedModel, at_step: u64, passed: bool, x0: &[f64]) {
        self.set_model(model);
        self.checked_at_step = Some(at_step);
        self.checked_passed = passed;
        self.unchecked = false;
        self.restart_from(x0);
    }

    /// Whether the neural run moves (a checked model, or unchecked mode).
    pub fn neural_runs(&self) -> bool {
        self.checked_at_step.is_some() || self.unchecked
    }

    /// Runs both on a real plant (`Some`) or on the model's plant, from
    /// the start again.
    pub fn set_real_plant(&mut self, settings: Option<RealPlantSettings>) {
        if settings != self.real_plant {
            self.real_plant = settings;
            self.real = None;
            let x0 = self.x0.clone();
            self.restart_from(&x0);
        }
    }

    /// The real plant's loop the runs are on (`None`: the model's plant),
    /// or why it could not be made.
    pub fn real_loop(&self) -> Option<&Result<RealLoop, String>> {
        self.real.as_ref()
    }

    /// Makes the real loop for the model's system if it is missing or of
    /// another system or torque limit; whether the runs must restart.
    fn refresh_real_loop(&mut self) -> bool {
        let Some(settings) = &self.real_plant else {
            return std::mem::take(&mut self.real).is_some();
        };
        let Some(model) = self.evaluator.as_ref().map(|e| &e.model) else {
            return false;
        };
        let current = self.real.as_ref().is_some_and(|real| match real {
            Ok(real) => {
                real.nominal == model.system && real.setup.torque_limit == self.torque_limit
            }
            Err(_) => true,
        });
        if current {
            return false;
        }
        self.real = Some(RealLoop::new(
            &model.system,
            &model.design.q_star,
            settings,
            self.torque_limit,
        ));
        true
    }

    /// The inputs of the model's plant when the runs are on a real one.
    fn real_inputs(&self) -> Option<usize> {
        match &self.real {
            Some(Ok(real)) => Some(real.nominal.plant().input_count()),
            _ => None,
        }
    }

    /// Both runs from `x0`, same model.
    pub fn restart_from(&mut self, x0: &[f64]) {
        self.refresh_real_loop();
        let inputs = self.real_inputs();
        self.x0 = x0.to_vec();
        self.neural = Run::start(x0, inputs);
        self.baseline = Run::start(x0, inputs);
        self.t_s = 0.0;
        self.sample_accumulator = 0;
        self.step_accumulator_s = 0.0;
        self.restarts += 1;
        self.record();
    }

    /// Moves both pendulums to `x` (while dragging) without running.
    pub fn hold_at(&mut self, x: &[f64]) {
        self.held = true;
        let inputs = self.real_inputs();
        self.neural = Run::start(x, inputs);
        self.baseline = Run::start(x, inputs);
        self.t_s = 0.0;
    }

    /// Adds momentum `dp` to both runs (a push), N·m·s.
    pub fn push(&mut self, dp: &[f64]) {
        let n = dp.len();
        for run in [&mut self.neural, &mut self.baseline] {
            if run.x.len() == 2 * n {
                for (p, d) in run.x[n..].iter_mut().zip(dp) {
                    *p += d;
                }
                if let Some(live) = run.live.as_mut() {
                    live.push(dp);
                }
            }
        }
    }

    /// The controller's model, the runs going on (unchecked mode's
    /// refresh; a new check restarts them instead).
    pub fn set_model(&mut self, model: &TrainedModel) {
        self.evaluator = Some(model.evaluator());
        self.refreshed = Some(Instant::now());
    }

    /// Share of the recorded samples of each run (neural, baseline) where
    /// some torque sits on the limit; zero without a limit.
    pub fn saturated_share(&self) -> (f64, f64) {
        let Some(limit) = self.torque_limit else {
            return (0.0, 0.0);
        };
        let share = |run: &Run| {
            let on_limit = run
                .samples
                .iter()
                .filter(|s| s.u.iter().any(|u| u.abs() >= limit.abs() * (1.0 - 1e-12)))
                .count();
            on_limit as f64 / run.samples.len().max(1) as f64
        };
        (share(&self.neural), share(&self.baseline))
    }

    /// In unchecked mode, whether the weights are due for a refresh.
    pub fn wants_model(&self) -> bool {
        self.unchecked
            && self
                .refreshed
                .is_none_or(|t| t.elapsed().as_secs_f64() >= MODEL_REFRESH_S)
    }

    pub fn model(&self) -> Option<&TrainedModel> {
        self.evaluator.as_ref().map(|e| &e.model)
    }

    fn record(&mut self) {
        if let Some(mut evaluator) = self.evaluator.take() {
            self.record_with(&mut evaluator);
            self.evaluator = Some(evaluator);
        }
    }

    fn record_with(&mut self, evaluator: &mut Evaluator) {
        // A state of another system (the settings changed, the engine's
        // new model is not in yet) is not evaluated: its model comes soon.
        if self.neural.x.len() != 2 * evaluator.model.dof() {
            return;
        }
        let system = evaluator.model.system.clone();
        let design = evaluator.model.design.clone();
        if !self.neural.failed && self.neural_runs() {
            self.neural.record(
                self.t_s,
                self.torque_limit,
                &mut Controller::Neural(evaluator),
            );
        }
        if !self.baseline.failed {
            self.baseline.record(
                self.t_s,
                self.torque_limit,
                &mut Controller::Baseline(&system, &design),
            );
        }
    }

    /// Advances by a frame's wall time times `rate`; restarts from
    /// `x0` after `loop_after_s` (0: never).
    pub fn advance(&mut self, frame_dt_s: f64, rate: f64, loop_after_s: f64, x0: &[f64]) {
        if self.held {
            return;
        }
        // A new system or torque limit makes a new real plant.
        if self.refresh_real_loop() {
            let x0 = self.x0.clone();
            self.restart_from(&x0);
        }
        let Some(mut evaluator) = self.evaluator.take() else {
            return;
        };
        if self.neural.x.len() != 2 * evaluator.model.dof() {
            self.evaluator = Some(evaluator);
            return;
        }
        self.step_accumulator_s += frame_dt_s.clamp(0.0, 0.1) * rate.clamp(0.0, 10.0);
        let steps = ((self.step_accumulator_s / DT_S) as usize).min(MAX_STEPS_PER_FRAME);
        self.step_accumulator_s -= steps as f64 * DT_S;
        self.step_accumulator_s = self.step_accumulator_s.min(DT_S * 2.0);
        let system = evaluator.model.system.clone();
        let design = evaluator.model.design.clone();
        let limit = self.torque_limit;
        let neural_runs = self.neural_runs();
        // Lent for the frame (as the evaluator is), not cloned.
        let real = self.real.take();
        let real_loop = match &real {
            Some(Ok(real)) => Some(real),
            _ => None,
        };
        for _ in 0..steps {
            if neural_runs {
                self.neural.step(
                    &system,
                    limit,
                    real_loop,
                    &mut Controller::Neural(&mut evaluator),
                );
            }
            self.baseline.step(
                &system,
                limit,
                real_loop,
                &mut Controller::Baseline(&system, &design),
            );
            self.t_s += DT_S;
            self.sample_accumulator += 1;
            if self.sample_accumulator >= 3 {
                self.sample_accumulator = 0;
                self.record_with(&mut evaluator);
            }
            if loop_after_s > 0.0 && self.t_s >= loop_after_s {
                self.real = real;
                self.evaluator = Some(evaluator);
                self.restart_from(x0);
                return;
            }
        }
        self.real = real;
        self.evaluator = Some(evaluator);
    }
}
