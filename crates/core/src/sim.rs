//! Closed-loop simulation of the real plant (SPEC §5): fixed-step RK4 of
//! `ẋ = F ∇H + g u(x)`. The plant, not the target system, is integrated, so
//! a matching error shows up as a displaced or slow closed loop.

use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use crate::plant::MechanicalSystem;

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
pub(crate) const BLOW_UP_NORM: f64 = 1e6;

/// Whether a state (or the torque at it) is non-finite or beyond
/// `BLOW_UP_NORM`: the one blow-up test of every closed loop.
pub fn is_blown_up(x: &[f64]) -> bool {
    x.iter().any(|v| !v.is_finite() || v.abs() > BLOW_UP_NORM)
}

/// `u` clamped to `±limit` on every axis (N·m), if a limit is set. A
/// negative limit counts as its magnitude and a NaN limit as none (never a
/// panic in `f64::clamp`).
pub fn saturate(mut u: DVector<f64>, torque_limit: Option<f64>) -> DVector<f64> {
    if let Some(limit) = torque_limit.map(f64::abs).filter(|l| !l.is_nan()) {
        u.iter_mut().for_each(|v| *v = v.clamp(-limit, limit));
    }
    u
}

/// One fixed-step RK4 step of the real plant `ẋ = F ∇H + g u`, from `x`
/// where the torque `u_at_x` was already evaluated (callers record it);
/// `input` gives the torque at the intermediate stages. The one RK4 of the
/// project: the check, the CLI, the figures, the explorer's animation and
/// the benchmark all step with it.
pub fn rk4_step(
    plant: &dyn MechanicalSystem,
    x: &DVector<f64>,
    u_at_x: &DVector<f64>,
    dt_s: f64,
    mut input: impl FnMut(&[f64]) -> DVector<f64>,
) -> DVector<f64> {
    let field = |x: &DVector<f64>, u: &DVector<f64>| plant.dynamics(x.as_slice(), u.as_slice());
    let k1 = field(x, u_at_x);
    let x2 = x + &k1 * (0.5 * dt_s);
    let k2 = field(&x2, &input(x2.as_slice()));
    let x3 = x + &k2 * (0.5 * dt_s);
    let k3 = field(&x3, &input(x3.as_slice()));
    let x4 = x + &k3 * dt_s;
    let k4 = field(&x4, &input(x4.as_slice()));
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt_s / 6.0)
}

/// A closed-loop run that can be advanced a few steps at a time (the
/// explorer spreads the SPEC §7 check over frames). Running it in pieces
/// gives exactly the trajectory of one `simulate` call.
#[derive(Clone, Debug)]
pub struct Simulation {
    x: DVector<f64>,
    /// Index of the next step to take (its state is `x`).
    step: usize,
    steps: usize,
    config: SimConfig,
    trajectory: Trajectory,
    finished: bool,
}

impl Simulation {
    pub fn new(x0: &[f64], config: &SimConfig) -> Self {
        Self {
            x: DVector::from_column_slice(x0),
            step: 0,
            steps: (config.t_end_s / config.dt_s).round().max(0.0) as usize,
            config: config.clone(),
            trajectory: Trajectory::default(),
            finished: false,
        }
    }

    pub fn is_finished(&self) -> bool {
        self.finished
    }

    /// Fraction of the horizon simulated, in [0, 1].
    pub fn progress(&self) -> f64 {
        if self.finished {
            1.0
        } else {
            self.step as f64 / (self.steps as f64 + 1.0)
        }
    }

    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    pub fn into_trajectory(self) -> Trajectory {
        self.trajectory
    }

    /// Takes up to `max_steps` RK4 steps of the real plant under `control`;
    /// `energy` gives the desired energy to record. Returns whether the run
    /// has finished (horizon reached or blown up).
    pub fn advance(
        &mut self,
        plant: &dyn MechanicalSystem,
        max_steps: usize,
        mut control: impl FnMut(&[f64]) -> DVector<f64>,
        mut energy: impl FnMut(&[f64]) -> f64,
    ) -> bool {
        let limit = self.config.torque_limit;
        let mut input = |x: &[f64]| saturate(control(x), limit);
        let every = self.config.record_every.max(1);
        let dt = self.config.dt_s;
        let mut taken = 0;
        while !self.finished && taken < max_steps {
            let step = self.step;
            let t = step as f64 * dt;
            let x = &mut self.x;
            let u = input(x.as_slice());
            if is_blown_up(x.as_slice()) || u.iter().any(|v| !v.is_finite()) {
                self.trajectory.failure = Some(SimFailure::BlewUp { t_s: t });
                self.finished = true;
                break;
            }
            if step.is_multiple_of(every) || step == self.steps {
                self.trajectory.t_s.push(t);
                self.trajectory.x.push(x.as_slice().to_vec());
                self.trajectory.u.push(u.as_slice().to_vec());
                self.trajectory.h_d.push(energy(x.as_slice()));
            }
            if step == self.steps {
                self.finished = true;
                break;
            }
            *x = rk4_step(plant, x, &u, dt, &mut input);
            self.step += 1;
            taken += 1;
        }
        self.finished
    }
}

/// Integrates the real plant under `control` from `x0`; `energy` gives the
/// desired energy to record.
pub fn simulate(
    plant: &dyn MechanicalSystem,
    x0: &[f64],
    config: &SimConfig,
    control: impl FnMut(&[f64]) -> DVector<f64>,
    energy: impl FnMut(&[f64]) -> f64,
) -> Trajectory {
    let mut run = Simulation::new(x0, config);
    run.advance(plant, usize::MAX, control, energy);
    run.into_trajectory()
}

/// Many closed-loop runs under one controller, stepped in lockstep: every
/// RK4 stage asks the controller for the torques of all running states at
/// once (`controls`: states `k × 2n` in, one torque each out), so a neural
/// controller runs one batched forward pass per stage instead of one per
/// run. Each run's trajectory is that of its own [`Simulation`]; like it,
/// a batch can be advanced a few steps at a time.
#[derive(Clone, Debug)]
pub struct BatchSimulation {
    runs: Vec<Simulation>,
}

impl BatchSimulation {
    pub fn new(x0s: &[Vec<f64>], config: &SimConfig) -> Self {
        Self {
            runs: x0s.iter().map(|x0| Simulation::new(x0, config)).collect(),
        }
    }

    pub fn is_finished(&self) -> bool {
        self.runs.iter().all(Simulation::is_finished)
    }

    /// Fraction of the horizon simulated, in [0, 1] (the mean of the runs).
    pub fn progress(&self) -> f64 {
        let sum: f64 = self.runs.iter().map(Simulation::progress).sum();
        sum / self.runs.len().max(1) as f64
    }

    pub fn runs(&self) -> &[Simulation] {
        &self.runs
    }

    pub fn into_trajectories(self) -> Vec<Trajectory> {
        self.runs
            .into_iter()
            .map(Simulation::into_trajectory)
            .collect()
    }

    /// Takes up to `max_steps` RK4 steps of every running state under
    /// `controls`; `energies` gives the desired energies to record (states
    /// `k × 2n` in). Returns whether every run has finished.
    pub fn advance(
        &mut self,
        plant: &dyn MechanicalSystem,
        max_steps: usize,
        controls: impl FnMut(&[f64]) -> Vec<DVector<f64>>,
        energies: impl FnMut(&[f64]) -> Vec<f64>,
    ) -> bool {
        self.advance_until(plant, max_steps, controls, energies, &|_, _| false)
    }

    /// What `Simulation::advance` does before its RK4 step, for every
    /// active run: a run that blew up, has settled or reached its horizon
    /// finishes. Returns the runs that recorded and those that step on.
    fn record_or_finish(
        &mut self,
        active: &[usize],
        torques: Vec<DVector<f64>>,
        settled: &dyn Fn(&[f64], &[f64]) -> bool,
    ) -> (Vec<usize>, Vec<(usize, DVector<f64>)>) {
        let mut recorded = Vec::new();
        let mut stepping = Vec::new();
        for (&i, u) in active.iter().zip(torques) {
            let run = &mut self.runs[i];
            let t = run.step as f64 * run.config.dt_s;
            if is_blown_up(run.x.as_slice()) || u.iter().any(|v| !v.is_finite()) {
                run.trajectory.failure = Some(SimFailure::BlewUp { t_s: t });
                run.finished = true;
                continue;
            }
            if run.step.is_multiple_of(run.config.record_every.max(1)) || run.step == run.steps {
                run.trajectory.t_s.push(t);
                run.trajectory.x.push(run.x.as_slice().to_vec());
                run.trajectory.u.push(u.as_slice().to_vec());
                recorded.push(i);
                let records = run.trajectory.x.len();
                if records >= 2
                    && settled(
                        &run.trajectory.x[records - 2],
                        &run.trajectory.x[records - 1],
                    )
                {
                    run.finished = true;
                    continue;
                }
            }
            if run.step == run.steps {
                run.finished = true;
                continue;
            }
            stepping.push((i, u));
        }
        (recorded, stepping)
    }

    /// [`Self::advance`], and a run also ends at a record where
    /// `settled(previous record, this record)` holds: its trajectory ends
    /// there (what the basins use to stop runs that have arrived).
    pub fn advance_until(
        &mut self,
        plant: &dyn MechanicalSystem,
        max_steps: usize,
        mut controls: impl FnMut(&[f64]) -> Vec<DVector<f64>>,
        mut energies: impl FnMut(&[f64]) -> Vec<f64>,
        settled: &dyn Fn(&[f64], &[f64]) -> bool,
    ) -> bool {
        let mut taken = 0;
        while taken < max_steps {
            let active: Vec<usize> = (0..self.runs.len())
                .filter(|&i| !self.runs[i].finished)
                .collect();
            let Some(&first) = active.first() else {
                break;
            };
            let config = self.runs[first].config.clone();
            let limit = config.torque_limit;
            let mut inputs = |states: &[&DVector<f64>]| -> Vec<DVector<f64>> {
                let stacked: Vec<f64> = states.iter().flat_map(|x| x.iter().copied()).collect();
                controls(&stacked)
                    .into_iter()
                    .map(|u| saturate(u, limit))
                    .collect()
            };
            let states: Vec<&DVector<f64>> = active.iter().map(|&i| &self.runs[i].x).collect();
            let torques = inputs(&states);
            let (recorded, stepping) = self.record_or_finish(&active, torques, settled);
            if !recorded.is_empty() {
                let stacked: Vec<f64> = recorded
                    .iter()
                    .flat_map(|&i| self.runs[i].x.iter().copied())
                    .collect();
                for (&i, h_d) in recorded.iter().zip(energies(&stacked)) {
                    self.runs[i].trajectory.h_d.push(h_d);
                }
            }
            if stepping.is_empty() {
                continue;
            }
            // `rk4_step`, stage by stage over all stepping runs.
            let dt = config.dt_s;
            let field =
                |x: &DVector<f64>, u: &DVector<f64>| plant.dynamics(x.as_slice(), u.as_slice());
            let x0: Vec<DVector<f64>> = stepping
                .iter()
                .map(|(i, _)| self.runs[*i].x.clone())
                .collect();
            let k1: Vec<DVector<f64>> = x0
                .iter()
                .zip(&stepping)
                .map(|(x, (_, u))| field(x, u))
                .collect();
            let x2: Vec<DVector<f64>> = x0
                .iter()
                .zip(&k1)
                .map(|(x, k)| x + k * (0.5 * dt))
                .collect();
            let u2 = inputs(&x2.iter().collect::<Vec<_>>());
            let k2: Vec<DVector<f64>> = x2.iter().zip(&u2).map(|(x, u)| field(x, u)).collect();
            let x3: Vec<DVector<f64>> = x0
                .iter()
                .zip(&k2)
                .map(|(x, k)| x + k * (0.5 * dt))
                .collect();
            let u3 = inputs(&x3.iter().collect::<Vec<_>>());
            let k3: Vec<DVector<f64>> = x3.iter().zip(&u3).map(|(x, u)| field(x, u)).collect();
            let x4: Vec<DVector<f64>> = x0.iter().zip(&k3).map(|(x, k)| x + k * dt).collect();
            let u4 = inputs(&x4.iter().collect::<Vec<_>>());
            for (slot, (i, _)) in stepping.iter().enumerate() {
                let k4 = field(&x4[slot], &u4[slot]);
                let run = &mut self.runs[*i];
                run.x = &x0[slot]
                    + (k1[slot].clone() + &k2[slot] * 2.0 + &k3[slot] * 2.0 + k4) * (dt / 6.0);
                run.step += 1;
            }
            taken += 1;
        }
        self.is_finished()
    }
}
