//! Analyses of the current model that are too slow for one frame: the
//! landscape maps, closed-loop trajectories over them and the live SPEC §7
//! metrics. Each is a job over a snapshot of the model that advances in
//! small pieces within a time budget per frame, so the frame rate holds.

use web_time::{Duration, Instant};

use crate::check::{
    evaluation_grid, grid_values, CheckConfig, FINAL_STATE_TOLERANCE, GRADIENT_TOLERANCE,
    MATCHING_TOLERANCE,
};
use crate::design::spec_initial_offsets;
use crate::model::{baseline_control, baseline_energy, TrainedModel};
use crate::sim::{distance, simulate, SimConfig};

use super::state::{Settings, Slice};

/// Grid points per axis of the landscape maps.
pub const MAP_RESOLUTION: usize = 48;
/// Points evaluated per piece of a grid job.
const GRID_CHUNK: usize = 96;
/// Simulated time per piece of a trajectory job, s.
const SIM_CHUNK_S: f64 = 0.1;

/// The landscape over one 2-D slice of the state space.
#[derive(Clone, Debug)]
pub struct LandscapeMap {
    pub at_step: u64,
    pub axes: (usize, usize),
    pub x_range: (f64, f64),
    pub y_range: (f64, f64),
    /// Row-major, row 0 at `y_range.0`; `MAP_RESOLUTION²` values.
    pub h_d: Vec<f64>,
    /// `|(I + J1) ∂H_d/∂p - ∂H/∂p|` per point.
    pub matching: Vec<f64>,
    /// `λ_min(∇²H_d)` per point.
    pub lyap_min_eig: Vec<f64>,
    /// Closed-loop trajectories from SPEC §7's initial conditions,
    /// projected onto the slice.
    pub trajectories: Vec<Vec<[f64; 2]>>,
    pub x_star: [f64; 2],
}

struct MapJob {
    model: TrainedModel,
    at_step: u64,
    axes: (usize, usize),
    x_range: (f64, f64),
    y_range: (f64, f64),
    points: Vec<f64>,
    cursor: usize,
    h_d: Vec<f64>,
    matching: Vec<f64>,
    lyap_min_eig: Vec<f64>,
    rollouts: Vec<Rollout>,
}

/// A closed-loop run that advances a piece at a time.
struct Rollout {
    x: Vec<f64>,
    t_s: f64,
    t_end_s: f64,
    neural: bool,
    /// Recorded states (every `record_every` steps).
    path: Vec<Vec<f64>>,
    record_every: usize,
    settled_since: Option<f64>,
    failed: bool,
}

impl Rollout {
    fn new(x0: Vec<f64>, t_end_s: f64, neural: bool, record_every: usize) -> Self {
        Self {
            record_every,
            path: vec![x0.clone()],
            x: x0,
            t_s: 0.0,
            t_end_s,
            neural,
            settled_since: None,
            failed: false,
        }
    }

    fn done(&self) -> bool {
        self.failed || self.t_s >= self.t_end_s - 1e-9
    }

    /// Simulates one piece with `sim::simulate`, keeping track of settling.
    fn advance(&mut self, model: &TrainedModel, evaluator: &mut crate::model::Evaluator) {
        let x_star = model.design.x_star();
        let chunk = SIM_CHUNK_S.min(self.t_end_s - self.t_s);
        let config = SimConfig {
            t_end_s: chunk,
            record_every: self.record_every,
            ..SimConfig::default()
        };
        let traj = if self.neural {
            simulate(
                &model.system,
                &self.x,
                &config,
                |x| evaluator.control(x),
                |_| 0.0,
            )
        } else {
            simulate(
                &model.system,
                &self.x,
                &config,
                |x| baseline_control(&model.system, &model.design, x),
                |x| baseline_energy(&model.system, &model.design, x),
            )
        };
        if traj.failure.is_some() {
            self.failed = true;
            return;
        }
        for (t, x) in traj.t_s.iter().zip(&traj.x).skip(1) {
            let t_abs = self.t_s + t;
            if distance(x, &x_star) < FINAL_STATE_TOLERANCE {
                self.settled_since.get_or_insert(t_abs);
            } else {
                self.settled_since = None;
            }
            self.path.push(x.clone());
        }
        if let Some(last) = traj.x.last() {
            self.x.clone_from(last);
        }
        self.t_s += chunk;
    }

    fn final_error(&self, x_star: &[f64]) -> f64 {
        if self.failed {
            f64::INFINITY
        } else {
            distance(&self.x, x_star)
        }
    }
}

/// One closed-loop case of the live check.
#[derive(Clone, Debug)]
pub struct CaseResult {
    pub x0: Vec<f64>,
    pub final_error: f64,
    pub settling_time_s: Option<f64>,
    pub baseline_final_error: f64,
    pub baseline_settling_time_s: Option<f64>,
}

impl CaseResult {
    pub fn passed(&self) -> bool {
        self.final_error < FINAL_STATE_TOLERANCE
    }
}

/// The SPEC §7 metrics of one model, as `check::check` defines them.
#[derive(Clone, Debug)]
pub struct LiveMetrics {
    pub at_step: u64,
    pub grid_points: usize,
    pub matching_relative_rms: f64,
    pub grad_norm_at_star: f64,
    pub minimiser_offset_cells: f64,
    pub points_not_above_star: usize,
    pub hessian_min_eig_at_star: f64,
    pub psd_fraction: f64,
    pub lyapunov_ok: bool,
    pub cases: Vec<CaseResult>,
    /// Wall time the whole computation took, s.
    pub took_s: f64,
}

impl LiveMetrics {
    pub fn matching_ok(&self) -> bool {
        self.matching_relative_rms < MATCHING_TOLERANCE
    }
    pub fn equilibrium_ok(&self) -> bool {
        self.grad_norm_at_star < GRADIENT_TOLERANCE && self.minimiser_offset_cells <= 1.0 + 1e-9
    }
    pub fn closed_loop_ok(&self) -> bool {
        self.cases.iter().all(CaseResult::passed)
    }
    pub fn passed(&self) -> bool {
        self.matching_ok() && self.equilibrium_ok() && self.lyapunov_ok && self.closed_loop_ok()
    }
}

struct MetricsJob {
    model: TrainedModel,
    at_step: u64,
    started: Instant,
    per_axis: usize,
    grid: Vec<f64>,
    cursor: usize,
    residual_sq: f64,
    reference_sq: f64,
    min_value: f64,
    minimiser: Vec<f64>,
    star_h_d: f64,
    grad_norm_at_star: f64,
    hessian_min_eig_at_star: f64,
    points_not_above_star: usize,
    psd_count: usize,
    rollouts: Vec<(Rollout, Rollout)>,
    rollout_cursor: usize,
}

/// Every background analysis and its latest results.
pub struct Analysis {
    pub map: Option<LandscapeMap>,
    map_job: Option<MapJob>,
    map_started: Option<Instant>,
    pub metrics: Option<LiveMetrics>,
    metrics_job: Option<MetricsJob>,
    /// Whether the live check runs (it costs a little every frame).
    pub metrics_enabled: bool,
    evaluator: Option<crate::model::Evaluator>,
}

impl Default for Analysis {
    fn default() -> Self {
        Self {
            map: None,
            map_job: None,
            map_started: None,
            metrics: None,
            metrics_job: None,
            metrics_enabled: true,
            evaluator: None,
        }
    }
}

/// Time between map refreshes while training, s.
const MAP_REFRESH_S: f64 = 0.6;

impl Analysis {
    /// Drops work on an outdated model (the design or system changed).
    pub fn invalidate(&mut self) {
        self.map_job = None;
        self.metrics_job = None;
        self.map = None;
        self.metrics = None;
        self.map_started = None;
    }

    /// Forces the map to be recomputed soon (a new slice was chosen).
    pub fn refresh_map(&mut self) {
        self.map_job = None;
        self.map_started = None;
    }

    /// Does up to `budget` of work. `model` is called only to start a job.
    pub fn advance(
        &mut self,
        model: impl Fn() -> TrainedModel,
        step: u64,
        settings: &Settings,
        budget: Duration,
    ) {
        let start = Instant::now();
        let due = self
            .map_started
            .is_none_or(|t| t.elapsed().as_secs_f64() >= MAP_REFRESH_S);
        let stale = self.map.as_ref().is_none_or(|m| m.at_step != step);
        if self.map_job.is_none() && due && stale {
            self.map_job = Some(MapJob::new(model(), step, settings.slice));
            self.map_started = Some(Instant::now());
        }
        if self.metrics_enabled && self.metrics_job.is_none() {
            let stale = self.metrics.as_ref().is_none_or(|m| m.at_step != step);
            if stale {
                self.metrics_job = Some(MetricsJob::new(model(), step));
            }
        }
        // Alternate pieces so both make progress.
        let mut turn = 0;
        while start.elapsed() < budget {
            let map_busy = self.map_job.is_some();
            let metrics_busy = self.metrics_job.is_some();
            if !map_busy && !metrics_busy {
                break;
            }
            if (turn % 3 != 2 && map_busy) || !metrics_busy {
                if let Some(job) = self.map_job.as_mut() {
                    let evaluator = self.evaluator.get_or_insert_with(|| job.model.evaluator());
                    if job.advance(evaluator) {
                        self.map = self.map_job.take().map(MapJob::finish);
                        self.evaluator = None;
                    }
                }
            } else if let Some(job) = self.metrics_job.as_mut() {
                if job.advance() {
                    self.metrics = self.metrics_job.take().map(MetricsJob::finish);
                }
            }
            turn += 1;
        }
    }

    /// Progress of the live check in [0, 1], if one is running.
    pub fn metrics_progress(&self) -> Option<f64> {
        self.metrics_job.as_ref().map(MetricsJob::progress)
    }
}

impl MapJob {
    fn new(model: TrainedModel, at_step: u64, slice: Slice) -> Self {
        let n = model.dof();
        let axes = slice.axes(n);
        let lo = model.design.domain.lower();
        let hi = model.design.domain.upper();
        let base = model.design.x_star();
        let x_range = (lo[axes.0], hi[axes.0]);
        let y_range = (lo[axes.1], hi[axes.1]);
        let res = MAP_RESOLUTION;
        let mut points = Vec::with_capacity(res * res * 2 * n);
        for row in 0..res {
            for col in 0..res {
                let mut x = base.clone();
                x[axes.0] = x_range.0 + (x_range.1 - x_range.0) * col as f64 / (res - 1) as f64;
                x[axes.1] = y_range.0 + (y_range.1 - y_range.0) * row as f64 / (res - 1) as f64;
                points.extend(x);
            }
        }
        // Trajectories start on the slice so that they are drawn where they
        // begin: SPEC §7 offsets for the pendulum, slice-plane offsets else.
        let t_end_s = if n == 1 { 5.0 } else { 8.0 };
        let offsets: Vec<Vec<f64>> = if n == 1 {
            spec_initial_offsets(1).into_iter().take(4).collect()
        } else {
            [
                (0.6, 0.6),
                (-0.6, -0.6),
                (0.6, -0.6),
                (-0.6, 0.6),
                (0.0, 0.7),
            ]
            .iter()
            .map(|(a, b)| {
                let mut o = vec![0.0; 2 * n];
                o[axes.0] = *a;
                o[axes.1] = *b;
                o
            })
            .collect()
        };
        let rollouts = offsets
            .iter()
            .map(|o| Rollout::new(model.design.state_from_offset(o), t_end_s, true, 5))
            .collect();
        Self {
            at_step,
            axes,
            x_range,
            y_range,
            points,
            cursor: 0,
            h_d: vec![],
            matching: vec![],
            lyap_min_eig: vec![],
            rollouts,
            model,
        }
    }

    /// One piece of work; `true` when finished.
    fn advance(&mut self, evaluator: &mut crate::model::Evaluator) -> bool {
        let n = self.model.dof();
        let d = 2 * n;
        let total = self.points.len() / d;
        if self.cursor < total {
            let end = (self.cursor + GRID_CHUNK).min(total);
            let chunk = &self.points[self.cursor * d..end * d];
            let values = grid_values(&self.model, chunk, true);
            let a = self.model.design.interconnection();
            for k in 0..end - self.cursor {
                let mut norm_sq = 0.0;
                for i in 0..n {
                    let mut r = -values.h_grad[k * d + n + i];
                    for j in 0..n {
                        r += a[(i, j)] * values.h_d_grad[k * d + n + j];
                    }
                    norm_sq += r * r;
                }
                self.matching.push(norm_sq.sqrt());
            }
            self.h_d.extend(values.h_d);
            self.lyap_min_eig.extend(values.hess_min_eig);
            self.cursor = end;
            return false;
        }
        match self.rollouts.iter_mut().find(|r| !r.done()) {
            Some(rollout) => {
                rollout.advance(&self.model, evaluator);
                false
            }
            None => true,
        }
    }

    fn finish(self) -> LandscapeMap {
        let (a, b) = self.axes;
        let x_star = self.model.design.x_star();
        LandscapeMap {
            at_step: self.at_step,
            axes: self.axes,
            x_range: self.x_range,
            y_range: self.y_range,
            h_d: self.h_d,
            matching: self.matching,
            lyap_min_eig: self.lyap_min_eig,
            trajectories: self
                .rollouts
                .iter()
                .map(|r| r.path.iter().map(|x| [x[a], x[b]]).collect())
                .collect(),
            x_star: [x_star[a], x_star[b]],
        }
    }
}

impl MetricsJob {
    fn new(model: TrainedModel, at_step: u64) -> Self {
        let n = model.dof();
        let config = CheckConfig::default_for(n);
        let grid = evaluation_grid(&model, config.grid_per_axis);
        let x_star = model.design.x_star();
        let mut evaluator = model.evaluator();
        let star = evaluator.desired_energy(&x_star);
        let rollouts = config
            .initial_offsets
            .iter()
            .map(|o| {
                let x0 = model.design.state_from_offset(o);
                (
                    Rollout::new(x0.clone(), config.sim.t_end_s, true, 1),
                    Rollout::new(x0, config.sim.t_end_s, false, 1),
                )
            })
            .collect();
        Self {
            at_step,
            started: Instant::now(),
            per_axis: config.grid_per_axis,
            grid,
            cursor: 0,
            residual_sq: 0.0,
            reference_sq: 0.0,
            min_value: star.h_d,
            minimiser: x_star,
            star_h_d: star.h_d,
            grad_norm_at_star: star.h_d_grad.norm(),
            hessian_min_eig_at_star: star.h_d_hess.clone().symmetric_eigenvalues().min(),
            points_not_above_star: 0,
            psd_count: 0,
            rollouts,
            rollout_cursor: 0,
            model,
        }
    }

    fn progress(&self) -> f64 {
        let d = 2 * self.model.dof();
        let grid_total = (self.grid.len() / d).max(1) as f64;
        let grid_part = self.cursor as f64 / grid_total;
        let sims: f64 = self
            .rollouts
            .iter()
            .map(|(a, b)| (a.t_s / a.t_end_s + b.t_s / b.t_end_s) * 0.5)
            .sum::<f64>()
            / self.rollouts.len().max(1) as f64;
        0.3 * grid_part + 0.7 * sims
    }

    /// One piece of work; `true` when finished. Mirrors `check::check`.
    fn advance(&mut self) -> bool {
        let n = self.model.dof();
        let d = 2 * n;
        let total = self.grid.len() / d;
        if self.cursor < total {
            let end = (self.cursor + GRID_CHUNK).min(total);
            let chunk = &self.grid[self.cursor * d..end * d];
            let values = grid_values(&self.model, chunk, true);
            let a = self.model.design.interconnection();
            let x_star = self.model.design.x_star();
            let cell: Vec<f64> = self
                .model
                .design
                .domain
                .half_width()
                .iter()
                .map(|h| 2.0 * h / (self.per_axis - 1) as f64)
                .collect();
            for k in 0..end - self.cursor {
                for i in 0..n {
                    let mut r = -values.h_grad[k * d + n + i];
                    for j in 0..n {
                        r += a[(i, j)] * values.h_d_grad[k * d + n + j];
                    }
                    self.residual_sq += r * r;
                    self.reference_sq += values.h_grad[k * d + n + i].powi(2);
                }
                let x = &chunk[k * d..(k + 1) * d];
                let on_star = x
                    .iter()
                    .zip(&x_star)
                    .zip(&cell)
                    .all(|((v, s), c)| (v - s).abs() < 1e-9 * c.max(1.0));
                if !on_star && values.h_d[k] <= self.star_h_d {
                    self.points_not_above_star += 1;
                }
                if values.h_d[k] < self.min_value {
                    self.min_value = values.h_d[k];
                    self.minimiser = x.to_vec();
                }
                if values.hess_min_eig.get(k).is_some_and(|m| *m >= -1e-9) {
                    self.psd_count += 1;
                }
            }
            self.cursor = end;
            return false;
        }
        let Some((neural, baseline)) = self.rollouts.get_mut(self.rollout_cursor) else {
            return true;
        };
        let mut evaluator = self.model.evaluator();
        if !neural.done() {
            neural.advance(&self.model, &mut evaluator);
        } else if !baseline.done() {
            baseline.advance(&self.model, &mut evaluator);
        } else {
            self.rollout_cursor += 1;
        }
        false
    }

    fn finish(self) -> LiveMetrics {
        let d = 2 * self.model.dof();
        let x_star = self.model.design.x_star();
        let cell: Vec<f64> = self
            .model
            .design
            .domain
            .half_width()
            .iter()
            .map(|h| 2.0 * h / (self.per_axis - 1) as f64)
            .collect();
        let minimiser_offset_cells = self
            .minimiser
            .iter()
            .zip(&x_star)
            .zip(&cell)
            .map(|((m, s), c)| (m - s).abs() / c)
            .fold(0.0, f64::max);
        let grid_points = self.grid.len() / d;
        let cases = self
            .rollouts
            .iter()
            .map(|(neural, baseline)| CaseResult {
                x0: neural.path.first().cloned().unwrap_or_default(),
                final_error: neural.final_error(&x_star),
                settling_time_s: if neural.failed {
                    None
                } else {
                    neural.settled_since
                },
                baseline_final_error: baseline.final_error(&x_star),
                baseline_settling_time_s: if baseline.failed {
                    None
                } else {
                    baseline.settled_since
                },
            })
            .collect();
        LiveMetrics {
            at_step: self.at_step,
            grid_points,
            matching_relative_rms: (self.residual_sq / self.reference_sq.max(1e-300)).sqrt(),
            grad_norm_at_star: self.grad_norm_at_star,
            minimiser_offset_cells,
            points_not_above_star: self.points_not_above_star,
            hessian_min_eig_at_star: self.hessian_min_eig_at_star,
            psd_fraction: self.psd_count as f64 / grid_points.max(1) as f64,
            lyapunov_ok: self.points_not_above_star == 0 && self.hessian_min_eig_at_star > 0.0,
            cases,
            took_s: self.started.elapsed().as_secs_f64(),
        }
    }
}
