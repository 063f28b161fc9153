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

use nalgebra::{Matrix2, SymmetricEigen};

use crate::under::plant::UnderPlant;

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

/// `M_d0`, or why no constant `M_d` can give `V_d` a minimum at `q*`;
/// `floor` is the `ε` of the learned `M_d = L Lᵀ + εI`.
pub fn linearised_start(plant: &UnderPlant, floor: f64) -> Result<Matrix2<f64>, String> {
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
}
