//! What "solved" means for an underactuated design (SPEC §9,
//! docs/METHOD.md §9): matching on a held-out grid over the q-domain, the
//! minimum at `q*`, `M_d` positive definite, a Hurwitz linearisation, and
//! closed-loop runs of the real plant from published initial states,
//! beside the analytic baseline; the basins over the q-plane at `p = 0`
//! beside the baseline's ([`crate::basin`]).

use nalgebra::Matrix2;
use serde::{Deserialize, Serialize};

use crate::basin::{BasinConfig, BasinJob, BasinMap};
use crate::check::verdict::{
    mark, Criterion, Verdict, FINAL_STATE_TOLERANCE, GRADIENT_TOLERANCE, MATCHING_TOLERANCE,
};
use crate::closed_loop::{
    self, settling_time, BatchLaw, ClosedLoop, Controller, EnergyAndControls,
};
use crate::job::{run_to_end, Job};
use crate::lqr::Lqr;
use crate::sim::{distance, BatchSimulation, SimConfig, Trajectory};
use crate::under::design::check_initial_states;
use crate::under::model::{analytic_linearisation, nearest_equilibrium, BaselineKind, UnderModel};
use crate::under::plant::{lqr_closed_loop, UnderPlant};
use crate::under::shaping::{
    kinetic_residual, kinetic_scale, potential_residual, PlantAt, KINETIC_MOMENTA,
};

/// Settings of a check.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnderCheckConfig {
    /// Grid points per q-axis for matching and `M_d`.
    pub grid_per_axis: usize,
    pub sim: SimConfig,
    pub initial_states: Vec<Vec<f64>>,
    /// Basin grid per q-axis (0: no basins).
    pub basin_grid: usize,
    /// The input limit of the basins' runs (the plant file's
    /// `basin_input_limit`, else the runs' limit).
    #[serde(default)]
    pub basin_torque_limit: Option<f64>,
}

impl UnderCheckConfig {
    /// SPEC §9's initial states and horizon for the wheel (`T = 60 s`, its
    /// slow mode along `z`); for the ball and beam states along the beam
    /// and tilts, `T = 40 s` (docs/METHOD.md §9).
    pub fn default_for(plant: &UnderPlant) -> Self {
        let t_end_s = plant.file_plant().check_horizon_s().unwrap_or(40.0);
        Self {
            grid_per_axis: 61,
            sim: SimConfig {
                dt_s: 0.01,
                t_end_s,
                torque_limit: plant.file_plant().check_input_limit(),
                record_every: 5,
            },
            initial_states: check_initial_states(plant),
            basin_grid: 9,
            basin_torque_limit: plant.file_plant().check_basin_input_limit(),
        }
    }

    /// The basins over the q-plane at `p = 0`, with the check's runs.
    fn basin_config(&self) -> BasinConfig {
        BasinConfig {
            axes: (0, 1),
            per_axis: self.basin_grid,
            sim: SimConfig {
                torque_limit: self.basin_torque_limit,
                ..self.sim.clone()
            },
            tolerance: FINAL_STATE_TOLERANCE,
            stop_on_arrival: false,
        }
    }
}

/// Closed-loop runs of one controller from `x0s`, batched.
pub fn simulate(
    model: &UnderModel,
    controller: Controller,
    x0s: &[Vec<f64>],
    config: &SimConfig,
) -> Vec<Trajectory> {
    let mut batch = BatchSimulation::new(x0s, config);
    closed_loop::advance(model, controller, &mut batch, usize::MAX);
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
    /// The plant's LQR from the same state, where the baseline is an
    /// analytic one (LQR is every underactuated plant's reference). Never
    /// skipped when empty: the report crosses to the page as postcard,
    /// which does not describe itself.
    #[serde(default)]
    pub lqr_settling_time_s: Option<f64>,
    #[serde(default)]
    pub lqr_peak_input: Option<f64>,
    pub passed: bool,
}

/// Every metric of SPEC §9's "solved".
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnderCheckReport {
    pub plant: String,
    /// What the neural controller is compared with: the analytic IDA-PBC
    /// design, a plant file's known solution (`[baseline]`), or its LQR.
    #[serde(default = "analytic_label")]
    pub baseline: String,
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
    /// The LQR beside an analytic baseline: its linearisation's slowest
    /// mode, its share of the basin grid and its cells (as `basin_neural`).
    #[serde(default)]
    pub lqr_max_real_eig: Option<f64>,
    #[serde(default)]
    pub lqr_basin_fraction: Option<f64>,
    #[serde(default)]
    pub basin_lqr: Vec<bool>,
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

/// The whole check at once ([`UnderCheckJob`] run to its end).
pub fn check(model: &UnderModel, config: &UnderCheckConfig) -> UnderCheckReport {
    run_to_end(UnderCheckJob::new(model.clone(), config.clone()))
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

/// The plant under its LQR alone: the check's LQR column beside an
/// analytic baseline. Both controller slots are the LQR (the check runs
/// the baseline's).
#[derive(Clone)]
struct LqrLoop {
    model: UnderModel,
    lqr: Lqr,
}

impl LqrLoop {
    /// `None` where the baseline is the LQR already, or the plant has none.
    fn beside(model: &UnderModel) -> Option<Self> {
        if model.design.baseline_is_lqr(&model.plant) {
            return None;
        }
        model.plant_lqr().map(|lqr| Self {
            model: model.clone(),
            lqr,
        })
    }
}

struct LqrLaw(Lqr);

impl BatchLaw for LqrLaw {
    fn controls(&mut self, xs: &[f64]) -> Vec<nalgebra::DVector<f64>> {
        xs.chunks_exact(4).map(|x| self.0.control(x)).collect()
    }
    fn energies(&mut self, xs: &[f64]) -> Vec<f64> {
        xs.chunks_exact(4)
            .map(|x| self.0.value_and_grad(x).0)
            .collect()
    }
    fn energy_and_controls(&mut self, xs: &[f64]) -> EnergyAndControls {
        let mut out = EnergyAndControls::default();
        for x in xs.chunks_exact(4) {
            let (value, grad) = self.0.value_and_grad(x);
            out.h_d.push(value);
            out.h_d_grad.push(grad);
            out.controls.push(self.0.control(x));
        }
        out
    }
}

impl ClosedLoop for LqrLoop {
    fn plant(&self) -> &dyn crate::plant::MechanicalSystem {
        self.model.plant()
    }
    fn x_star(&self) -> Vec<f64> {
        self.model.x_star()
    }
    fn state_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.model.state_bounds()
    }
    fn initial_states(&self) -> Vec<Vec<f64>> {
        self.model.initial_states()
    }
    fn law(&self, _controller: Controller) -> Box<dyn BatchLaw> {
        Box::new(LqrLaw(self.lqr.clone()))
    }
    fn equilibrium_near(&self, x: &[f64]) -> Vec<f64> {
        self.model.equilibrium_near(x)
    }
}

/// The check in pieces, so the explorer can spread it over frames; run to
/// its end it gives exactly [`check`]'s report: the static metrics, the
/// runs from the initial states (neural, then analytic), then the basins.
pub struct UnderCheckJob {
    model: UnderModel,
    config: UnderCheckConfig,
    metrics: Option<StaticMetrics>,
    neural_runs: BatchSimulation,
    analytic_runs: BatchSimulation,
    basin: Option<BasinJob<UnderModel>>,
    /// The LQR's runs and basin beside an analytic baseline.
    lqr: Option<(LqrLoop, BatchSimulation, Option<BasinJob<LqrLoop>>)>,
    /// Whether a neural run missed `x*`, once they have all ended.
    neural_failed: Option<bool>,
}

impl UnderCheckJob {
    pub fn new(model: UnderModel, config: UnderCheckConfig) -> Self {
        let basin =
            (config.basin_grid >= 2).then(|| BasinJob::new(model.clone(), config.basin_config()));
        let lqr = LqrLoop::beside(&model).map(|lqr| {
            let runs = BatchSimulation::new(&config.initial_states, &config.sim);
            let basin = (config.basin_grid >= 2)
                .then(|| BasinJob::baseline_only(lqr.clone(), config.basin_config()));
            (lqr, runs, basin)
        });
        Self {
            lqr,
            neural_runs: BatchSimulation::new(&config.initial_states, &config.sim),
            analytic_runs: BatchSimulation::new(&config.initial_states, &config.sim),
            model,
            config,
            metrics: None,
            basin,
            neural_failed: None,
        }
    }

    pub fn model(&self) -> &UnderModel {
        &self.model
    }
}

impl UnderCheckJob {
    /// Whether the static metrics are in and all of them pass: what is
    /// left are the closed-loop runs (the job's progress is worth showing).
    pub fn passed_statically(&self) -> bool {
        self.metrics.is_some() && !self.failed_statically()
    }

    /// Whether the check can no longer pass: a static metric fails, or a
    /// neural run has missed `x*` (what follows, the baselines' runs and
    /// the basins, is reported but decides nothing).
    pub fn cannot_pass(&self) -> bool {
        self.failed_statically() || self.neural_failed == Some(true)
    }

    /// Whether the static metrics are in and one of them fails already:
    /// the closed-loop runs cannot make the check pass.
    pub fn failed_statically(&self) -> bool {
        self.metrics.as_ref().is_some_and(|m| {
            let matching = m.potential < MATCHING_TOLERANCE
                && m.kinetic.is_none_or(|k| k < MATCHING_TOLERANCE);
            let minimum = m.grad_norm < GRADIENT_TOLERANCE && m.hess_min > 0.0;
            !(matching && minimum && m.m_d_min > 0.0 && m.max_re < 0.0)
        })
    }
}

/// Whether `model` passes the check: its report if it does; `None` as soon
/// as a criterion fails (the closed-loop runs are skipped when a static
/// metric fails already).
pub fn passes(model: &UnderModel, config: &UnderCheckConfig) -> Option<UnderCheckReport> {
    let mut job = UnderCheckJob::new(model.clone(), config.clone());
    loop {
        if job.cannot_pass() {
            return None;
        }
        if job.advance(usize::MAX) {
            break;
        }
    }
    let report = job.finish();
    report.passed.then_some(report)
}

impl Job for UnderCheckJob {
    type Output = UnderCheckReport;

    /// Fraction done, in [0, 1] (the basin weighs by its runs).
    fn progress(&self) -> f64 {
        let runs = self.config.initial_states.len() as f64;
        let cells = self.basin.as_ref().map_or(0.0, |_| {
            (self.config.basin_grid * self.config.basin_grid) as f64
        });
        let mut done = runs * (self.neural_runs.progress() + self.analytic_runs.progress())
            + 2.0 * cells * self.basin.as_ref().map_or(0.0, Job::progress);
        let mut total = 2.0 * (runs + cells);
        if let Some((_, lqr_runs, lqr_basin)) = &self.lqr {
            done +=
                runs * lqr_runs.progress() + cells * lqr_basin.as_ref().map_or(0.0, Job::progress);
            total += runs + cells;
        }
        if total > 0.0 {
            (done / total).clamp(0.0, 1.0)
        } else {
            1.0
        }
    }

    /// The static metrics first, then up to `max_steps` RK4 steps of every
    /// run of the current batch. Returns whether it is done.
    fn advance(&mut self, max_steps: usize) -> bool {
        if self.metrics.is_none() {
            self.metrics = Some(static_metrics(&self.model, &self.config));
            return false;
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
        if self.neural_failed.is_none() {
            let model = &self.model;
            let missed =
                self.neural_runs.runs().iter().any(|run| {
                    settling_time(model, run.trajectory(), FINAL_STATE_TOLERANCE).is_none()
                });
            self.neural_failed = Some(missed);
        }
        if !self.analytic_runs.is_finished() {
            closed_loop::advance(
                &self.model,
                Controller::Baseline,
                &mut self.analytic_runs,
                max_steps,
            );
            return false;
        }
        if let Some((lqr, lqr_runs, _)) = &mut self.lqr {
            if !lqr_runs.is_finished() {
                closed_loop::advance(&*lqr, Controller::Baseline, lqr_runs, max_steps);
                return false;
            }
        }
        if !self
            .basin
            .as_mut()
            .is_none_or(|basin| basin.advance(max_steps))
        {
            return false;
        }
        match &mut self.lqr {
            Some((_, _, Some(lqr_basin))) => lqr_basin.advance(max_steps),
            _ => true,
        }
    }

    /// The report (what is not done yet counts as failed).
    fn finish(self) -> UnderCheckReport {
        let model = &self.model;
        let metrics = self
            .metrics
            .clone()
            .unwrap_or_else(|| static_metrics(model, &self.config));
        let final_error = |t: &Trajectory| match t.x.last() {
            Some(x) if t.failure.is_none() => distance(x, &nearest_equilibrium(model, x)),
            _ => f64::INFINITY,
        };
        let finished = |batch: &BatchSimulation| -> Vec<Trajectory> {
            batch
                .runs()
                .iter()
                .map(|run| {
                    if run.is_finished() {
                        run.trajectory().clone()
                    } else {
                        Trajectory::default()
                    }
                })
                .collect()
        };
        let runs = [&self.neural_runs, &self.analytic_runs].map(finished);
        let lqr_runs = self.lqr.as_ref().map(|(_, runs, _)| finished(runs));
        let cases = cases_of(
            model,
            &self.config.initial_states,
            &runs,
            lqr_runs.as_deref(),
            final_error,
        );
        let basin: Option<BasinMap> = self.basin.map(Job::finish);
        let (lqr_max_real_eig, lqr_basin) = match self.lqr {
            Some((lqr, _, lqr_basin)) => (
                Some(max_real(&lqr_closed_loop(&lqr.lqr))),
                lqr_basin.map(Job::finish),
            ),
            None => (None, None),
        };
        // The report lists the cells `q1` outer (as [`q_grid`]); the map
        // is row-major in `q2`.
        let cells_of =
            |basin: Option<&BasinMap>, times: fn(&BasinMap) -> &Vec<Option<f64>>| -> Vec<bool> {
                basin.map_or(Vec::new(), |map| {
                    let per_axis = map.per_axis;
                    (0..per_axis * per_axis)
                        .map(|k| times(map)[(k % per_axis) * per_axis + k / per_axis].is_some())
                        .collect()
                })
            };
        let cells = |times: fn(&BasinMap) -> &Vec<Option<f64>>| cells_of(basin.as_ref(), times);
        let (basin_neural, basin_analytic) = (cells(|m| &m.neural), cells(|m| &m.baseline));
        let basin_lqr = cells_of(lqr_basin.as_ref(), |m| &m.baseline);
        let fractions = basin.as_ref().map(BasinMap::fractions);
        let matching_ok = metrics.potential < MATCHING_TOLERANCE
            && metrics.kinetic.is_none_or(|k| k < MATCHING_TOLERANCE);
        let minimum_ok = metrics.grad_norm < GRADIENT_TOLERANCE && metrics.hess_min > 0.0;
        let m_d_ok = metrics.m_d_min > 0.0;
        let hurwitz_ok = metrics.max_re < 0.0;
        let closed_loop_ok = !cases.is_empty() && cases.iter().all(|c| c.passed);
        UnderCheckReport {
            plant: model.plant.name().to_string(),
            baseline: match BaselineKind::of(&model.plant, &model.design) {
                BaselineKind::Lqr => LQR_LABEL.into(),
                kind => kind.label().into(),
            },
            potential_relative_rms: metrics.potential,
            kinetic_relative_rms: metrics.kinetic,
            grad_norm_at_star: metrics.grad_norm,
            hessian_min_eig_at_star: metrics.hess_min,
            m_d_min_eig: metrics.m_d_min,
            max_real_eig: metrics.max_re,
            analytic_max_real_eig: metrics.analytic_max_re,
            cases,
            t_end_s: self.config.sim.t_end_s,
            basin_fraction: fractions.map(|f| f.0),
            analytic_basin_fraction: fractions.map(|f| f.1),
            basin_grid: basin.as_ref().map_or(0, |map| map.per_axis),
            basin_neural,
            basin_analytic,
            lqr_max_real_eig,
            lqr_basin_fraction: lqr_basin.as_ref().map(|map| map.fractions().1),
            basin_lqr,
            matching_ok,
            minimum_ok,
            m_d_ok,
            hurwitz_ok,
            closed_loop_ok,
            passed: matching_ok && minimum_ok && m_d_ok && hurwitz_ok && closed_loop_ok,
        }
    }
}

/// One case per initial state from the runs of each controller (neural,
/// baseline, and the LQR where it is shown beside the baseline).
fn cases_of(
    model: &UnderModel,
    initial_states: &[Vec<f64>],
    [neural, analytic]: &[Vec<Trajectory>; 2],
    lqr_runs: Option<&[Trajectory]>,
    final_error: impl Fn(&Trajectory) -> f64,
) -> Vec<UnderCase> {
    initial_states
        .iter()
        .zip(neural.iter().zip(analytic))
        .enumerate()
        .map(|(k, (x0, (n, a)))| {
            let settling = settling_time(model, n, FINAL_STATE_TOLERANCE);
            let lqr = lqr_runs.and_then(|runs| runs.get(k));
            UnderCase {
                x0: x0.clone(),
                settling_time_s: settling,
                final_error: final_error(n),
                peak_input: n.peak_torque(),
                analytic_settling_time_s: settling_time(model, a, FINAL_STATE_TOLERANCE),
                analytic_final_error: final_error(a),
                analytic_peak_input: a.peak_torque(),
                lqr_settling_time_s: lqr
                    .and_then(|run| settling_time(model, run, FINAL_STATE_TOLERANCE)),
                lqr_peak_input: lqr.map(Trajectory::peak_torque),
                passed: settling.is_some(),
            }
        })
        .collect()
}

/// How the check names the plant's LQR.
const LQR_LABEL: &str = "LQR (Q = I, R = 1)";

fn analytic_label() -> String {
    "analytic".into()
}

impl UnderCheckReport {
    /// The criteria: matching, the minimum at `q*`, `M_d > 0`, Hurwitz,
    /// the closed loop.
    pub fn verdict(&self) -> Verdict {
        let lines = self.criterion_lines();
        let criteria = lines
            .into_iter()
            .map(|(name, passed, line)| Criterion {
                name: name.into(),
                passed,
                detail: line,
            })
            .collect();
        let mut verdict = Verdict::from_criteria(criteria);
        verdict.passed = self.passed;
        verdict
    }

    /// One line per criterion (without the mark), with its name.
    fn criterion_lines(&self) -> Vec<(&'static str, bool, String)> {
        let kinetic = self.kinetic_relative_rms.map_or(String::new(), |k| {
            format!("; kinetic relative RMS {k:.2e} (< {MATCHING_TOLERANCE:.0e})")
        });
        let reached = self.cases.iter().filter(|c| c.passed).count();
        vec![
            (
                "matching",
                self.matching_ok,
                format!(
                    "matching: potential relative RMS {:.2e} (< {MATCHING_TOLERANCE:.0e}){kinetic}",
                    self.potential_relative_rms
                ),
            ),
            (
                "equilibrium",
                self.minimum_ok,
                format!(
                    "minimum at q*: |∇V_d(q*)| = {:.2e} (< {GRADIENT_TOLERANCE:.0e}), λ_min ∇²V_d(q*) = {:.4}",
                    self.grad_norm_at_star, self.hessian_min_eig_at_star
                ),
            ),
            (
                "M_d",
                self.m_d_ok,
                format!(
                    "M_d positive definite on the grid: smallest eigenvalue {:.4}",
                    self.m_d_min_eig
                ),
            ),
            (
                "hurwitz",
                self.hurwitz_ok,
                format!(
                    "linearised closed loop at x*: max Re λ = {:.4} ({} {:.4}{})",
                    self.max_real_eig,
                    self.baseline,
                    self.analytic_max_real_eig,
                    self.lqr_max_real_eig
                        .map_or(String::new(), |re| format!(", {LQR_LABEL} {re:.4}"))
                ),
            ),
            (
                "closed loop",
                self.closed_loop_ok,
                format!(
                    "closed loop: {reached} of {} states reach x* within {:.0} s (tolerance {FINAL_STATE_TOLERANCE:.0e})",
                    self.cases.len(),
                    self.t_end_s
                ),
            ),
        ]
    }

    /// The report as the CLI prints it.
    pub fn lines(&self) -> Vec<String> {
        let time = |t: Option<f64>| t.map_or("—".to_string(), |t| format!("{t:.1} s"));
        let mut lines: Vec<String> = self
            .criterion_lines()
            .into_iter()
            .map(|(_, passed, line)| format!("{} {line}", mark(passed)))
            .collect();
        for case in &self.cases {
            let lqr = case.lqr_peak_input.map_or(String::new(), |peak| {
                format!(
                    ", {LQR_LABEL} {} (|u| ≤ {peak:.1})",
                    time(case.lqr_settling_time_s)
                )
            });
            lines.push(format!(
                "     x0 = {:?}: neural settles {} (|u| ≤ {:.1}), {} {} (|u| ≤ {:.1}){lqr}",
                case.x0,
                time(case.settling_time_s),
                case.peak_input,
                self.baseline,
                time(case.analytic_settling_time_s),
                case.analytic_peak_input
            ));
        }
        if let (Some(n), Some(a)) = (self.basin_fraction, self.analytic_basin_fraction) {
            let lqr = self.lqr_basin_fraction.map_or(String::new(), |l| {
                format!(", {LQR_LABEL} {:.0} %", 100.0 * l)
            });
            lines.push(format!(
                "     basin over the q-plane at p = 0: neural {:.0} %, {} {:.0} %{lqr}",
                100.0 * n,
                self.baseline,
                100.0 * a
            ));
        }
        lines.push(format!("{} overall", mark(self.passed)));
        lines
    }
}
