//! Basins of attraction, for every plant family ([`ClosedLoop`]): from
//! every state of a grid over a 2-D slice of `Ω`, the real plant under the neural controller and under the baseline
//! (with the torque limit, if any); each cell records whether its run
//! reaches `x*` within the horizon, and how fast. The runs of a grid are
//! stepped together ([`BatchSimulation`]: one batched forward pass per RK4
//! stage for all of them).

use serde::{Deserialize, Serialize};

use crate::closed_loop::{advance, settling_time, ClosedLoop, Controller};
use crate::job::{run_to_end, Job};
use crate::sim::{BatchSimulation, SimConfig};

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

fn grid_states<M: ClosedLoop>(model: &M, config: &BasinConfig) -> Grid {
    let (a, b) = config.axes;
    let (lo, hi) = model.state_bounds();
    let base = model.x_star();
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

/// Simulates the grid of `config` under both controllers.
pub fn basin_map<M: ClosedLoop>(model: &M, config: &BasinConfig) -> BasinMap {
    run_to_end(BasinJob::new(model.clone(), config.clone()))
}

/// [`basin_map`] as a job that advances a few integration steps at a time
/// (the explorer computes it in the background, within a time budget): the
/// neural runs first, then the baseline's.
pub struct BasinJob<M: ClosedLoop> {
    model: M,
    config: BasinConfig,
    grid: Grid,
    neural: BatchSimulation,
    baseline: BatchSimulation,
}

impl<M: ClosedLoop> BasinJob<M> {
    pub fn new(model: M, config: BasinConfig) -> Self {
        let grid = grid_states(&model, &config);
        Self {
            neural: BatchSimulation::new(&grid.states, &config.sim),
            baseline: BatchSimulation::new(&grid.states, &config.sim),
            grid,
            model,
            config,
        }
    }
}

impl<M: ClosedLoop> Job for BasinJob<M> {
    type Output = BasinMap;

    fn progress(&self) -> f64 {
        0.5 * (self.neural.progress() + self.baseline.progress())
    }

    /// Takes up to `max_steps` integration steps; returns whether both
    /// controllers' runs have finished.
    fn advance(&mut self, max_steps: usize) -> bool {
        if !self.neural.is_finished() {
            advance(&self.model, Controller::Neural, &mut self.neural, max_steps);
            return false;
        }
        advance(
            &self.model,
            Controller::Baseline,
            &mut self.baseline,
            max_steps,
        )
    }

    /// The map (the unfinished runs count as not reaching `x*`).
    fn finish(self) -> BasinMap {
        let tolerance = self.config.tolerance;
        let model = &self.model;
        let times = |batch: BatchSimulation| -> Vec<Option<f64>> {
            batch
                .runs()
                .iter()
                .map(|run| {
                    run.is_finished()
                        .then(|| settling_time(model, run.trajectory(), tolerance))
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
