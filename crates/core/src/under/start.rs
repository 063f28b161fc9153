//! Where a learned `M_d` starts when no one has written a solution down
//! (docs/METHOD.md §11): a constant `M_d0` for which the potential
//! matching, linearised at `q* = 0`, has a solution with `∇²V_d(q*) > 0`.
//!
//! With `M_d` constant and `∇V_d(q*) = 0`, the potential equation
//! `G⊥(∇V − M_d M⁻¹ ∇V_d) = 0` to first order in `q` reads
//! `K w = ∇²V G⊥ᵀ =: b` with `K = ∇²V_d(q*)` and `w = M⁻¹ M_d G⊥ᵀ` (all
//! at `q*`). A symmetric `K > 0` with `Kw = b` exists (n = 2) exactly
//! when `wᵀb > 0`, and `wᵀb = G⊥ M_d M⁻¹ ∇²V G⊥ᵀ = ⟨M_d, C⟩` with
//! `C = sym(M⁻¹ ∇²V G⊥ᵀ G⊥)`: linear in `M_d`. So the start is an
//! eigenproblem: `M_d0` along `C`'s top eigenvector `v`
//! (`⟨M_d, C⟩ = λ_max > 0` needed), plus a share `δ` of the other
//! eigenvector `w` that keeps `M_d0` positive definite and the margin at
//! `λ_max / 2`: `M_d0 = v vᵀ + δ w wᵀ`, scaled so that its smallest
//! eigenvalue stays well above the floor `ε` of a learned `M_d`. For the
//! inertia wheel the condition is the known `a1 + a2 < 0`.
//!
//! That cone leaves the rest of the linear design open, and the eigen
//! start's learned loop kept a marginal linearisation (the cart-pole's
//! slowest mode −0.0009 s⁻¹, the acrobot's −0.11). So the start is
//! instead, where one exists, the design inside the cone whose IDA-PBC
//! law linearises to the LQR's closed loop ([`lqr_matched`]), with its
//! `∇²V_d(q*)` and `K_v`; the eigen start remains for a plant whose LQR
//! cannot be matched.

use std::cell::RefCell;

use nalgebra::{Matrix2, SymmetricEigen};

use crate::under::plant::{lqr_closed_loop, UnderPlant};

/// `C = sym(M⁻¹ ∇²V G⊥ᵀ G⊥)` at `q* = 0`.
fn margin_matrix(plant: &UnderPlant) -> Option<Matrix2<f64>> {
    let q = [0.0, 0.0];
    let m_inv = plant.mass(&q).try_inverse()?;
    let g_perp = plant.g_perp();
    let c = m_inv * plant.potential_hess(&q) * g_perp * g_perp.transpose();
    Some((c + c.transpose()) * 0.5)
}

/// `⟨M_d, C⟩ = G⊥ M_d M⁻¹ ∇²V G⊥ᵀ`: positive exactly when a constant
/// `M_d` lets the linearised potential matching have `∇²V_d(q*) > 0`.
pub fn linearised_margin(plant: &UnderPlant, m_d: &Matrix2<f64>) -> f64 {
    margin_matrix(plant).map_or(f64::NAN, |c| m_d.component_mul(&c).sum())
}

/// `M_d0` of [`linearised_design`], or why no constant `M_d` can give
/// `V_d` a minimum at `q*`; `floor` is the `ε` of the learned
/// `M_d = L Lᵀ + εI`.
pub fn linearised_start(plant: &UnderPlant, floor: f64) -> Result<Matrix2<f64>, String> {
    linearised_design(plant, floor).map(|design| design.m_d)
}

/// The eigen start: `M_d0 = v vᵀ + δ w wᵀ` (module docs), or why no
/// constant `M_d` can give `V_d` a minimum at `q*`.
fn eigen_start(plant: &UnderPlant, floor: f64) -> Result<Matrix2<f64>, String> {
    let c = margin_matrix(plant).ok_or_else(|| "M(q*) is singular".to_owned())?;
    let eigen = SymmetricEigen::new(c);
    let (top, bottom) = if eigen.eigenvalues[0] >= eigen.eigenvalues[1] {
        (0, 1)
    } else {
        (1, 0)
    };
    let (lambda_max, lambda_min) = (eigen.eigenvalues[top], eigen.eigenvalues[bottom]);
    let scale = lambda_max.abs().max(lambda_min.abs());
    // NaN fails this test too.
    if lambda_max.is_nan() || lambda_max <= 1e-12 * scale.max(1e-300) {
        return Err(format!(
            "no constant M_d gives V_d a minimum at q* (the linearised potential matching needs \
             G⊥ M_d M⁻¹ ∇²V G⊥ᵀ > 0; its largest attainable value is {lambda_max:.3e})"
        ));
    }
    let delta = if lambda_min < 0.0 {
        (lambda_max / (2.0 * -lambda_min)).min(1.0)
    } else {
        1.0
    };
    let v = eigen.eigenvectors.column(top);
    let w = eigen.eigenvectors.column(bottom);
    let m_d0 = v * v.transpose() + w * w.transpose() * delta;
    // The learned M_d = L Lᵀ + εI cannot go below ε: the start's smallest
    // eigenvalue is kept at 10ε (the cart-pole's δ is about 1e-3, so at
    // unit scale the floor would swallow it), its largest at 1 or more.
    let (smallest, largest) = (delta.min(1.0), delta.max(1.0));
    let scale = (1.0 / largest).max(10.0 * floor / smallest);
    Ok(m_d0 * scale)
}

/// A linear IDA-PBC design at `q* = 0`: a constant `M_d`, and, where
/// the LQR's closed loop can be matched, the `∇²V_d(q*)` and `K_v` that
/// make the IDA-PBC law's linearisation equal it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearisedDesign {
    pub m_d: Matrix2<f64>,
    /// `K = ∇²V_d(q*)`, at `m_d`'s scale.
    pub v_d_hess: Option<Matrix2<f64>>,
    /// `K_v`, at `m_d`'s scale.
    pub k_v: Option<f64>,
}

/// The `K` of the linearised potential matching `K w = b` (`w = M⁻¹ M_d
/// G⊥ᵀ`, `b = ∇²V G⊥ᵀ` at `q*`) with curvature `k` along `w`'s normal:
/// `K = b bᵀ / wᵀb + k n nᵀ`, positive definite exactly when `wᵀb > 0`
/// and `k > 0`. `None` outside the cone `wᵀb > 0`.
pub fn matched_hessian(plant: &UnderPlant, m_d: &Matrix2<f64>, k: f64) -> Option<Matrix2<f64>> {
    let q = [0.0, 0.0];
    let g_perp = plant.g_perp();
    let w = plant.mass(&q).try_inverse()? * m_d * g_perp;
    let b = plant.potential_hess(&q) * g_perp;
    let wb = w.dot(&b);
    if wb.is_nan() || wb <= 0.0 || w.norm() == 0.0 {
        return None;
    }
    let normal = nalgebra::Vector2::new(-w[1], w[0]) / w.norm();
    Some(b * b.transpose() / wb + normal * normal.transpose() * k)
}

/// The IDA-PBC law's closed loop linearised at `x*` for a constant `M_d`
/// (`J2` drops out at `p = 0`), `K = ∇²V_d(q*)` and `K_v`: `A = [[0, M⁻¹],
/// [−∇²V + G ∂u/∂q, −D M⁻¹ + G ∂u/∂p]]` with `∂u/∂q = (GᵀG)⁻¹Gᵀ(∇²V −
/// M_d M⁻¹ K)` and `∂u/∂p = −K_v Gᵀ M_d⁻¹` (`under::shaping::linearisation`
/// for a constant `M_d`, where `∇V_d(q*) = 0`).
fn linear_closed_loop(
    plant: &UnderPlant,
    m_d: &Matrix2<f64>,
    v_d_hess: &Matrix2<f64>,
    k_v: f64,
) -> nalgebra::Matrix4<f64> {
    let q = [0.0, 0.0];
    let nan = nalgebra::Matrix4::from_element(f64::NAN);
    let Some(m_inv) = plant.mass(&q).try_inverse() else {
        return nan;
    };
    let Some(m_d_inv) = m_d.try_inverse() else {
        return nan;
    };
    let g = plant.g();
    let v_hess = plant.potential_hess(&q);
    let du_dq = (v_hess - m_d * m_inv * v_d_hess).transpose() * g / g.norm_squared();
    let du_dp = -(m_d_inv * g) * k_v;
    let d = plant.plant().damping();
    let d = Matrix2::new(d[(0, 0)], d[(0, 1)], d[(1, 0)], d[(1, 1)]);
    let mut a = nalgebra::Matrix4::zeros();
    a.fixed_view_mut::<2, 2>(0, 2).copy_from(&m_inv);
    a.fixed_view_mut::<2, 2>(2, 0)
        .copy_from(&(-v_hess + g * du_dq.transpose()));
    a.fixed_view_mut::<2, 2>(2, 2)
        .copy_from(&(-d * m_inv + g * du_dp.transpose()));
    a
}

/// `(M_d, K, K_v)` of the search's coordinates `[r, t, ln k, ln K_v]`:
/// `M_d = [[1, r], [r, r² + eᵗ]]` is positive definite for every `(r, t)`,
/// and `M_d11 = 1` fixes the scale the matching leaves free.
fn design_of(plant: &UnderPlant, x: &[f64]) -> Option<(Matrix2<f64>, Matrix2<f64>, f64)> {
    let [r, t, ln_k, ln_k_v] = [x[0], x[1], x[2], x[3]];
    let m_d = Matrix2::new(1.0, r, r, r * r + t.exp());
    let v_d_hess = matched_hessian(plant, &m_d, ln_k.exp())?;
    Some((m_d, v_d_hess, ln_k_v.exp()))
}

/// `‖A_cl − A_lqr‖²_F / ‖A_lqr‖²_F`, or a large value outside the cone.
struct LqrMismatch<'a> {
    plant: &'a UnderPlant,
    target: nalgebra::Matrix4<f64>,
}

impl LqrMismatch<'_> {
    fn value(&self, x: &[f64]) -> f64 {
        match design_of(self.plant, x) {
            Some((m_d, k, k_v)) => {
                let a = linear_closed_loop(self.plant, &m_d, &k, k_v);
                let value = (a - self.target).norm_squared() / self.target.norm_squared();
                if value.is_finite() {
                    value
                } else {
                    1e6
                }
            }
            None => 1e6,
        }
    }
}

impl argmin::core::CostFunction for LqrMismatch<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, x: &Self::Param) -> Result<f64, argmin::core::Error> {
        Ok(self.value(x))
    }
}

/// Relative mismatch below which the LQR's loop counts as matched.
const LQR_MATCH_TOLERANCE: f64 = 1e-10;

/// The linear IDA-PBC design whose closed loop at `x*` is the LQR's
/// (`Q = I`, `R = 1`, the check's baseline), if one exists. The law's
/// linearisation, `u = −F x`, has as many free numbers as `F` (for
/// `n = 2`, `m = 1`: `M_d`'s three, the curvature `k` the matching
/// leaves free, and `K_v`, less the common scale): a coarse grid over
/// them, then Nelder–Mead (argmin) on the relative mismatch of the
/// closed-loop matrices. Deterministic. Returns the design at
/// `M_d11 = 1`.
pub fn lqr_matched(plant: &UnderPlant) -> Option<LinearisedDesign> {
    thread_local! {
        /// The last plants' designs: the search takes tens of
        /// milliseconds, and the explorer's controls ask for the start
        /// every frame.
        static MATCHED: RefCell<Vec<(UnderPlant, Option<LinearisedDesign>)>> =
            const { RefCell::new(Vec::new()) };
    }
    let hit = MATCHED.with(|cache| {
        cache
            .borrow()
            .iter()
            .find(|(known, _)| known == plant)
            .map(|(_, design)| *design)
    });
    if let Some(design) = hit {
        return design;
    }
    let design = search_lqr_match(plant);
    MATCHED.with(|cache| {
        let mut cache = cache.borrow_mut();
        if cache.len() >= 8 {
            cache.remove(0);
        }
        cache.push((plant.clone(), design));
    });
    design
}

/// [`lqr_matched`]'s search, uncached.
fn search_lqr_match(plant: &UnderPlant) -> Option<LinearisedDesign> {
    let target = lqr_closed_loop(&plant.lqr().ok()?);
    let problem = LqrMismatch { plant, target };
    let mut best = (f64::INFINITY, vec![0.0; 4]);
    // M_d12 over quarter decades of either sign: the cone wᵀb > 0 can be
    // narrow (the cart-pole's needs 0 < M_d12 < 1/12 at M_d11 = 1).
    let offsets = (0..=20).flat_map(|i| {
        let r = 10f64.powf(-4.0 + 0.25 * i as f64);
        [r, -r]
    });
    for r in std::iter::once(0.0).chain(offsets) {
        for t in (-16..=4).step_by(2) {
            for ln_k in (-8..=8).step_by(2) {
                for ln_k_v in (-6..=8).step_by(2) {
                    let x = vec![r, t as f64, ln_k as f64, ln_k_v as f64];
                    let value = problem.value(&x);
                    if value < best.0 {
                        best = (value, x);
                    }
                }
            }
        }
    }
    if best.0 >= 1e6 {
        return None;
    }
    let mut x = best.1;
    // Restarts: Nelder–Mead's simplex can collapse short of the minimum.
    for _ in 0..4 {
        let simplex: Vec<Vec<f64>> = std::iter::once(x.clone())
            .chain((0..4).map(|i| {
                let mut v = x.clone();
                v[i] += if i == 0 {
                    0.1 * v[0].abs().max(1e-4)
                } else {
                    0.5
                };
                v
            }))
            .collect();
        let solver = argmin::solver::neldermead::NelderMead::new(simplex)
            .with_sd_tolerance(1e-16)
            .ok()?;
        let result = argmin::core::Executor::new(
            LqrMismatch {
                plant,
                target: problem.target,
            },
            solver,
        )
        .configure(|state| state.max_iters(3000))
        .run()
        .ok()?;
        let state = argmin::core::State::get_best_param(&result.state)?.clone();
        x = state;
        if problem.value(&x) < LQR_MATCH_TOLERANCE {
            break;
        }
    }
    if problem.value(&x) >= LQR_MATCH_TOLERANCE {
        return None;
    }
    let (m_d, v_d_hess, k_v) = design_of(plant, &x)?;
    Some(LinearisedDesign {
        m_d,
        v_d_hess: Some(v_d_hess),
        k_v: Some(k_v),
    })
}

/// The start of a learned `M_d` (docs/METHOD.md §11): the design whose
/// linearised loop is the LQR's where one exists, else the eigen start
/// ([`linearised_start`]'s construction); scaled so that `M_d`'s smallest
/// eigenvalue is `100 ε` (the learned `M_d = L Lᵀ + εI` cannot go below
/// `ε`, and `M_d`'s small eigenvalue shrinks away from `q*`: 25-60 times
/// over the cart-pole's pole range, docs/MEASUREMENTS.md). With `M_d`
/// scaled by `α`, `∇²V_d` scales by `1/α` and `K_v` by `α`: the pair
/// `(α M_d, V_d / α)` matches whenever `(M_d, V_d)` does, with the same
/// closed loop.
pub fn linearised_design(plant: &UnderPlant, floor: f64) -> Result<LinearisedDesign, String> {
    let Some(unit) = lqr_matched(plant) else {
        return eigen_start(plant, floor).map(|m_d| LinearisedDesign {
            m_d,
            v_d_hess: None,
            k_v: None,
        });
    };
    let smallest = unit.m_d.symmetric_eigenvalues().min();
    let alpha = 100.0 * floor / smallest;
    Ok(LinearisedDesign {
        m_d: unit.m_d * alpha,
        v_d_hess: unit.v_d_hess.map(|k| k / alpha),
        k_v: unit.k_v.map(|k_v| k_v * alpha),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::under::design::M_D_EPSILON;

    #[test]
    fn the_start_gives_the_linearised_matching_a_positive_v_d_hessian() {
        let cart_pole = crate::plant_file::shipped("cart_pole").expect("shipped");
        let cart_pole =
            UnderPlant::from_file(cart_pole).expect("a two-coordinate, one-input plant");
        for plant in [
            UnderPlant::inertia_wheel(),
            UnderPlant::ball_beam(),
            cart_pole,
        ] {
            let m_d0 = linearised_start(&plant, M_D_EPSILON).expect("a start");
            assert!(m_d0.cholesky().is_some(), "M_d0 > 0");
            let smallest = m_d0.symmetric_eigenvalues().min();
            assert!(
                smallest >= 10.0 * M_D_EPSILON * (1.0 - 1e-12),
                "{}: M_d0's smallest eigenvalue {smallest} clears the floor ε of L Lᵀ + εI",
                plant.title()
            );
            let q = [0.0, 0.0];
            let g_perp = plant.g_perp();
            let w = plant.mass(&q).try_inverse().expect("invertible") * m_d0 * g_perp;
            let b = plant.potential_hess(&q) * g_perp;
            assert!(w.dot(&b) > 0.0, "{}: wᵀb = {}", plant.title(), w.dot(&b));
        }
        let wheel = linearised_start(&UnderPlant::inertia_wheel(), M_D_EPSILON).expect("a start");
        assert!(
            wheel[(0, 0)] + wheel[(0, 1)] < 0.0,
            "the wheel's a1 + a2 < 0: {wheel}"
        );
        // The margin is the wheel's −(m3/I1)(a1 + a2).
        let paper = Matrix2::new(1.0, -1.5, -1.5, 6.0);
        let margin = linearised_margin(&UnderPlant::inertia_wheel(), &paper);
        assert!((margin - 50.0).abs() < 1e-12, "margin {margin}");
    }

    /// The cart-pole's and the acrobot's start reproduce the LQR's closed
    /// loop: the law's linearisation from `(M_d, K, K_v)` equals `A − BK`,
    /// `K` solves the linearised matching, and both are positive definite.
    #[test]
    fn the_start_of_a_file_without_a_solution_linearises_to_the_lqr_s_loop() {
        for name in ["cart_pole", "acrobot"] {
            let file = crate::plant_file::shipped(name).expect("shipped");
            let plant = UnderPlant::from_file(file).expect("two coordinates, one input");
            let design = linearised_design(&plant, M_D_EPSILON).expect("a start");
            let (k, k_v) = (
                design.v_d_hess.expect("the LQR is matched"),
                design.k_v.expect("a K_v"),
            );
            let smallest = design.m_d.symmetric_eigenvalues().min();
            assert!(
                (smallest - 100.0 * M_D_EPSILON).abs() < 1e-9,
                "{name}: M_d's smallest eigenvalue {smallest} is 100ε"
            );
            assert!(k.symmetric_eigenvalues().min() > 0.0, "{name}: K = {k}");
            assert!(k_v > 0.0, "{name}: K_v = {k_v}");
            let q = [0.0, 0.0];
            let g_perp = plant.g_perp();
            let w = plant.mass(&q).try_inverse().expect("invertible") * design.m_d * g_perp;
            let b = plant.potential_hess(&q) * g_perp;
            assert!((k * w - b).norm() < 1e-9 * b.norm(), "{name}: K w = b");
            let target = lqr_closed_loop(&plant.lqr().expect("LQR"));
            let a = linear_closed_loop(&plant, &design.m_d, &k, k_v);
            assert!(
                (a - target).norm() < 1e-6 * target.norm(),
                "{name}: the law's linearisation {a} against the LQR's {target}"
            );
        }
    }
}
