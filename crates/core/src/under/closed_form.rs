//! The closed-form `V_d` of a constant `M_d` (`J2 = 0`) on a plant with
//! constant `M` and `G` whose potential is of one coordinate `q_i` (the
//! inertia-wheel pendulum's analytic solution, SPEC §9, written for any
//! such plant file; docs/METHOD.md §9).
//!
//! With `M`, `M_d` and `G` constant the potential matching
//! `G⊥∇V = G⊥ M_d M⁻¹ ∇V_d` reads `wᵀ∇V_d = G⊥_i V'(q_i)` with
//! `w = (G⊥ M_d M⁻¹)ᵀ`. Its solutions are
//! `V_d = s (V(q) − V(q*)) + Φ(z)` with `s = G⊥_i / w_i` and
//! `z = q_j − (w_j / w_i) q_i` (so `wᵀ∇z = 0`); the tool takes
//! `Φ(z) = (k/2) z²`, `k` the design's baseline gain. `∇²V_d(q*) > 0`
//! exactly when `s V''(q*) > 0`, the sign of the linearised margin
//! `G⊥ M_d M⁻¹ ∇²V G⊥ᵀ` the design is validated with
//! ([`crate::under::start::linearised_margin`]). For the wheel
//! (`G⊥ = (1, 1)`, `M = diag(I1, I2)`) this is `s = I1 / (a1 + a2)` and
//! `z = q2 + γ2 q1`, `γ2 = −I1 (a2 + a3) / (I2 (a1 + a2))`.

use nalgebra::{Matrix2, Vector2};

use crate::plant::MechanicalSystem;
use crate::under::plant::UnderPlant;

/// The closed-form `V_d` of a design, where it exists.
#[derive(Clone, Debug, PartialEq)]
pub struct ClosedFormVd {
    /// `i`: the coordinate `V` depends on.
    pub coordinate: usize,
    /// `s = G⊥_i / w_i`, `V_d`'s factor on `V − V(q*)`.
    pub potential_scale: f64,
    /// `∇z`: `z = ∇z · q` (`q* = 0`), the direction the free part
    /// `(k/2) z²` bends.
    pub z_grad: Vector2<f64>,
    /// `k` of `(k/2) z²`.
    pub gain: f64,
    /// `V(q*)`.
    v_star: f64,
}

impl ClosedFormVd {
    /// The closed form of the constant `M_d = [[a1, a2], [a2, a3]]` with
    /// gain `k` on `plant`: `None` unless `M` is constant, `V` reads one
    /// coordinate `q_i` and `w_i ≠ 0` (`UnderDesign::closed_form` asks
    /// for a design's).
    pub fn of(plant: &UnderPlant, [a1, a2, a3]: [f64; 3], gain: f64) -> Option<Self> {
        let file = plant.file_plant();
        if !file.has_constant_mass() {
            return None;
        }
        let i = file.potential_coordinate()?;
        let j = 1 - i;
        let q_star = [0.0, 0.0];
        let m_inv = plant.mass(&q_star).try_inverse()?;
        let g_perp = plant.g_perp();
        let w = (g_perp.transpose() * Matrix2::new(a1, a2, a2, a3) * m_inv).transpose();
        if !(w[i].is_finite() && w[i] != 0.0 && w[j].is_finite()) {
            return None;
        }
        let mut z_grad = Vector2::zeros();
        z_grad[i] = -w[j] / w[i];
        z_grad[j] = 1.0;
        Some(Self {
            coordinate: i,
            potential_scale: g_perp[i] / w[i],
            z_grad,
            gain,
            v_star: file.potential(&q_star),
        })
    }

    /// `V_d`, `∇V_d`, `∇²V_d` at `q` (`V_d(q*) = 0`).
    pub fn at(&self, plant: &UnderPlant, q: &[f64]) -> (f64, Vector2<f64>, Matrix2<f64>) {
        let (v_d, v_d_grad) = self.law_at(plant, q);
        let hess = plant.potential_hess(q) * self.potential_scale
            + self.z_grad * self.z_grad.transpose() * self.gain;
        (v_d, v_d_grad, hess)
    }

    /// `V_d` and `∇V_d` at `q`: what the control law needs at every RK4
    /// stage, without the Hessian's second-order evaluation of `V`.
    pub fn law_at(&self, plant: &UnderPlant, q: &[f64]) -> (f64, Vector2<f64>) {
        let s = self.potential_scale;
        let k = self.gain;
        let z = self.z_grad[0] * q[0] + self.z_grad[1] * q[1];
        let v = plant.plant().potential(q);
        (
            s * (v - self.v_star) + 0.5 * k * z * z,
            plant.potential_grad(q) * s + self.z_grad * (k * z),
        )
    }

    /// The closed-loop equilibrium nearest to `q` in `q_i`: for a
    /// `2π`-periodic `V` the family `q_i = 2πj`, `z = 0` (SPEC §9's for
    /// the wheel); else `q* = 0`.
    pub fn nearest_equilibrium(&self, plant: &UnderPlant, q: &[f64]) -> [f64; 2] {
        if !periodic_in(plant, self.coordinate) {
            return [0.0, 0.0];
        }
        let i = self.coordinate;
        let q_i = (q[i] / std::f64::consts::TAU).round() * std::f64::consts::TAU;
        // z = z_grad_i q_i + q_j = 0.
        let mut out = [0.0; 2];
        out[i] = q_i;
        out[1 - i] = -self.z_grad[i] * q_i;
        out
    }
}

/// Whether `V(q + 2π e_i) = V(q)` at a few fixed points (to rounding):
/// how a potential such as `m3 (cos q1 − 1)` is told from one that is not
/// periodic.
fn periodic_in(plant: &UnderPlant, i: usize) -> bool {
    let potential = |q: &[f64]| plant.plant().potential(q);
    [-2.1, -0.7, 0.3, 1.9].iter().all(|&q_i| {
        let mut q = [0.37, 0.37];
        q[i] = q_i;
        let mut turned = q;
        turned[i] += std::f64::consts::TAU;
        let (v, v_turned) = (potential(&q), potential(&turned));
        (v - v_turned).abs() <= 1e-9 * (1.0 + v.abs())
    })
}
