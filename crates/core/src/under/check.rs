//! What "solved" means for an underactuated design (SPEC §9): matching on
//! a held-out grid over the q-domain, the minimum at `q*`, `M_d` positive
//! definite, a Hurwitz linearisation, and closed-loop runs of the real
//! plant from published initial states, beside the analytic baseline; the
//! basin fraction over a grid of the q-plane beside the baseline's.

use nalgebra::{DVector, Matrix2};
use serde::{Deserialize, Serialize};

use crate::sim::{distance, BatchSimulation, SimConfig, Trajectory};
use crate::under::model::{analytic_linearisation, Controller, UnderModel};
use crate::under::plant::UnderPlant;
use crate::under::shaping::{
    kinetic_residual, kinetic_scale, potential_residual, PlantAt, KINETIC_MOMENTA,
};

pub const MATCHING_TOLERANCE: f64 = 1e-2;
pub const GRADIENT_TOLERANCE: f64 = 1e-3;
pub const FINAL_STATE_TOLERANCE: f64 = 1e-2;

/// Settings of a check.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnderCheckConfig {
    /// Grid points per q-axis for matching and `M_d`.
    pub grid_per_axis: usize,
    pub sim: SimConfig,
    pub initial_states: Vec<Vec<f64>>,
    /// Basin grid per q-axis (0: no basins).
    pub basin_grid: usize,
}

impl UnderCheckConfig {
    /// SPEC §9's initial states and horizon for the wheel (`T = 60 s`, its
    /// slow mode along `z`); for the ball and beam states along the beam
    /// and tilts, `T = 40 s` (docs/METHOD.md §9).
    pub fn default_for(plant: &UnderPlant) -> Self {
        match plant {
            UnderPlant::InertiaWheel(_) => Self {
                grid_per_axis: 61,
                sim: SimConfig {
                    dt_s: 0.01,
                    t_end_s: 60.0,
                    torque_limit: None,
                    record_every: 5,
                },
                initial_states: wheel_initial_states(),
                basin_grid: 9,
            },
            UnderPlant::BallBeam(_) => Self {
                grid_per_axis: 61,
                sim: SimConfig {
                    dt_s: 0.01,
                    t_end_s: 40.0,
                    torque_limit: None,
                    record_every: 5,
                },
                initial_states: ball_beam_initial_states(),
                basin_grid: 9,
            },
        }
    }
}

/// SPEC §9's states for the wheel, `(q1, q2, p1, p2)`, with the swing-up
/// from `q1 = 3` mirrored: nine.
pub fn wheel_initial_states() -> Vec<Vec<f64>> {
    vec![
        vec![0.5, 0.0, 0.0, 0.0],
        vec![-0.5, 0.0, 0.0, 0.0],
        vec![1.5, 0.0, 0.0, 0.0],
        vec![-1.5, 0.0, 0.0, 0.0],
        vec![3.0, 0.0, 0.0, 0.0],
        vec![0.0, 0.0, 0.3, 0.0],
        vec![0.5, 2.0, 0.0, 0.0],
        vec![-1.0, -3.0, 0.0, 0.0],
        vec![-3.0, 0.0, 0.0, 0.0],
    ]
}

/// The ball and beam's states: the ball off centre either way, the beam
/// tilted, both, and a push.
pub fn ball_beam_initial_states() -> Vec<Vec<f64>> {
    vec![
        vec![1.0, 0.0, 0.0, 0.0],
        vec![-1.0, 0.0, 0.0, 0.0],
        vec![2.0, 0.0, 0.0, 0.0],
        vec![0.0, 0.3, 0.0, 0.0],
        vec![1.0, -0.2, 0.0, 0.0],
        vec![0.0, 0.0, 0.5, 0.0],
    ]
}

/// The closed-loop equilibrium a state belongs to: for the wheel the
/// family `(2πj, −2πjγ2, 0, 0)` (SPEC §9), nearest in `q1`; else `x*`.
pub fn nearest_equilibrium(model: &UnderModel, x: &[f64]) -> Vec<f64> {
    match model.design.wheel_gamma2(&model.plant) {
        Some(gamma2) => {
            let turns = (x[0] / std::f64::consts::TAU).round();
            let q1 = turns * std::f64::consts::TAU;
            vec![q1, -q1 * gamma2, 0.0, 0.0]
        }
        None => model.design.x_star(),
    }
}

/// First time after which the state stays within `tolerance` of one
/// equilibrium (of the family), or `None`.
pub fn settling_time(model: &UnderModel, trajectory: &Trajectory, tolerance: f64) -> Option<f64> {
    if trajectory.failure.is_some() {
        return None;
    }
    let last = trajectory.x.last()?;
    let target = nearest_equilibrium(model, last);
    let mut since = None;
    for (t, x) in trajectory.t_s.iter().zip(&trajectory.x) {
        if distance(x, &target) < tolerance {
            since.get_or_insert(*t);
        } else {
            since = None;
        }
    }
    since
}

/// Closed-loop runs of one controller from `x0s`, batched.
pub fn simulate(
    model: &UnderModel,
    controller: Controller,
    x0s: &[Vec<f64>],
    config: &SimConfig,
) -> Vec<Trajectory> {
    let mut batch = BatchSimulation::new(x0s, config);
    advance_batch(model, controller, &mut batch, usize::MAX);
    batch.into_trajectories()
}

/// Up to `max_steps` RK4 steps of every run of `batch` under one
/// controller (one batched evaluation of the networks per stage).
fn advance_batch(
    model: &UnderModel,
    controller: Controller,
    batch: &mut BatchSimulation,
    max_steps: usize,
) -> bool {
    let mut ev = model.evaluator();
    let mut ev_energy = model.evaluator();
    batch.advance(
        model.plant.plant(),
        max_steps,
        |xs| {
            model
                .controls(&mut ev, controller, xs)
                .into_iter()
                .map(|(u, _)| DVector::from_element(1, u))
                .collect()
        },
        |xs| {
            model
                .controls(&mut ev_energy, controller, xs)
                .into_iter()
                .map(|(_, h_d)| h_d)
                .collect()
        },
    )
}

/// One initial state, both controllers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnderCase {
    pub x0: Vec<f64>,
    pub settling_time_s: Option<f64>,
    pub final_error: f64,
    pub peak_input: f64,
    pub analytic_settling_time_s: Option<f64>,
    pub analytic_final_error: f64,
    pub analytic_peak_input: f64,
    pub passed: bool,
}

/// Every metric of SPEC §9's "solved".
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnderCheckReport {
    pub plant: String,
    /// RMS of the potential residual over RMS of `G⊥∇V` on the grid.
    pub potential_relative_rms: f64,
    /// The same for the kinetic residual (learned `M_d`), over the RMS of
    /// the sum of its three terms' magnitudes: `G⊥∇_q(pᵀM⁻¹p)` alone is
    /// nearly zero on the ball and beam (`−2q1p2²/s²`), so the residual is
    /// measured against the terms that must cancel.
    pub kinetic_relative_rms: Option<f64>,
    pub grad_norm_at_star: f64,
    pub hessian_min_eig_at_star: f64,
    /// Smallest eigenvalue of `M_d` on the grid.
    pub m_d_min_eig: f64,
    /// Largest real part of the eigenvalues of the linearised closed loop.
    pub max_real_eig: f64,
    pub analytic_max_real_eig: f64,
    pub cases: Vec<UnderCase>,
    pub t_end_s: f64,
    /// Share of basin-grid states each controller brings to `x*`.
    pub basin_fraction: Option<f64>,
    pub analytic_basin_fraction: Option<f64>,
    /// The basin grid's points per axis (0 without basins) and, per point
    /// (row-major as [`q_grid`], `q1` outer), whether each controller
    /// brought it to `x*`.
    pub basin_grid: usize,
    pub basin_neural: Vec<bool>,
    pub basin_analytic: Vec<bool>,
    pub matching_ok: bool,
    pub minimum_ok: bool,
    pub m_d_ok: bool,
    pub hurwitz_ok: bool,
    pub closed_loop_ok: bool,
    pub passed: bool,
}

/// The grid over the q-domain (`per_axis²` points, row-major).
pub fn q_grid(model: &UnderModel, per_axis: usize) -> Vec<f64> {
    let per_axis = per_axis.max(2);
    let (lo, hi) = (&model.design.q_min, &model.design.q_max);
    let at = |i: usize, k: usize| lo[i] + (hi[i] - lo[i]) * k as f64 / (per_axis - 1) as f64;
    let mut q = Vec::with_capacity(2 * per_axis * per_axis);
    for a in 0..per_axis {
        for b in 0..per_axis {
            q.push(at(0, a));
            q.push(at(1, b));
        }
    }
    q
}

/// Matching (relative RMS of the potential and, when learned, kinetic
/// residuals) and the smallest eigenvalue of `M_d` over `qs`.
pub fn matching_on(model: &UnderModel, qs: &[f64]) -> (f64, Option<f64>, f64) {
    let mut ev = model.evaluator();
    let values = model.point_values(&mut ev, qs);
    let (mut res, mut reference, mut kin, mut kin_ref) = (0.0, 0.0, 0.0, 0.0);
    let mut m_d_min = f64::INFINITY;
    for (q, v) in qs.chunks_exact(2).zip(&values) {
        let at = PlantAt::new(&model.plant, q);
        res += potential_residual(&at, &v.shaping, [v.v_d_grad[0], v.v_d_grad[1]]).powi(2);
        reference += at.g_perp.dot(&at.v_grad).powi(2);
        if model.nets.shape.is_some() {
            for p in KINETIC_MOMENTA {
                kin += kinetic_residual(&at, &v.shaping, p).powi(2);
                kin_ref += kinetic_scale(&at, &v.shaping, p).powi(2);
            }
        }
        let m = v.shaping.m_d;
        let m_d = Matrix2::new(m[0][0], m[0][1], m[1][0], m[1][1]);
        let eig = m_d.symmetric_eigenvalues();
        m_d_min = m_d_min.min(eig[0].min(eig[1]));
        if !m_d_min.is_finite() {
            m_d_min = f64::NAN;
        }
    }
    let ratio = |a: f64, b: f64| if b > 0.0 { (a / b).sqrt() } else { a.sqrt() };
    let kinetic = model.nets.shape.is_some().then(|| ratio(kin, kin_ref));
    (ratio(res, reference), kinetic, m_d_min)
}

fn max_real(a: &nalgebra::Matrix4<f64>) -> f64 {
    if a.iter().any(|v| !v.is_finite()) {
        return f64::NAN;
    }
    a.complex_eigenvalues()
        .iter()
        .map(|e| e.re)
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Basin-grid states: the q-plane at `p = 0`, inside the domain.
pub fn basin_states(model: &UnderModel, per_axis: usize) -> Vec<Vec<f64>> {
    q_grid(model, per_axis)
        .chunks_exact(2)
        .map(|q| vec![q[0], q[1], 0.0, 0.0])
        .collect()
}

/// The whole check at once ([`UnderCheckJob`] run to its end).
pub fn check(model: &UnderModel, config: &UnderCheckConfig) -> UnderCheckReport {
    let mut job = UnderCheckJob::new(model.clone(), config.clone());
    while !job.advance(usize::MAX) {}
    job.finish()
}

/// The static part of the check: matching, the minimum, `M_d`, Hurwitz.
#[derive(Clone, Debug, PartialEq)]
struct StaticMetrics {
    potential: f64,
    kinetic: Option<f64>,
    grad_norm: f64,
    hess_min: f64,
    m_d_min: f64,
    max_re: f64,
    analytic_max_re: f64,
}

fn static_metrics(model: &UnderModel, config: &UnderCheckConfig) -> StaticMetrics {
    let qs = q_grid(model, config.grid_per_axis);
    let (potential, kinetic, m_d_min) = matching_on(model, &qs);
    let mut ev = model.evaluator();
    let (_, grad, hess) = model.v_d_at_star(&mut ev);
    let eig = hess.symmetric_eigenvalues();
    StaticMetrics {
        potential,
        kinetic,
        grad_norm: grad.norm(),
        hess_min: eig[0].min(eig[1]),
        m_d_min,
        max_re: max_real(&model.linearisation(&mut ev)),
        analytic_max_re: max_real(&analytic_linearisation(&model.plant, &model.design)),
    }
}

/// The closed-loop batches of the check, in order: the initial states
/// (neural, analytic), then the basin grid (neural, analytic).
const BATCHES: [(Controller, bool); 4] = [
    (Controller::Neural, false),
    (Controller::Analytic, false),
    (Controller::Neural, true),
    (Controller::Analytic, true),
];

/// The check in pieces, so the explorer can spread it over frames; run to
/// its end it gives exactly [`check`]'s report.
pub struct UnderCheckJob {
    model: UnderModel,
    config: UnderCheckConfig,
    metrics: Option<StaticMetrics>,
    batch: usize,
    running: Option<BatchSimulation>,
    done: Vec<Vec<Trajectory>>,
    basin_states: Vec<Vec<f64>>,
}

impl UnderCheckJob {
    pub fn new(model: UnderModel, config: UnderCheckConfig) -> Self {
        let basin_states = if config.basin_grid >= 2 {
            basin_states(&model, config.basin_grid)
        } else {
            Vec::new()
        };
        Self {
            model,
            config,
            metrics: None,
            batch: 0,
            running: None,
            done: Vec::new(),
            basin_states,
        }
    }

    pub fn model(&self) -> &UnderModel {
        &self.model
    }

    fn batch_count(&self) -> usize {
        if self.basin_states.is_empty() {
            2
        } else {
            4
        }
    }

    /// Fraction done, in [0, 1] (the basin batches weigh by their runs).
    pub fn progress(&self) -> f64 {
        let runs = |basin: bool| {
            if basin {
                self.basin_states.len()
            } else {
                self.config.initial_states.len()
            }
        } as f64;
        let total: f64 = BATCHES[..self.batch_count()]
            .iter()
            .map(|b| runs(b.1))
            .sum();
        let mut done: f64 = BATCHES[..self.batch.min(self.batch_count())]
            .iter()
            .map(|b| runs(b.1))
            .sum();
        if let (Some(run), Some(b)) = (&self.running, BATCHES.get(self.batch)) {
            done += run.progress() * runs(b.1);
        }
        if total > 0.0 {
            (done / total).clamp(0.0, 1.0)
        } else {
            1.0
        }
    }

    /// Takes up to `max_steps` RK4 steps (of every run of the current
    /// batch); the static metrics come first. Returns whether it is done.
    pub fn advance(&mut self, max_steps: usize) -> bool {
        if self.metrics.is_none() {
            self.metrics = Some(static_metrics(&self.model, &self.config));
            return false;
        }
        if self.batch >= self.batch_count() {
            return true;
        }
        let (controller, basin) = BATCHES[self.batch];
        let states = if basin {
            &self.basin_states
        } else {
            &self.config.initial_states
        };
        let run = self
            .running
            .get_or_insert_with(|| BatchSimulation::new(states, &self.config.sim));
        let finished = advance_batch(&self.model, controller, run, max_steps);
        if finished {
            if let Some(run) = self.running.take() {
                self.done.push(run.into_trajectories());
            }
            self.batch += 1;
        }
        self.batch >= self.batch_count()
    }

    /// The report (what is not done yet counts as failed).
    pub fn finish(self) -> UnderCheckReport {
        let model = &self.model;
        let metrics = self
            .metrics
            .clone()
            .unwrap_or_else(|| static_metrics(model, &self.config));
        let empty = Vec::new();
        let batch = |i: usize| self.done.get(i).unwrap_or(&empty);
        let final_error = |t: &Trajectory| match t.x.last() {
            Some(x) if t.failure.is_none() => distance(x, &nearest_equilibrium(model, x)),
            _ => f64::INFINITY,
        };
        let blank = Trajectory::default();
        let cases: Vec<UnderCase> = self
            .config
            .initial_states
            .iter()
            .enumerate()
            .map(|(i, x0)| {
                let n = batch(0).get(i).unwrap_or(&blank);
                let a = batch(1).get(i).unwrap_or(&blank);
                let settling = settling_time(model, n, FINAL_STATE_TOLERANCE);
                UnderCase {
                    x0: x0.clone(),
                    settling_time_s: settling,
                    final_error: final_error(n),
                    peak_input: n.peak_torque(),
                    analytic_settling_time_s: settling_time(model, a, FINAL_STATE_TOLERANCE),
                    analytic_final_error: final_error(a),
                    analytic_peak_input: a.peak_torque(),
                    passed: settling.is_some(),
                }
            })
            .collect();
        let reached = |runs: &Vec<Trajectory>| -> Vec<bool> {
            (0..self.basin_states.len())
                .map(|i| {
                    runs.get(i)
                        .is_some_and(|t| settling_time(model, t, FINAL_STATE_TOLERANCE).is_some())
                })
                .collect()
        };
        let (basin_neural, basin_analytic) = (reached(batch(2)), reached(batch(3)));
        let fraction = |cells: &[bool]| {
            cells.iter().filter(|r| **r).count() as f64 / cells.len().max(1) as f64
        };
        let (basin, analytic_basin) = if self.basin_states.is_empty() {
            (None, None)
        } else {
            (
                Some(fraction(&basin_neural)),
                Some(fraction(&basin_analytic)),
            )
        };
        let matching_ok = metrics.potential < MATCHING_TOLERANCE
            && metrics.kinetic.is_none_or(|k| k < MATCHING_TOLERANCE);
        let minimum_ok = metrics.grad_norm < GRADIENT_TOLERANCE && metrics.hess_min > 0.0;
        let m_d_ok = metrics.m_d_min > 0.0;
        let hurwitz_ok = metrics.max_re < 0.0;
        let closed_loop_ok = !cases.is_empty() && cases.iter().all(|c| c.passed);
        UnderCheckReport {
            plant: model.plant.name().to_string(),
            potential_relative_rms: metrics.potential,
            kinetic_relative_rms: metrics.kinetic,
            grad_norm_at_star: metrics.grad_norm,
            hessian_min_eig_at_star: metrics.hess_min,
            m_d_min_eig: metrics.m_d_min,
            max_real_eig: metrics.max_re,
            analytic_max_real_eig: metrics.analytic_max_re,
            cases,
            t_end_s: self.config.sim.t_end_s,
            basin_fraction: basin,
            analytic_basin_fraction: analytic_basin,
            basin_grid: if self.basin_states.is_empty() {
                0
            } else {
                self.config.basin_grid
            },
            basin_neural,
            basin_analytic,
            matching_ok,
            minimum_ok,
            m_d_ok,
            hurwitz_ok,
            closed_loop_ok,
            passed: matching_ok && minimum_ok && m_d_ok && hurwitz_ok && closed_loop_ok,
        }
    }
}

impl UnderCheckReport {
    /// The report as the CLI prints it.
    pub fn lines(&self) -> Vec<String> {
        let mark = |ok: bool| if ok { "ok  " } else { "FAIL" };
        let time = |t: Option<f64>| t.map_or("—".to_string(), |t| format!("{t:.1} s"));
        let mut lines = vec![format!(
            "{} potential matching: relative RMS {:.2e} (< {MATCHING_TOLERANCE:.0e})",
            mark(self.potential_relative_rms < MATCHING_TOLERANCE),
            self.potential_relative_rms
        )];
        if let Some(k) = self.kinetic_relative_rms {
            lines.push(format!(
                "{} kinetic matching: relative RMS {k:.2e} (< {MATCHING_TOLERANCE:.0e})",
                mark(k < MATCHING_TOLERANCE)
            ));
        }
        lines.push(format!(
            "{} minimum at q*: |∇V_d(q*)| = {:.2e} (< {GRADIENT_TOLERANCE:.0e}), λ_min ∇²V_d(q*) = {:.4}",
            mark(self.minimum_ok),
            self.grad_norm_at_star,
            self.hessian_min_eig_at_star
        ));
        lines.push(format!(
            "{} M_d positive definite on the grid: smallest eigenvalue {:.4}",
            mark(self.m_d_ok),
            self.m_d_min_eig
        ));
        lines.push(format!(
            "{} linearised closed loop at x*: max Re λ = {:.4} (analytic {:.4})",
            mark(self.hurwitz_ok),
            self.max_real_eig,
            self.analytic_max_real_eig
        ));
        lines.push(format!(
            "{} closed loop from {} states within {:.0} s (tolerance {FINAL_STATE_TOLERANCE:.0e}):",
            mark(self.closed_loop_ok),
            self.cases.len(),
            self.t_end_s
        ));
        for case in &self.cases {
            lines.push(format!(
                "     x0 = {:?}: neural settles {} (|u| ≤ {:.1}), analytic {} (|u| ≤ {:.1})",
                case.x0,
                time(case.settling_time_s),
                case.peak_input,
                time(case.analytic_settling_time_s),
                case.analytic_peak_input
            ));
        }
        if let (Some(n), Some(a)) = (self.basin_fraction, self.analytic_basin_fraction) {
            lines.push(format!(
                "     basin over the q-plane at p = 0: neural {:.0} %, analytic {:.0} %",
                100.0 * n,
                100.0 * a
            ));
        }
        lines.push(if self.passed {
            "SOLVED".to_string()
        } else {
            "NOT SOLVED".to_string()
        });
        lines
    }
}
