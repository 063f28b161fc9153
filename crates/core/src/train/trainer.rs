//! Training: Adam until a convergence tolerance, then L-BFGS (the paper's
//! schedule), steppable one iteration at a time or within a time budget so
//! that a browser frame can train a little and draw. Bit-for-bit
//! deterministic for a seed; a non-finite loss or gradient reverts to the
//! last finite weights and halves the learning rate.

use std::cell::RefCell;
use std::rc::Rc;

use argmin::core::Problem;
use serde::{Deserialize, Serialize};
use web_time::{Duration, Instant};

use crate::design::{Design, DesignError, DesignWarning};
use crate::model::{TrainedModel, TrainingRecord};
use crate::nn::networks::{NetworkConfig, Networks};
use crate::plant::System;
use crate::train::collocation::{sample_domain_with, Sampling};
use crate::train::loss::{Loss, LossTerms};
use crate::train::optim::{Adam, AdamConfig, Lbfgs, LossProblem};

/// When to leave Adam and when to stop.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Schedule {
    /// Adam steps before the switch is considered.
    pub min_adam_steps: u64,
    /// Adam steps at most; then L-BFGS regardless.
    pub max_adam_steps: u64,
    /// Switch when the best loss improved by less than this fraction over
    /// the last `window` Adam steps.
    pub switch_tolerance: f64,
    pub window: u64,
    /// L-BFGS iterations at most.
    pub max_lbfgs_iterations: u64,
    pub lbfgs_memory: usize,
    /// Draw fresh collocation points every this many Adam steps (0: never).
    pub resample_every: u64,
    /// Draw fresh points every this many L-BFGS iterations and restart
    /// L-BFGS on them (0: never): a fixed set lets L-BFGS overfit it (the
    /// training residual falls while the grid's stalls).
    #[serde(default)]
    pub lbfgs_resample_every: u64,
    /// Multiply the learning rate by this every `decay_every` Adam steps.
    pub lr_decay: f64,
    pub decay_every: u64,
}

impl Schedule {
    /// The paper's: Adam at a fixed rate until it stalls, then L-BFGS.
    pub fn paper() -> Self {
        Self {
            min_adam_steps: 1000,
            max_adam_steps: 20_000,
            switch_tolerance: 1e-3,
            window: 1000,
            max_lbfgs_iterations: 5000,
            lbfgs_memory: 10,
            resample_every: 0,
            lbfgs_resample_every: 0,
            lr_decay: 1.0,
            decay_every: 1000,
        }
    }
}

/// Everything about a training run except the design.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    pub points: usize,
    /// Where collocation points are drawn (see [`Sampling`]).
    #[serde(default)]
    pub sampling: Sampling,
    pub seed: u64,
    pub net: NetworkConfig,
    pub adam: AdamConfig,
    pub schedule: Schedule,
}

impl TrainConfig {
    /// Defaults that pass SPEC §7 (see README) for a system.
    pub fn default_for(system: &System) -> Self {
        let n = system.dof();
        Self {
            points: if n == 1 { 512 } else { 1024 },
            // Double pendulum, measured (seed 0, J1 = diag(-0.5), 14,000
            // steps): 3×20 on Ω 1.43 %; +10 % margin 1.06 %; 3×32 0.97 %;
            // + half the points denser near the faces 0.83 % (SPEC bar 1 %).
            // 12,000 L-BFGS iterations left one seed of four at 1.06 %;
            // the loss is still falling there, and 18,000 brought it to 0.85 %.
            sampling: if n == 1 {
                Sampling::default()
            } else {
                Sampling {
                    margin: 0.1,
                    edge_fraction: 0.5,
                }
            },
            seed: 0,
            net: if n == 1 {
                NetworkConfig::default()
            } else {
                NetworkConfig {
                    hidden: vec![32, 32, 32],
                    ..NetworkConfig::default()
                }
            },
            adam: AdamConfig {
                learning_rate: 1e-2,
                ..AdamConfig::default()
            },
            schedule: Schedule {
                min_adam_steps: 500,
                max_adam_steps: if n == 1 { 3000 } else { 2000 },
                switch_tolerance: 1e-2,
                window: 250,
                max_lbfgs_iterations: if n == 1 { 2000 } else { 18_000 },
                lbfgs_memory: 20,
                resample_every: 0,
                lbfgs_resample_every: 0,
                lr_decay: 0.7,
                decay_every: 500,
            },
        }
    }
}

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Phase {
    Adam,
    Lbfgs,
    /// Training has ended (converged or the step limit reached).
    Done,
}

/// One point of the loss history.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HistoryPoint {
    pub step: u64,
    pub elapsed_s: f64,
    pub terms: LossTerms,
}

/// Something the user should be told about (a reverted step, the switch).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainEvent {
    pub step: u64,
    pub message: String,
}

pub struct Trainer {
    pub system: System,
    pub design: Design,
    pub config: TrainConfig,
    pub warnings: Vec<DesignWarning>,
    nets: Networks,
    loss: Rc<RefCell<Loss>>,
    problem: Problem<LossProblem>,
    theta: Vec<f64>,
    grad: Vec<f64>,
    last_finite: Vec<f64>,
    adam: Adam,
    /// Adam moments of the R2 weights while L-BFGS runs on H_a.
    adam_r2: Adam,
    failed_restarts: u32,
    learning_rate: f64,
    lbfgs: Option<Lbfgs>,
    pub phase: Phase,
    pub adam_steps: u64,
    pub lbfgs_iterations: u64,
    lbfgs_base: u64,
    pub history: Vec<HistoryPoint>,
    pub events: Vec<TrainEvent>,
    pub last_terms: LossTerms,
    best_in_window: (u64, f64),
    window_start_loss: f64,
    elapsed: Duration,
    resample_count: u64,
}

impl Trainer {
    /// Validates the design and initialises the networks from the seed.
    pub fn new(system: System, design: Design, config: TrainConfig) -> Result<Self, DesignError> {
        design.validate(&system)?;
        let nets = Networks::new(system.dof(), &config.net, &design);
        let mut theta = nets.init(config.seed);
        // Start R2 near critical damping of F_d (r = 2a for J1 = (a-1)I),
        // where the transient residual wants it: from Glorot's R2 ~ 0 the
        // band it may end in reaches up to heavily overdamped (slow) loops.
        let n = system.dof();
        let critical = 2.0 * design.transient_bound();
        let outputs = n * (n + 1) / 2;
        let bias_start = theta.len() - outputs;
        let mut idx = 0;
        for i in 0..n {
            for j in 0..=i {
                theta[bias_start + idx] = if i == j { critical.sqrt() } else { 0.0 };
                idx += 1;
            }
        }
        Self::with_weights(system, design, config, nets, theta)
    }

    /// Starts from given networks and weights (warm start, imported file).
    pub fn with_weights(
        system: System,
        design: Design,
        config: TrainConfig,
        nets: Networks,
        theta: Vec<f64>,
    ) -> Result<Self, DesignError> {
        design.validate(&system)?;
        let warnings = design.warnings(&system);
        let x = sample_domain_with(&design, config.points, config.seed, &config.sampling);
        let loss = Rc::new(RefCell::new(Loss::new(
            system.clone(),
            design.clone(),
            nets.clone(),
            x,
        )));
        let problem = Problem::new(LossProblem {
            loss: loss.clone(),
            theta_r2: vec![],
        });
        let len = theta.len();
        let mut trainer = Self {
            warnings,
            loss,
            problem,
            grad: vec![0.0; len],
            last_finite: theta.clone(),
            adam: Adam::new(len),
            adam_r2: Adam::default(),
            failed_restarts: 0,
            learning_rate: config.adam.learning_rate,
            lbfgs: None,
            phase: Phase::Adam,
            adam_steps: 0,
            lbfgs_iterations: 0,
            lbfgs_base: 0,
            history: vec![],
            events: vec![],
            last_terms: LossTerms::default(),
            best_in_window: (0, f64::INFINITY),
            window_start_loss: f64::INFINITY,
            elapsed: Duration::ZERO,
            resample_count: 0,
            theta,
            nets,
            system,
            design,
            config,
        };
        trainer.last_terms = trainer.evaluate_current();
        Ok(trainer)
    }

    fn loss(&self) -> std::cell::RefMut<'_, Loss> {
        self.loss.borrow_mut()
    }

    /// A fresh argmin problem over the shared loss (argmin loses its own
    /// when a line search fails).
    fn fresh_problem(&self) -> Problem<LossProblem> {
        let (_, theta_r2) = self.nets.split(&self.theta);
        Problem::new(LossProblem {
            loss: self.loss.clone(),
            theta_r2: theta_r2.to_vec(),
        })
    }

    fn evaluate_current(&mut self) -> LossTerms {
        let theta = self.theta.clone();
        self.loss().evaluate(&theta, None)
    }

    pub fn steps(&self) -> u64 {
        self.adam_steps + self.lbfgs_iterations
    }
    pub fn elapsed_s(&self) -> f64 {
        self.elapsed.as_secs_f64()
    }
    pub fn theta(&self) -> &[f64] {
        &self.theta
    }
    pub fn networks(&self) -> &Networks {
        &self.nets
    }
    pub fn learning_rate(&self) -> f64 {
        self.learning_rate
    }
    pub fn is_done(&self) -> bool {
        self.phase == Phase::Done
    }

    /// The current weights as a model (cheap: copies ~2k numbers).
    pub fn model(&self) -> TrainedModel {
        TrainedModel {
            system: self.system.clone(),
            design: self.design.clone(),
            nets: self.nets.clone(),
            theta: self.theta.clone(),
            record: TrainingRecord {
                seed: self.config.seed,
                adam_steps: self.adam_steps,
                lbfgs_iterations: self.lbfgs_iterations,
                loss: self.last_terms,
            },
        }
    }

    /// Changes the design and keeps training from the current weights.
    pub fn set_design(&mut self, design: Design) -> Result<(), DesignError> {
        design.validate(&self.system)?;
        self.warnings = design.warnings(&self.system);
        self.design = design.clone();
        let x = sample_domain_with(
            &design,
            self.config.points,
            self.config.seed,
            &self.config.sampling,
        );
        self.loss = Rc::new(RefCell::new(Loss::new(
            self.system.clone(),
            design,
            self.nets.clone(),
            x,
        )));
        self.problem = self.fresh_problem();
        self.restart_optimiser();
        self.last_terms = self.evaluate_current();
        Ok(())
    }

    /// Back to Adam from the current weights (fresh moments).
    pub fn restart_optimiser(&mut self) {
        self.adam = Adam::new(self.theta.len());
        self.learning_rate = self.config.adam.learning_rate;
        self.lbfgs = None;
        self.phase = Phase::Adam;
        self.best_in_window = (self.adam_steps, f64::INFINITY);
        self.window_start_loss = f64::INFINITY;
    }

    /// Switch to L-BFGS now ("polish").
    pub fn polish(&mut self) {
        if self.phase != Phase::Lbfgs {
            self.start_lbfgs("polish requested");
        }
    }

    fn start_lbfgs(&mut self, why: &str) {
        self.problem = self.fresh_problem();
        let theta_h = self.nets.split(&self.theta).0.to_vec();
        if self.phase != Phase::Lbfgs {
            self.adam_r2 = Adam::new(self.nets.r2.param_count());
        }
        match Lbfgs::start(
            &mut self.problem,
            theta_h,
            self.config.schedule.lbfgs_memory,
        ) {
            Ok(run) => {
                self.lbfgs_base = self.lbfgs_iterations;
                self.lbfgs = Some(run);
                self.phase = Phase::Lbfgs;
                self.event(format!("L-BFGS on the H_a weights, Adam on R2 ({why})"));
            }
            Err(e) => {
                self.event(e);
                self.phase = Phase::Done;
            }
        }
    }

    fn event(&mut self, message: String) {
        self.events.push(TrainEvent {
            step: self.steps(),
            message,
        });
    }

    /// One Adam step or one L-BFGS iteration. Returns `false` when done.
    pub fn step(&mut self) -> bool {
        let start = Instant::now();
        let more = match self.phase {
            Phase::Adam => {
                self.adam_step();
                true
            }
            Phase::Lbfgs => self.lbfgs_step(),
            Phase::Done => false,
        };
        self.elapsed += start.elapsed();
        more
    }

    /// Up to `count` steps.
    pub fn run_steps(&mut self, count: u64) {
        for _ in 0..count {
            if !self.step() {
                break;
            }
        }
    }

    /// Steps until `budget` has passed (at least one step).
    pub fn run_for(&mut self, budget: Duration) -> u64 {
        let start = Instant::now();
        let mut done = 0;
        loop {
            if !self.step() {
                break;
            }
            done += 1;
            if start.elapsed() >= budget {
                break;
            }
        }
        done
    }

    fn record(&mut self, terms: LossTerms) {
        self.last_terms = terms;
        self.history.push(HistoryPoint {
            step: self.steps(),
            elapsed_s: self.elapsed.as_secs_f64(),
            terms,
        });
    }

    fn adam_step(&mut self) {
        let schedule = self.config.schedule.clone();
        if schedule.resample_every > 0
            && self.adam_steps > 0
            && self.adam_steps.is_multiple_of(schedule.resample_every)
        {
            self.resample();
        }
        let theta = self.theta.clone();
        let mut grad = std::mem::take(&mut self.grad);
        let terms = self.loss().evaluate(&theta, Some(&mut grad));
        if !terms.is_finite() || grad.iter().any(|g| !g.is_finite()) {
            self.theta.clone_from(&self.last_finite);
            self.learning_rate *= 0.5;
            self.adam = Adam::new(self.theta.len());
            let message = format!(
                "non-finite loss or gradient: reverted to the last finite weights, learning rate halved to {:.2e}",
                self.learning_rate
            );
            self.event(message);
            self.grad = grad;
            self.adam_steps += 1;
            return;
        }
        self.last_finite.clone_from(&self.theta);
        self.adam.update(
            &self.config.adam,
            self.learning_rate,
            &mut self.theta,
            &grad,
        );
        self.grad = grad;
        self.adam_steps += 1;
        self.record(terms);

        if schedule.decay_every > 0 && self.adam_steps.is_multiple_of(schedule.decay_every) {
            self.learning_rate *= schedule.lr_decay;
        }
        // Convergence test for the switch: relative improvement of the best
        // loss over a window of steps.
        if terms.total < self.best_in_window.1 {
            self.best_in_window = (self.adam_steps, terms.total);
        }
        if schedule.window > 0 && self.adam_steps.is_multiple_of(schedule.window) {
            let improvement = (self.window_start_loss - self.best_in_window.1)
                / self.window_start_loss.abs().max(1e-300);
            let stalled = self.window_start_loss.is_finite()
                && improvement < schedule.switch_tolerance
                && self.adam_steps >= schedule.min_adam_steps;
            self.window_start_loss = self.best_in_window.1;
            if stalled {
                self.start_lbfgs(&format!(
                    "Adam improved by {:.2e} over {} steps",
                    improvement.max(0.0),
                    schedule.window
                ));
                return;
            }
        }
        if self.adam_steps >= schedule.max_adam_steps {
            self.start_lbfgs("Adam step limit");
        }
    }

    /// Fresh collocation points from the next seed of this run's stream.
    fn resample(&mut self) {
        self.resample_count += 1;
        let seed = self
            .config
            .seed
            .wrapping_add(self.resample_count.wrapping_mul(7919));
        let x = sample_domain_with(
            &self.design,
            self.config.points,
            seed,
            &self.config.sampling,
        );
        self.loss().set_points(x);
    }

    fn lbfgs_step(&mut self) -> bool {
        let Some(mut run) = self.lbfgs.take() else {
            self.phase = Phase::Done;
            return false;
        };
        if self.problem.problem.is_none() {
            self.problem = self.fresh_problem();
        }
        let n_h = self.nets.h_a.param_count();
        let before = self.loss_of_energy_part();
        let more = run.step(&mut self.problem);
        if let Some((param, cost)) = run.current() {
            if cost.is_finite() && param.iter().all(|v| v.is_finite()) {
                self.theta[..n_h].copy_from_slice(param);
            }
        }
        self.lbfgs_iterations = self.lbfgs_base + run.iterations;

        // Adam on R2 with the gradient at the new point (the evaluation is
        // needed for the history anyway).
        let theta = self.theta.clone();
        let mut grad = std::mem::take(&mut self.grad);
        let terms = self.loss().evaluate(&theta, Some(&mut grad));
        if terms.is_finite() && grad.iter().all(|g| g.is_finite()) {
            self.last_finite.clone_from(&self.theta);
            let lr = self.learning_rate;
            self.adam_r2
                .update(&self.config.adam, lr, &mut self.theta[n_h..], &grad[n_h..]);
            if let Some(op) = self.problem.problem.as_mut() {
                op.theta_r2.copy_from_slice(&self.theta[n_h..]);
            }
        } else {
            self.theta.clone_from(&self.last_finite);
        }
        self.grad = grad;
        self.record(terms);
        // R2 sits in a narrow band near critical damping where its residual
        // has unbounded slope: keep shrinking Adam's step so it settles.
        let schedule = &self.config.schedule;
        if more
            && schedule.decay_every > 0
            && self.lbfgs_iterations.is_multiple_of(schedule.decay_every)
        {
            self.learning_rate *= schedule.lr_decay;
        }

        let limit = self.lbfgs_iterations >= self.config.schedule.max_lbfgs_iterations;
        if limit {
            self.event("training finished: L-BFGS iteration limit".into());
            self.phase = Phase::Done;
            return false;
        }
        let every = self.config.schedule.lbfgs_resample_every;
        if every > 0
            && self.lbfgs_iterations > self.lbfgs_base
            && self.lbfgs_iterations.is_multiple_of(every)
        {
            self.resample();
            self.failed_restarts = 0;
            self.start_lbfgs("fresh collocation points");
            return self.phase == Phase::Lbfgs;
        }
        if !more {
            // Line searches fail near the loss's kinks; a restart with
            // fresh curvature memory starts from steepest descent again.
            let after = self.loss_of_energy_part();
            let progressed = after < before * (1.0 - 1e-9);
            self.failed_restarts = if progressed {
                0
            } else {
                self.failed_restarts + 1
            };
            let why = run.finished.clone().unwrap_or_default();
            if self.failed_restarts >= 3 {
                self.event(format!("training finished: {why}"));
                self.phase = Phase::Done;
                return false;
            }
            self.start_lbfgs(&format!("restart after: {why}"));
            return self.phase == Phase::Lbfgs;
        }
        self.lbfgs = Some(run);
        true
    }

    fn loss_of_energy_part(&self) -> f64 {
        let weights = self.loss().term_weights;
        crate::train::optim::energy_part(&self.last_terms, &weights)
    }
}
