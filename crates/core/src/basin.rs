//! Basins of attraction, for every plant family ([`ClosedLoop`]): from
//! every state of a grid over a 2-D slice of `Ω`, the real plant under the neural controller and under the baseline
//! (with the torque limit, if any); each cell records whether its run
//! reaches `x*` within the horizon, and how fast. The runs of a grid are
//! stepped together in chunks ([`BatchSimulation`]: one batched forward
//! pass per RK4 stage for a chunk), the chunks in parallel natively, and a
//! run ends once it has arrived ([`crate::closed_loop::arrived`]).

use serde::{Deserialize, Serialize};

use crate::check::verdict::FINAL_STATE_TOLERANCE;
use crate::closed_loop::{advance, advance_until_arrived, settling_time, ClosedLoop, Controller};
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
    /// Runs end once they have arrived ([`crate::closed_loop::arrived`])
    /// rather than at the horizon: the same map, a fraction of the work.
    #[serde(default)]
    pub stop_on_arrival: bool,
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
            tolerance: FINAL_STATE_TOLERANCE,
            stop_on_arrival: true,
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

/// Cells per chunk: the runs of a chunk are stepped together (one batched
/// forward pass per RK4 stage); natively the chunks run in parallel.
const CHUNK_CELLS: usize = 64;

/// [`basin_map`] as a job that advances a few integration steps at a time
/// (the explorer computes it in the background, within a time budget): the
/// neural runs first, then the baseline's.
pub struct BasinJob<M: ClosedLoop> {
    model: M,
    config: BasinConfig,
    grid: Grid,
    neural: Vec<BatchSimulation>,
    baseline: Vec<BatchSimulation>,
}

impl<M: ClosedLoop> BasinJob<M> {
    pub fn new(model: M, config: BasinConfig) -> Self {
        let grid = grid_states(&model, &config);
        let chunks = || {
            grid.states
                .chunks(CHUNK_CELLS)
                .map(|states| BatchSimulation::new(states, &config.sim))
                .collect::<Vec<_>>()
        };
        Self {
            neural: chunks(),
            baseline: chunks(),
            grid,
            model,
            config,
        }
    }

    /// The baseline's runs alone (the map's `neural` stays empty): the
    /// underactuated check's LQR column beside an analytic baseline.
    pub fn baseline_only(model: M, config: BasinConfig) -> Self {
        let mut job = Self::new(model, config);
        job.neural.clear();
        job
    }

    /// Advances every chunk of `controller`'s runs by up to `max_steps`
    /// (natively in parallel); whether all have finished.
    fn advance_chunks(&mut self, controller: Controller, max_steps: usize) -> bool {
        let (model, tolerance, early) = (
            &self.model,
            self.config.tolerance,
            self.config.stop_on_arrival,
        );
        let chunks = match controller {
            Controller::Neural => &mut self.neural,
            Controller::Baseline => &mut self.baseline,
        };
        let step = |batch: &mut BatchSimulation| {
            if early {
                advance_until_arrived(model, controller, batch, max_steps, tolerance)
            } else {
                advance(model, controller, batch, max_steps)
            }
        };
        #[cfg(not(target_arch = "wasm32"))]
        {
            use rayon::prelude::*;
            chunks
                .par_iter_mut()
                .map(step)
                .collect::<Vec<bool>>()
                .into_iter()
                .all(|done| done)
        }
        #[cfg(target_arch = "wasm32")]
        {
            // One chunk per piece, the first unfinished: a piece of every
            // chunk at once (25 ms for 289 cells) outlasted the analysis
            // slice it ran in, and the live check beside it starved. The
            // chunks are independent, so the map is the same.
            if let Some(chunk) = chunks.iter_mut().find(|c| !c.is_finished()) {
                let _: bool = step(chunk);
            }
            chunks.iter().all(BatchSimulation::is_finished)
        }
    }
}

impl<M: ClosedLoop> Job for BasinJob<M> {
    type Output = BasinMap;

    fn progress(&self) -> f64 {
        let mean = |chunks: &[BatchSimulation]| {
            chunks.iter().map(BatchSimulation::progress).sum::<f64>() / chunks.len().max(1) as f64
        };
        if self.neural.is_empty() {
            return mean(&self.baseline);
        }
        0.5 * (mean(&self.neural) + mean(&self.baseline))
    }

    /// Takes up to `max_steps` integration steps; returns whether both
    /// controllers' runs have finished.
    fn advance(&mut self, max_steps: usize) -> bool {
        if !self.neural.iter().all(BatchSimulation::is_finished) {
            self.advance_chunks(Controller::Neural, max_steps);
            return false;
        }
        self.advance_chunks(Controller::Baseline, max_steps)
    }

    /// The map (the unfinished runs count as not reaching `x*`).
    fn finish(self) -> BasinMap {
        let tolerance = self.config.tolerance;
        let model = &self.model;
        let times = |chunks: Vec<BatchSimulation>| -> Vec<Option<f64>> {
            chunks
                .iter()
                .flat_map(BatchSimulation::runs)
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
