//! The matching equations of SPEC §9 and the analytic IDA-PBC solutions.
//!
//! The residuals are written once, generic over `num_dual::DualNum`, so the
//! trainer gets their exact derivatives with respect to the networks'
//! outputs by forward-mode dual numbers (a dozen inputs per point) and the
//! check evaluates the same code on `f64`.

use nalgebra::{Matrix2, Vector2};
use num_dual::DualNum;

use crate::under::design::{InertiaDesign, UnderDesign, M_D_EPSILON};
use crate::under::plant::UnderPlant;

/// 2 × 2 matrices over any dual number.
pub(crate) type Mat<D> = [[D; 2]; 2];

/// `M_d(q)`, `∂M_d/∂q_i` and the `J2` coefficients `j(q)` at one `q`
/// (`J2 = [[0, j·p], [−j·p, 0]]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shaping<D> {
    pub m_d: Mat<D>,
    pub m_d_grad: [Mat<D>; 2],
    pub j2_coef: [D; 2],
}

/// The plant's data at one `q`, shared by every residual there.
#[derive(Clone, Copy, Debug)]
pub struct PlantAt {
    pub m: Matrix2<f64>,
    pub m_inv: Matrix2<f64>,
    pub m_grad: [Matrix2<f64>; 2],
    pub v_grad: Vector2<f64>,
    pub g_perp: Vector2<f64>,
}

impl PlantAt {
    pub fn new(plant: &UnderPlant, q: &[f64]) -> Self {
        let m = plant.mass(q);
        Self {
            m,
            m_inv: m.try_inverse().unwrap_or(Matrix2::from_element(f64::NAN)),
            m_grad: plant.mass_grad(q),
            v_grad: plant.potential_grad(q),
            g_perp: plant.g_perp(),
        }
    }
}

pub(crate) fn inverse<D: DualNum<f64> + Copy>(m: &Mat<D>) -> Mat<D> {
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    let inv = det.recip();
    [
        [m[1][1] * inv, -m[0][1] * inv],
        [-m[1][0] * inv, m[0][0] * inv],
    ]
}

fn mat_vec<D: DualNum<f64> + Copy>(m: &Mat<D>, v: [D; 2]) -> [D; 2] {
    [
        m[0][0] * v[0] + m[0][1] * v[1],
        m[1][0] * v[0] + m[1][1] * v[1],
    ]
}

/// `M_d M⁻¹` (a dual matrix times a plant matrix).
fn times_plant<D: DualNum<f64> + Copy>(m_d: &Mat<D>, m_inv: &Matrix2<f64>) -> Mat<D> {
    let mut out = [[m_d[0][0]; 2]; 2];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, entry) in row.iter_mut().enumerate() {
            *entry = m_d[i][0] * m_inv[(0, j)] + m_d[i][1] * m_inv[(1, j)];
        }
    }
    out
}

/// Potential matching residual `G⊥ {∇V − M_d M⁻¹ ∇V_d}` (one row, `m = 1`).
pub fn potential_residual<D: DualNum<f64> + Copy>(
    at: &PlantAt,
    shaping: &Shaping<D>,
    v_d_grad: [D; 2],
) -> D {
    let w = mat_vec(&times_plant(&shaping.m_d, &at.m_inv), v_d_grad);
    (-w[0] + at.v_grad[0]) * at.g_perp[0] + (-w[1] + at.v_grad[1]) * at.g_perp[1]
}

/// The three terms of the kinetic residual at momentum `p`, before `G⊥`:
/// `∇_q(pᵀM⁻¹p)`, `−M_d M⁻¹ ∇_q(pᵀM_d⁻¹p)` and `2 J2 M_d⁻¹ p`.
fn kinetic_terms<D: DualNum<f64> + Copy>(
    at: &PlantAt,
    shaping: &Shaping<D>,
    p: [f64; 2],
) -> [[D; 2]; 3] {
    let pv = Vector2::new(p[0], p[1]);
    let v = at.m_inv * pv;
    let zero = shaping.m_d[0][0] * 0.0;
    let plant_part = [
        zero - v.dot(&(at.m_grad[0] * v)),
        zero - v.dot(&(at.m_grad[1] * v)),
    ];
    let p_d = [zero + p[0], zero + p[1]];
    let y = mat_vec(&inverse(&shaping.m_d), p_d);
    let quad = |m: &Mat<D>| {
        let my = mat_vec(m, y);
        -(y[0] * my[0] + y[1] * my[1])
    };
    let desired_part = [quad(&shaping.m_d_grad[0]), quad(&shaping.m_d_grad[1])];
    let w = mat_vec(&times_plant(&shaping.m_d, &at.m_inv), desired_part);
    let j = shaping.j2_coef[0] * p[0] + shaping.j2_coef[1] * p[1];
    let gyro = [j * y[1] * 2.0, -j * y[0] * 2.0];
    [plant_part, [-w[0], -w[1]], gyro]
}

/// Kinetic matching residual at momentum `p`:
/// `G⊥ {∇_q(pᵀM⁻¹p) − M_d M⁻¹ ∇_q(pᵀM_d⁻¹p) + 2 J2 M_d⁻¹ p}`.
pub fn kinetic_residual<D: DualNum<f64> + Copy>(
    at: &PlantAt,
    shaping: &Shaping<D>,
    p: [f64; 2],
) -> D {
    let [plant_part, desired, gyro] = kinetic_terms(at, shaping, p);
    let row = |i: usize| desired[i] + gyro[i] + plant_part[i];
    row(0) * at.g_perp[0] + row(1) * at.g_perp[1]
}

/// The size of the kinetic residual's terms at `p`: the sum of the
/// magnitudes of its three terms (after `G⊥`), the scale its residual is
/// measured against.
pub(crate) fn kinetic_scale(at: &PlantAt, shaping: &Shaping<f64>, p: [f64; 2]) -> f64 {
    kinetic_terms(at, shaping, p)
        .iter()
        .map(|term| (at.g_perp[0] * term[0] + at.g_perp[1] * term[1]).abs())
        .sum()
}

/// The momenta at which the kinetic residual, quadratic in `p`, is sampled:
/// its three coefficients.
pub(crate) const KINETIC_MOMENTA: [[f64; 2]; 3] = [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]];

/// A learned `M_d = L Lᵀ + εI`, `L = [[l0, 0], [l1, l2]]`, with its
/// q-derivatives from those of `l` (`l_grad[i]` = `∂l/∂q_i`).
pub(crate) fn learned_shaping<D: DualNum<f64> + Copy>(
    l: [D; 3],
    l_grad: [[D; 3]; 2],
    j2_coef: [D; 2],
) -> Shaping<D> {
    let lower = |l: &[D; 3]| [[l[0], l[0] * 0.0], [l[1], l[2]]];
    let product = |a: &Mat<D>, b: &Mat<D>| {
        // a bᵀ
        let mut out = [[a[0][0] * 0.0; 2]; 2];
        for (i, row) in out.iter_mut().enumerate() {
            for (j, entry) in row.iter_mut().enumerate() {
                *entry = a[i][0] * b[j][0] + a[i][1] * b[j][1];
            }
        }
        out
    };
    let big_l = lower(&l);
    let mut m_d = product(&big_l, &big_l);
    m_d[0][0] += M_D_EPSILON;
    m_d[1][1] += M_D_EPSILON;
    let grad = |i: usize| {
        let dl = lower(&l_grad[i]);
        let a = product(&dl, &big_l);
        let b = product(&big_l, &dl);
        [
            [a[0][0] + b[0][0], a[0][1] + b[0][1]],
            [a[1][0] + b[1][0], a[1][1] + b[1][1]],
        ]
    };
    Shaping {
        m_d,
        m_d_grad: [grad(0), grad(1)],
        j2_coef,
    }
}

/// The fixed (not learned) `M_d`, `J2` of a design at `q`, or `None` when
/// they are learned.
pub fn fixed_shaping(plant: &UnderPlant, design: &UnderDesign, q: &[f64]) -> Option<Shaping<f64>> {
    match (&design.inertia, plant) {
        (InertiaDesign::Constant { a1, a2, a3 }, _) => Some(Shaping {
            m_d: [[*a1, *a2], [*a2, *a3]],
            m_d_grad: [[[0.0; 2]; 2]; 2],
            j2_coef: [0.0; 2],
        }),
        // First order: the law and the residuals need M_d, ∂M_d and J2.
        (InertiaDesign::FileBaseline, plant) => {
            Some(file_shaping(&plant.file_plant().baseline()?.law_at(q)))
        }
        _ => None,
    }
}

/// A plant file's known `M_d`, `∂M_d/∂q` and `J2` at one `q`.
fn file_shaping(at: &crate::plant_file::BaselineLawAt) -> Shaping<f64> {
    let entries = |m: &Matrix2<f64>| [[m[(0, 0)], m[(0, 1)]], [m[(1, 0)], m[(1, 1)]]];
    Shaping {
        m_d: entries(&at.m_d),
        m_d_grad: [entries(&at.m_d_grad[0]), entries(&at.m_d_grad[1])],
        j2_coef: at.j2_coef,
    }
}

/// `V_d`, `∇V_d`, `∇²V_d` at one `q`.
pub(crate) type PotentialAt = (f64, Vector2<f64>, Matrix2<f64>);

/// [`fixed_shaping`] and [`analytic_v_d`] of a baseline design at `q`
/// together: a plant file's known solution is evaluated once (its
/// formulas give both), not once for each.
pub(crate) fn baseline_at(
    plant: &UnderPlant,
    baseline: &UnderDesign,
    q: &[f64],
) -> Option<(Shaping<f64>, PotentialAt)> {
    if let InertiaDesign::FileBaseline = baseline.inertia {
        let at = plant.file_plant().baseline()?.at(q);
        return Some((file_shaping(&at.law()), (at.v_d, at.v_d_grad, at.v_d_hess)));
    }
    Some((
        fixed_shaping(plant, baseline, q)?,
        analytic_v_d(plant, baseline, q)?,
    ))
}

/// What the baseline's control law needs at `q`: [`baseline_at`] without
/// `∇²V_d` (a plant file's known solution from first-order duals: this
/// runs at every RK4 stage of the baseline's closed loop).
pub(crate) fn baseline_law_at(
    plant: &UnderPlant,
    baseline: &UnderDesign,
    q: &[f64],
) -> Option<(Shaping<f64>, f64, Vector2<f64>)> {
    if let InertiaDesign::FileBaseline = baseline.inertia {
        let at = plant.file_plant().baseline()?.law_at(q);
        return Some((file_shaping(&at), at.v_d, at.v_d_grad));
    }
    let (v_d, v_d_grad) = baseline.closed_form(plant)?.law_at(plant, q);
    Some((fixed_shaping(plant, baseline, q)?, v_d, v_d_grad))
}

/// `V_d`, `∇V_d`, `∇²V_d` of a plant's analytic baseline at `q`
/// (`V_d(q*) = 0`): a constant `M_d`'s closed form (`UnderDesign::closed_form`) or a
/// plant file's known `V_d`; `None` where the design has none (a learned
/// `M_d`: a file's baseline is then its known solution, see
/// `baseline_design`, or the LQR).
pub fn analytic_v_d(
    plant: &UnderPlant,
    design: &UnderDesign,
    q: &[f64],
) -> Option<(f64, Vector2<f64>, Matrix2<f64>)> {
    match &design.inertia {
        InertiaDesign::Constant { .. } => Some(design.closed_form(plant)?.at(plant, q)),
        InertiaDesign::FileBaseline => {
            let at = plant.file_plant().baseline()?.at(q);
            Some((at.v_d, at.v_d_grad, at.v_d_hess))
        }
        InertiaDesign::Learned { .. } => None,
    }
}

/// The potential matching to first order at `q* = 0`, for a learned
/// `M_d = L Lᵀ + εI` and `K = ∇²V_d(q*)` (`[K11, K12, K22]`):
/// `G⊥(∇²V − M_d M⁻¹ K)`, two entries (the term `∂(M_d M⁻¹)∇V_d` is left
/// out: the equilibrium rows hold `∇V_d(q*)` at zero). It vanishes for an
/// exact solution; as rows it keeps `M_d(q*)` where a `K > 0` can match
/// (docs/METHOD.md §11).
pub(crate) fn linearised_residual<D: DualNum<f64> + Copy>(
    at: &PlantAt,
    v_hess: &Matrix2<f64>,
    l: [D; 3],
    k: [D; 3],
) -> [D; 2] {
    let zero = l[0] * 0.0;
    let m_d = learned_shaping(l, [[zero; 3]; 2], [zero; 2]).m_d;
    let k = [[k[0], k[1]], [k[1], k[2]]];
    // u = G⊥ M_d M⁻¹ (a row), then r_j = (G⊥∇²V)_j − Σ_c u_c K_cj.
    let g = at.g_perp;
    let row: [D; 2] = [
        m_d[0][0] * g[0] + m_d[1][0] * g[1],
        m_d[0][1] * g[0] + m_d[1][1] * g[1],
    ];
    let u = [
        row[0] * at.m_inv[(0, 0)] + row[1] * at.m_inv[(1, 0)],
        row[0] * at.m_inv[(0, 1)] + row[1] * at.m_inv[(1, 1)],
    ];
    let target = v_hess.transpose() * g;
    [
        -(u[0] * k[0][0] + u[1] * k[1][0]) + target[0],
        -(u[0] * k[0][1] + u[1] * k[1][1]) + target[1],
    ]
}

/// The design the analytic baseline uses: for a plant file with a known
/// solution, that solution (with the design's `K_v`); else the design
/// itself (the wheel's constant `M_d` with its analytic `V_d`; a file
/// without a known solution has the LQR instead).
pub(crate) fn baseline_design(plant: &UnderPlant, design: &UnderDesign) -> UnderDesign {
    let mut baseline = design.clone();
    if plant.file_plant().baseline().is_some() {
        // The design's K_v (by default the file's): the K_v slider moves
        // both controllers, which are then compared at the same damping.
        baseline.inertia = InertiaDesign::FileBaseline;
    }
    baseline
}

/// The IDA-PBC control law of SPEC §9 (`m = 1`):
/// `u = (GᵀG)⁻¹Gᵀ(∇_qH − M_d M⁻¹∇_qH_d + J2 M_d⁻¹p) − K_v Gᵀ M_d⁻¹ p`,
/// and `H_d = ½ pᵀM_d⁻¹p + V_d`. Returns `(u, H_d, ∇H_d)` with
/// `∇_q H_d = ∇V_d − ½ (M_d⁻¹p)ᵀ ∂M_d/∂q (M_d⁻¹p)` and `∇_p H_d = M_d⁻¹p`.
pub(crate) fn control_law_and_grad(
    plant: &UnderPlant,
    shaping: &Shaping<f64>,
    v_d: f64,
    v_d_grad: Vector2<f64>,
    k_v: f64,
    x: &[f64],
) -> (f64, f64, [f64; 4]) {
    let h_grad = plant.plant().energy_grad(x);
    let p = [x[2], x[3]];
    let m_d_inv = inverse(&shaping.m_d);
    let y = mat_vec(&m_d_inv, p);
    let quad = |m: &Mat<f64>| {
        let my = mat_vec(m, y);
        -(y[0] * my[0] + y[1] * my[1])
    };
    let h_d_q = [
        v_d_grad[0] + 0.5 * quad(&shaping.m_d_grad[0]),
        v_d_grad[1] + 0.5 * quad(&shaping.m_d_grad[1]),
    ];
    let m_inv = plant
        .mass(&x[..2])
        .try_inverse()
        .unwrap_or(Matrix2::from_element(f64::NAN));
    let w = mat_vec(&times_plant(&shaping.m_d, &m_inv), h_d_q);
    let j = shaping.j2_coef[0] * p[0] + shaping.j2_coef[1] * p[1];
    let t = [h_grad[0] - w[0] + j * y[1], h_grad[1] - w[1] - j * y[0]];
    let g = plant.g();
    let u = (g[0] * t[0] + g[1] * t[1]) / g.norm_squared() - k_v * (g[0] * y[0] + g[1] * y[1]);
    let h_d = 0.5 * (p[0] * y[0] + p[1] * y[1]) + v_d;
    (u, h_d, [h_d_q[0], h_d_q[1], y[0], y[1]])
}

/// The real closed loop linearised at `x* = 0`, exactly:
/// `A = [[0, M⁻¹], [−∇²V + G ∂u/∂q, −D M⁻¹ + G ∂u/∂p]]` with, at `p = 0`,
/// `∂u/∂q_j = (GᵀG)⁻¹Gᵀ(∂_j∇V − ∂_j(M_d M⁻¹)∇V_d − M_d M⁻¹ ∂_j∇V_d)` and
/// `∂u/∂p = −K_v Gᵀ M_d⁻¹` (every other term is quadratic in `p`).
pub fn linearisation(
    plant: &UnderPlant,
    shaping: &Shaping<f64>,
    v_d_grad: Vector2<f64>,
    v_d_hess: Matrix2<f64>,
    k_v: f64,
) -> nalgebra::Matrix4<f64> {
    let q = [0.0, 0.0];
    let at = PlantAt::new(plant, &q);
    let m_d = Matrix2::new(
        shaping.m_d[0][0],
        shaping.m_d[0][1],
        shaping.m_d[1][0],
        shaping.m_d[1][1],
    );
    let dm_d = |i: usize| {
        let d = shaping.m_d_grad[i];
        Matrix2::new(d[0][0], d[0][1], d[1][0], d[1][1])
    };
    let g = plant.g();
    let gg = g.norm_squared();
    let v_hess = plant.potential_hess(&q);
    let w = m_d * at.m_inv;
    let mut du_dq = Vector2::zeros();
    for j in 0..2 {
        let d_m_inv = -at.m_inv * at.m_grad[j] * at.m_inv;
        let d_w = dm_d(j) * at.m_inv + m_d * d_m_inv;
        let col = v_hess.column(j) - d_w * v_d_grad - w * v_d_hess.column(j);
        du_dq[j] = g.dot(&col) / gg;
    }
    let m_d_inv = m_d.try_inverse().unwrap_or(Matrix2::from_element(f64::NAN));
    let du_dp = -(m_d_inv * g) * k_v; // (Gᵀ M_d⁻¹)ᵀ, M_d symmetric
    let d = plant.plant().damping();
    let d = Matrix2::new(d[(0, 0)], d[(0, 1)], d[(1, 0)], d[(1, 1)]);
    let mut a = nalgebra::Matrix4::zeros();
    a.fixed_view_mut::<2, 2>(0, 2).copy_from(&at.m_inv);
    a.fixed_view_mut::<2, 2>(2, 0)
        .copy_from(&(-v_hess + g * du_dq.transpose()));
    a.fixed_view_mut::<2, 2>(2, 2)
        .copy_from(&(-d * at.m_inv + g * du_dp.transpose()));
    a
}
