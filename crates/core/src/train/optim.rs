//! Optimisers, steppable one iteration at a time: Adam (by hand: a dozen
//! lines) and L-BFGS with a Moré–Thuente line search from argmin, driven
//! iteration by iteration instead of through argmin's `Executor` so that a
//! browser frame can run a few and hand control back.

use std::cell::RefCell;
use std::rc::Rc;

use argmin::core::{CostFunction, Error, Gradient, IterState, Problem, Solver, State};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::train::loss::{Loss, LossTerms, TermWeights};

/// Adam hyper-parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    pub learning_rate: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub epsilon: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            learning_rate: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            epsilon: 1e-8,
        }
    }
}

/// Adam moments.
#[derive(Clone, Debug, Default)]
pub struct Adam {
    first: Vec<f64>,
    second: Vec<f64>,
    step: u64,
}

impl Adam {
    pub fn new(len: usize) -> Self {
        Self {
            first: vec![0.0; len],
            second: vec![0.0; len],
            step: 0,
        }
    }
    /// One bias-corrected Adam update of `theta` with learning rate `lr`.
    pub fn update(&mut self, config: &AdamConfig, lr: f64, theta: &mut [f64], grad: &[f64]) {
        self.step += 1;
        let t = self.step as i32;
        let c1 = 1.0 - config.beta1.powi(t);
        let c2 = 1.0 - config.beta2.powi(t);
        for i in 0..theta.len() {
            self.first[i] = config.beta1 * self.first[i] + (1.0 - config.beta1) * grad[i];
            self.second[i] =
                config.beta2 * self.second[i] + (1.0 - config.beta2) * grad[i] * grad[i];
            let m_hat = self.first[i] / c1;
            let v_hat = self.second[i] / c2;
            theta[i] -= lr * m_hat / (v_hat.sqrt() + config.epsilon);
        }
    }
}

/// The loss as an argmin problem. argmin's traits take `&self` and the
/// loss reuses buffers, hence the `RefCell`; it is shared (`Rc`) with the
/// trainer because argmin drops its problem when a line search fails.
///
/// L-BFGS works on `θ_Ha` alone: the loss separates into the transient
/// residual (a function of `θ_R2` only, with unbounded derivatives at
/// critical damping that break line searches) and the rest (a function of
/// `θ_Ha` only), so the `R2` weights are held at `theta_r2` and trained by
/// Adam alongside. The closed-loop rate residual (off by default) depends on
/// both; with it on, the cost L-BFGS sees moves a little with each Adam
/// step on `R2` between its iterations, which its memory does not know of.
pub struct LossProblem {
    pub loss: Rc<RefCell<Loss>>,
    pub theta_r2: Vec<f64>,
}

impl LossProblem {
    fn full(&self, theta_h: &[f64]) -> Vec<f64> {
        let mut theta = theta_h.to_vec();
        theta.extend_from_slice(&self.theta_r2);
        theta
    }
}

/// The part of the loss that depends on `θ_Ha`: all but the transient
/// residual (the rate residual, when on, depends on `θ_R2` as well).
pub(crate) fn energy_part(terms: &LossTerms, weights: &TermWeights) -> f64 {
    terms.total - weights.damping * terms.damping - weights.harmonic * terms.harmonic
}

impl CostFunction for LossProblem {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, theta_h: &Self::Param) -> Result<f64, Error> {
        let mut loss = self.loss.borrow_mut();
        let terms = loss.evaluate(&self.full(theta_h), None);
        let cost = energy_part(&terms, &loss.term_weights);
        // A NaN inside a line search would poison its bracketing; report
        // an infinite cost so the search backs off instead.
        Ok(if cost.is_finite() {
            cost
        } else {
            f64::INFINITY
        })
    }
}

impl Gradient for LossProblem {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, theta_h: &Self::Param) -> Result<Vec<f64>, Error> {
        let theta = self.full(theta_h);
        let mut grad = vec![0.0; theta.len()];
        self.loss.borrow_mut().evaluate(&theta, Some(&mut grad));
        grad.truncate(theta_h.len());
        Ok(grad)
    }
}

type LbfgsSolver = LBFGS<MoreThuenteLineSearch<Vec<f64>, Vec<f64>, f64>, Vec<f64>, Vec<f64>, f64>;
type LbfgsState = IterState<Vec<f64>, Vec<f64>, (), (), (), f64>;

/// Why an L-BFGS run could not start (argmin's message inside).
#[derive(Debug, Error, Clone, PartialEq, Serialize, Deserialize)]
pub enum LbfgsError {
    /// The solver rejected its settings.
    #[error("{0}")]
    Settings(String),
    /// The first cost and gradient evaluation failed.
    #[error("L-BFGS could not start: {0}")]
    Start(String),
}

/// An L-BFGS run in progress.
pub struct Lbfgs {
    solver: LbfgsSolver,
    state: Option<LbfgsState>,
    pub iterations: u64,
    pub finished: Option<String>,
}

impl Lbfgs {
    /// Starts from `theta` (evaluates cost and gradient once).
    pub fn start(
        problem: &mut Problem<LossProblem>,
        theta: Vec<f64>,
        memory: usize,
    ) -> Result<Self, LbfgsError> {
        let solver = LBFGS::new(MoreThuenteLineSearch::new(), memory.max(1))
            .with_tolerance_grad(1e-12)
            .and_then(|s| s.with_tolerance_cost(1e-14))
            .map_err(|e| LbfgsError::Settings(e.to_string()))?;
        let mut run = Self {
            solver,
            state: None,
            iterations: 0,
            finished: None,
        };
        let state = IterState::new().param(theta);
        let (mut state, _) = run
            .solver
            .init(problem, state)
            .map_err(|e| LbfgsError::Start(e.to_string()))?;
        state.update();
        run.state = Some(state);
        Ok(run)
    }

    /// One L-BFGS iteration (one line search). Returns `false` once the
    /// run has ended (converged or the line search gave up).
    pub fn step(&mut self, problem: &mut Problem<LossProblem>) -> bool {
        if self.finished.is_some() {
            return false;
        }
        let Some(state) = self.state.take() else {
            self.finished = Some("no state".into());
            return false;
        };
        let state =
            match Solver::<LossProblem, LbfgsState>::terminate_internal(&mut self.solver, &state) {
                argmin::core::TerminationStatus::Terminated(reason) => {
                    self.finished = Some(reason.to_string());
                    self.state = Some(state);
                    return false;
                }
                argmin::core::TerminationStatus::NotTerminated => state,
            };
        match Solver::<LossProblem, LbfgsState>::next_iter(&mut self.solver, problem, state) {
            Ok((mut state, _)) => {
                state.update();
                state.increment_iter();
                self.iterations += 1;
                if let argmin::core::TerminationStatus::Terminated(reason) =
                    state.get_termination_status().clone()
                {
                    self.finished = Some(reason.to_string());
                }
                self.state = Some(state);
                self.finished.is_none()
            }
            Err(e) => {
                self.finished = Some(format!("L-BFGS stopped: {e}"));
                false
            }
        }
    }

    /// The current iterate and its cost.
    pub fn current(&self) -> Option<(&Vec<f64>, f64)> {
        let state = self.state.as_ref()?;
        Some((state.get_param()?, state.get_cost()))
    }
}
