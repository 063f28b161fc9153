//! Eigenvalues of `F_d` and of the symmetric `∇²H_d`, with their exact
//! derivatives, for the transient and Lyapunov residuals (SPEC §4).
//!
//! `F_d = [[0, A], [-Aᵀ, -B]]` with `A = I + J1` and `B = D + R2 - J2`.
//! Its characteristic polynomial is `p(λ) = det(Q(λ))`, `Q = λ²I + λB + AᵀA`,
//! so by implicit differentiation `∂λ/∂B_ab = -λ adj(Q)_ba / p'(λ)` with
//! `p'(λ) = tr(adj(Q) (2λI + B))`. For n ≤ 2 the adjugate is closed-form.
//! At a repeated eigenvalue `p'(λ) = 0` and the derivative does not exist;
//! there the documented subgradient is zero for that eigenvalue.

use nalgebra::{Complex, DMatrix, Matrix2, Matrix4, SymmetricEigen};

/// Relative size of `|p'(λ)|` under which an eigenvalue counts as repeated.
const REPEATED_ROOT_TOLERANCE: f64 = 1e-7;

/// Eigenvalues of `F_d` and `∂λ_i/∂B` (n × n, row-major) for each.
#[derive(Clone, Debug, Default)]
pub struct FdSpectrum {
    pub eigenvalues: Vec<Complex<f64>>,
    /// `d_eig_d_b[i][a * n + b] = ∂λ_i/∂B_ab`.
    pub d_eig_d_b: Vec<Vec<Complex<f64>>>,
}

/// Spectrum of `F_d` for `n ∈ {1, 2}` given `A = I + J1` and `B`; `None`
/// when the inputs are not finite or the QR iteration does not converge.
pub fn fd_spectrum(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Option<FdSpectrum> {
    let n = a.nrows();
    if a.iter().chain(b.iter()).any(|v| !v.is_finite()) {
        return None;
    }
    let k = a.transpose() * a;
    match n {
        1 => Some(spectrum_1(b[(0, 0)], k[(0, 0)])),
        2 => spectrum_2(a, b, &k),
        _ => None,
    }
}

fn spectrum_1(b: f64, k: f64) -> FdSpectrum {
    // λ² + bλ + k = 0
    let disc = b * b - 4.0 * k;
    let (eigenvalues, derivs) = if disc < 0.0 {
        let omega = 0.5 * (-disc).sqrt();
        let l1 = Complex::new(-0.5 * b, omega);
        let l2 = l1.conj();
        // ∂λ/∂b = -λ/(2λ + b) = -1/2 ∓ i b/(4ω)
        let d = |l: Complex<f64>| {
            let denom = 2.0 * l + b;
            if denom.norm() <= REPEATED_ROOT_TOLERANCE * (b.abs() + k.abs().sqrt() + 1.0) {
                Complex::new(-0.5, 0.0)
            } else {
                -l / denom
            }
        };
        (vec![l1, l2], vec![vec![d(l1)], vec![d(l2)]])
    } else {
        let root = disc.sqrt();
        let l1 = 0.5 * (-b + root);
        let l2 = 0.5 * (-b - root);
        // ∂λ±/∂b = -1/2 ± b/(2√disc); at √disc = 0 the mean (-1/2) of the
        // one-sided limits' real parts is used.
        let (d1, d2) = if root <= REPEATED_ROOT_TOLERANCE * (b.abs() + 1.0) {
            (-0.5, -0.5)
        } else {
            (-0.5 + 0.5 * b / root, -0.5 - 0.5 * b / root)
        };
        (
            vec![Complex::new(l1, 0.0), Complex::new(l2, 0.0)],
            vec![vec![Complex::new(d1, 0.0)], vec![Complex::new(d2, 0.0)]],
        )
    };
    FdSpectrum {
        eigenvalues,
        d_eig_d_b: derivs,
    }
}

fn spectrum_2(a: &DMatrix<f64>, b: &DMatrix<f64>, k: &DMatrix<f64>) -> Option<FdSpectrum> {
    let mut fd = Matrix4::<f64>::zeros();
    for i in 0..2 {
        for j in 0..2 {
            fd[(i, 2 + j)] = a[(i, j)];
            fd[(2 + i, j)] = -a[(j, i)];
            fd[(2 + i, 2 + j)] = -b[(i, j)];
        }
    }
    let schur = nalgebra::Schur::try_new(fd, 1e-14, 500)?;
    let eigenvalues: Vec<Complex<f64>> = schur.complex_eigenvalues().iter().copied().collect();
    let b_c =
        Matrix2::new(b[(0, 0)], b[(0, 1)], b[(1, 0)], b[(1, 1)]).map(|v| Complex::new(v, 0.0));
    let k_c =
        Matrix2::new(k[(0, 0)], k[(0, 1)], k[(1, 0)], k[(1, 1)]).map(|v| Complex::new(v, 0.0));
    let scale = 1.0 + b.amax() + k.amax().sqrt();
    let one = Complex::new(1.0, 0.0);
    let d_eig_d_b = eigenvalues
        .iter()
        .map(|&l| {
            let q = Matrix2::identity() * (l * l) + b_c * l + k_c;
            let adj = Matrix2::new(q[(1, 1)], -q[(0, 1)], -q[(1, 0)], q[(0, 0)]);
            let dq = Matrix2::identity() * (l * 2.0) + b_c;
            let dp = (adj * dq).trace();
            // |p'| ~ scale³ for well-separated roots.
            if dp.norm() <= REPEATED_ROOT_TOLERANCE * scale.powi(3) {
                vec![Complex::new(0.0, 0.0); 4]
            } else {
                let factor = -l / dp;
                vec![
                    factor * adj[(0, 0)] * one,
                    factor * adj[(1, 0)],
                    factor * adj[(0, 1)],
                    factor * adj[(1, 1)],
                ]
            }
        })
        .collect();
    Some(FdSpectrum {
        eigenvalues,
        d_eig_d_b,
    })
}

/// Eigenvalues `μ_i` and unit eigenvectors of a symmetric matrix (2n × 2n);
/// `∂μ_i/∂H = v_i v_iᵀ`. `None` if not finite or not converged.
pub fn symmetric_spectrum(h: &DMatrix<f64>) -> Option<(Vec<f64>, DMatrix<f64>)> {
    if h.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let eig = SymmetricEigen::try_new(h.clone(), 1e-15, 500)?;
    Some((eig.eigenvalues.iter().copied().collect(), eig.eigenvectors))
}
