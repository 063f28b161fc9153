//! The live closed loop of an underactuated plant: the real plant under
//! the neural controller and under the analytic IDA-PBC baseline, from the
//! same state, stepped in real time with the core's RK4 at the check's
//! step and restarted together. The neural controller is the model the
//! solved check judged: until a check has, the neural plant waits where it
//! starts. No drawing here (that is `animation`).

use nalgebra::DVector;

use nidapbc_core::closed_loop::Controller;
use nidapbc_core::sim::{is_blown_up, rk4_step};
use nidapbc_core::under::model::{controller_label, UnderEvaluator, UnderModel};

/// Integration step, s: the solved check's.
pub const DT_S: f64 = 0.01;
/// Most RK4 steps per frame: a slow frame does not stall the next.
const MAX_STEPS_PER_FRAME: usize = 12;
/// Most samples kept per run (older ones are dropped).
const MAX_SAMPLES: usize = 3000;
/// Record a sample every this many steps.
const RECORD_EVERY: usize = 3;

/// One sample of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UnderSample {
    pub t_s: f64,
    pub x: [f64; 4],
    pub u: f64,
    pub h_d: f64,
}

/// One controlled plant.
#[derive(Clone, Debug, Default)]
pub struct UnderRun {
    /// `(q1, q2, p1, p2)`.
    pub x: Vec<f64>,
    /// The input at `x`, N·m (or N for the beam's torque).
    pub u: f64,
    pub samples: Vec<UnderSample>,
}

impl UnderRun {
    fn start(x0: &[f64]) -> Self {
        Self {
            x: x0.to_vec(),
            u: 0.0,
            samples: Vec::new(),
        }
    }
}

/// Both runs and the clock.
#[derive(Default)]
pub struct UnderClosedLoop {
    pub neural: UnderRun,
    pub analytic: UnderRun,
    pub t_s: f64,
    /// Where both start (set by dragging).
    pub x0: Vec<f64>,
    /// While the user drags, the clock stands still.
    pub held: bool,
    /// Why the runs were last reset by themselves (a blow-up), if they were.
    pub message: Option<String>,
    /// Both restart from `x0` after this long, s (0: never).
    pub loop_after_s: f64,
    /// The neural run is the model the check judged (else it waits).
    pub checked: bool,
    model: Option<UnderModel>,
    evaluator: UnderEvaluator,
    step_accumulator_s: f64,
    steps_since_record: usize,
}

impl UnderClosedLoop {
    pub fn new(x0: Vec<f64>, loop_after_s: f64) -> Self {
        let mut closed_loop = Self {
            x0,
            loop_after_s,
            ..Self::default()
        };
        closed_loop.restart();
        closed_loop
    }

    /// The plant and design of a new run (the analytic controller follows
    /// them): the first model of a run starts the analytic plant; the
    /// neural one waits for the check.
    pub fn set_baseline_model(&mut self, model: &UnderModel) {
        if self.model.is_none() {
            self.evaluator = model.evaluator();
            self.model = Some(model.clone());
            self.restart();
        }
    }

    /// The model the check judged: both restart from `x0` with it.
    pub fn show_checked(&mut self, model: &UnderModel) {
        self.evaluator = model.evaluator();
        self.model = Some(model.clone());
        self.checked = true;
        self.message = None;
        self.restart();
    }

    /// A new run: no model yet (its first one starts the analytic plant).
    pub fn forget_models(&mut self) {
        self.model = None;
        self.checked = false;
        self.restart();
    }

    /// Both runs from `x0`.
    pub fn restart(&mut self) {
        self.neural = UnderRun::start(&self.x0);
        self.analytic = UnderRun::start(&self.x0);
        self.t_s = 0.0;
        self.step_accumulator_s = 0.0;
        self.steps_since_record = 0;
        self.record();
    }

    /// Holds both at `x` (while dragging).
    pub fn hold_at(&mut self, x: Vec<f64>) {
        self.held = true;
        self.message = None;
        self.x0 = x;
        self.restart();
    }

    /// Lets go: both start from where they were held.
    pub fn release(&mut self) {
        self.held = false;
        self.restart();
    }

    /// `(u, H_d)` of `controller` at `x` (NaN without a model).
    fn control(&mut self, controller: Controller, x: &[f64]) -> (f64, f64) {
        match &self.model {
            Some(model) => model
                .controls(&mut self.evaluator, controller, x)
                .first()
                .copied()
                .unwrap_or((f64::NAN, f64::NAN)),
            None => (f64::NAN, f64::NAN),
        }
    }

    fn record(&mut self) {
        let t_s = self.t_s;
        for controller in [Controller::Neural, Controller::Baseline] {
            if controller == Controller::Neural && !self.checked {
                continue;
            }
            let x = self.run(controller).x.clone();
            if x.len() != 4 {
                continue;
            }
            let (u, h_d) = self.control(controller, &x);
            let run = self.run_mut(controller);
            run.u = u;
            run.samples.push(UnderSample {
                t_s,
                x: [x[0], x[1], x[2], x[3]],
                u,
                h_d,
            });
            if run.samples.len() > MAX_SAMPLES {
                run.samples.drain(..MAX_SAMPLES / 4);
            }
        }
    }

    pub fn run(&self, controller: Controller) -> &UnderRun {
        match controller {
            Controller::Neural => &self.neural,
            Controller::Baseline => &self.analytic,
        }
    }

    fn run_mut(&mut self, controller: Controller) -> &mut UnderRun {
        match controller {
            Controller::Neural => &mut self.neural,
            Controller::Baseline => &mut self.analytic,
        }
    }

    /// One RK4 step of one run; false if it blew up.
    fn step(&mut self, controller: Controller) -> bool {
        if controller == Controller::Neural && !self.checked {
            return true;
        }
        let Some(model) = self.model.take() else {
            return true;
        };
        let x = DVector::from_column_slice(&self.run(controller).x);
        let mut input = |state: &[f64]| {
            let u = model
                .controls(&mut self.evaluator, controller, state)
                .first()
                .map_or(f64::NAN, |(u, _)| *u);
            DVector::from_element(1, u)
        };
        let u = input(x.as_slice());
        let next = rk4_step(model.plant.plant(), &x, &u, DT_S, &mut input);
        self.model = Some(model);
        if is_blown_up(next.as_slice()) {
            return false;
        }
        self.run_mut(controller).x = next.as_slice().to_vec();
        true
    }

    /// Advances by a frame's wall time (real time, at most
    /// `MAX_STEPS_PER_FRAME` steps); a run that blows up resets both
    /// with a message.
    pub fn advance(&mut self, frame_dt_s: f64) {
        if self.held || self.model.is_none() || self.neural.x.len() != 4 {
            return;
        }
        self.step_accumulator_s += frame_dt_s.clamp(0.0, 0.1);
        let steps = ((self.step_accumulator_s / DT_S) as usize).min(MAX_STEPS_PER_FRAME);
        self.step_accumulator_s = (self.step_accumulator_s - steps as f64 * DT_S).min(2.0 * DT_S);
        for _ in 0..steps {
            for controller in [Controller::Neural, Controller::Baseline] {
                if !self.step(controller) {
                    let label = self
                        .model
                        .as_ref()
                        .map_or("", |m| controller_label(&m.plant, &m.design, controller));
                    self.message = Some(format!(
                        "the {label} closed loop blew up at t = {:.1} s: both restarted from the start",
                        self.t_s
                    ));
                    self.restart();
                    return;
                }
            }
            self.t_s += DT_S;
            self.steps_since_record += 1;
            if self.steps_since_record >= RECORD_EVERY {
                self.steps_since_record = 0;
                self.record();
            }
            if self.loop_after_s > 0.0 && self.t_s >= self.loop_after_s {
                self.restart();
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::UnderClosedLoop;
    use nidapbc_core::under::design::UnderDesign;
    use nidapbc_core::under::plant::UnderPlant;
    use nidapbc_core::under::train::{UnderTrainConfig, UnderTrainer};

    fn closed_loop(plant: UnderPlant, x0: Vec<f64>) -> UnderClosedLoop {
        let design = UnderDesign::default_for(&plant);
        let config = UnderTrainConfig::default_for(&design);
        let trainer =
            UnderTrainer::new(plant, design, config).expect("the default design is valid");
        let mut closed_loop = UnderClosedLoop::new(x0, 0.0);
        closed_loop.show_checked(&trainer.model());
        closed_loop
    }

    /// The analytic wheel controller brings a small swing back, in real time.
    #[test]
    fn the_runs_advance_in_real_time() {
        let mut closed_loop = closed_loop(UnderPlant::inertia_wheel(), vec![0.3, 0.0, 0.0, 0.0]);
        for _ in 0..100 {
            closed_loop.advance(1.0 / 60.0);
        }
        assert!(
            (closed_loop.t_s - 100.0 / 60.0).abs() < 0.03,
            "t = {}",
            closed_loop.t_s
        );
        assert!(closed_loop.message.is_none());
        assert!(closed_loop.analytic.samples.len() > 10);
        assert!(
            closed_loop.analytic.x[0].abs() < 0.3,
            "the analytic run moves toward q*"
        );
    }

    /// A state past the blow-up bound resets both runs with a message.
    #[test]
    fn a_blow_up_resets_with_a_message() {
        let mut closed_loop = closed_loop(UnderPlant::ball_beam(), vec![0.0, 0.0, 0.0, 0.0]);
        closed_loop.hold_at(vec![0.0, 0.0, 2e6, 0.0]);
        closed_loop.release();
        closed_loop.advance(0.05);
        let message = closed_loop.message.clone().expect("a message");
        assert!(message.contains("blew up"), "{message}");
        assert_eq!(closed_loop.t_s, 0.0, "restarted");
    }

    /// Holding stops the clock at the held state; letting go starts both there.
    #[test]
    fn dragging_holds_then_releases_both() {
        let mut closed_loop = closed_loop(UnderPlant::inertia_wheel(), vec![0.3, 0.0, 0.0, 0.0]);
        closed_loop.hold_at(vec![-1.0, 2.0, 0.0, 0.0]);
        closed_loop.advance(0.05);
        assert_eq!(closed_loop.t_s, 0.0, "held");
        assert_eq!(closed_loop.neural.x, vec![-1.0, 2.0, 0.0, 0.0]);
        closed_loop.release();
        closed_loop.advance(0.05);
        assert!(closed_loop.t_s > 0.0);
        assert_eq!(closed_loop.neural.samples[0].x, [-1.0, 2.0, 0.0, 0.0]);
        assert_eq!(closed_loop.analytic.samples[0].x, [-1.0, 2.0, 0.0, 0.0]);
    }
}
