//! The digital controller on the real plant: the control is computed at
//! the sample instants `t_k = k / f` from measured states and held over the
//! period (zero-order hold); between samples the real plant is integrated
//! by the project's one RK4 ([`crate::sim::rk4_step`]).
//!
//! What the controller measures: each coordinate quantised to its encoder
//! (`2π / cpr` per count for an angle, the linear resolution for a length;
//! counts from `q = 0`, rounded to the nearest), the velocity as the
//! backward difference of two successive quantised readings over one
//! period (at the first sample, the true initial velocity: the estimator
//! starts from rest knowledge of the state, not from a spurious jump), and
//! the momenta `p̂ = M(q̂) q̇̂` from the nominal model's `M`. No Gaussian
//! noise: the measurement error is the quantisation and the difference.
//! Optionally the control reaches the plant one sample late (zero over the
//! first period). The actuator saturates at the real plant's limit.
//!
//! A run may end before the horizon once its outcome is settled
//! (`stop_early`), checked at the end of every block of samples one dwell
//! long (a tenth of the horizon): a run that stayed within the tolerance
//! over a whole block succeeds; one parked outside it (its distance from
//! the equilibrium varying by less than half the tolerance over the block,
//! at least 1.5 tolerances away, and not approaching fast enough to arrive
//! by the horizon even at its block's average rate) fails. The distance,
//! not the state, is watched: a quantised loop chatters in its momenta
//! around a parked state. Its cost is completed with the block's
//! mean over the rest of the horizon (exact for a state at rest). An
//! engineering criterion, not a proof; `tests/robust.rs` and
//! docs/MEASUREMENTS.md compare it with runs to the horizon.

use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use crate::closed_loop::{ClosedLoop, Controller};
use crate::plant::MechanicalSystem;
use crate::robust::config::{CoordinateKind, Digital, RobustConfig};
use crate::robust::real_plant::{holding_input, NominalPlant};
use crate::sim::{distance, is_blown_up, rk4_step, saturate, Trajectory};

/// Everything a batch of digital runs needs besides the model and the
/// real plant.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopSetup {
    pub digital: Digital,
    /// How each coordinate is measured.
    pub kinds: Vec<CoordinateKind>,
    /// The actuator's symmetric limit, N·m.
    pub torque_limit: Option<f64>,
    /// Horizon, s (rounded to a whole number of periods).
    pub t_end_s: f64,
    /// The longest RK4 step, s.
    pub max_dt_s: f64,
    /// Success: within this distance of the equilibrium to the end.
    pub tolerance: f64,
    /// The input's weight in the cost.
    pub rho: f64,
    /// The input that holds `x*` on the nominal plant (the cost's `u*`).
    pub u_star: Vec<f64>,
    /// Keep the sampled trajectories (tests, plots).
    pub record: bool,
    /// End a run once its outcome is settled (see the module).
    pub stop_early: bool,
}

/// The dwell of the early stop, as a fraction of the horizon.
pub const DWELL_FRACTION: f64 = 0.1;

impl LoopSetup {
    /// The loop of a study with `config` on `nominal` (equilibrium
    /// coordinates `q_star`): nothing recorded, the early stop as
    /// configured.
    pub fn of(nominal: NominalPlant<'_>, config: &RobustConfig, q_star: &[f64]) -> Self {
        Self {
            digital: config.digital.clone(),
            kinds: nominal.coordinate_kinds(),
            torque_limit: config.mismatch.torque_limit,
            t_end_s: config.t_end_s,
            max_dt_s: config.max_dt_s,
            tolerance: config.tolerance,
            rho: config.rho,
            u_star: holding_input(nominal.plant(), q_star).as_slice().to_vec(),
            record: false,
            stop_early: config.stop_early,
        }
    }

    /// The sample period, s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.digital.rate_hz
    }
    /// Samples per run: the control is computed at `k = 0 … samples − 1`,
    /// the run ends at `t = samples · period`.
    pub fn samples(&self) -> usize {
        (self.t_end_s / self.period_s()).round().max(1.0) as usize
    }
    /// Samples per dwell block of the early stop.
    pub fn dwell_samples(&self) -> usize {
        ((DWELL_FRACTION * self.t_end_s / self.period_s()).round() as usize).max(1)
    }
    /// RK4 steps per period (each at most `max_dt_s`).
    pub fn substeps(&self) -> usize {
        (self.period_s() / self.max_dt_s - 1e-9).ceil().max(1.0) as usize
    }
    /// The quantisation step of coordinate `i` (`None`: exact).
    fn step(&self, i: usize) -> Option<f64> {
        let cpr = self.digital.encoder_cpr?;
        Some(match self.kinds.get(i) {
            Some(CoordinateKind::Linear) => self.digital.linear_resolution_m,
            _ => std::f64::consts::TAU / f64::from(cpr),
        })
    }
    /// `q` as the encoders read it.
    pub fn quantise(&self, q: &[f64]) -> Vec<f64> {
        q.iter()
            .enumerate()
            .map(|(i, &v)| match self.step(i) {
                Some(step) => (v / step).round() * step,
                None => v,
            })
            .collect()
    }
}

/// What one run did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunOutcome {
    pub x0: Vec<f64>,
    /// Within the tolerance of its equilibrium from some sample to the end.
    pub succeeded: bool,
    /// The first sample time after which it stayed within the tolerance.
    pub settling_time_s: Option<f64>,
    /// `‖x(T) − x*‖` (to the nearest equilibrium of a family); infinite if
    /// it blew up.
    pub final_error: f64,
    /// `Σ_k T_s (‖x_k − x*‖² + ρ ‖u_k − u*‖²)` over the samples; infinite
    /// if it blew up.
    pub cost: f64,
    /// The largest applied input, N·m.
    pub peak_input: f64,
    pub blew_up: bool,
    /// Controller samples taken (the work done).
    pub samples: usize,
    /// When the run ended early, its outcome settled (`None`: it ran to
    /// the horizon or blew up).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stopped_at_s: Option<f64>,
    /// The sampled states and applied inputs (`record` only; the last
    /// sample repeats the last input).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectory: Option<Trajectory>,
}

/// One run's state between samples.
struct Run {
    x: DVector<f64>,
    /// The last quantised reading of `q`.
    q_read: Vec<f64>,
    /// The control computed at the last sample (applied at this one when
    /// delayed).
    pending: DVector<f64>,
    inside_since: Option<f64>,
    cost: f64,
    peak_input: f64,
    blew_up: bool,
    samples: usize,
    /// Ended early at this sample, its outcome settled.
    stopped: Option<usize>,
    /// The final distance from the equilibrium (at the stop).
    final_error: f64,
    block: Block,
    trajectory: Trajectory,
}

/// The current dwell block of a run (the early stop's evidence).
#[derive(Default)]
struct Block {
    start: usize,
    distance: f64,
    /// The largest and smallest distance from the equilibrium so far.
    farthest: f64,
    nearest: f64,
    /// The cost of the block's samples.
    cost: f64,
}

impl Block {
    fn at(start: usize, distance: f64) -> Self {
        Self {
            start,
            distance,
            farthest: distance,
            nearest: distance,
            cost: 0.0,
        }
    }
}

/// Whether a run whose block ends at sample `k` (distance `error` there)
/// has settled its outcome: `Some(succeeded)`.
fn settled(run: &Run, k: usize, error: f64, setup: &LoopSetup) -> Option<bool> {
    let block = &run.block;
    let tolerance = setup.tolerance;
    let block_t = block.start as f64 * setup.period_s();
    if run.inside_since.is_some_and(|t| t <= block_t + 1e-12) {
        return Some(true);
    }
    let length = (k - block.start) as f64;
    let remaining = (setup.samples() - k) as f64;
    let approach = (block.distance - error).max(0.0);
    let parked = block.farthest - block.nearest <= 0.5 * tolerance
        && block.nearest > 1.5 * tolerance
        && error - approach * remaining / length > tolerance;
    parked.then_some(false)
}

/// What the controller reads of the real state `x` at a sample: `(q̂, p̂)`
/// and the quantised `q̂` (the next sample's previous reading). The
/// velocity is the backward difference of `q̂` with the `previous` reading
/// over one period; at the first sample (no previous reading) the true
/// velocity, from the real plant's `M`. `p̂ = M(q̂) q̇̂` by the nominal model.
fn measure(
    nominal: &dyn MechanicalSystem,
    plant: &dyn MechanicalSystem,
    setup: &LoopSetup,
    x: &[f64],
    previous: Option<&[f64]>,
) -> (Vec<f64>, Vec<f64>) {
    let n = nominal.dof();
    let (q, p) = x.split_at(n);
    let q_read = setup.quantise(q);
    let velocity: DVector<f64> = match previous {
        None => plant.mass_matrix(q).try_inverse().map_or_else(
            || DVector::from_element(n, f64::NAN),
            |inv| inv * DVector::from_column_slice(p),
        ),
        Some(previous) => DVector::from_fn(n, |j, _| (q_read[j] - previous[j]) / setup.period_s()),
    };
    let momenta = nominal.mass_matrix(&q_read) * velocity;
    let state = q_read
        .iter()
        .copied()
        .chain(momenta.iter().copied())
        .collect();
    (state, q_read)
}

/// What the controller of a run measures at one sample.
struct Reading {
    /// `(q̂, p̂)`.
    state: Vec<f64>,
    /// The distance from the equilibrium (for the cost).
    error: f64,
}

impl Run {
    fn new(x0: &[f64], inputs: usize) -> Self {
        Self {
            x: DVector::from_column_slice(x0),
            q_read: Vec::new(),
            pending: DVector::zeros(inputs),
            inside_since: None,
            cost: 0.0,
            peak_input: 0.0,
            blew_up: false,
            samples: 0,
            stopped: None,
            final_error: f64::NAN,
            block: Block::default(),
            trajectory: Trajectory::default(),
        }
    }

    fn running(&self) -> bool {
        !self.blew_up && self.stopped.is_none()
    }

    /// Records the last state with the last input (the end of a run).
    fn record_end(&mut self, t: f64, inputs: usize) {
        let last = self
            .trajectory
            .u
            .last()
            .cloned()
            .unwrap_or(vec![0.0; inputs]);
        self.trajectory.t_s.push(t);
        self.trajectory.x.push(self.x.as_slice().to_vec());
        self.trajectory.u.push(last);
    }

    /// Sample `k`: the distance, success so far, the early stop; then, if
    /// the run goes on, what its controller reads. `None`: it has ended.
    fn observe<M: ClosedLoop>(
        &mut self,
        model: &M,
        plant: &dyn MechanicalSystem,
        k: usize,
        setup: &LoopSetup,
    ) -> Option<Reading> {
        let (period, samples) = (setup.period_s(), setup.samples());
        let t = k as f64 * period;
        let inputs = model.plant().input_count();
        if is_blown_up(self.x.as_slice()) {
            self.blew_up = true;
            return None;
        }
        let error = distance(
            self.x.as_slice(),
            &model.equilibrium_near(self.x.as_slice()),
        );
        self.final_error = error;
        if error < setup.tolerance {
            self.inside_since.get_or_insert(t);
        } else {
            self.inside_since = None;
        }
        if k == 0 {
            self.block = Block::at(0, error);
        } else {
            self.block.farthest = self.block.farthest.max(error);
            self.block.nearest = self.block.nearest.min(error);
        }
        if setup.stop_early && k > 0 && k < samples && k - self.block.start >= setup.dwell_samples()
        {
            match settled(self, k, error, setup) {
                Some(succeeded) => {
                    // The rest of the horizon at the block's mean.
                    let per_sample = self.block.cost / (k - self.block.start) as f64;
                    self.cost += per_sample * (samples - k) as f64;
                    self.stopped = Some(k);
                    if !succeeded {
                        self.inside_since = None;
                    }
                    if setup.record {
                        self.record_end(t, inputs);
                    }
                    return None;
                }
                None => self.block = Block::at(k, error),
            }
        }
        if k == samples {
            if setup.record {
                self.record_end(t, inputs);
            }
            return None;
        }
        let previous = (k > 0).then_some(self.q_read.as_slice());
        let (state, q_read) = measure(model.plant(), plant, setup, self.x.as_slice(), previous);
        self.q_read = q_read;
        Some(Reading { state, error })
    }

    /// The controller's `u` at sample `k`: saturated, held (or delayed),
    /// its cost, then the real plant over one period.
    fn apply(
        &mut self,
        plant: &dyn MechanicalSystem,
        k: usize,
        u: DVector<f64>,
        error: f64,
        setup: &LoopSetup,
        u_star: &DVector<f64>,
    ) {
        let period = setup.period_s();
        let u = saturate(u, setup.torque_limit);
        if u.iter().any(|v| !v.is_finite()) {
            self.blew_up = true;
            return;
        }
        let applied = if setup.digital.delay {
            std::mem::replace(&mut self.pending, u)
        } else {
            u
        };
        let cost = period * (error * error + setup.rho * (&applied - u_star).norm_squared());
        self.cost += cost;
        self.block.cost += cost;
        self.samples += 1;
        self.peak_input = applied.iter().fold(self.peak_input, |a, v| a.max(v.abs()));
        if setup.record {
            self.trajectory.t_s.push(k as f64 * period);
            self.trajectory.x.push(self.x.as_slice().to_vec());
            self.trajectory.u.push(applied.as_slice().to_vec());
        }
        let substeps = setup.substeps();
        let h = period / substeps as f64;
        for _ in 0..substeps {
            self.x = rk4_step(plant, &self.x, &applied, h, |_| applied.clone());
        }
    }

    fn outcome(mut self, x0: &[f64], setup: &LoopSetup) -> RunOutcome {
        if self.blew_up && setup.record {
            self.trajectory.failure = Some(crate::sim::SimFailure::BlewUp {
                t_s: self.trajectory.t_s.last().copied().unwrap_or(0.0),
            });
        }
        let blew_up = self.blew_up;
        RunOutcome {
            x0: x0.to_vec(),
            succeeded: !blew_up && self.inside_since.is_some(),
            settling_time_s: self.inside_since.filter(|_| !blew_up),
            final_error: if blew_up {
                f64::INFINITY
            } else {
                self.final_error
            },
            cost: if blew_up { f64::INFINITY } else { self.cost },
            peak_input: self.peak_input,
            blew_up,
            samples: self.samples,
            stopped_at_s: self.stopped.map(|k| k as f64 * setup.period_s()),
            trajectory: setup.record.then_some(self.trajectory),
        }
    }
}

/// Every run from `x0s` under `controller` on the real `plant`, in
/// lockstep: one batched evaluation of the law per sample for all runs
/// still going. The law is the model's (nominal); only `plant` is real.
pub fn run_digital<M: ClosedLoop>(
    model: &M,
    controller: Controller,
    plant: &dyn MechanicalSystem,
    x0s: &[Vec<f64>],
    setup: &LoopSetup,
) -> Vec<RunOutcome> {
    let inputs = model.plant().input_count();
    let u_star = DVector::from_column_slice(&setup.u_star);
    let mut law = model.law(controller);
    let mut runs: Vec<Run> = x0s.iter().map(|x0| Run::new(x0, inputs)).collect();
    let mut measured = Vec::new();
    let mut active: Vec<(usize, f64)> = Vec::with_capacity(runs.len());
    for k in 0..=setup.samples() {
        measured.clear();
        active.clear();
        for (i, run) in runs.iter_mut().enumerate() {
            if !run.running() {
                continue;
            }
            if let Some(reading) = run.observe(model, plant, k, setup) {
                measured.extend_from_slice(&reading.state);
                active.push((i, reading.error));
            }
        }
        if active.is_empty() {
            break;
        }
        let controls = law.controls(&measured);
        for (&(i, error), u) in active.iter().zip(controls) {
            runs[i].apply(plant, k, u, error, setup, &u_star);
        }
    }
    runs.into_iter()
        .zip(x0s)
        .map(|(run, x0)| run.outcome(x0, setup))
        .collect()
}

/// One digital loop stepped in real time, a frame at a time (the
/// explorer's closed loop on a real plant): the measurements, the hold,
/// the saturation and the delay of [`run_digital`], with the same RK4
/// steps between samples, so that after `k` periods its state is the one
/// `run_digital` records at sample `k`. Time advances in whole periods:
/// what is left of a frame is carried to the next.
#[derive(Clone, Debug, PartialEq)]
pub struct LiveLoop {
    x: DVector<f64>,
    /// Samples taken so far (the next is sample `k`).
    k: usize,
    /// Time asked for but not yet run (less than a period), s.
    carried_s: f64,
    q_read: Vec<f64>,
    /// The control computed at the last sample (applied at this one when
    /// delayed).
    pending: DVector<f64>,
    /// The input held until the next sample.
    applied: DVector<f64>,
    blew_up: bool,
}

impl LiveLoop {
    /// A loop at `x0`, before its first sample, for a plant of `inputs`
    /// inputs.
    pub fn new(x0: &[f64], inputs: usize) -> Self {
        Self {
            x: DVector::from_column_slice(x0),
            k: 0,
            carried_s: 0.0,
            q_read: Vec::new(),
            pending: DVector::zeros(inputs),
            applied: DVector::zeros(inputs),
            blew_up: false,
        }
    }

    /// The real plant's state.
    pub fn state(&self) -> &[f64] {
        self.x.as_slice()
    }

    /// The input applied over the current period.
    pub fn input(&self) -> &[f64] {
        self.applied.as_slice()
    }

    /// The time of the state, s (a whole number of periods).
    pub fn t_s(&self, setup: &LoopSetup) -> f64 {
        self.k as f64 * setup.period_s()
    }

    /// Whether the state or an input became non-finite or blew up (the
    /// loop then stands still).
    pub fn blew_up(&self) -> bool {
        self.blew_up
    }

    /// Adds `dp` to the real plant's momenta (a push).
    pub fn push(&mut self, dp: &[f64]) {
        let n = self.x.len() / 2;
        for (p, d) in self.x.as_mut_slice()[n..].iter_mut().zip(dp) {
            *p += d;
        }
    }

    /// Runs the loop for `dt_s` more (whole periods; the rest is carried):
    /// at each sample the controller reads the real state through
    /// `setup`'s encoders and `nominal`'s `M`, `control` computes the law
    /// of the nominal model at that reading, and the real `plant` runs one
    /// period under the held (saturated, perhaps delayed) input.
    pub fn advance(
        &mut self,
        dt_s: f64,
        nominal: &dyn MechanicalSystem,
        plant: &dyn MechanicalSystem,
        setup: &LoopSetup,
        mut control: impl FnMut(&[f64]) -> DVector<f64>,
    ) {
        let period = setup.period_s();
        self.carried_s += dt_s.max(0.0);
        while self.carried_s >= period && !self.blew_up {
            self.carried_s -= period;
            self.sample(nominal, plant, setup, &mut control);
        }
    }

    fn sample(
        &mut self,
        nominal: &dyn MechanicalSystem,
        plant: &dyn MechanicalSystem,
        setup: &LoopSetup,
        control: &mut impl FnMut(&[f64]) -> DVector<f64>,
    ) {
        if is_blown_up(self.x.as_slice()) {
            self.blew_up = true;
            return;
        }
        let previous = (self.k > 0).then_some(self.q_read.as_slice());
        let (reading, q_read) = measure(nominal, plant, setup, self.x.as_slice(), previous);
        self.q_read = q_read;
        let u = saturate(control(&reading), setup.torque_limit);
        if u.iter().any(|v| !v.is_finite()) {
            self.blew_up = true;
            return;
        }
        self.applied = if setup.digital.delay {
            std::mem::replace(&mut self.pending, u)
        } else {
            u
        };
        let substeps = setup.substeps();
        let h = setup.period_s() / substeps as f64;
        for _ in 0..substeps {
            self.x = rk4_step(plant, &self.x, &self.applied, h, |_| self.applied.clone());
        }
        self.k += 1;
    }
}
