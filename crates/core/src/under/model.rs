//! The networks of an underactuated design and the trained model: `V_d(q)`
//! always, and when `M_d` is learned one more network whose five outputs
//! are `L(q)` (three entries of the lower triangle, `M_d = L Lᵀ + εI`) and
//! the two `J2` coefficients `j(q)` (`J2 = [[0, j·p], [−j·p, 0]]`).

use nalgebra::{DVector, Matrix2, Vector2};
use serde::{Deserialize, Serialize};

use crate::closed_loop::{BatchLaw, ClosedLoop, Controller, EnergyAndControls};
use crate::lqr::Lqr;
use crate::nn::kernel::{hessian_channel, Mlp, Order, Workspace, VALUE_CHANNEL};
use crate::nn::rng::seeded_rng;
use crate::under::design::{check_initial_states, UnderDesign};
use crate::under::plant::{lqr_closed_loop, UnderPlant};
use crate::under::shaping::{
    analytic_v_d, baseline_at, baseline_design, baseline_law_at, control_law_and_grad,
    fixed_shaping, learned_shaping, linearisation, potential_residual, PlantAt, Shaping,
};

/// Outputs of the shape network: `L` (3) then `j` (2).
pub(crate) const SHAPE_OUTPUTS: usize = 5;

/// Network shapes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnderNetworkConfig {
    pub hidden: Vec<usize>,
    /// Output scale of `V_d` in training (folded on export).
    pub v_d_output_scale: f64,
}

impl Default for UnderNetworkConfig {
    fn default() -> Self {
        Self {
            hidden: vec![16, 16],
            v_d_output_scale: 10.0,
        }
    }
}

/// `V_d` and, when learned, the shape network; `θ = [θ_Vd | θ_shape]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnderNetworks {
    pub v_d: Mlp,
    pub shape: Option<Mlp>,
}

impl UnderNetworks {
    pub fn new(config: &UnderNetworkConfig, design: &UnderDesign) -> Self {
        let center = design.domain_center();
        let scale: Vec<f64> = design.domain_half_width().iter().map(|h| 1.0 / h).collect();
        let build = |outputs: usize| {
            let mut sizes = vec![2];
            sizes.extend(&config.hidden);
            sizes.push(outputs);
            let mut net = Mlp::new(sizes);
            net.input_center = center.clone();
            net.input_scale = scale.clone();
            net
        };
        let mut v_d = build(1);
        v_d.output_scale = config.v_d_output_scale;
        let shape = design.learns_inertia().then(|| build(SHAPE_OUTPUTS));
        Self { v_d, shape }
    }
    pub fn param_count(&self) -> usize {
        self.v_d.param_count() + self.shape.as_ref().map_or(0, Mlp::param_count)
    }
    pub fn split<'a>(&self, theta: &'a [f64]) -> (&'a [f64], &'a [f64]) {
        theta.split_at(self.v_d.param_count())
    }
    /// The weights, in these networks' scaling, of the same functions as
    /// `other`'s with `theta`; `None` if the shapes (or whether `M_d` is
    /// learned) differ.
    pub fn params_from(&self, other: &UnderNetworks, theta: &[f64]) -> Option<Vec<f64>> {
        let (theta_v, theta_s) = other.split(theta);
        let mut params = self
            .v_d
            .params_for_layers(&other.v_d.folded_layers(theta_v))?;
        match (&self.shape, &other.shape) {
            (Some(mine), Some(theirs)) => {
                params.extend(mine.params_for_layers(&theirs.folded_layers(theta_s))?);
            }
            (None, None) => {}
            _ => return None,
        }
        Some(params)
    }
    /// Glorot initialisation from one seed.
    pub fn init(&self, seed: u64) -> Vec<f64> {
        let mut rng = seeded_rng(seed);
        let mut theta = self.v_d.glorot_init(&mut rng);
        if let Some(shape) = &self.shape {
            theta.extend(shape.glorot_init(&mut rng));
        }
        theta
    }
}

/// The loss terms (SPEC §9), unweighted, and the weighted total.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UnderTerms {
    /// Mean squared potential residual.
    pub potential: f64,
    /// Mean squared kinetic residual (0 unless `M_d` is learned).
    pub kinetic: f64,
    /// `‖∇V_d(q*)‖² + V_d(q*)²`.
    pub eq: f64,
    /// `max{0, c − λ_min(∇²V_d(q*))}`.
    pub lyap: f64,
    /// `(M_d11(q*) − m_d11_star)²` (0 unless learned); for a plant file
    /// `‖M_d(q*) − M_d*‖²` over its three entries (see `under::train`).
    pub scale: f64,
    /// `‖G⊥(∇²V − M_d M⁻¹ ∇²V_d)(q*)‖²`, the matching to first order at
    /// `q*` (0 unless `M_d` is learned and the term weighted).
    #[serde(default)]
    pub linear: f64,
    /// The mean squared `max{0, ½c‖q − q*‖² − V_d(q)}` over the points
    /// (0 unless the term is weighted).
    #[serde(default)]
    pub floor: f64,
    pub total: f64,
}

impl UnderTerms {
    pub fn is_finite(&self) -> bool {
        [
            self.potential,
            self.kinetic,
            self.eq,
            self.lyap,
            self.scale,
            self.linear,
            self.floor,
            self.total,
        ]
        .iter()
        .all(|v| v.is_finite())
    }
}

/// What the training left on record.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UnderRecord {
    pub seed: u64,
    pub gauss_newton_iterations: u64,
    /// The loss when the model was taken (per term).
    pub loss: UnderTerms,
}

/// A trained (or training) underactuated controller.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnderModel {
    pub plant: UnderPlant,
    pub design: UnderDesign,
    pub nets: UnderNetworks,
    pub theta: Vec<f64>,
    pub record: UnderRecord,
}

/// The learned quantities at one `q`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointValues {
    pub v_d: f64,
    pub v_d_grad: Vector2<f64>,
    pub shaping: Shaping<f64>,
}

/// What a map of a model over `q` shows, per point: the learned `V_d`,
/// the analytic baseline's `V_d`, and `|G⊥{∇V − M_d M⁻¹∇V_d}|` of the
/// learned one.
#[derive(Clone, Debug, PartialEq)]
pub struct Landscape {
    pub v_d: Vec<f64>,
    pub analytic_v_d: Vec<f64>,
    pub residual: Vec<f64>,
    /// The smallest eigenvalue of `M_d(q)` (the learned one's, or the
    /// design's).
    pub m_d_min_eig: Vec<f64>,
}

/// The baseline an underactuated design is judged against.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BaselineKind {
    /// The LQR of a plant file that gives no IDA-PBC solution.
    Lqr,
    /// The plant file's known solution (`[baseline]`).
    Known,
    /// The closed-form solution of a constant `M_d` (the wheel's).
    Analytic,
}

impl BaselineKind {
    pub fn of(plant: &UnderPlant, design: &UnderDesign) -> Self {
        if design.baseline_is_lqr(plant) {
            BaselineKind::Lqr
        } else if plant.file_plant().baseline().is_some() {
            BaselineKind::Known
        } else {
            BaselineKind::Analytic
        }
    }

    /// Its name in the check and the panels.
    pub fn label(self) -> &'static str {
        match self {
            BaselineKind::Lqr => "LQR",
            BaselineKind::Known => "known solution",
            BaselineKind::Analytic => "analytic",
        }
    }

    /// Its title over its drawing.
    pub fn title(self) -> &'static str {
        match self {
            BaselineKind::Lqr => "LQR",
            BaselineKind::Known => "Known IDA-PBC solution",
            BaselineKind::Analytic => "Analytic IDA-PBC",
        }
    }
}

/// How the underactuated views name a controller (the baseline by its
/// [`BaselineKind`]).
pub fn controller_label(
    plant: &UnderPlant,
    design: &UnderDesign,
    controller: Controller,
) -> &'static str {
    match controller {
        Controller::Neural => "neural",
        Controller::Baseline => BaselineKind::of(plant, design).label(),
    }
}

/// Reusable buffers for evaluating a model.
#[derive(Clone, Debug, Default)]
pub struct UnderEvaluator {
    ws_v: Workspace,
    ws_shape: Workspace,
    /// A plant file's baseline, designed once per evaluator.
    lqr: Option<Lqr>,
}

impl UnderModel {
    pub fn evaluator(&self) -> UnderEvaluator {
        UnderEvaluator {
            lqr: self.lqr(),
            ..UnderEvaluator::default()
        }
    }

    /// A plant file's baseline: the LQR at `x*` with `Q = I`, `R = 1`
    /// (`None` for the plants with an analytic baseline, or if the
    /// Riccati equation has no stabilising solution).
    pub fn lqr(&self) -> Option<Lqr> {
        if !self.design.baseline_is_lqr(&self.plant) {
            return None;
        }
        self.plant_lqr()
    }

    /// The plant's LQR at `x*` with `Q = I`, `R = 1`, whatever the
    /// baseline: the check shows it beside an analytic one too (`None` if
    /// the Riccati equation has no stabilising solution).
    pub fn plant_lqr(&self) -> Option<Lqr> {
        self.plant.lqr().ok()
    }

    /// `V_d`, `∇V_d` and the shaping at each `q` (`points × 2`).
    pub fn point_values(&self, ev: &mut UnderEvaluator, qs: &[f64]) -> Vec<PointValues> {
        let points = qs.len() / 2;
        let (theta_v, theta_s) = self.nets.split(&self.theta);
        self.nets
            .v_d
            .forward(theta_v, qs, Order::Gradient, &mut ev.ws_v);
        if let Some(shape) = &self.nets.shape {
            shape.forward(theta_s, qs, Order::Gradient, &mut ev.ws_shape);
        }
        (0..points)
            .map(|k| {
                let q = &qs[2 * k..2 * k + 2];
                let shaping = match &self.nets.shape {
                    None => fixed_shaping(&self.plant, &self.design, q).unwrap_or_else(nan_shaping),
                    Some(_) => shaping_from_outputs(&ev.ws_shape, k),
                };
                PointValues {
                    v_d: ev.ws_v.output(VALUE_CHANNEL, k, 0),
                    v_d_grad: Vector2::new(ev.ws_v.output(1, k, 0), ev.ws_v.output(2, k, 0)),
                    shaping,
                }
            })
            .collect()
    }

    /// The [`Landscape`] at each `q` (`points × 2`).
    pub fn landscape(&self, qs: &[f64]) -> Landscape {
        let mut ev = self.evaluator();
        let values = self.point_values(&mut ev, qs);
        let baseline = baseline_design(&self.plant, &self.design);
        let mut landscape = Landscape {
            v_d: Vec::with_capacity(values.len()),
            analytic_v_d: Vec::with_capacity(values.len()),
            residual: Vec::with_capacity(values.len()),
            m_d_min_eig: Vec::with_capacity(values.len()),
        };
        for (q, v) in qs.chunks_exact(2).zip(&values) {
            landscape.v_d.push(v.v_d);
            landscape
                .analytic_v_d
                .push(analytic_v_d(&self.plant, &baseline, q).map_or(f64::NAN, |a| a.0));
            let at = PlantAt::new(&self.plant, q);
            let grad = [v.v_d_grad[0], v.v_d_grad[1]];
            landscape
                .residual
                .push(potential_residual(&at, &v.shaping, grad).abs());
            let [[a, b], [_, d]] = v.shaping.m_d;
            let half_gap = (0.25 * (a - d) * (a - d) + b * b).sqrt();
            landscape.m_d_min_eig.push(0.5 * (a + d) - half_gap);
        }
        landscape
    }

    /// `V_d(q*)`, `∇V_d(q*)`, `∇²V_d(q*)`.
    pub(crate) fn v_d_at_star(&self, ev: &mut UnderEvaluator) -> (f64, Vector2<f64>, Matrix2<f64>) {
        let (theta_v, _) = self.nets.split(&self.theta);
        let q = self.design.q_star();
        self.nets
            .v_d
            .forward(theta_v, &q, Order::Hessian, &mut ev.ws_v);
        let out = |ch: usize| ev.ws_v.output(ch, 0, 0);
        let h01 = out(hessian_channel(2, 0, 1));
        (
            out(VALUE_CHANNEL),
            Vector2::new(out(1), out(2)),
            Matrix2::new(
                out(hessian_channel(2, 0, 0)),
                h01,
                h01,
                out(hessian_channel(2, 1, 1)),
            ),
        )
    }

    /// `(u, H_d)` of a controller at each state (`k × 4`).
    pub fn controls(
        &self,
        ev: &mut UnderEvaluator,
        controller: Controller,
        xs: &[f64],
    ) -> Vec<(f64, f64)> {
        self.laws(ev, controller, xs)
            .into_iter()
            .map(|(u, h_d, _)| (u, h_d))
            .collect()
    }

    /// `(u, H_d, ∇H_d)` of a controller at each state (`k × 4`).
    pub(crate) fn laws(
        &self,
        ev: &mut UnderEvaluator,
        controller: Controller,
        xs: &[f64],
    ) -> Vec<(f64, f64, [f64; 4])> {
        let states: Vec<&[f64]> = xs.chunks_exact(4).collect();
        match controller {
            Controller::Neural => {
                let qs: Vec<f64> = states.iter().flat_map(|x| x[..2].iter().copied()).collect();
                let values = self.point_values(ev, &qs);
                states
                    .iter()
                    .zip(values)
                    .map(|(x, v)| {
                        control_law_and_grad(
                            &self.plant,
                            &v.shaping,
                            v.v_d,
                            v.v_d_grad,
                            self.design.k_v,
                            x,
                        )
                    })
                    .collect()
            }
            Controller::Baseline if self.design.baseline_is_lqr(&self.plant) => states
                .iter()
                .map(|x| match &ev.lqr {
                    Some(lqr) => {
                        let (value, grad) = lqr.value_and_grad(x);
                        (
                            lqr.control(x)[0],
                            value,
                            [grad[0], grad[1], grad[2], grad[3]],
                        )
                    }
                    None => (f64::NAN, f64::NAN, [f64::NAN; 4]),
                })
                .collect(),
            Controller::Baseline => {
                let baseline = baseline_design(&self.plant, &self.design);
                states
                    .iter()
                    .map(|x| baseline_control(&self.plant, &baseline, x))
                    .collect()
            }
        }
    }

    /// The neural closed loop linearised at `x*`.
    pub fn linearisation(&self, ev: &mut UnderEvaluator) -> nalgebra::Matrix4<f64> {
        let (_, grad, hess) = self.v_d_at_star(ev);
        let q = self.design.q_star();
        let shaping = self.point_values(ev, &q)[0].shaping;
        linearisation(&self.plant, &shaping, grad, hess, self.design.k_v)
    }
}

/// The learned `M_d`, `∂M_d/∂q` and `J2` at point `k` of a gradient-order
/// pass of the shape network.
pub(crate) fn shaping_from_outputs(ws: &Workspace, k: usize) -> Shaping<f64> {
    let o = |ch: usize, i: usize| ws.output(ch, k, i);
    learned_shaping(
        [o(0, 0), o(0, 1), o(0, 2)],
        [[o(1, 0), o(1, 1), o(1, 2)], [o(2, 0), o(2, 1), o(2, 2)]],
        [o(0, 3), o(0, 4)],
    )
}

fn nan_shaping() -> Shaping<f64> {
    Shaping {
        m_d: [[f64::NAN; 2]; 2],
        m_d_grad: [[[f64::NAN; 2]; 2]; 2],
        j2_coef: [f64::NAN; 2],
    }
}

/// `(u, H_d, ∇H_d)` of the analytic IDA-PBC baseline (SPEC §9) at `x`,
/// for the baseline's own design ([`baseline_design`]; made once per
/// batch, not per state).
fn baseline_control(plant: &UnderPlant, baseline: &UnderDesign, x: &[f64]) -> (f64, f64, [f64; 4]) {
    match baseline_law_at(plant, baseline, &x[..2]) {
        Some((shaping, v_d, grad)) => {
            control_law_and_grad(plant, &shaping, v_d, grad, baseline.k_v, x)
        }
        None => (f64::NAN, f64::NAN, [f64::NAN; 4]),
    }
}

/// The closed-loop equilibrium a state belongs to: where the design has a
/// closed-form `V_d` of a `2π`-periodic potential, the family
/// `q_i = 2πj`, `z = 0` nearest in `q_i` (the wheel's
/// `(2πj, −2πjγ2, 0, 0)`, SPEC §9); else `x*`.
pub(crate) fn nearest_equilibrium(model: &UnderModel, x: &[f64]) -> Vec<f64> {
    match model.design.closed_form(&model.plant) {
        Some(closed_form) => {
            let [q1, q2] = closed_form.nearest_equilibrium(&model.plant, x);
            vec![q1, q2, 0.0, 0.0]
        }
        None => model.design.x_star(),
    }
}

/// One controller of an underactuated model, for the analyses.
struct UnderLaw {
    model: UnderModel,
    evaluator: UnderEvaluator,
    controller: Controller,
}

impl BatchLaw for UnderLaw {
    fn controls(&mut self, xs: &[f64]) -> Vec<DVector<f64>> {
        self.model
            .controls(&mut self.evaluator, self.controller, xs)
            .into_iter()
            .map(|(u, _)| DVector::from_element(1, u))
            .collect()
    }
    fn energies(&mut self, xs: &[f64]) -> Vec<f64> {
        self.model
            .controls(&mut self.evaluator, self.controller, xs)
            .into_iter()
            .map(|(_, h_d)| h_d)
            .collect()
    }
    fn energy_and_controls(&mut self, xs: &[f64]) -> EnergyAndControls {
        let mut out = EnergyAndControls::default();
        for (u, h_d, grad) in self.model.laws(&mut self.evaluator, self.controller, xs) {
            out.h_d.push(h_d);
            out.h_d_grad.push(DVector::from_column_slice(&grad));
            out.controls.push(DVector::from_element(1, u));
        }
        out
    }
}

impl ClosedLoop for UnderModel {
    fn plant(&self) -> &dyn crate::plant::MechanicalSystem {
        self.plant.plant()
    }
    fn x_star(&self) -> Vec<f64> {
        self.design.x_star()
    }
    fn state_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let p_max = |i: usize| self.design.p_max.get(i).copied().unwrap_or(1.0);
        (
            vec![
                self.design.q_min[0],
                self.design.q_min[1],
                -p_max(0),
                -p_max(1),
            ],
            vec![
                self.design.q_max[0],
                self.design.q_max[1],
                p_max(0),
                p_max(1),
            ],
        )
    }
    fn initial_states(&self) -> Vec<Vec<f64>> {
        check_initial_states(&self.plant)
    }
    fn law(&self, controller: Controller) -> Box<dyn BatchLaw> {
        Box::new(UnderLaw {
            model: self.clone(),
            evaluator: self.evaluator(),
            controller,
        })
    }
    fn equilibrium_near(&self, x: &[f64]) -> Vec<f64> {
        nearest_equilibrium(self, x)
    }
}

/// The baseline's closed loop linearised at `x*`: the analytic IDA-PBC
/// design's, or a plant file's LQR `A − BK`.
pub(crate) fn analytic_linearisation(
    plant: &UnderPlant,
    design: &UnderDesign,
) -> nalgebra::Matrix4<f64> {
    if design.baseline_is_lqr(plant) {
        return match plant.lqr() {
            Ok(lqr) => lqr_closed_loop(&lqr),
            Err(_) => nalgebra::Matrix4::from_element(f64::NAN),
        };
    }
    let baseline = baseline_design(plant, design);
    let q = baseline.q_star();
    match baseline_at(plant, &baseline, &q) {
        Some((shaping, (_, grad, hess))) => {
            linearisation(plant, &shaping, grad, hess, baseline.k_v)
        }
        None => nalgebra::Matrix4::from_element(f64::NAN),
    }
}
