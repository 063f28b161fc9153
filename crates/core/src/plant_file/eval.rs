//! `M(q)`, `V(q)` and their exact q-derivatives from the compiled formulas:
//! each formula runs once over num-dual numbers seeded with the
//! coordinates (`DualSVec64<N>` for gradients, `Dual2SVec64<N>` for
//! gradients and Hessians), `N = n` fixed at compile time for n ≤ 4.

use nalgebra::{Const, DMatrix, DVector, SMatrix, SVector, U1};
use num_dual::{Derivative, Dual2SVec64, DualSVec64};

use crate::expr::Program;
use crate::mechanical::ConfigurationTerms;

/// Runs `$body` with `N` the const generic equal to `$n` (1 to 4).
macro_rules! with_dof {
    ($n:expr, $f:ident($($arg:expr),*)) => {
        match $n {
            1 => $f::<1>($($arg),*),
            2 => $f::<2>($($arg),*),
            3 => $f::<3>($($arg),*),
            _ => $f::<4>($($arg),*),
        }
    };
}

/// Upper-triangle index of `(i, j)` (`i ≤ j`) in row-major order.
fn upper(n: usize, i: usize, j: usize) -> usize {
    let (i, j) = if i <= j { (i, j) } else { (j, i) };
    i * n - i * (i + 1) / 2 + j
}

pub(crate) fn mass_value(n: usize, mass: &[Program], q: &[f64]) -> DMatrix<f64> {
    let mut stack = Vec::new();
    let mut m = DMatrix::zeros(n, n);
    for i in 0..n {
        for j in i..n {
            let value = mass[upper(n, i, j)].eval(q, &mut stack);
            m[(i, j)] = value;
            m[(j, i)] = value;
        }
    }
    m
}

pub(crate) fn first_order(
    n: usize,
    mass: &[Program],
    potential: &Program,
    q: &[f64],
) -> (DMatrix<f64>, Vec<DMatrix<f64>>, DVector<f64>) {
    with_dof!(n, first_order_n(mass, potential, q))
}

/// `∇H` at `x = (q, p)` with fixed-size matrices (no allocation but the
/// formulas' stack and the result): the same operations in the same order
/// as the generic `MechanicalSystem::energy_grad`, so the same numbers
/// (`tests/plant_file.rs` compares; a zero's sign aside). The closed loops'
/// hot path: every RK4 stage of every run.
pub(crate) fn energy_grad(
    n: usize,
    mass: &[Program],
    potential: &Program,
    x: &[f64],
) -> DVector<f64> {
    with_dof!(n, energy_grad_n(mass, potential, x))
}

fn energy_grad_n<const N: usize>(mass: &[Program], potential: &Program, x: &[f64]) -> DVector<f64> {
    let FirstOrder {
        m, m_grad, u_grad, ..
    } = first_order_static::<N>(mass, potential, &x[..N]);
    let p = SVector::<f64, N>::from_column_slice(&x[N..2 * N]);
    let m_inv = m
        .try_inverse()
        .unwrap_or_else(|| SMatrix::from_element(f64::NAN));
    let v = m_inv * p;
    let mut grad = DVector::zeros(2 * N);
    for (i, mi) in m_grad.iter().enumerate() {
        grad[i] = -0.5 * v.dot(&(mi * v)) + u_grad[i];
        grad[N + i] = v[i];
    }
    grad
}

pub(crate) fn second_order(
    n: usize,
    mass: &[Program],
    potential: &Program,
    q: &[f64],
) -> ConfigurationTerms {
    with_dof!(n, second_order_n(mass, potential, q))
}

/// `M`, `∂M/∂q_k`, `U` and `∇U` at `q` in fixed-size matrices: each
/// formula once over first-order duals.
pub(crate) struct FirstOrder<const N: usize> {
    pub(crate) m: SMatrix<f64, N, N>,
    pub(crate) m_grad: [SMatrix<f64, N, N>; N],
    pub(crate) u: f64,
    pub(crate) u_grad: SVector<f64, N>,
}

pub(crate) fn first_order_static<const N: usize>(
    mass: &[Program],
    potential: &Program,
    q: &[f64],
) -> FirstOrder<N> {
    let coords: [DualSVec64<N>; N] = std::array::from_fn(|i| {
        DualSVec64::<N>::new(q[i], Derivative::derivative_generic(Const::<N>, U1, i))
    });
    let mut stack = Vec::new();
    let mut m = SMatrix::<f64, N, N>::zeros();
    let mut m_grad = [SMatrix::<f64, N, N>::zeros(); N];
    for i in 0..N {
        for j in i..N {
            let program = &mass[upper(N, i, j)];
            if let Some(value) = program.constant() {
                m[(i, j)] = value;
                m[(j, i)] = value;
                continue;
            }
            let entry = program.eval(&coords, &mut stack);
            m[(i, j)] = entry.re;
            m[(j, i)] = entry.re;
            let grad = entry.eps.unwrap_generic(Const::<N>, U1);
            for (k, slot) in m_grad.iter_mut().enumerate() {
                slot[(i, j)] = grad[k];
                slot[(j, i)] = grad[k];
            }
        }
    }
    let u = potential.eval(&coords, &mut stack);
    FirstOrder {
        m,
        m_grad,
        u: u.re,
        u_grad: u.eps.unwrap_generic(Const::<N>, U1),
    }
}

fn first_order_n<const N: usize>(
    mass: &[Program],
    potential: &Program,
    q: &[f64],
) -> (DMatrix<f64>, Vec<DMatrix<f64>>, DVector<f64>) {
    let terms = first_order_static::<N>(mass, potential, q);
    let dynamic = |m: &SMatrix<f64, N, N>| DMatrix::from_column_slice(N, N, m.as_slice());
    (
        dynamic(&terms.m),
        terms.m_grad.iter().map(dynamic).collect(),
        DVector::from_column_slice(terms.u_grad.as_slice()),
    )
}

fn second_order_n<const N: usize>(
    mass: &[Program],
    potential: &Program,
    q: &[f64],
) -> ConfigurationTerms {
    let coords: Vec<Dual2SVec64<N>> = (0..N)
        .map(|i| {
            Dual2SVec64::<N>::new(
                q[i],
                Derivative::derivative_generic(U1, Const::<N>, i),
                Derivative::none(),
            )
        })
        .collect();
    let mut stack = Vec::new();
    let mut m = DMatrix::zeros(N, N);
    let mut m_grad = vec![DMatrix::zeros(N, N); N];
    let mut m_hess = vec![DMatrix::zeros(N, N); N * N];
    for i in 0..N {
        for j in i..N {
            let program = &mass[upper(N, i, j)];
            if let Some(value) = program.constant() {
                m[(i, j)] = value;
                m[(j, i)] = value;
                continue;
            }
            let entry = program.eval(&coords, &mut stack);
            m[(i, j)] = entry.re;
            m[(j, i)] = entry.re;
            let grad = entry.v1.unwrap_generic(U1, Const::<N>);
            let hess = entry.v2.unwrap_generic(Const::<N>, Const::<N>);
            for k in 0..N {
                m_grad[k][(i, j)] = grad[k];
                m_grad[k][(j, i)] = grad[k];
                for l in 0..N {
                    m_hess[k * N + l][(i, j)] = hess[(k, l)];
                    m_hess[k * N + l][(j, i)] = hess[(k, l)];
                }
            }
        }
    }
    let v = potential.eval(&coords, &mut stack);
    let v_grad = v.v1.unwrap_generic(U1, Const::<N>);
    let v_hess = v.v2.unwrap_generic(Const::<N>, Const::<N>);
    ConfigurationTerms {
        m,
        m_grad,
        m_hess,
        u: v.re,
        u_grad: DVector::from_iterator(N, v_grad.iter().copied()),
        u_hess: DMatrix::from_iterator(N, N, v_hess.iter().copied()),
    }
}
