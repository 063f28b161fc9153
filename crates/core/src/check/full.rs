//! What "solved" means for the paper's fully actuated plants (SPEC §7,
//! docs/METHOD.md §7), measured on an evaluation grid over `Ω` that is not
//! the training set, and in closed loop on the real plant.

use serde::{Deserialize, Serialize};

use crate::check::verdict::{
    mark, time_text, Criterion, Verdict, FINAL_STATE_TOLERANCE, GRADIENT_TOLERANCE,
    MATCHING_TOLERANCE,
};
use crate::closed_loop::{self, box_grid, Controller};
use crate::design::spec_initial_offsets;
use crate::job::{run_to_end, Job};
use crate::model::{Evaluator, TrainedModel};
use crate::nn::kernel::{gradient_channel, hessian_channel, Order, Workspace, VALUE_CHANNEL};
use crate::sim::{distance, BatchSimulation, SimConfig, Trajectory};

/// Settings of a check.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckConfig {
    /// Grid points per state coordinate (odd, so a centred `x*` is on it).
    pub grid_per_axis: usize,
    /// Instead of the grid, this many states drawn uniformly from `Ω`
    /// with a fixed seed of their own (not the training points): where a
    /// grid is unaffordable (n ≥ 3: 13⁶ = 4.8 million states).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sample_points: Option<usize>,
    pub sim: SimConfig,
    /// Initial conditions as offsets in fractions of `Ω`'s half-widths.
    pub initial_offsets: Vec<Vec<f64>>,
}

impl CheckConfig {
    pub fn default_for(n: usize) -> Self {
        Self {
            grid_per_axis: if n == 1 { 61 } else { 13 },
            sample_points: (n > 2).then_some(CHECK_SAMPLE_POINTS),
            sim: SimConfig {
                t_end_s: if n == 1 { 20.0 } else { 30.0 },
                ..SimConfig::default()
            },
            initial_offsets: spec_initial_offsets(n),
        }
    }
}

/// One closed-loop run of the check, neural and baseline.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClosedLoopCase {
    pub x0: Vec<f64>,
    pub final_error: f64,
    pub settling_time_s: Option<f64>,
    pub baseline_final_error: f64,
    pub baseline_settling_time_s: Option<f64>,
    pub peak_torque: f64,
    pub baseline_peak_torque: f64,
    pub blew_up: bool,
    pub passed: bool,
}

/// What a live check whose grid failed says of its closed loop.
pub const SKIPPED_RUNS: &str =
    "not run: a criterion on the grid fails, so the runs could not make the check pass";

/// States of the sampled check (n ≥ 3).
pub const CHECK_SAMPLE_POINTS: usize = 20_000;

/// The sampled check's own seed: its states are not the training points
/// (those come from the training seed's stream).
const CHECK_SAMPLE_SEED: u64 = 0x00c0_ffee_5eed_0007;

/// Every SPEC §7 metric.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckReport {
    pub grid_points: usize,
    /// RMS of the matching residual over RMS of `∂H/∂p`.
    pub matching_relative_rms: f64,
    /// The same over the grid points inside `Ω` (no coordinate on a face):
    /// where the residual lives (reported, not required).
    #[serde(default)]
    pub matching_interior_relative_rms: f64,
    pub grad_norm_at_star: f64,
    /// Distance (per coordinate, in grid cells) of the grid minimiser of
    /// `H_d` from `x*`.
    pub minimiser_offset_cells: f64,
    pub minimiser: Vec<f64>,
    /// `H_d(x) > H_d(x*)` at every other grid point.
    pub strict_minimum: bool,
    /// Grid points where `H_d(x) ≤ H_d(x*)` (x* excluded).
    pub points_not_above_star: usize,
    pub hessian_min_eig_at_star: f64,
    /// Fraction of the grid where `∇²H_d ⪰ 0` (reported, not required).
    pub psd_fraction: f64,
    pub closed_loop: Vec<ClosedLoopCase>,
    /// A live check whose grid failed: the closed-loop runs, which could
    /// not make it pass, were not made (`closed_loop` is empty).
    #[serde(default)]
    pub closed_loop_skipped: bool,
    /// `max Re σ(F_d(x*) ∇²H_d(x*))`, s⁻¹: the slowest mode of the closed
    /// loop linearised at `x*` (what the optional rate residual bounds);
    /// reported, not required.
    #[serde(default)]
    pub rate_at_star: f64,
    /// The same for the baseline.
    #[serde(default)]
    pub baseline_rate_at_star: f64,
    pub matching_ok: bool,
    pub equilibrium_ok: bool,
    pub lyapunov_ok: bool,
    pub closed_loop_ok: bool,
    pub passed: bool,
}

/// Evaluation grid: `per_axis` points per coordinate spanning `Ω`.
pub(crate) fn evaluation_grid(model: &TrainedModel, per_axis: usize) -> Vec<f64> {
    box_grid(
        &model.design.domain.lower(),
        &model.design.domain.upper(),
        per_axis,
    )
}

/// The check's states: the grid, or the held-out sample of `Ω`.
fn evaluation_states(model: &TrainedModel, config: &CheckConfig) -> Vec<f64> {
    match config.sample_points {
        Some(count) => {
            let (lower, upper) = (model.design.domain.lower(), model.design.domain.upper());
            let mut rng = crate::nn::rng::seeded_rng(CHECK_SAMPLE_SEED);
            let mut x = Vec::with_capacity(count * lower.len());
            for _ in 0..count {
                for (lo, hi) in lower.iter().zip(&upper) {
                    x.push(lo + crate::nn::rng::uniform01(&mut rng) * (hi - lo));
                }
            }
            x
        }
        None => evaluation_grid(model, config.grid_per_axis),
    }
}

/// Chunked evaluation of `H_d` and its derivatives over many points.
pub struct GridValues {
    pub h_d: Vec<f64>,
    /// `points × 2n`.
    pub h_d_grad: Vec<f64>,
    /// `∂H/∂x` of the plant, `points × 2n`.
    pub h_grad: Vec<f64>,
    /// Smallest eigenvalue of `∇²H_d` (if requested).
    pub hess_min_eig: Vec<f64>,
}

impl GridValues {
    /// Component `i` of the matching residual `(I + J1) ∂H_d/∂p − ∂H/∂p`
    /// at point `k`; `a` is the design's `I + J1`.
    pub fn matching_residual(&self, a: &nalgebra::DMatrix<f64>, k: usize, i: usize) -> f64 {
        let n = a.nrows();
        let d = 2 * n;
        let mut r = -self.h_grad[k * d + n + i];
        for j in 0..n {
            r += a[(i, j)] * self.h_d_grad[k * d + n + j];
        }
        r
    }
}

pub fn grid_values(model: &TrainedModel, x: &[f64], with_hessian: bool) -> GridValues {
    let d = 2 * model.dof();
    let points = x.len() / d;
    let (theta_h, _) = model.nets.split(&model.theta);
    let order = if with_hessian {
        Order::Hessian
    } else {
        Order::Gradient
    };
    let mut ws = Workspace::default();
    let mut values = GridValues {
        h_d: Vec::with_capacity(points),
        h_d_grad: Vec::with_capacity(points * d),
        h_grad: Vec::with_capacity(points * d),
        hess_min_eig: vec![],
    };
    const CHUNK: usize = 2048;
    let mut hess = nalgebra::DMatrix::zeros(d, d);
    for start in (0..points).step_by(CHUNK) {
        let end = (start + CHUNK).min(points);
        let chunk = &x[start * d..end * d];
        model.nets.h_a.forward(theta_h, chunk, order, &mut ws);
        for k in 0..end - start {
            let e = model.system.plant().energy(&chunk[k * d..(k + 1) * d]);
            values.h_d.push(e.h + ws.output(VALUE_CHANNEL, k, 0));
            for j in 0..d {
                values
                    .h_d_grad
                    .push(e.h_grad[j] + ws.output(gradient_channel(j), k, 0));
                values.h_grad.push(e.h_grad[j]);
            }
            if with_hessian {
                for i in 0..d {
                    for j in 0..d {
                        hess[(i, j)] = e.h_hess[(i, j)] + ws.output(hessian_channel(d, i, j), k, 0);
                    }
                }
                values
                    .hess_min_eig
                    .push(hess.clone().symmetric_eigenvalues().min());
            }
        }
    }
    values
}

/// Runs every SPEC §7 check.
pub fn check(model: &TrainedModel, config: &CheckConfig) -> CheckReport {
    run_to_end(CheckJob::new(model.clone(), config.clone()))
}

/// Grid points evaluated per piece of a `CheckJob`.
const GRID_PIECE_POINTS: usize = 96;

/// The SPEC §7 check as a job that advances one small piece at a time, so
/// the explorer can run it within a frame budget. `check` runs the same
/// job to the end, so both report identical numbers.
pub struct CheckJob {
    model: TrainedModel,
    config: CheckConfig,
    grid: Vec<f64>,
    /// Grid points done.
    cursor: usize,
    residual_sq: f64,
    reference_sq: f64,
    interior_residual_sq: f64,
    interior_reference_sq: f64,
    star_h_d: f64,
    grad_norm_at_star: f64,
    hessian_min_eig_at_star: f64,
    min_value: f64,
    minimiser: Vec<f64>,
    points_not_above_star: usize,
    psd_count: usize,
    /// The neural runs from every initial condition, stepped together
    /// (one batched forward pass per RK4 stage), then the baseline's.
    neural_runs: BatchSimulation,
    baseline_runs: BatchSimulation,
    rate_at_star: f64,
    baseline_rate_at_star: f64,
    /// Ends after the grid when one of its criteria fails ([`CheckJob::live`]).
    skip_runs_after_failing_grid: bool,
}

/// The slowest linearised mode at `x*`, s⁻¹, of the neural closed loop and
/// of the baseline's (NaN if not computable).
fn rates_at_star(model: &TrainedModel, evaluator: &mut Evaluator) -> (f64, f64) {
    let x_star = model.design.x_star();
    let n = model.dof();
    let slowest = |m: nalgebra::DMatrix<f64>| {
        crate::train::eig::max_real_eigenvalue(&m).map_or(f64::NAN, |(rho, _)| rho)
    };
    let star = evaluator.desired_energy(&x_star);
    let neural = slowest(evaluator.f_d(&x_star) * &star.h_d_hess);
    // Baseline: F_d⁰ = [[0, I], [-I, -(D + K_v)]], ∇²H_d⁰ = ∇²H with the
    // potential's Hessian replaced by G_d.
    let plant = model.system.plant();
    let mut hess = plant.energy(&x_star).h_hess;
    let potential_hess = plant.potential_hess(&x_star[..n]);
    let mut f_d = nalgebra::DMatrix::zeros(2 * n, 2 * n);
    for i in 0..n {
        f_d[(i, n + i)] = 1.0;
        f_d[(n + i, i)] = -1.0;
        for j in 0..n {
            hess[(i, j)] += model.design.g_d[(i, j)] - potential_hess[(i, j)];
            f_d[(n + i, n + j)] = -(model.system.damping()[(i, j)] + model.design.k_v[(i, j)]);
        }
    }
    (neural, slowest(f_d * hess))
}

impl CheckJob {
    pub fn new(model: TrainedModel, config: CheckConfig) -> Self {
        let grid = evaluation_states(&model, &config);
        let x_star = model.design.x_star();
        let mut evaluator = model.evaluator();
        let star = evaluator.desired_energy(&x_star);
        let x0s: Vec<Vec<f64>> = config
            .initial_offsets
            .iter()
            .map(|offset| model.design.state_from_offset(offset))
            .collect();
        let (rate_at_star, baseline_rate_at_star) = rates_at_star(&model, &mut evaluator);
        Self {
            rate_at_star,
            baseline_rate_at_star,
            grid,
            cursor: 0,
            residual_sq: 0.0,
            reference_sq: 0.0,
            interior_residual_sq: 0.0,
            interior_reference_sq: 0.0,
            star_h_d: star.h_d,
            grad_norm_at_star: star.h_d_grad.norm(),
            hessian_min_eig_at_star: star.h_d_hess.clone().symmetric_eigenvalues().min(),
            min_value: star.h_d,
            minimiser: x_star,
            points_not_above_star: 0,
            psd_count: 0,
            neural_runs: BatchSimulation::new(&x0s, &config.sim),
            baseline_runs: BatchSimulation::new(&x0s, &config.sim),
            model,
            config,
            skip_runs_after_failing_grid: false,
        }
    }

    /// The check as the explorer runs it while training: once a criterion
    /// of the grid fails, the job ends without the closed-loop runs (they
    /// could not make it pass, and they are most of its cost), and its
    /// report says they were skipped. The next snapshot is checked sooner.
    pub fn live(model: TrainedModel, config: CheckConfig) -> Self {
        Self {
            skip_runs_after_failing_grid: true,
            ..Self::new(model, config)
        }
    }

    pub fn model(&self) -> &TrainedModel {
        &self.model
    }

    /// Whether the grid is done and all its criteria pass: what is left
    /// are the closed-loop runs, which decide the check.
    pub fn passed_on_grid(&self) -> bool {
        self.cursor >= self.grid_points() && !self.failed_on_grid()
    }

    fn grid_points(&self) -> usize {
        self.grid.len() / (2 * self.model.dof())
    }

    /// Grid cell widths per coordinate (for a sample, those of a grid with
    /// as many states).
    fn cell(&self) -> Vec<f64> {
        let per_axis = match self.config.sample_points {
            Some(count) => ((count as f64)
                .powf(1.0 / (2 * self.model.dof()) as f64)
                .floor() as usize)
                .max(2),
            None => self.config.grid_per_axis,
        };
        self.model
            .design
            .domain
            .half_width()
            .iter()
            .map(|h| 2.0 * h / (per_axis - 1) as f64)
            .collect()
    }

    fn advance_grid(&mut self) {
        let n = self.model.dof();
        let d = 2 * n;
        let end = (self.cursor + GRID_PIECE_POINTS).min(self.grid_points());
        let chunk = &self.grid[self.cursor * d..end * d];
        let values = grid_values(&self.model, chunk, true);
        let design = &self.model.design;
        let a = design.interconnection();
        let (lower, upper) = (design.domain.lower(), design.domain.upper());
        let x_star = design.x_star();
        let cell = self.cell();
        for (k, x) in chunk.chunks_exact(d).enumerate() {
            // Matching residual (I + J1) ∂H_d/∂p − ∂H/∂p.
            let on_face = (0..d).any(|i| {
                let tolerance = 1e-9 * (upper[i] - lower[i]).abs().max(1.0);
                (x[i] - lower[i]).abs() <= tolerance || (x[i] - upper[i]).abs() <= tolerance
            });
            for i in 0..n {
                let r = values.matching_residual(&a, k, i);
                let reference = values.h_grad[k * d + n + i].powi(2);
                self.residual_sq += r * r;
                self.reference_sq += reference;
                if !on_face {
                    self.interior_residual_sq += r * r;
                    self.interior_reference_sq += reference;
                }
            }
            // Minimiser over grid ∪ {x*}, and strictness of the minimum.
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
    }

    /// What the grid has shown so far: matching, the equilibrium, the
    /// Lyapunov condition.
    fn grid_criteria(&self) -> GridCriteria {
        let x_star = self.model.design.x_star();
        let matching_relative_rms = (self.residual_sq / self.reference_sq.max(1e-300)).sqrt();
        let matching_interior_relative_rms =
            (self.interior_residual_sq / self.interior_reference_sq.max(1e-300)).sqrt();
        let minimiser_offset_cells = self
            .minimiser
            .iter()
            .zip(&x_star)
            .zip(&self.cell())
            .map(|((m, s), c)| (m - s).abs() / c)
            .fold(0.0, f64::max);
        GridCriteria {
            matching_relative_rms,
            matching_interior_relative_rms,
            minimiser_offset_cells,
            matching_ok: matching_relative_rms < MATCHING_TOLERANCE,
            equilibrium_ok: self.grad_norm_at_star < GRADIENT_TOLERANCE
                && minimiser_offset_cells <= 1.0 + 1e-9,
            lyapunov_ok: self.points_not_above_star == 0 && self.hessian_min_eig_at_star > 0.0,
        }
    }

    /// Whether the grid is done and one of its criteria fails already: the
    /// closed-loop runs cannot make the check pass (a caller that only
    /// needs to know whether it passes stops here).
    pub fn failed_on_grid(&self) -> bool {
        if self.cursor < self.grid_points() {
            return false;
        }
        let grid = self.grid_criteria();
        !(grid.matching_ok && grid.equilibrium_ok && grid.lyapunov_ok)
    }
}

/// The grid's part of the check.
struct GridCriteria {
    matching_relative_rms: f64,
    matching_interior_relative_rms: f64,
    minimiser_offset_cells: f64,
    matching_ok: bool,
    equilibrium_ok: bool,
    lyapunov_ok: bool,
}

/// Whether `model` passes the check: its report if it does; `None` as soon
/// as a criterion fails (the closed-loop runs are skipped when the grid
/// fails already, so a failing check costs a fraction of a whole one).
pub fn passes(model: &TrainedModel, config: &CheckConfig) -> Option<CheckReport> {
    let report = run_to_end(CheckJob::live(model.clone(), config.clone()));
    report.passed.then_some(report)
}

impl Job for CheckJob {
    type Output = CheckReport;

    /// Work done, in [0, 1] (the grid counts for 30 %, the runs for 70 %).
    fn progress(&self) -> f64 {
        let grid_part = self.cursor as f64 / self.grid_points().max(1) as f64;
        let runs_part = 0.5 * (self.neural_runs.progress() + self.baseline_runs.progress());
        0.3 * grid_part + 0.7 * runs_part
    }

    /// One piece: grid points, or up to `max_steps` steps of the runs.
    fn advance(&mut self, max_steps: usize) -> bool {
        if self.cursor < self.grid_points() {
            self.advance_grid();
            return false;
        }
        if self.skip_runs_after_failing_grid && self.failed_on_grid() {
            return true;
        }
        if !self.neural_runs.is_finished() {
            closed_loop::advance(
                &self.model,
                Controller::Neural,
                &mut self.neural_runs,
                max_steps,
            );
            return false;
        }
        closed_loop::advance(
            &self.model,
            Controller::Baseline,
            &mut self.baseline_runs,
            max_steps,
        )
    }

    /// The report; call once `advance` has returned `true` (earlier, the
    /// unfinished parts count as failed).
    fn finish(self) -> CheckReport {
        let x_star = self.model.design.x_star();
        let points = self.grid_points();
        let grid = self.grid_criteria();
        let closed_loop_skipped = self.skip_runs_after_failing_grid && self.failed_on_grid();
        let closed_loop: Vec<ClosedLoopCase> = self
            .neural_runs
            .runs()
            .iter()
            .zip(self.baseline_runs.runs())
            .map(|(neural, baseline)| {
                let x0 = neural.trajectory().x.first().cloned().unwrap_or_default();
                let finished = neural.is_finished() && baseline.is_finished();
                let mut case =
                    closed_loop_case(x0, neural.trajectory(), baseline.trajectory(), &x_star);
                case.passed &= finished;
                case
            })
            .filter(|_| !closed_loop_skipped)
            .collect();
        let GridCriteria {
            matching_relative_rms,
            matching_interior_relative_rms,
            minimiser_offset_cells,
            matching_ok,
            equilibrium_ok,
            lyapunov_ok,
        } = grid;
        let closed_loop_ok = !closed_loop_skipped && closed_loop.iter().all(|c| c.passed);
        CheckReport {
            grid_points: points,
            matching_relative_rms,
            matching_interior_relative_rms,
            grad_norm_at_star: self.grad_norm_at_star,
            minimiser_offset_cells,
            minimiser: self.minimiser,
            strict_minimum: self.points_not_above_star == 0,
            points_not_above_star: self.points_not_above_star,
            hessian_min_eig_at_star: self.hessian_min_eig_at_star,
            psd_fraction: self.psd_count as f64 / points.max(1) as f64,
            closed_loop,
            closed_loop_skipped,
            rate_at_star: self.rate_at_star,
            baseline_rate_at_star: self.baseline_rate_at_star,
            matching_ok,
            equilibrium_ok,
            lyapunov_ok,
            closed_loop_ok,
            passed: matching_ok && equilibrium_ok && lyapunov_ok && closed_loop_ok,
        }
    }
}

fn closed_loop_case(
    x0: Vec<f64>,
    neural: &Trajectory,
    baseline: &Trajectory,
    x_star: &[f64],
) -> ClosedLoopCase {
    let final_error = neural
        .final_state()
        .filter(|_| neural.failure.is_none())
        .map_or(f64::INFINITY, |x| distance(x, x_star));
    let baseline_final_error = baseline
        .final_state()
        .filter(|_| baseline.failure.is_none())
        .map_or(f64::INFINITY, |x| distance(x, x_star));
    ClosedLoopCase {
        x0,
        final_error,
        settling_time_s: neural.settling_time(x_star, FINAL_STATE_TOLERANCE),
        baseline_final_error,
        baseline_settling_time_s: baseline.settling_time(x_star, FINAL_STATE_TOLERANCE),
        peak_torque: neural.peak_torque(),
        baseline_peak_torque: baseline.peak_torque(),
        blew_up: neural.failure.is_some(),
        passed: final_error < FINAL_STATE_TOLERANCE,
    }
}

impl CheckReport {
    /// The criteria: matching, equilibrium, Lyapunov, the closed loop.
    pub fn verdict(&self) -> Verdict {
        let lines = self.lines();
        let detail = |i: usize| lines.get(i).map_or(String::new(), |l| l[5..].to_string());
        let runs_passed = self.closed_loop.iter().filter(|c| c.passed).count();
        let mut verdict = Verdict::from_criteria(vec![
            Criterion {
                name: "matching".into(),
                passed: self.matching_ok,
                detail: detail(0),
            },
            Criterion {
                name: "equilibrium".into(),
                passed: self.equilibrium_ok,
                detail: detail(1),
            },
            Criterion {
                name: "lyapunov".into(),
                passed: self.lyapunov_ok,
                detail: detail(2),
            },
            Criterion {
                name: "closed loop".into(),
                passed: self.closed_loop_ok,
                detail: if self.closed_loop_skipped {
                    SKIPPED_RUNS.to_string()
                } else {
                    format!(
                        "{runs_passed} of {} runs reach x* (|x(T) − x*| < {FINAL_STATE_TOLERANCE:.0e})",
                        self.closed_loop.len()
                    )
                },
            },
        ]);
        verdict.passed = self.passed;
        verdict
    }

    /// One line per criterion, for the CLI.
    pub fn lines(&self) -> Vec<String> {
        let fmt_t = time_text;
        let mut lines = vec![
            format!(
                "{} matching: relative RMS {:.3e} (< {MATCHING_TOLERANCE:.0e}) over {} grid points ({:.3e} inside Ω, off its faces)",
                mark(self.matching_ok),
                self.matching_relative_rms,
                self.grid_points,
                self.matching_interior_relative_rms
            ),
            format!(
                "{} equilibrium: |∇H_d(x*)| = {:.3e} (< {GRADIENT_TOLERANCE:.0e}); grid minimiser {:.2} cells from x*",
                mark(self.equilibrium_ok),
                self.grad_norm_at_star,
                self.minimiser_offset_cells
            ),
            format!(
                "{} lyapunov: strict minimum at x* ({} grid points not above it); min eig ∇²H_d(x*) = {:.3e}; ∇²H_d ⪰ 0 on {:.1}% of the grid",
                mark(self.lyapunov_ok),
                self.points_not_above_star,
                self.hessian_min_eig_at_star,
                100.0 * self.psd_fraction
            ),
        ];
        for case in &self.closed_loop {
            lines.push(format!(
                "{} closed loop from {:?}: |x(T)-x*| = {:.2e}, settles in {} (baseline {:.2e}, {}), peak |u| {:.2} N·m (baseline {:.2}){}",
                mark(case.passed),
                case.x0.iter().map(|v| (v * 1000.0).round() / 1000.0).collect::<Vec<_>>(),
                case.final_error,
                fmt_t(case.settling_time_s),
                case.baseline_final_error,
                fmt_t(case.baseline_settling_time_s),
                case.peak_torque,
                case.baseline_peak_torque,
                if case.blew_up { " — simulation blew up" } else { "" }
            ));
        }
        if self.closed_loop_skipped {
            lines.push(format!("{} closed loop: {SKIPPED_RUNS}", mark(false)));
        }
        lines.push(format!(
            "     closed-loop rate at x* (slowest linearised mode, max Re σ(F_d ∇²H_d)): {:.3} s⁻¹ (baseline {:.3} s⁻¹); reported, not required",
            self.rate_at_star, self.baseline_rate_at_star
        ));
        lines.push(format!("{} overall", mark(self.passed)));
        lines
    }
}
