//! What every analysis of a trained controller needs, whatever the plant
//! family: the real plant, the target `x*`, the domain `Ω` as a box in the
//! state space, the check's initial states, and both controllers (the
//! neural one and the family's baseline) evaluated at many states at once.
//! The solved checks, the basins ([`crate::basin`]) and the region
//! estimate ([`crate::region`]) are written once against [`ClosedLoop`];
//! the paper's [`crate::model::TrainedModel`] and the underactuated
//! [`crate::under::model::UnderModel`] implement it.

use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use crate::plant::MechanicalSystem;
use crate::sim::{BatchSimulation, Trajectory};

/// Which controller: the learned one, or the family's baseline (the
/// paper's potential compensation, the underactuated plants' analytic
/// IDA-PBC solution).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Controller {
    Neural,
    Baseline,
}

impl Controller {
    pub fn name(self) -> &'static str {
        match self {
            Controller::Neural => "neural",
            Controller::Baseline => "baseline",
        }
    }
}

/// `H_d`, `∇H_d` and `u(x)` at many states.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EnergyAndControls {
    pub h_d: Vec<f64>,
    pub h_d_grad: Vec<DVector<f64>>,
    pub controls: Vec<DVector<f64>>,
}

/// One controller's law at many states (`k × 2n`, unsaturated).
pub trait BatchLaw {
    /// `u(x)` at each state.
    fn controls(&mut self, xs: &[f64]) -> Vec<DVector<f64>>;
    /// `H_d(x)` at each state (what the runs record).
    fn energies(&mut self, xs: &[f64]) -> Vec<f64>;
    /// `H_d`, `∇H_d` and `u` at each state (the region estimate's `Ḣ_d`).
    fn energy_and_controls(&mut self, xs: &[f64]) -> EnergyAndControls;
}

/// A trained controller in closed loop with its real plant.
pub trait ClosedLoop: Clone + Sync {
    fn plant(&self) -> &dyn MechanicalSystem;
    /// The state dimension `2n`.
    fn state_dim(&self) -> usize {
        2 * self.plant().dof()
    }
    fn x_star(&self) -> Vec<f64>;
    /// `Ω` in the state space: lower and upper corners.
    fn state_bounds(&self) -> (Vec<f64>, Vec<f64>);
    /// The solved check's initial states.
    fn initial_states(&self) -> Vec<Vec<f64>>;
    /// `controller`'s law, owning what it needs.
    fn law(&self, controller: Controller) -> Box<dyn BatchLaw>;
    /// The closed-loop equilibrium a run ending at `x` belongs to: `x*`,
    /// unless the loop has a family of equilibria (the inertia wheel's
    /// `(2πj, −2πjγ2, 0, 0)`).
    fn equilibrium_near(&self, _x: &[f64]) -> Vec<f64> {
        self.x_star()
    }
}

/// Up to `max_steps` RK4 steps of every run of `batch` under `controller`
/// (one batched evaluation of the law per stage); whether all finished.
pub fn advance<M: ClosedLoop>(
    model: &M,
    controller: Controller,
    batch: &mut BatchSimulation,
    max_steps: usize,
) -> bool {
    let mut control = model.law(controller);
    let mut energy = model.law(controller);
    batch.advance(
        model.plant(),
        max_steps,
        |xs| control.controls(xs),
        |xs| energy.energies(xs),
    )
}

/// [`advance`], and a run ends early once it has arrived: at a record
/// within half the tolerance of its equilibrium and less than a hundredth
/// of it from the record before (see [`arrived`]).
pub fn advance_until_arrived<M: ClosedLoop>(
    model: &M,
    controller: Controller,
    batch: &mut BatchSimulation,
    max_steps: usize,
    tolerance: f64,
) -> bool {
    let mut control = model.law(controller);
    let mut energy = model.law(controller);
    let settled = |previous: &[f64], current: &[f64]| arrived(model, previous, current, tolerance);
    batch.advance_until(
        model.plant(),
        max_steps,
        |xs| control.controls(xs),
        |xs| energy.energies(xs),
        &settled,
    )
}

/// Whether a run has arrived at its equilibrium: its state within half
/// the settling tolerance of it, and moving less than a hundredth of the
/// tolerance between two records. Near a stable equilibrium (a Hurwitz
/// linearisation) such a state stays within the tolerance, so a basin
/// computed with runs that stop here is the one of runs to the horizon:
/// the criterion the basins use (an engineering criterion, not a proof;
/// `crates/core/tests/basin.rs` compares the two maps).
pub fn arrived<M: ClosedLoop>(
    model: &M,
    previous: &[f64],
    current: &[f64],
    tolerance: f64,
) -> bool {
    let target = model.equilibrium_near(current);
    crate::sim::distance(current, &target) < 0.5 * tolerance
        && crate::sim::distance(current, previous) < 0.01 * tolerance
}

/// The first time after which a run stays within `tolerance` of the
/// equilibrium it ends at ([`ClosedLoop::equilibrium_near`]); `None` if it
/// never settles or blew up.
pub fn settling_time<M: ClosedLoop>(
    model: &M,
    trajectory: &Trajectory,
    tolerance: f64,
) -> Option<f64> {
    let last = trajectory.x.last()?;
    trajectory.settling_time(&model.equilibrium_near(last), tolerance)
}

/// A grid of `per_axis` points per coordinate spanning the box
/// `[lower, upper]`, coordinate 0 varying fastest.
pub(crate) fn box_grid(lower: &[f64], upper: &[f64], per_axis: usize) -> Vec<f64> {
    let d = lower.len();
    let total = per_axis.pow(d as u32);
    let mut x = Vec::with_capacity(total * d);
    for index in 0..total {
        let mut rest = index;
        for i in 0..d {
            let step = rest % per_axis;
            rest /= per_axis;
            let t = step as f64 / (per_axis - 1) as f64;
            x.push(lower[i] + t * (upper[i] - lower[i]));
        }
    }
    x
}
