//! Eigenvalues of `F_d` and of the symmetric `∇²H_d`, with their exact
//! derivatives, for the transient and Lyapunov residuals (SPEC §4).
//!
//! `F_d = [[0, A], [-Aᵀ, -B]]` with `A = I + J1` and `B = D + R2 - J2`.
//! Its characteristic polynomial is `p(λ) = det(Q(λ))`, `Q = λ²I + λB + AᵀA`,
//! so by implicit differentiation `∂λ/∂B_ab = -λ adj(Q)_ba / p'(λ)` with
//! `p'(λ) = tr(adj(Q) (2λI + B))`. For n ≤ 2 the adjugate is closed-form,
//! for n = 3, 4 it is taken by cofactors.
//! At a repeated eigenvalue `p'(λ) = 0` and the derivative does not exist;
//! there the documented subgradient is zero for that eigenvalue.
//!
//! The closed-loop rate residual needs the largest real part of the
//! eigenvalues of the closed-loop Jacobian `F_d(x*) ∇²H_d(x*)`, a general
//! real matrix: see [`max_real_eigenvalue`].

use nalgebra::{Complex, DMatrix, Matrix2, Matrix4, SMatrix, SymmetricEigen};

/// An `n × n` block (`n ≤ 4`: the plant files' limit) in fixed-size form,
/// so the per-point work does not allocate; entries beyond `n` are zero.
pub(crate) type Block = Matrix4<f64>;

/// A `2n × 2n` state matrix (`∇²H_d`), fixed-size, zero beyond `2n`.
pub(crate) type StateMatrix = SMatrix<f64, 8, 8>;

/// Relative size of `|p'(λ)|` under which an eigenvalue counts as repeated.
const REPEATED_ROOT_TOLERANCE: f64 = 1e-7;

/// Eigenvalues of `F_d` and `∂λ_i/∂B` for each, for `n ≤ 4`
/// (fixed-size so the per-point work does not allocate).
#[derive(Clone, Copy, Debug)]
pub(crate) struct FdSpectrum {
    /// Number of eigenvalues, `2n`.
    pub count: usize,
    pub eigenvalues: [Complex<f64>; 8],
    /// `d_eig_d_b[i][a * n + b] = ∂λ_i/∂B_ab`.
    pub d_eig_d_b: [[Complex<f64>; 16]; 8],
}

impl Default for FdSpectrum {
    fn default() -> Self {
        let zero = Complex::new(0.0, 0.0);
        Self {
            count: 0,
            eigenvalues: [zero; 8],
            d_eig_d_b: [[zero; 16]; 8],
        }
    }
}

/// Spectrum of `F_d` given `A = I + J1`, `B` and `K = AᵀA` (the top-left
/// `n × n` blocks are used); `None` when the inputs are not finite or the
/// QR iteration does not converge.
pub(crate) fn fd_spectrum(n: usize, a: &Block, b: &Block, k: &Block) -> Option<FdSpectrum> {
    if a.iter().chain(b.iter()).any(|v| !v.is_finite()) {
        return None;
    }
    match n {
        1 => Some(spectrum_1(b[(0, 0)], k[(0, 0)])),
        2..=4 if is_scalar(k, n) && is_symmetric(b, n) => spectrum_decoupled(n, b, k[(0, 0)]),
        2 => spectrum_2(
            &a.fixed_view::<2, 2>(0, 0).into_owned(),
            &b.fixed_view::<2, 2>(0, 0).into_owned(),
            &k.fixed_view::<2, 2>(0, 0).into_owned(),
        ),
        3 | 4 => spectrum_general(n, a, b, k),
        _ => None,
    }
}

/// `K = kI` on the top-left `n × n` block.
fn is_scalar(k: &Block, n: usize) -> bool {
    let tol = 1e-14 * (1.0 + k.amax());
    (0..n).all(|i| {
        (0..n).all(|j| {
            if i == j {
                (k[(i, i)] - k[(0, 0)]).abs() <= tol
            } else {
                k[(i, j)].abs() <= tol
            }
        })
    })
}

fn is_symmetric(b: &Block, n: usize) -> bool {
    let tol = 1e-14 * (1.0 + b.amax());
    (0..n).all(|i| (0..i).all(|j| (b[(i, j)] - b[(j, i)]).abs() <= tol))
}

/// `AᵀA = kI` and `B` symmetric (every scalar `J1` with `J2 = 0`, the
/// paper's cases): `F_d` decouples along the eigenvectors `u_i` of `B` into
/// `λ² + β_i λ + k = 0`, so `∂λ/∂B = (∂λ/∂β_i) u_i u_iᵀ`. This stays exact
/// when `B ∝ I` makes every eigenvalue of `F_d` double, where the general
/// formula has no derivative at all.
fn spectrum_decoupled(n: usize, b: &Block, k: f64) -> Option<FdSpectrum> {
    let mut padded = StateMatrix::zeros();
    padded.fixed_view_mut::<4, 4>(0, 0).copy_from(b);
    let mut out = FdSpectrum {
        count: 2 * n,
        ..FdSpectrum::default()
    };
    let Some((betas, vectors)) = symmetric_spectrum(n, &padded) else {
        return Some(out);
    };
    for axis in 0..n {
        let scalar = spectrum_1(betas[axis], k);
        for root in 0..2 {
            let slot = 2 * axis + root;
            out.eigenvalues[slot] = scalar.eigenvalues[root];
            let d_beta = scalar.d_eig_d_b[root][0];
            for row in 0..n {
                for col in 0..n {
                    out.d_eig_d_b[slot][row * n + col] =
                        d_beta * (vectors[(row, axis)] * vectors[(col, axis)]);
                }
            }
        }
    }
    Some(out)
}

/// Any `A`, `B`, `K` for n = 3, 4: the eigenvalues of `F_d` by Schur,
/// their derivatives by the adjugate of `Q(λ)` (cofactors).
fn spectrum_general(n: usize, a: &Block, b: &Block, k: &Block) -> Option<FdSpectrum> {
    let d = 2 * n;
    let fd = DMatrix::from_fn(d, d, |i, j| match (i < n, j < n) {
        (true, true) => 0.0,
        (true, false) => a[(i, j - n)],
        (false, true) => -a[(j, i - n)],
        (false, false) => -b[(i - n, j - n)],
    });
    let eigenvalues = nalgebra::Schur::try_new(fd, 1e-14, 500)?.complex_eigenvalues();
    let b_c = DMatrix::from_fn(n, n, |i, j| Complex::new(b[(i, j)], 0.0));
    let k_c = DMatrix::from_fn(n, n, |i, j| Complex::new(k[(i, j)], 0.0));
    let identity = DMatrix::<Complex<f64>>::identity(n, n);
    let scale = 1.0 + b.amax() + k.amax().sqrt();
    let mut out = FdSpectrum {
        count: d,
        ..FdSpectrum::default()
    };
    for (i, &l) in eigenvalues.iter().enumerate() {
        out.eigenvalues[i] = l;
        let q = &identity * (l * l) + &b_c * l + &k_c;
        let adj = adjugate(&q);
        let dq = &identity * (l * 2.0) + &b_c;
        let dp = (&adj * dq).trace();
        // |p'| ~ scale^(2n−1) for well-separated roots; below the
        // tolerance the root is repeated: zero subgradient.
        if dp.norm() > REPEATED_ROOT_TOLERANCE * scale.powi(2 * n as i32 - 1) {
            let factor = -l / dp;
            for row in 0..n {
                for col in 0..n {
                    out.d_eig_d_b[i][row * n + col] = factor * adj[(col, row)];
                }
            }
        }
    }
    Some(out)
}

fn spectrum_1(b: f64, k: f64) -> FdSpectrum {
    // λ² + bλ + k = 0
    let disc = b * b - 4.0 * k;
    let mut out = FdSpectrum {
        count: 2,
        ..FdSpectrum::default()
    };
    if disc < 0.0 {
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
        out.eigenvalues[0] = l1;
        out.eigenvalues[1] = l2;
        out.d_eig_d_b[0][0] = d(l1);
        out.d_eig_d_b[1][0] = d(l2);
    } else {
        let root = disc.sqrt();
        let l1 = 0.5 * (-b + root);
        let l2 = 0.5 * (-b - root);
        // ∂λ±/∂b = -1/2 ± b/(2√disc); at √disc = 0 the mean (-1/2) of the
        // one-sided limits is used.
        let (d1, d2) = if root <= REPEATED_ROOT_TOLERANCE * (b.abs() + 1.0) {
            (-0.5, -0.5)
        } else {
            (-0.5 + 0.5 * b / root, -0.5 - 0.5 * b / root)
        };
        out.eigenvalues[0] = Complex::new(l1, 0.0);
        out.eigenvalues[1] = Complex::new(l2, 0.0);
        out.d_eig_d_b[0][0] = Complex::new(d1, 0.0);
        out.d_eig_d_b[1][0] = Complex::new(d2, 0.0);
    }
    out
}

fn spectrum_2(a: &Matrix2<f64>, b: &Matrix2<f64>, k: &Matrix2<f64>) -> Option<FdSpectrum> {
    let mut fd = Matrix4::<f64>::zeros();
    for i in 0..2 {
        for j in 0..2 {
            fd[(i, 2 + j)] = a[(i, j)];
            fd[(2 + i, j)] = -a[(j, i)];
            fd[(2 + i, 2 + j)] = -b[(i, j)];
        }
    }
    let schur = nalgebra::Schur::try_new(fd, 1e-14, 500)?;
    let eigenvalues = schur.complex_eigenvalues();
    let b_c = b.map(|v| Complex::new(v, 0.0));
    let k_c = k.map(|v| Complex::new(v, 0.0));
    let scale = 1.0 + b.amax() + k.amax().sqrt();
    let mut out = FdSpectrum {
        count: 4,
        ..FdSpectrum::default()
    };
    for (i, &l) in eigenvalues.iter().enumerate() {
        out.eigenvalues[i] = l;
        let q = Matrix2::identity() * (l * l) + b_c * l + k_c;
        let adj = Matrix2::new(q[(1, 1)], -q[(0, 1)], -q[(1, 0)], q[(0, 0)]);
        let dq = Matrix2::identity() * (l * 2.0) + b_c;
        let dp = (adj * dq).trace();
        // |p'| ~ scale³ for well-separated roots; below the tolerance the
        // root is repeated and its zero subgradient is used.
        if dp.norm() > REPEATED_ROOT_TOLERANCE * scale.powi(3) {
            let factor = -l / dp;
            out.d_eig_d_b[i][0] = factor * adj[(0, 0)];
            out.d_eig_d_b[i][1] = factor * adj[(1, 0)];
            out.d_eig_d_b[i][2] = factor * adj[(0, 1)];
            out.d_eig_d_b[i][3] = factor * adj[(1, 1)];
        }
    }
    Some(out)
}

/// Eigenvalues `μ_i` and unit eigenvectors (columns) of the symmetric
/// top-left `d × d` block of `h`, `d ≤ 8`; `∂μ_i/∂H = v_i v_iᵀ`. `None` if
/// not finite or not converged.
pub(crate) fn symmetric_spectrum(d: usize, h: &StateMatrix) -> Option<([f64; 8], StateMatrix)> {
    if h.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mut values = [0.0; 8];
    let mut vectors = StateMatrix::zeros();
    /// The fixed-size eigen-decomposition of the `D × D` block.
    macro_rules! block {
        ($d:literal) => {{
            let eig =
                SymmetricEigen::try_new(h.fixed_view::<$d, $d>(0, 0).into_owned(), 1e-15, 500)?;
            values[..$d].copy_from_slice(eig.eigenvalues.as_slice());
            vectors
                .fixed_view_mut::<$d, $d>(0, 0)
                .copy_from(&eig.eigenvectors);
        }};
    }
    match d {
        1 => {
            values[0] = h[(0, 0)];
            vectors[(0, 0)] = 1.0;
        }
        2 => {
            // Closed form for [[a, b], [b, c]].
            let (a, b, c) = (h[(0, 0)], h[(0, 1)], h[(1, 1)]);
            let mean = 0.5 * (a + c);
            let half_diff = 0.5 * (a - c);
            let radius = half_diff.hypot(b);
            // Eigenvector of the larger eigenvalue: angle θ with
            // tan 2θ = 2b/(a - c).
            let theta = 0.5 * b.atan2(half_diff);
            let (sin, cos) = theta.sin_cos();
            vectors[(0, 0)] = cos;
            vectors[(1, 0)] = sin;
            vectors[(0, 1)] = -sin;
            vectors[(1, 1)] = cos;
            values[0] = mean + radius;
            values[1] = mean - radius;
        }
        3 => block!(3),
        4 => block!(4),
        6 => block!(6),
        8 => block!(8),
        _ => return None,
    }
    Some((values, vectors))
}

/// Eigenvalues of the closed-loop Jacobian this close to the slowest one,
/// relative to `1 + max |M_ij|`, count as one repeated eigenvalue. A double
/// eigenvalue computed in floating point splits by about `√ε ≈ 1e-8` of
/// the scale; below this the exact derivative of the slowest root (which
/// grows like the inverse of the split) is no longer trusted.
const CLUSTER_TOLERANCE: f64 = 1e-6;

/// The largest real part `ρ = max_i Re λ_i(M)` of a real `d × d` matrix
/// (`d ≤ 4`: the closed-loop Jacobian at `x*`) and `∂ρ/∂M` (`d × d`,
/// entry `(i, j)` the derivative with respect to `M_ij`). `None` if `M` is
/// not finite or the QR iteration does not converge.
///
/// For a simple slowest eigenvalue `λ` (or one of a complex pair: both have
/// the same real part, and the same derivative of it), Jacobi's formula on
/// `p(λ) = det(λI − M)` gives `∂λ/∂M_ij = adj(λI − M)_ji / tr adj(λI − M)`;
/// `adj(λI − M) / tr adj(λI − M)` is the spectral projector `v uᵀ / uᵀv`.
///
/// When `k ≥ 2` eigenvalues lie within [`CLUSTER_TOLERANCE`] of the slowest
/// one (a critically damped mode, or a complex pair about to split into
/// two real roots), `ρ` has no derivative: on the complex side it is the
/// cluster's mean real part, on the real side the larger root, whose slope
/// is unbounded. The subgradient used is the derivative of the cluster's
/// mean, `P_Cᵀ / k` with `P_C` the spectral projector onto the cluster
/// (`I` minus the projectors of the other, simple, eigenvalues): it is the
/// exact gradient on the complex side, the mean of the roots' derivatives
/// on the real side (like [`fd_spectrum`]'s `-1/2` at `√disc = 0` for the
/// pendulum), and finite. If the other eigenvalues are repeated too (two
/// double roots at once) the subgradient is zero.
pub(crate) fn max_real_eigenvalue(m: &DMatrix<f64>) -> Option<(f64, DMatrix<f64>)> {
    let d = m.nrows();
    if d == 0 || m.ncols() != d || m.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let eigenvalues: Vec<Complex<f64>> = nalgebra::Schur::try_new(m.clone(), 1e-14, 500)?
        .complex_eigenvalues()
        .iter()
        .copied()
        .collect();
    let slowest = (0..d).max_by(|&i, &j| eigenvalues[i].re.total_cmp(&eigenvalues[j].re))?;
    let lambda = eigenvalues[slowest];
    let tolerance = CLUSTER_TOLERANCE * (1.0 + m.amax());
    let near = |a: Complex<f64>, b: Complex<f64>| (a - b).norm() <= tolerance;
    let cluster: Vec<usize> = (0..d).filter(|&i| near(eigenvalues[i], lambda)).collect();
    let m_c = m.map(|v| Complex::new(v, 0.0));
    let projector = |l: Complex<f64>| {
        let adj = adjugate(&(DMatrix::identity(d, d) * l - &m_c));
        let trace = adj.trace();
        (trace.norm() > 0.0).then(|| adj / trace)
    };
    let zero = DMatrix::zeros(d, d);
    let grad = if cluster.len() == 1 {
        match projector(lambda) {
            Some(p) => p.transpose().map(|v| v.re),
            None => zero,
        }
    } else {
        let others: Vec<usize> = (0..d).filter(|i| !cluster.contains(i)).collect();
        let others_simple = others
            .iter()
            .all(|&i| (0..d).all(|j| j == i || !near(eigenvalues[i], eigenvalues[j])));
        let mut p_cluster = Some(DMatrix::<Complex<f64>>::identity(d, d));
        if others_simple {
            for &i in &others {
                p_cluster = match (p_cluster, projector(eigenvalues[i])) {
                    (Some(p), Some(p_i)) => Some(p - p_i),
                    _ => None,
                };
            }
        } else {
            p_cluster = None;
        }
        match p_cluster {
            Some(p) => p.transpose().map(|v| v.re / cluster.len() as f64),
            None => zero,
        }
    };
    Some((lambda.re, grad))
}

/// `adj(A)` of a small complex matrix, by cofactors: exact in form at a
/// singular `A` (`λI − M` at an eigenvalue), where an inverse is not.
fn adjugate(a: &DMatrix<Complex<f64>>) -> DMatrix<Complex<f64>> {
    let d = a.nrows();
    if d == 1 {
        return DMatrix::from_element(1, 1, Complex::new(1.0, 0.0));
    }
    DMatrix::from_fn(d, d, |i, j| {
        // adj(A)_ij = (-1)^(i+j) det(A without row j and column i)
        let minor = a.clone().remove_row(j).remove_column(i);
        let sign = if (i + j) % 2 == 0 { 1.0 } else { -1.0 };
        minor.determinant() * sign
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// At `R2 ∝ I` every eigenvalue of the double pendulum's `F_d` is double;
    /// the derivative of a symmetric function of them still exists and must be
    /// right (the decoupled path), not the zero subgradient.
    #[test]
    fn fd_spectrum_derivative_at_double_eigenvalues() {
        let a = Block::from_fn(|i, j| if i == j && i < 2 { 0.5 } else { 0.0 });
        let k = a.transpose() * a;
        let sum_of_slow = |b: &Block| {
            let s = fd_spectrum(2, &a, b, &k).expect("spectrum");
            // the two slowest real eigenvalues (one per mode)
            let mut re: Vec<f64> = s.eigenvalues[..4].iter().map(|l| l.re).collect();
            re.sort_by(|x, y| y.total_cmp(x));
            re[0] + re[1]
        };
        let b = Block::from_fn(|i, j| if i == j && i < 2 { 1.2 } else { 0.0 });
        let s = fd_spectrum(2, &a, &b, &k).expect("spectrum");
        let slow = -0.6 + (0.36f64 - 0.25).sqrt();
        let mut re: Vec<f64> = s.eigenvalues[..4].iter().map(|l| l.re).collect();
        re.sort_by(|x, y| y.total_cmp(x));
        assert!(
            (re[0] - slow).abs() < 1e-12 && (re[1] - slow).abs() < 1e-12,
            "{re:?}"
        );
        // Analytic derivative of the two slow eigenvalues with respect to B.
        let mut analytic = nalgebra::Matrix2::<f64>::zeros();
        for i in 0..4 {
            if (s.eigenvalues[i].re - slow).abs() < 1e-9 {
                for idx in 0..4 {
                    analytic[(idx / 2, idx % 2)] += s.d_eig_d_b[i][idx].re;
                }
            }
        }
        assert!(
            analytic.amax() > 0.1,
            "zero derivative at a double eigenvalue"
        );
        let h = 1e-6;
        for (r, c) in [(0, 0), (1, 1)] {
            let mut plus = b;
            plus[(r, c)] += h;
            let mut minus = b;
            minus[(r, c)] -= h;
            let fd = (sum_of_slow(&plus) - sum_of_slow(&minus)) / (2.0 * h);
            assert!(
                (fd - analytic[(r, c)]).abs() < 1e-6,
                "({r},{c}): {fd} vs {}",
                analytic[(r, c)]
            );
        }
    }

    /// n = 3 and 4: the general path (non-scalar `K`, non-symmetric `B`)
    /// and the decoupled one (scalar `K`, symmetric `B`), every simple
    /// eigenvalue's `∂λ/∂B` against central differences of the spectrum.
    #[test]
    fn fd_spectrum_derivatives_for_three_and_four_coordinates() {
        let block = |n: usize, f: &dyn Fn(usize, usize) -> f64| {
            Block::from_fn(|i, j| if i < n && j < n { f(i, j) } else { 0.0 })
        };
        for n in [3, 4] {
            let general_a = block(n, &|i, j| {
                if i == j {
                    0.6 + 0.1 * i as f64
                } else {
                    0.05 * (i + 2 * j) as f64
                }
            });
            let general_b = block(n, &|i, j| {
                if i == j {
                    1.1 + 0.3 * i as f64
                } else {
                    0.07 * (3 * i + j) as f64 - 0.1
                }
            });
            let scalar_a = block(n, &|i, j| if i == j { 0.5 } else { 0.0 });
            let symmetric_b = block(n, &|i, j| {
                if i == j {
                    0.9 + 0.4 * i as f64
                } else {
                    0.08 * (i + j) as f64
                }
            });
            for (a, b) in [(general_a, general_b), (scalar_a, symmetric_b)] {
                let k = a.transpose() * a;
                let s = fd_spectrum(n, &a, &b, &k).expect("spectrum");
                assert_eq!(s.count, 2 * n, "2n eigenvalues");
                let h = 1e-6;
                for i in 0..2 * n {
                    let l = s.eigenvalues[i];
                    // The same eigenvalue in a perturbed spectrum: the nearest.
                    let nearest = |b: &Block| {
                        let t = fd_spectrum(n, &a, b, &k).expect("spectrum");
                        t.eigenvalues[..2 * n]
                            .iter()
                            .copied()
                            .min_by(|x, y| (x - l).norm().total_cmp(&(y - l).norm()))
                            .expect("eigenvalues")
                    };
                    for row in 0..n {
                        for col in 0..n {
                            let (mut plus, mut minus) = (b, b);
                            plus[(row, col)] += h;
                            minus[(row, col)] -= h;
                            let fd = (nearest(&plus) - nearest(&minus)) / (2.0 * h);
                            let exact = s.d_eig_d_b[i][row * n + col];
                            assert!(
                                (fd - exact).norm() < 1e-5,
                                "n = {n}, λ = {l}, ∂/∂B[{row}][{col}]: {exact} against {fd}"
                            );
                        }
                    }
                }
            }
        }
    }

    fn max_re(m: &DMatrix<f64>) -> f64 {
        max_real_eigenvalue(m).expect("spectrum").0
    }

    /// Central differences of `max Re σ(M)` with respect to every entry.
    fn central_differences(m: &DMatrix<f64>) -> DMatrix<f64> {
        let h = 1e-6;
        DMatrix::from_fn(m.nrows(), m.ncols(), |i, j| {
            let (mut plus, mut minus) = (m.clone(), m.clone());
            plus[(i, j)] += h;
            minus[(i, j)] -= h;
            (max_re(&plus) - max_re(&minus)) / (2.0 * h)
        })
    }

    /// A simple slowest eigenvalue, real or one of a complex pair: Jacobi's
    /// formula against central differences.
    #[test]
    fn max_real_eigenvalue_derivative_matches_central_differences() {
        let real_slowest = DMatrix::from_row_slice(
            4,
            4,
            &[
                -1.0, 0.3, 0.2, 0.0, 0.1, -2.0, 0.4, 0.5, 0.0, 0.7, -3.5, 0.2, 0.3, 0.0, 0.1, -5.0,
            ],
        );
        let complex_slowest = DMatrix::from_row_slice(
            4,
            4,
            &[
                0.0, 0.0, 0.8, 0.1, 0.0, 0.0, 0.2, 1.1, -2.0, -0.5, -0.9, 0.3, -0.4, -3.0, 0.1,
                -1.7,
            ],
        );
        let pendulum = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -2.5, -2.0]);
        for m in [real_slowest, complex_slowest, pendulum] {
            let (_, grad) = max_real_eigenvalue(&m).expect("spectrum");
            let fd = central_differences(&m);
            let err = (&grad - &fd).amax();
            assert!(err < 1e-7, "error {err:.2e}\n{grad}\n{fd}");
            assert!(grad.amax() > 0.1);
        }
    }

    /// At a double eigenvalue (a critically damped mode) the subgradient is
    /// the derivative of the cluster's mean: the exact gradient just on
    /// the complex side, where the slowest real part is that mean.
    #[test]
    fn max_real_eigenvalue_at_a_double_root_is_the_cluster_mean() {
        // λ² + 2λ + k: double root -1 at k = 1, complex for k > 1.
        let critical = |k: f64| {
            let mut m = DMatrix::zeros(4, 4);
            m[(0, 1)] = 1.0;
            m[(1, 0)] = -k;
            m[(1, 1)] = -2.0;
            m[(2, 2)] = -3.0;
            m[(3, 3)] = -5.0;
            m[(2, 0)] = 0.4; // couples the fast modes to the slow one
            m
        };
        let (rho, grad) = max_real_eigenvalue(&critical(1.0)).expect("spectrum");
        assert!((rho + 1.0).abs() < 1e-6, "{rho}");
        // The gradient just on the complex side differs from the limit by
        // O(k - 1) (1.25e-5 at k - 1 = 1e-3).
        let complex_side = central_differences(&critical(1.0 + 1e-4));
        let err = (&grad - &complex_side).amax();
        assert!(err < 1e-5, "error {err:.2e}\n{grad}\n{complex_side}");
        assert!((grad[(0, 0)] - 0.5).abs() < 1e-9 && (grad[(1, 1)] - 0.5).abs() < 1e-9);
        // n = 1: the whole spectrum is the cluster, ∂/∂M of tr(M)/2.
        let m = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -1.0, -2.0]);
        let (_, grad) = max_real_eigenvalue(&m).expect("spectrum");
        assert!(
            (&grad - DMatrix::identity(2, 2) * 0.5).amax() < 1e-12,
            "{grad}"
        );
    }
}
