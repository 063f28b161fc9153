//! A trained Neural IDA-PBC controller and the analytical baseline
//! (SPEC §5–6): `H_d`, `R2` and `u(x)` from the networks' weights.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::closed_loop::{BatchLaw, ClosedLoop, Controller, EnergyAndControls};
use crate::design::{spec_initial_offsets, Design};
use crate::nn::kernel::{gradient_channel, hessian_channel, Order, Workspace, VALUE_CHANNEL};
use crate::nn::networks::{r2_from_output, Networks};
use crate::plant::{MechanicalSystem, System};
use crate::sim::{simulate, BatchSimulation, SimConfig, Trajectory};
use crate::train::loss::LossTerms;

/// Where a trained model came from (SPEC §8 `training`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainingRecord {
    pub seed: u64,
    pub adam_steps: u64,
    #[serde(default)]
    pub gauss_newton_iterations: u64,
    pub lbfgs_iterations: u64,
    pub loss: LossTerms,
    /// Robust training's settings (`None`: trained on the nominal plant).
    /// Always written: the wire format (postcard) does not describe
    /// itself, so a skipped field would shift every field after it.
    #[serde(default)]
    pub robust: Option<crate::train::config::RobustTraining>,
}

/// Networks, weights and the design they were trained for.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainedModel {
    pub system: System,
    pub design: Design,
    pub nets: Networks,
    pub theta: Vec<f64>,
    pub record: TrainingRecord,
}

/// `H_d`, `∇H_d`, `∇²H_d` at one state.
#[derive(Clone, Debug, PartialEq)]
pub struct DesiredEnergy {
    pub h_d: f64,
    pub h_d_grad: DVector<f64>,
    pub h_d_hess: DMatrix<f64>,
}

/// Evaluates a trained model; holds reusable buffers.
#[derive(Clone, Debug)]
pub struct Evaluator {
    pub model: TrainedModel,
    h_a_ws: Workspace,
    r2_ws: Workspace,
}

impl TrainedModel {
    pub fn dof(&self) -> usize {
        self.system.dof()
    }
    pub fn evaluator(&self) -> Evaluator {
        Evaluator {
            model: self.clone(),
            h_a_ws: Workspace::default(),
            r2_ws: Workspace::default(),
        }
    }
}

impl Evaluator {
    /// `H_a` values at many points (`points × 2n`), for heat maps.
    pub fn h_a_values(&mut self, x: &[f64]) -> Vec<f64> {
        let (theta_h, _) = self.model.nets.split(&self.model.theta);
        self.model
            .nets
            .h_a
            .forward(theta_h, x, Order::Value, &mut self.h_a_ws);
        let ws = &self.h_a_ws;
        (0..ws.points())
            .map(|k| ws.output(VALUE_CHANNEL, k, 0))
            .collect()
    }

    /// `H_d = H + H_a` values at many points.
    pub fn h_d_values(&mut self, x: &[f64]) -> Vec<f64> {
        let d = 2 * self.model.dof();
        let h_a = self.h_a_values(x);
        h_a.iter()
            .enumerate()
            .map(|(k, v)| {
                self.model
                    .system
                    .plant()
                    .hamiltonian(&x[k * d..(k + 1) * d])
                    + v
            })
            .collect()
    }

    /// `H_d` and its exact gradient and Hessian at one state.
    pub fn desired_energy(&mut self, x: &[f64]) -> DesiredEnergy {
        let d = 2 * self.model.dof();
        let (theta_h, _) = self.model.nets.split(&self.model.theta);
        self.model
            .nets
            .h_a
            .forward(theta_h, x, Order::Hessian, &mut self.h_a_ws);
        let e = self.model.system.plant().energy(x);
        let ws = &self.h_a_ws;
        DesiredEnergy {
            h_d: e.h + ws.output(VALUE_CHANNEL, 0, 0),
            h_d_grad: DVector::from_fn(d, |j, _| {
                e.h_grad[j] + ws.output(gradient_channel(j), 0, 0)
            }),
            h_d_hess: DMatrix::from_fn(d, d, |i, j| {
                e.h_hess[(i, j)] + ws.output(hessian_channel(d, i, j), 0, 0)
            }),
        }
    }

    /// `∇H_d` at one state (cheaper than [`Evaluator::desired_energy`]).
    pub fn h_d_grad(&mut self, x: &[f64]) -> DVector<f64> {
        let d = 2 * self.model.dof();
        let (theta_h, _) = self.model.nets.split(&self.model.theta);
        self.model
            .nets
            .h_a
            .forward(theta_h, x, Order::Gradient, &mut self.h_a_ws);
        let grad = self.model.system.plant().energy_grad(x);
        let ws = &self.h_a_ws;
        DVector::from_fn(d, |j, _| grad[j] + ws.output(gradient_channel(j), 0, 0))
    }

    /// The learned damping `R2(x)` (n × n).
    pub fn r2(&mut self, x: &[f64]) -> DMatrix<f64> {
        let n = self.model.dof();
        let (_, theta_r) = self.model.nets.split(&self.model.theta);
        self.model
            .nets
            .r2
            .forward(theta_r, x, Order::Value, &mut self.r2_ws);
        r2_from_output(self.r2_ws.point_outputs(VALUE_CHANNEL, 0), n)
    }

    /// `F_d(x) = J_d - R_d` (2n × 2n).
    pub fn f_d(&mut self, x: &[f64]) -> DMatrix<f64> {
        let n = self.model.dof();
        let r2 = self.r2(x);
        let a = self.model.design.interconnection();
        let lower = &self.model.design.j2 - self.model.system.damping() - r2;
        let mut f = DMatrix::zeros(2 * n, 2 * n);
        f.view_mut((0, n), (n, n)).copy_from(&a);
        f.view_mut((n, 0), (n, n)).copy_from(&(-a.transpose()));
        f.view_mut((n, n), (n, n)).copy_from(&lower);
        f
    }

    /// The Neural IDA-PBC control law (SPEC §5):
    /// `u = -(I+J1)ᵀ ∂H_d/∂q + (J2 - D - R2) ∂H_d/∂p + ∂H/∂q + D ∂H/∂p`.
    pub fn control(&mut self, x: &[f64]) -> DVector<f64> {
        let h_d_grad = self.h_d_grad(x);
        self.control_from_grad(x, &h_d_grad)
    }

    /// [`Evaluator::control`] at many states (`points × 2n`): one batched
    /// forward pass of each network for all of them.
    pub fn controls(&mut self, x: &[f64]) -> Vec<DVector<f64>> {
        let d = 2 * self.model.dof();
        let a = self.model.design.interconnection();
        self.batched_forward(x);
        x.chunks_exact(d)
            .enumerate()
            .map(|(k, state)| {
                let h_grad = self.model.system.plant().energy_grad(state);
                self.h_d_grad_and_control(&a, k, &h_grad).1
            })
            .collect()
    }

    /// `H_d`, `∇H_d` and `u(x)` at many states (`points × 2n`), from one
    /// batched forward pass of each network (the region estimate needs all
    /// three).
    pub(crate) fn energy_and_controls(&mut self, x: &[f64]) -> EnergyAndControls {
        let d = 2 * self.model.dof();
        let a = self.model.design.interconnection();
        self.batched_forward(x);
        let mut out = EnergyAndControls::default();
        for (k, state) in x.chunks_exact(d).enumerate() {
            let plant = self.model.system.plant();
            let h_grad = plant.energy_grad(state);
            let (h_d_grad, u) = self.h_d_grad_and_control(&a, k, &h_grad);
            out.h_d
                .push(plant.hamiltonian(state) + self.h_a_ws.output(VALUE_CHANNEL, k, 0));
            out.h_d_grad.push(h_d_grad);
            out.controls.push(u);
        }
        out
    }

    /// Both networks at many states: `H_a` with its gradient, `R2`.
    fn batched_forward(&mut self, x: &[f64]) {
        let (theta_h, theta_r) = self.model.nets.split(&self.model.theta);
        self.model
            .nets
            .h_a
            .forward(theta_h, x, Order::Gradient, &mut self.h_a_ws);
        self.model
            .nets
            .r2
            .forward(theta_r, x, Order::Value, &mut self.r2_ws);
    }

    /// `∇H_d` and `u` at point `k` of the last [`Self::batched_forward`],
    /// given `a = I + J1` and the plant's `∇H` there.
    fn h_d_grad_and_control(
        &self,
        a: &DMatrix<f64>,
        k: usize,
        h_grad: &DVector<f64>,
    ) -> (DVector<f64>, DVector<f64>) {
        let n = self.model.dof();
        let h_d_grad = DVector::from_fn(2 * n, |j, _| {
            h_grad[j] + self.h_a_ws.output(gradient_channel(j), k, 0)
        });
        let r2 = r2_from_output(self.r2_ws.point_outputs(VALUE_CHANNEL, k), n);
        let u = control_law(&self.model, a, &h_d_grad, h_grad, r2);
        (h_d_grad, u)
    }

    /// [`Evaluator::control`] with `∇H_d(x)` already at hand (from
    /// [`Evaluator::desired_energy`], say).
    pub(crate) fn control_from_grad(&mut self, x: &[f64], h_d_grad: &DVector<f64>) -> DVector<f64> {
        let h_grad = self.model.system.plant().energy_grad(x);
        let r2 = self.r2(x);
        let a = self.model.design.interconnection();
        control_law(&self.model, &a, h_d_grad, &h_grad, r2)
    }
}

/// The Neural IDA-PBC law (SPEC §5) from `a = I + J1`, `∇H_d`, the
/// plant's `∇H` and `R2`:
/// `u = -(I+J1)ᵀ ∂H_d/∂q + (J2 - D - R2) ∂H_d/∂p + ∂H/∂q + D ∂H/∂p`.
fn control_law(
    model: &TrainedModel,
    a: &DMatrix<f64>,
    h_d_grad: &DVector<f64>,
    h_grad: &DVector<f64>,
    r2: DMatrix<f64>,
) -> DVector<f64> {
    let n = model.dof();
    let damping = model.system.damping();
    -a.transpose() * h_d_grad.rows(0, n)
        + (&model.design.j2 - damping - r2) * h_d_grad.rows(n, n)
        + h_grad.rows(0, n)
        + damping * h_grad.rows(n, n)
}

/// Pure potential-energy compensation (SPEC §6):
/// `u⁰ = ∂U/∂q - G_d (q - q*) - K_v M(q)⁻¹ p`.
pub fn baseline_control(system: &System, design: &Design, x: &[f64]) -> DVector<f64> {
    let n = system.dof();
    let (q, p) = x.split_at(n);
    let plant = system.plant();
    let velocity = plant
        .mass_matrix(q)
        .try_inverse()
        .map(|m_inv| m_inv * DVector::from_column_slice(p))
        .unwrap_or_else(|| DVector::from_element(n, f64::NAN));
    let q_err = DVector::from_fn(n, |i, _| q[i] - design.q_star[i]);
    plant.potential_grad(q) - &design.g_d * q_err - &design.k_v * velocity
}

/// `∇H_d⁰`: the plant's `∇H` with `∇U` replaced by `G_d (q - q*)`.
pub(crate) fn baseline_energy_grad(system: &System, design: &Design, x: &[f64]) -> DVector<f64> {
    let n = system.dof();
    let plant = system.plant();
    let mut grad = plant.energy_grad(x);
    let potential_grad = plant.potential_grad(&x[..n]);
    let q_err = DVector::from_fn(n, |i, _| x[i] - design.q_star[i]);
    let spring = &design.g_d * q_err;
    for i in 0..n {
        grad[i] += spring[i] - potential_grad[i];
    }
    grad
}

/// The baseline's desired energy `H_d⁰ = ½ pᵀ M⁻¹ p + ½ (q-q*)ᵀ G_d (q-q*)`.
pub fn baseline_energy(system: &System, design: &Design, x: &[f64]) -> f64 {
    let n = system.dof();
    let (q, _) = x.split_at(n);
    let plant = system.plant();
    let kinetic = plant.hamiltonian(x) - plant.potential(q);
    let q_err = DVector::from_fn(n, |i, _| q[i] - design.q_star[i]);
    kinetic + 0.5 * q_err.dot(&(&design.g_d * &q_err))
}

/// The neural law of a paper model.
struct NeuralLaw(Evaluator);

impl BatchLaw for NeuralLaw {
    fn controls(&mut self, xs: &[f64]) -> Vec<DVector<f64>> {
        self.0.controls(xs)
    }
    fn energies(&mut self, xs: &[f64]) -> Vec<f64> {
        self.0.h_d_values(xs)
    }
    fn energy_and_controls(&mut self, xs: &[f64]) -> EnergyAndControls {
        self.0.energy_and_controls(xs)
    }
}

/// The paper's baseline, potential compensation (SPEC §6).
struct BaselineLaw {
    system: System,
    design: Design,
}

impl BatchLaw for BaselineLaw {
    fn controls(&mut self, xs: &[f64]) -> Vec<DVector<f64>> {
        xs.chunks_exact(2 * self.system.dof())
            .map(|x| baseline_control(&self.system, &self.design, x))
            .collect()
    }
    fn energies(&mut self, xs: &[f64]) -> Vec<f64> {
        xs.chunks_exact(2 * self.system.dof())
            .map(|x| baseline_energy(&self.system, &self.design, x))
            .collect()
    }
    fn energy_and_controls(&mut self, xs: &[f64]) -> EnergyAndControls {
        let (system, design) = (&self.system, &self.design);
        let states = xs.chunks_exact(2 * system.dof());
        EnergyAndControls {
            h_d: states
                .clone()
                .map(|x| baseline_energy(system, design, x))
                .collect(),
            h_d_grad: states
                .clone()
                .map(|x| baseline_energy_grad(system, design, x))
                .collect(),
            controls: states
                .map(|x| baseline_control(system, design, x))
                .collect(),
        }
    }
}

impl ClosedLoop for TrainedModel {
    fn plant(&self) -> &dyn MechanicalSystem {
        self.system.plant()
    }
    fn x_star(&self) -> Vec<f64> {
        self.design.x_star()
    }
    fn state_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (self.design.domain.lower(), self.design.domain.upper())
    }
    fn initial_states(&self) -> Vec<Vec<f64>> {
        spec_initial_offsets(self.dof())
            .iter()
            .map(|offset| self.design.state_from_offset(offset))
            .collect()
    }
    fn law(&self, controller: Controller) -> Box<dyn BatchLaw> {
        match controller {
            Controller::Neural => Box::new(NeuralLaw(self.evaluator())),
            Controller::Baseline => Box::new(BaselineLaw {
                system: self.system.clone(),
                design: self.design.clone(),
            }),
        }
    }
}

/// Desired energy `H + H_a` of the neural design at `x`.
pub fn neural_energy(evaluator: &mut Evaluator, x: &[f64]) -> f64 {
    let h_a = evaluator.h_a_values(x)[0];
    evaluator.model.system.plant().hamiltonian(x) + h_a
}

/// The real plant under the Neural IDA-PBC law.
pub fn simulate_neural(evaluator: &mut Evaluator, x0: &[f64], config: &SimConfig) -> Trajectory {
    let system = evaluator.model.system.clone();
    // A second evaluator for the recorded energies, since both closures
    // need one mutably.
    let mut energy_eval = evaluator.clone();
    simulate(
        &system,
        x0,
        config,
        |x| evaluator.control(x),
        |x| neural_energy(&mut energy_eval, x),
    )
}

/// The real plant under the analytical baseline.
pub fn simulate_baseline(
    system: &System,
    design: &Design,
    x0: &[f64],
    config: &SimConfig,
) -> Trajectory {
    simulate(
        system,
        x0,
        config,
        |x| baseline_control(system, design, x),
        |x| baseline_energy(system, design, x),
    )
}

/// Every run of `x0s` under the Neural IDA-PBC law, batched
/// ([`BatchSimulation`]); the same trajectories as [`simulate_neural`] on
/// each.
pub fn simulate_neural_batch(
    evaluator: &mut Evaluator,
    x0s: &[Vec<f64>],
    config: &SimConfig,
) -> Vec<Trajectory> {
    let mut energy_eval = evaluator.clone();
    let mut batch = BatchSimulation::new(x0s, config);
    let system = evaluator.model.system.clone();
    batch.advance(
        &system,
        usize::MAX,
        |xs| evaluator.controls(xs),
        |xs| energy_eval.h_d_values(xs),
    );
    batch.into_trajectories()
}
