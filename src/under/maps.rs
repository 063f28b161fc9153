//! What the landscape panel draws, computed from a model (no drawing):
//! the neural and the analytic `V_d` and the neural potential matching
//! residual `|G⊥{∇V − M_d M⁻¹∇V_d}|` on one grid over the q-domain.

use nidapbc_core::under::check::q_grid;
use nidapbc_core::under::model::UnderModel;
use nidapbc_core::under::shaping::{analytic_v_d, baseline_design, potential_residual, PlantAt};

/// Grid points per axis: cheap enough to redo twice a second.
pub const MAP_PER_AXIS: usize = 61;

/// The maps of one model, values row-major with `q1` the outer index
/// (as `q_grid` lays them out).
#[derive(Clone, Debug, PartialEq)]
pub struct UnderMaps {
    pub per_axis: usize,
    pub q1_range: (f64, f64),
    pub q2_range: (f64, f64),
    pub neural_v_d: Vec<f64>,
    pub analytic_v_d: Vec<f64>,
    /// `|potential residual|` of the neural `V_d`.
    pub residual: Vec<f64>,
    /// Which model version these maps show.
    pub version: u64,
}

impl UnderMaps {
    pub fn compute(model: &UnderModel, version: u64) -> Self {
        let per_axis = MAP_PER_AXIS;
        let qs = q_grid(model, per_axis);
        let mut ev = model.evaluator();
        let values = model.point_values(&mut ev, &qs);
        let baseline = baseline_design(&model.design);
        let mut neural_v_d = Vec::with_capacity(values.len());
        let mut analytic = Vec::with_capacity(values.len());
        let mut residual = Vec::with_capacity(values.len());
        for (q, v) in qs.chunks_exact(2).zip(&values) {
            neural_v_d.push(v.v_d);
            analytic.push(analytic_v_d(&model.plant, &baseline, q).map_or(f64::NAN, |a| a.0));
            let at = PlantAt::new(&model.plant, q);
            residual
                .push(potential_residual(&at, &v.shaping, [v.v_d_grad[0], v.v_d_grad[1]]).abs());
        }
        let design = &model.design;
        Self {
            per_axis,
            q1_range: (design.q_min[0], design.q_max[0]),
            q2_range: (design.q_min[1], design.q_max[1]),
            neural_v_d,
            analytic_v_d: analytic,
            residual,
            version,
        }
    }

    /// The value of `values` nearest `(q1, q2)`, if inside the grid.
    pub fn at(&self, values: &[f64], q1: f64, q2: f64) -> Option<f64> {
        let index = |v: f64, (lo, hi): (f64, f64)| {
            let t = (v - lo) / (hi - lo);
            (0.0..=1.0)
                .contains(&t)
                .then(|| (t * (self.per_axis - 1) as f64).round() as usize)
        };
        let (a, b) = (index(q1, self.q1_range)?, index(q2, self.q2_range)?);
        values.get(a * self.per_axis + b).copied()
    }
}
