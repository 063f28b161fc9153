//! Closed-loop simulation of the real plant (SPEC §5): fixed-step RK4 of
//! `ẋ = F ∇H + g u(x)`. The plant, not the target system, is integrated, so
//! a matching error shows up as a displaced or slow closed loop.

use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use crate::design::Design;
use crate::model::{baseline_control, baseline_energy, Evaluator};
use crate::plant::System;

/// Integration settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimConfig {
    /// Step, s.
    pub dt_s: f64,
    /// Final time, s.
    pub t_end_s: f64,
    /// Optional symmetric limit on each torque, N·m.
    pub torque_limit: Option<f64>,
    /// Record every k-th step (1 = all).
    pub record_every: usize,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            dt_s: 0.01,
            t_end_s: 20.0,
            torque_limit: None,
            record_every: 1,
        }
    }
}

/// Why a simulation stopped early.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum SimFailure {
    /// The state left every reasonable bound or became non-finite.
    BlewUp { t_s: f64 },
}

/// One recorded trajectory.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    pub t_s: Vec<f64>,
    /// States `(q, p)`.
    pub x: Vec<Vec<f64>>,
    /// Torques applied (after the limit), N·m.
    pub u: Vec<Vec<f64>>,
    /// Desired energy along the trajectory.
    pub h_d: Vec<f64>,
    pub failure: Option<SimFailure>,
}

impl Trajectory {
    /// First time after which `‖x - x*‖` stays below `tolerance`
    /// (`None` if it never settles within the run).
    pub fn settling_time(&self, x_star: &[f64], tolerance: f64) -> Option<f64> {
        if self.failure.is_some() {
            return None;
        }
        let mut settled_since = None;
        for (t, x) in self.t_s.iter().zip(&self.x) {
            if distance(x, x_star) < tolerance {
                settled_since.get_or_insert(*t);
            } else {
                settled_since = None;
            }
        }
        settled_since
    }
    pub fn final_state(&self) -> Option<&Vec<f64>> {
        self.x.last()
    }
    /// Largest torque magnitude along the run, N·m.
    pub fn peak_torque(&self) -> f64 {
        self.u
            .iter()
            .flat_map(|u| u.iter())
            .fold(0.0, |m: f64, v| m.max(v.abs()))
    }
}

pub fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// State magnitude beyond which a run counts as blown up.
const BLOW_UP_NORM: f64 = 1e6;

/// Integrates the real plant under `control` from `x0`; `energy` gives the
/// desired energy to record.
pub fn simulate(
    system: &System,
    x0: &[f64],
    config: &SimConfig,
    mut control: impl FnMut(&[f64]) -> DVector<f64>,
    mut energy: impl FnMut(&[f64]) -> f64,
) -> Trajectory {
    let plant = system.plant();
    let limit = config.torque_limit;
    let mut input = |x: &[f64]| {
        let mut u = control(x);
        if let Some(limit) = limit {
            u.iter_mut().for_each(|v| *v = v.clamp(-limit, limit));
        }
        u
    };
    let steps = (config.t_end_s / config.dt_s).round().max(0.0) as usize;
    let every = config.record_every.max(1);
    let dt = config.dt_s;
    let mut traj = Trajectory::default();
    let mut x = DVector::from_column_slice(x0);
    for step in 0..=steps {
        let t = step as f64 * dt;
        let u = input(x.as_slice());
        let finite = x.iter().chain(u.iter()).all(|v| v.is_finite());
        if !finite || x.amax() > BLOW_UP_NORM {
            traj.failure = Some(SimFailure::BlewUp { t_s: t });
            break;
        }
        if step % every == 0 || step == steps {
            traj.t_s.push(t);
            traj.x.push(x.as_slice().to_vec());
            traj.u.push(u.as_slice().to_vec());
            traj.h_d.push(energy(x.as_slice()));
        }
        if step == steps {
            break;
        }
        let field = |x: &DVector<f64>, u: &DVector<f64>| plant.dynamics(x.as_slice(), u.as_slice());
        let k1 = field(&x, &u);
        let x2 = &x + &k1 * (0.5 * dt);
        let k2 = field(&x2, &input(x2.as_slice()));
        let x3 = &x + &k2 * (0.5 * dt);
        let k3 = field(&x3, &input(x3.as_slice()));
        let x4 = &x + &k3 * dt;
        let k4 = field(&x4, &input(x4.as_slice()));
        x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
    }
    traj
}

/// The real plant under the Neural IDA-PBC law.
pub fn simulate_neural(evaluator: &mut Evaluator, x0: &[f64], config: &SimConfig) -> Trajectory {
    let system = evaluator.model.system.clone();
    // One evaluator serves both closures through a RefCell-free split:
    // energies are recorded at the recorded states only.
    let mut energy_eval = evaluator.clone();
    simulate(
        &system,
        x0,
        config,
        |x| evaluator.control(x),
        |x| {
            let h_a = energy_eval.h_a_values(x)[0];
            system.plant().hamiltonian(x) + h_a
        },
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
