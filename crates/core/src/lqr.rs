//! The linear-quadratic regulator: the baseline every underactuated plant
//! has (docs/METHOD.md §11). The plant is linearised exactly at `x*`, the
//! gain comes from the continuous algebraic Riccati equation (CARE)
//! `AᵀP + PA − PBR⁻¹BᵀP + Q = 0`, and the law `u = u* − K(x − x*)` runs on
//! the real nonlinear plant.
//!
//! The CARE is solved by the matrix sign function of the Hamiltonian
//! (Roberts 1971, with Byers' determinant scaling, as Drake does): a few
//! dozen inversions of a `2n_x × 2n_x` matrix, robust for the stabilisable
//! and detectable pairs of these plants and with nothing to tune. No
//! well-kept Rust crate solves the CARE on nalgebra types.

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::plant::MechanicalSystem;

/// Why no LQR gain exists.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum LqrError {
    #[error("LQR: {0}")]
    Shape(String),
    #[error(
        "LQR: the Riccati equation has no stabilising solution (the linearised plant is not \
         stabilisable from its input, or the Hamiltonian has eigenvalues on the imaginary axis)"
    )]
    NoSolution,
    #[error("LQR: the inertia matrix M(q*) is singular")]
    SingularInertia,
}

/// An LQR design: weights, the Riccati solution and the gain.
#[derive(Clone, Debug, PartialEq)]
pub struct Lqr {
    /// State weight `Q` (`2n × 2n`), input weight `R` (`m × m`).
    pub q_weight: DMatrix<f64>,
    pub r_weight: DMatrix<f64>,
    /// The stabilising solution `P` of the CARE.
    pub p: DMatrix<f64>,
    /// `K = R⁻¹BᵀP` (`m × 2n`).
    pub gain: DMatrix<f64>,
    /// The linearisation `ẋ ≈ A(x − x*) + B(u − u*)`.
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub x_star: Vec<f64>,
    /// The input holding `x*`: `u* = G⁺∇V(q*)`.
    pub u_star: DVector<f64>,
}

/// The default weights: `Q = I`, `R = I` (stated in the check's output).
pub fn default_weights(state_dim: usize, inputs: usize) -> (DMatrix<f64>, DMatrix<f64>) {
    (
        DMatrix::identity(state_dim, state_dim),
        DMatrix::identity(inputs, inputs),
    )
}

impl Lqr {
    /// The LQR of `plant` at `(q*, 0)` with weights `Q`, `R`.
    pub fn design(
        plant: &dyn MechanicalSystem,
        q_star: &[f64],
        q_weight: DMatrix<f64>,
        r_weight: DMatrix<f64>,
    ) -> Result<Self, LqrError> {
        let (a, b, u_star) = linearise(plant, q_star)?;
        let p = care(&a, &b, &q_weight, &r_weight)?;
        let r_inv = r_weight
            .clone()
            .try_inverse()
            .ok_or_else(|| LqrError::Shape("R must be invertible".into()))?;
        let gain = r_inv * b.transpose() * &p;
        let mut x_star = q_star.to_vec();
        x_star.extend(std::iter::repeat_n(0.0, q_star.len()));
        Ok(Self {
            q_weight,
            r_weight,
            p,
            gain,
            a,
            b,
            x_star,
            u_star,
        })
    }

    /// `u = u* − K(x − x*)`.
    pub fn control(&self, x: &[f64]) -> DVector<f64> {
        let dx = DVector::from_iterator(x.len(), x.iter().zip(&self.x_star).map(|(a, b)| a - b));
        &self.u_star - &self.gain * dx
    }

    /// `½ (x − x*)ᵀ P (x − x*)`, the regulator's cost to go (a Lyapunov
    /// function of the linearised loop) and its gradient.
    pub fn value_and_grad(&self, x: &[f64]) -> (f64, DVector<f64>) {
        let dx = DVector::from_iterator(x.len(), x.iter().zip(&self.x_star).map(|(a, b)| a - b));
        let grad = &self.p * &dx;
        (0.5 * dx.dot(&grad), grad)
    }

    /// The linearised closed loop `A − BK`.
    pub fn closed_loop(&self) -> DMatrix<f64> {
        &self.a - &self.b * &self.gain
    }
}

/// `(A, B, u*)` of a linearisation.
pub type Linearisation = (DMatrix<f64>, DMatrix<f64>, DVector<f64>);

/// The plant linearised exactly at `(q*, p = 0)` under the input `u*`
/// that holds it: `A = [[0, M⁻¹], [−∇²V, −D M⁻¹]]`, `B = [[0], [G]]` (the
/// terms of `∂(M⁻¹)/∂q` multiply `p` and vanish there; `∇²V` is exact).
pub fn linearise(plant: &dyn MechanicalSystem, q_star: &[f64]) -> Result<Linearisation, LqrError> {
    let n = plant.dof();
    if q_star.len() != n {
        return Err(LqrError::Shape(format!(
            "q* has {} entries, the plant {n}",
            q_star.len()
        )));
    }
    let m_inv = plant
        .mass_matrix(q_star)
        .try_inverse()
        .ok_or(LqrError::SingularInertia)?;
    let g = plant.input_matrix();
    let inputs = g.ncols();
    let mut a = DMatrix::zeros(2 * n, 2 * n);
    a.view_mut((0, n), (n, n)).copy_from(&m_inv);
    a.view_mut((n, 0), (n, n))
        .copy_from(&(-plant.potential_hess(q_star)));
    a.view_mut((n, n), (n, n))
        .copy_from(&(-plant.damping() * &m_inv));
    let mut b = DMatrix::zeros(2 * n, inputs);
    b.view_mut((n, 0), (n, inputs)).copy_from(&g);
    let g_pinv = g
        .clone()
        .pseudo_inverse(1e-12)
        .map_err(|e| LqrError::Shape(e.into()))?;
    let u_star = g_pinv * plant.potential_grad(q_star);
    Ok((a, b, u_star))
}

/// The stabilising solution of `AᵀP + PA − PBR⁻¹BᵀP + Q = 0`, by the
/// sign function of `H = [[A, BR⁻¹Bᵀ], [Q, −Aᵀ]]`: with `W = sign(H)`,
/// `P` solves `[W₁₂; W₂₂ + I] P = [W₁₁ + I; W₂₁]` (least squares).
pub fn care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>, LqrError> {
    let n = a.nrows();
    if a.ncols() != n
        || b.nrows() != n
        || q.shape() != (n, n)
        || r.shape() != (b.ncols(), b.ncols())
    {
        return Err(LqrError::Shape("A, B, Q, R have inconsistent sizes".into()));
    }
    let r_inv = r
        .clone()
        .cholesky()
        .ok_or_else(|| LqrError::Shape("R must be symmetric positive definite".into()))?
        .inverse();
    let mut h = DMatrix::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(a);
    let input_metric = b * r_inv * b.transpose();
    h.view_mut((0, n), (n, n)).copy_from(&input_metric);
    h.view_mut((n, 0), (n, n)).copy_from(q);
    h.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));
    let w = matrix_sign(h)?;
    let identity = DMatrix::<f64>::identity(n, n);
    let mut lhs = DMatrix::zeros(2 * n, n);
    lhs.view_mut((0, 0), (n, n))
        .copy_from(&w.view((0, n), (n, n)));
    lhs.view_mut((n, 0), (n, n))
        .copy_from(&(w.view((n, n), (n, n)) + &identity));
    let mut rhs = DMatrix::zeros(2 * n, n);
    rhs.view_mut((0, 0), (n, n))
        .copy_from(&(w.view((0, 0), (n, n)) + &identity));
    rhs.view_mut((n, 0), (n, n))
        .copy_from(&w.view((n, 0), (n, n)));
    let p = lhs
        .svd(true, true)
        .solve(&rhs, 1e-14)
        .map_err(|_| LqrError::NoSolution)?;
    let p = (&p + p.transpose()) * 0.5;
    let closed = a - input_metric * &p;
    let stable = closed.complex_eigenvalues().iter().all(|e| e.re < 0.0);
    if !p.iter().all(|v| v.is_finite()) || !stable {
        return Err(LqrError::NoSolution);
    }
    Ok(p)
}

/// `sign(Z)` by the scaled Newton iteration `Z ← ½(cZ + (cZ)⁻¹)`,
/// `c = |det Z|^(−1/N)`.
fn matrix_sign(mut z: DMatrix<f64>) -> Result<DMatrix<f64>, LqrError> {
    let size = z.nrows() as f64;
    for _ in 0..100 {
        let det = z.determinant().abs();
        let inverse = z.clone().try_inverse().ok_or(LqrError::NoSolution)?;
        let c = if det.is_finite() && det > 0.0 {
            det.powf(-1.0 / size)
        } else {
            1.0
        };
        let next = (&z * c + inverse / c) * 0.5;
        let change = (&next - &z).norm();
        let scale = next.norm();
        z = next;
        if !change.is_finite() {
            return Err(LqrError::NoSolution);
        }
        if change <= 1e-13 * scale {
            return Ok(z);
        }
    }
    // Converged to the working precision or not at all: the caller's
    // stability test of A − BK decides.
    Ok(z)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn residual(
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        q: &DMatrix<f64>,
        r: &DMatrix<f64>,
        p: &DMatrix<f64>,
    ) -> f64 {
        let r_inv = r.clone().try_inverse().expect("R invertible");
        (a.transpose() * p + p * a - p * b * r_inv * b.transpose() * p + q).norm()
    }

    #[test]
    fn a_scalar_unstable_plant_has_the_closed_form_solution() {
        // ẋ = a x + b u: P = r (a + √(a² + b² q / r)) / b².
        let (a, b, q, r) = (2.0, 3.0, 5.0, 0.7);
        let p = care(
            &DMatrix::from_element(1, 1, a),
            &DMatrix::from_element(1, 1, b),
            &DMatrix::from_element(1, 1, q),
            &DMatrix::from_element(1, 1, r),
        )
        .expect("solvable");
        let expected = r * (a + (a * a + b * b * q / r).sqrt()) / (b * b);
        assert!(
            (p[(0, 0)] - expected).abs() < 1e-12 * expected,
            "{p} vs {expected}"
        );
    }

    #[test]
    fn the_double_integrator_has_its_textbook_solution() {
        // ẍ = u, Q = I, R = 1: P = [[√3, 1], [1, √3]], K = [1, √3].
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = DMatrix::from_column_slice(2, 1, &[0.0, 1.0]);
        let (q, r) = default_weights(2, 1);
        let p = care(&a, &b, &q, &r).expect("solvable");
        let s3 = 3f64.sqrt();
        let expected = DMatrix::from_row_slice(2, 2, &[s3, 1.0, 1.0, s3]);
        assert!((&p - expected).norm() < 1e-12, "{p}");
    }

    #[test]
    fn the_closed_loop_poles_are_the_hamiltonians_stable_eigenvalues() {
        // An unstable, coupled 4-state plant with two inputs.
        let a = DMatrix::from_row_slice(
            4,
            4,
            &[
                0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 3.0, -1.0, -0.1, 0.0, -1.0, 8.0, 0.0, -0.2,
            ],
        );
        let b = DMatrix::from_row_slice(4, 1, &[0.0, 0.0, 1.0, -0.5]);
        let q = DMatrix::from_diagonal(&DVector::from_column_slice(&[1.0, 2.0, 0.5, 0.1]));
        let r = DMatrix::from_element(1, 1, 0.3);
        let p = care(&a, &b, &q, &r).expect("solvable");
        assert!(
            residual(&a, &b, &q, &r, &p) < 1e-9 * p.norm(),
            "CARE residual"
        );
        assert!(p.clone().cholesky().is_some(), "P is positive definite");
        let gain = r.clone().try_inverse().expect("R") * b.transpose() * &p;
        let mut poles: Vec<_> = (&a - &b * gain)
            .complex_eigenvalues()
            .iter()
            .copied()
            .collect();
        let mut h = DMatrix::zeros(8, 8);
        h.view_mut((0, 0), (4, 4)).copy_from(&a);
        h.view_mut((0, 4), (4, 4))
            .copy_from(&(&b * r.clone().try_inverse().expect("R") * b.transpose()));
        h.view_mut((4, 0), (4, 4)).copy_from(&q);
        h.view_mut((4, 4), (4, 4)).copy_from(&(-a.transpose()));
        let mut stable: Vec<_> = h
            .complex_eigenvalues()
            .iter()
            .copied()
            .filter(|e| e.re < 0.0)
            .collect();
        let key = |e: &nalgebra::Complex<f64>| (e.re, e.im);
        poles.sort_by(|x, y| key(x).partial_cmp(&key(y)).expect("finite"));
        stable.sort_by(|x, y| key(x).partial_cmp(&key(y)).expect("finite"));
        assert_eq!(poles.len(), stable.len());
        for (pole, eig) in poles.iter().zip(&stable) {
            assert!((pole - eig).norm() < 1e-8, "{pole} vs {eig}");
        }
    }

    #[test]
    fn an_unstabilisable_plant_is_refused() {
        // The unstable mode ẋ₁ = x₁ is not reached by the input.
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1.0]);
        let b = DMatrix::from_column_slice(2, 1, &[0.0, 1.0]);
        let (q, r) = default_weights(2, 1);
        assert!(care(&a, &b, &q, &r).is_err());
    }
}
