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
use crate::under::shaping::{kinetic_residual, potential_residual, PlantAt, KINETIC_MOMENTA};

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
    let mut ev = model.evaluator();
    let mut ev_energy = model.evaluator();
    batch.advance(
        model.plant.plant(),
        usize::MAX,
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
    );
    batch.into_trajectories()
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
    /// The same for the kinetic residual over `G⊥∇_q(pᵀM⁻¹p)` (learned `M_d`).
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
                let pv = nalgebra::Vector2::new(p[0], p[1]);
                let vel = at.m_inv * pv;
                let plant_part = nalgebra::Vector2::new(
                    -vel.dot(&(at.m_grad[0] * vel)),
                    -vel.dot(&(at.m_grad[1] * vel)),
                );
                kin_ref += at.g_perp.dot(&plant_part).powi(2);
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

/// The share of `x0s` a controller brings to an equilibrium of `x*`'s family.
pub fn basin_fraction(
    model: &UnderModel,
    controller: Controller,
    x0s: &[Vec<f64>],
    config: &SimConfig,
) -> f64 {
    let runs = simulate(model, controller, x0s, config);
    let reached = runs
        .iter()
        .filter(|t| settling_time(model, t, FINAL_STATE_TOLERANCE).is_some())
        .count();
    reached as f64 / x0s.len().max(1) as f64
}

/// Basin-grid states: the q-plane at `p = 0`, inside the domain.
pub fn basin_states(model: &UnderModel, per_axis: usize) -> Vec<Vec<f64>> {
    q_grid(model, per_axis)
        .chunks_exact(2)
        .map(|q| vec![q[0], q[1], 0.0, 0.0])
        .collect()
}

/// The whole check.
pub fn check(model: &UnderModel, config: &UnderCheckConfig) -> UnderCheckReport {
    let qs = q_grid(model, config.grid_per_axis);
    let (potential, kinetic, m_d_min) = matching_on(model, &qs);
    let mut ev = model.evaluator();
    let (_, grad, hess) = model.v_d_at_star(&mut ev);
    let eig = hess.symmetric_eigenvalues();
    let hess_min = eig[0].min(eig[1]);
    let max_re = max_real(&model.linearisation(&mut ev));
    let analytic_max_re = max_real(&analytic_linearisation(&model.plant, &model.design));
    let neural = simulate(
        model,
        Controller::Neural,
        &config.initial_states,
        &config.sim,
    );
    let analytic = simulate(
        model,
        Controller::Analytic,
        &config.initial_states,
        &config.sim,
    );
    let final_error = |t: &Trajectory| match t.x.last() {
        Some(x) if t.failure.is_none() => distance(x, &nearest_equilibrium(model, x)),
        _ => f64::INFINITY,
    };
    let cases: Vec<UnderCase> = config
        .initial_states
        .iter()
        .zip(neural.iter().zip(&analytic))
        .map(|(x0, (n, a))| {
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
    let (basin, analytic_basin) = if config.basin_grid >= 2 {
        let states = basin_states(model, config.basin_grid);
        (
            Some(basin_fraction(
                model,
                Controller::Neural,
                &states,
                &config.sim,
            )),
            Some(basin_fraction(
                model,
                Controller::Analytic,
                &states,
                &config.sim,
            )),
        )
    } else {
        (None, None)
    };
    let matching_ok =
        potential < MATCHING_TOLERANCE && kinetic.is_none_or(|k| k < MATCHING_TOLERANCE);
    let minimum_ok = grad.norm() < GRADIENT_TOLERANCE && hess_min > 0.0;
    let m_d_ok = m_d_min > 0.0;
    let hurwitz_ok = max_re < 0.0;
    let closed_loop_ok = cases.iter().all(|c| c.passed);
    UnderCheckReport {
        plant: model.plant.name().to_string(),
        potential_relative_rms: potential,
        kinetic_relative_rms: kinetic,
        grad_norm_at_star: grad.norm(),
        hessian_min_eig_at_star: hess_min,
        m_d_min_eig: m_d_min,
        max_real_eig: max_re,
        analytic_max_real_eig: analytic_max_re,
        cases,
        t_end_s: config.sim.t_end_s,
        basin_fraction: basin,
        analytic_basin_fraction: analytic_basin,
        matching_ok,
        minimum_ok,
        m_d_ok,
        hurwitz_ok,
        closed_loop_ok,
        passed: matching_ok && minimum_ok && m_d_ok && hurwitz_ok && closed_loop_ok,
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
