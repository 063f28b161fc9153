//! Basins of attraction: from every state of a grid over a 2-D slice of
//! `Ω`, the real plant under the neural controller and under the baseline
//! (with the torque limit, if any); each cell records whether its run
//! reaches `x*` within the horizon, and how fast. The runs of a grid are
//! stepped together ([`BatchSimulation`]: one batched forward pass per RK4
//! stage for all of them).

use serde::{Deserialize, Serialize};

use crate::model::{Evaluator, TrainedModel};
use crate::sim::{BatchSimulation, SimConfig, Trajectory};

/// What to compute.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BasinConfig {
    /// Indices into the state `(q, p)` of the slice's two axes; the other
    /// coordinates stay at `x*`.
    pub axes: (usize, usize),
    /// Grid points per axis (the grid spans `Ω` on both axes).
    pub per_axis: usize,
    /// Horizon, step, torque limit of every run.
    pub sim: SimConfig,
    /// A run reaches `x*` if it stays within this distance of it to the
    /// end of the horizon (the solved check's 0.01).
    pub tolerance: f64,
}

impl BasinConfig {
    /// Axes `(0, 1)`: the `(q, p)` plane of the pendulum, `(q1, q2)` at
    /// `p = 0` of the double pendulum; `per_axis` points per axis, 20 s as
    /// the solved check.
    pub fn new(per_axis: usize) -> Self {
        Self {
            axes: (0, 1),
            per_axis,
            sim: SimConfig {
                t_end_s: 20.0,
                record_every: 10,
                ..SimConfig::default()
            },
            tolerance: 0.01,
        }
    }
}

/// The basins over one slice.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BasinMap {
    pub axes: (usize, usize),
    pub per_axis: usize,
    pub x_range: (f64, f64),
    pub y_range: (f64, f64),
    /// Row-major from `y_range.0`: the run's first state of each cell.
    pub starts: Vec<Vec<f64>>,
    /// Per cell: the settling time under the neural controller, s (`None`:
    /// it does not reach `x*` within the horizon, or blows up).
    pub neural: Vec<Option<f64>>,
    /// The same under the baseline.
    pub baseline: Vec<Option<f64>>,
}

impl BasinMap {
    /// Share of the cells whose run reaches `x*`: (neural, baseline).
    pub fn fractions(&self) -> (f64, f64) {
        let share = |cells: &[Option<f64>]| {
            cells.iter().filter(|c| c.is_some()).count() as f64 / cells.len().max(1) as f64
        };
        (share(&self.neural), share(&self.baseline))
    }
}

/// A grid of starting states over a slice, row-major from its lower `y`.
struct Grid {
    states: Vec<Vec<f64>>,
    x_range: (f64, f64),
    y_range: (f64, f64),
}

fn grid_states(model: &TrainedModel, config: &BasinConfig) -> Grid {
    let (a, b) = config.axes;
    let lo = model.design.domain.lower();
    let hi = model.design.domain.upper();
    let base = model.design.x_star();
    let per_axis = config.per_axis.max(2);
    let at = |lo: f64, hi: f64, i: usize| lo + (hi - lo) * i as f64 / (per_axis - 1) as f64;
    let mut states = Vec::with_capacity(per_axis * per_axis);
    for row in 0..per_axis {
        for col in 0..per_axis {
            let mut x = base.clone();
            x[a] = at(lo[a], hi[a], col);
            x[b] = at(lo[b], hi[b], row);
            states.push(x);
        }
    }
    Grid {
        states,
        x_range: (lo[a], hi[a]),
        y_range: (lo[b], hi[b]),
    }
}

/// Settling time of a run that ends within `tolerance` of `x_star`.
fn settled(trajectory: &Trajectory, x_star: &[f64], tolerance: f64) -> Option<f64> {
    trajectory.settling_time(x_star, tolerance)
}

/// Simulates the grid of `config` under both controllers.
pub fn basin_map(model: &TrainedModel, config: &BasinConfig) -> BasinMap {
    let mut job = BasinJob::new(model.clone(), config.clone());
    while !job.advance(usize::MAX) {}
    job.finish()
}

/// [`basin_map`] as a job that advances a few integration steps at a time
/// (the explorer computes it in the background, within a time budget): the
/// neural runs first, then the baseline's.
pub struct BasinJob {
    model: TrainedModel,
    config: BasinConfig,
    grid: Grid,
    control: Evaluator,
    energy: Evaluator,
    neural: BatchSimulation,
    baseline: BatchSimulation,
}

impl BasinJob {
    pub fn new(model: TrainedModel, config: BasinConfig) -> Self {
        let grid = grid_states(&model, &config);
        let control = model.evaluator();
        Self {
            energy: control.clone(),
            control,
            neural: BatchSimulation::new(&grid.states, &config.sim),
            baseline: BatchSimulation::new(&grid.states, &config.sim),
            grid,
            model,
            config,
        }
    }

    /// Work done, in [0, 1].
    pub fn progress(&self) -> f64 {
        0.5 * (self.neural.progress() + self.baseline.progress())
    }

    /// Takes up to `max_steps` integration steps; returns whether both
    /// controllers' runs have finished.
    pub fn advance(&mut self, max_steps: usize) -> bool {
        if !self.neural.is_finished() {
            self.neural
                .advance_neural(&mut self.control, &mut self.energy, max_steps);
            return false;
        }
        self.baseline
            .advance_baseline(&self.model.system, &self.model.design, max_steps)
    }

    /// The map; call once `advance` has returned `true` (earlier, the
    /// unfinished runs count as not reaching `x*`).
    pub fn finish(self) -> BasinMap {
        let x_star = self.model.design.x_star();
        let tolerance = self.config.tolerance;
        let times = |batch: BatchSimulation| -> Vec<Option<f64>> {
            batch
                .runs()
                .iter()
                .map(|run| {
                    run.is_finished()
                        .then(|| settled(run.trajectory(), &x_star, tolerance))
                        .flatten()
                })
                .collect()
        };
        BasinMap {
            axes: self.config.axes,
            per_axis: self.config.per_axis.max(2),
            x_range: self.grid.x_range,
            y_range: self.grid.y_range,
            neural: times(self.neural),
            baseline: times(self.baseline),
            starts: self.grid.states,
        }
    }
}
