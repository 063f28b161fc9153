//! Mechanical plants in port-Hamiltonian form (SPEC §1, §9).
//!
//! `ṗ = −∂H/∂q − D ∂H/∂p + G u`: the fully actuated plants of the paper
//! have `G = I`; the underactuated ones of SPEC §9 (`crate::under`) give an
//! `n × m` input matrix of rank `m < n`. A plant supplies its inertia matrix `M(q)`, potential `U(q)` and their
//! analytic q-derivatives; the exact `H`, `∇H` and `∇²H` (including the
//! q-dependence of `M(q)⁻¹`) are assembled generically from those.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// `H`, `∇H` and `∇²H` of a plant at one state `x = (q, p)`.
#[derive(Clone, Debug, PartialEq)]
pub struct EnergyDerivatives {
    pub h: f64,
    /// `∂H/∂x`, length 2n, ordered `(q, p)`.
    pub h_grad: DVector<f64>,
    /// `∂²H/∂x²`, 2n × 2n.
    pub h_hess: DMatrix<f64>,
}

/// A fully actuated mechanical system with `n` degrees of freedom.
///
/// Implementors give `M(q)`, `U(q)` and their first and second q-derivatives
/// in closed form; everything else is derived from them exactly.
pub trait MechanicalSystem {
    /// Number of degrees of freedom `n`.
    fn dof(&self) -> usize;
    /// Inertia matrix `M(q)` (n × n, SPD).
    fn mass_matrix(&self, q: &[f64]) -> DMatrix<f64>;
    /// `∂M/∂q_i`, one matrix per coordinate.
    fn mass_matrix_grad(&self, q: &[f64]) -> Vec<DMatrix<f64>>;
    /// `∂²M/∂q_i∂q_j`, row-major `i * n + j`.
    fn mass_matrix_hess(&self, q: &[f64]) -> Vec<DMatrix<f64>>;
    /// Potential energy `U(q)` in joules.
    fn potential(&self, q: &[f64]) -> f64;
    fn potential_grad(&self, q: &[f64]) -> DVector<f64>;
    fn potential_hess(&self, q: &[f64]) -> DMatrix<f64>;
    /// Natural damping `D` (n × n, symmetric PSD).
    fn damping(&self) -> &DMatrix<f64>;
    /// Number of inputs `m` (`n` when fully actuated).
    fn input_count(&self) -> usize {
        self.dof()
    }
    /// Input matrix `G` (n × m); the identity when fully actuated.
    fn input_matrix(&self) -> DMatrix<f64> {
        DMatrix::identity(self.dof(), self.dof())
    }
    /// Generalised force `(G u)_i` of the inputs on coordinate `i`.
    fn input_force(&self, u: &[f64], i: usize) -> f64 {
        u[i]
    }

    /// Exact `H`, `∇H`, `∇²H` at `x = (q, p)`.
    fn energy(&self, x: &[f64]) -> EnergyDerivatives {
        let n = self.dof();
        let (q, p) = x.split_at(n);
        let p = DVector::from_column_slice(p);
        let m = self.mass_matrix(q);
        // M is SPD for every physical parameter set; fall back to the
        // identity would hide a bug, so a singular M yields NaN and the
        // callers' finiteness checks report it.
        let m_inv = m
            .clone()
            .try_inverse()
            .unwrap_or_else(|| DMatrix::from_element(n, n, f64::NAN));
        let v = &m_inv * &p; // q̇ = M⁻¹ p
        let dm = self.mass_matrix_grad(q);
        let ddm = self.mass_matrix_hess(q);

        let h = 0.5 * p.dot(&v) + self.potential(q);
        let mut h_grad = DVector::zeros(2 * n);
        let mut h_hess = DMatrix::zeros(2 * n, 2 * n);
        let u_grad = self.potential_grad(q);
        let u_hess = self.potential_hess(q);
        // ∂(M⁻¹)/∂q_i = -M⁻¹ M_i M⁻¹, so ∂H/∂q_i = -½ vᵀ M_i v.
        let dm_v: Vec<DVector<f64>> = dm.iter().map(|mi| mi * &v).collect();
        for i in 0..n {
            h_grad[i] = -0.5 * v.dot(&dm_v[i]) + u_grad[i];
            h_grad[n + i] = v[i];
        }
        // ∂v/∂q_j = -M⁻¹ M_j v; ∂v/∂p = M⁻¹.
        let dv_dq: Vec<DVector<f64>> = dm_v.iter().map(|mjv| -(&m_inv * mjv)).collect();
        for i in 0..n {
            for j in 0..n {
                // ∂/∂q_j of -½ vᵀ M_i v = -vᵀ M_i ∂v/∂q_j - ½ vᵀ M_ij v
                let m_ij_v = &ddm[i * n + j] * &v;
                h_hess[(i, j)] = -dm_v[i].dot(&dv_dq[j]) - 0.5 * v.dot(&m_ij_v) + u_hess[(i, j)];
            }
            // ∂/∂p of -½ vᵀ M_i v = -(M⁻¹ M_i v)ᵀ
            for k in 0..n {
                let mixed = dv_dq[i][k];
                h_hess[(i, n + k)] = mixed;
                h_hess[(n + k, i)] = mixed;
            }
        }
        for i in 0..n {
            for k in 0..n {
                h_hess[(n + i, n + k)] = m_inv[(i, k)];
            }
        }
        EnergyDerivatives { h, h_grad, h_hess }
    }

    /// Open-loop vector field `ẋ = (J - R) ∇H + (0, G u)` of the real plant.
    fn dynamics(&self, x: &[f64], u: &[f64]) -> DVector<f64> {
        let n = self.dof();
        let e = self.energy_grad(x);
        let d = self.damping();
        let mut xdot = DVector::zeros(2 * n);
        for i in 0..n {
            xdot[i] = e[n + i];
            let mut damp = 0.0;
            for k in 0..n {
                damp += d[(i, k)] * e[n + k];
            }
            xdot[n + i] = -e[i] - damp + self.input_force(u, i);
        }
        xdot
    }

    /// `H` only (cheaper than [`MechanicalSystem::energy`]).
    fn hamiltonian(&self, x: &[f64]) -> f64 {
        let n = self.dof();
        let (q, p) = x.split_at(n);
        let p = DVector::from_column_slice(p);
        let m_inv = self
            .mass_matrix(q)
            .try_inverse()
            .unwrap_or_else(|| DMatrix::from_element(n, n, f64::NAN));
        0.5 * p.dot(&(m_inv * &p)) + self.potential(q)
    }

    /// `∇H` only (cheaper than [`MechanicalSystem::energy`]).
    fn energy_grad(&self, x: &[f64]) -> DVector<f64> {
        let n = self.dof();
        let (q, p) = x.split_at(n);
        let p = DVector::from_column_slice(p);
        let m_inv = self
            .mass_matrix(q)
            .try_inverse()
            .unwrap_or_else(|| DMatrix::from_element(n, n, f64::NAN));
        let v = &m_inv * &p;
        let u_grad = self.potential_grad(q);
        let mut grad = DVector::zeros(2 * n);
        for (i, mi) in self.mass_matrix_grad(q).iter().enumerate() {
            grad[i] = -0.5 * v.dot(&(mi * &v)) + u_grad[i];
            grad[n + i] = v[i];
        }
        grad
    }
}

/// Simple pendulum: `M = m l²`, `U = m g₀ l (1 - cos q)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pendulum {
    /// Bob mass, kg.
    pub m: f64,
    /// Rod length, m.
    pub l: f64,
    /// Gravitational acceleration, m/s².
    pub g: f64,
    /// Natural damping `D` (1 × 1), N·m·s.
    pub damping: DMatrix<f64>,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self {
            m: 1.0,
            l: 1.0,
            g: 9.81,
            damping: DMatrix::zeros(1, 1),
        }
    }
}

impl MechanicalSystem for Pendulum {
    fn dof(&self) -> usize {
        1
    }
    fn mass_matrix(&self, _q: &[f64]) -> DMatrix<f64> {
        DMatrix::from_element(1, 1, self.m * self.l * self.l)
    }
    fn mass_matrix_grad(&self, _q: &[f64]) -> Vec<DMatrix<f64>> {
        vec![DMatrix::zeros(1, 1)]
    }
    fn mass_matrix_hess(&self, _q: &[f64]) -> Vec<DMatrix<f64>> {
        vec![DMatrix::zeros(1, 1)]
    }
    fn potential(&self, q: &[f64]) -> f64 {
        self.m * self.g * self.l * (1.0 - q[0].cos())
    }
    fn potential_grad(&self, q: &[f64]) -> DVector<f64> {
        DVector::from_element(1, self.m * self.g * self.l * q[0].sin())
    }
    fn potential_hess(&self, q: &[f64]) -> DMatrix<f64> {
        DMatrix::from_element(1, 1, self.m * self.g * self.l * q[0].cos())
    }
    fn damping(&self) -> &DMatrix<f64> {
        &self.damping
    }
}

/// Double pendulum in absolute link angles (SPEC §1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DoublePendulum {
    /// Link masses, kg.
    pub m1: f64,
    pub m2: f64,
    /// Link lengths, m.
    pub l1: f64,
    pub l2: f64,
    /// Gravitational acceleration, m/s².
    pub g: f64,
    /// Natural damping `D` (2 × 2), N·m·s.
    pub damping: DMatrix<f64>,
}

impl Default for DoublePendulum {
    fn default() -> Self {
        Self {
            m1: 1.0,
            m2: 1.0,
            l1: 1.0,
            l2: 1.0,
            g: 9.81,
            damping: DMatrix::zeros(2, 2),
        }
    }
}

impl MechanicalSystem for DoublePendulum {
    fn dof(&self) -> usize {
        2
    }
    fn mass_matrix(&self, q: &[f64]) -> DMatrix<f64> {
        let off = self.m2 * self.l1 * self.l2 * (q[0] - q[1]).cos();
        DMatrix::from_row_slice(
            2,
            2,
            &[
                (self.m1 + self.m2) * self.l1 * self.l1,
                off,
                off,
                self.m2 * self.l2 * self.l2,
            ],
        )
    }
    fn mass_matrix_grad(&self, q: &[f64]) -> Vec<DMatrix<f64>> {
        // Only the off-diagonal term depends on q, through q1 - q2.
        let d_off = -self.m2 * self.l1 * self.l2 * (q[0] - q[1]).sin();
        let off = |s: f64| DMatrix::from_row_slice(2, 2, &[0.0, s, s, 0.0]);
        vec![off(d_off), off(-d_off)]
    }
    fn mass_matrix_hess(&self, q: &[f64]) -> Vec<DMatrix<f64>> {
        let dd_off = -self.m2 * self.l1 * self.l2 * (q[0] - q[1]).cos();
        let off = |s: f64| DMatrix::from_row_slice(2, 2, &[0.0, s, s, 0.0]);
        vec![off(dd_off), off(-dd_off), off(-dd_off), off(dd_off)]
    }
    fn potential(&self, q: &[f64]) -> f64 {
        (self.m1 + self.m2) * self.g * self.l1 * (1.0 - q[0].cos())
            + self.m2 * self.g * self.l2 * (1.0 - q[1].cos())
    }
    fn potential_grad(&self, q: &[f64]) -> DVector<f64> {
        DVector::from_column_slice(&[
            (self.m1 + self.m2) * self.g * self.l1 * q[0].sin(),
            self.m2 * self.g * self.l2 * q[1].sin(),
        ])
    }
    fn potential_hess(&self, q: &[f64]) -> DMatrix<f64> {
        DMatrix::from_row_slice(
            2,
            2,
            &[
                (self.m1 + self.m2) * self.g * self.l1 * q[0].cos(),
                0.0,
                0.0,
                self.m2 * self.g * self.l2 * q[1].cos(),
            ],
        )
    }
    fn damping(&self) -> &DMatrix<f64> {
        &self.damping
    }
}

/// The fully actuated plants of the paper, as one serialisable value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "name", rename_all = "snake_case")]
pub enum System {
    Pendulum(Pendulum),
    DoublePendulum(DoublePendulum),
}

impl System {
    pub fn pendulum() -> Self {
        System::Pendulum(Pendulum::default())
    }
    pub fn double_pendulum() -> Self {
        System::DoublePendulum(DoublePendulum::default())
    }
    /// The name used in files and on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            System::Pendulum(_) => "pendulum",
            System::DoublePendulum(_) => "double_pendulum",
        }
    }
    pub fn plant(&self) -> &dyn MechanicalSystem {
        match self {
            System::Pendulum(p) => p,
            System::DoublePendulum(p) => p,
        }
    }
    pub fn dof(&self) -> usize {
        self.plant().dof()
    }
    /// Physical parameters by name, as written to the weights file.
    pub fn params(&self) -> Vec<(&'static str, f64)> {
        match self {
            System::Pendulum(p) => vec![("m", p.m), ("l", p.l), ("g", p.g)],
            System::DoublePendulum(p) => vec![
                ("m1", p.m1),
                ("m2", p.m2),
                ("l1", p.l1),
                ("l2", p.l2),
                ("g", p.g),
            ],
        }
    }
    pub fn damping(&self) -> &DMatrix<f64> {
        self.plant().damping()
    }
    pub fn damping_mut(&mut self) -> &mut DMatrix<f64> {
        match self {
            System::Pendulum(p) => &mut p.damping,
            System::DoublePendulum(p) => &mut p.damping,
        }
    }
    /// Checks that every physical parameter is finite and positive and `D`
    /// is symmetric PSD.
    pub fn validate(&self) -> Result<(), SystemError> {
        for (name, value) in self.params() {
            if !value.is_finite() || value <= 0.0 {
                return Err(SystemError::Parameter { name, value });
            }
        }
        validate_damping(self.damping(), self.dof())
    }
}

/// `D` is `n × n`, finite, symmetric and positive semidefinite.
pub(crate) fn validate_damping(d: &DMatrix<f64>, n: usize) -> Result<(), SystemError> {
    if d.nrows() != n || d.ncols() != n {
        return Err(SystemError::DampingSize { n });
    }
    if d.iter().any(|v| !v.is_finite()) {
        return Err(SystemError::DampingNonFinite);
    }
    if (d - d.transpose()).amax() > 1e-12 {
        return Err(SystemError::DampingAsymmetric);
    }
    let min_eig = d.clone().symmetric_eigenvalues().min();
    if min_eig < -1e-12 {
        return Err(SystemError::DampingIndefinite { min_eig });
    }
    Ok(())
}

/// A `System` is the plant it holds (so the closed loop integrates either a
/// `System` or an underactuated plant through one RK4).
impl MechanicalSystem for System {
    fn dof(&self) -> usize {
        self.plant().dof()
    }
    fn mass_matrix(&self, q: &[f64]) -> DMatrix<f64> {
        self.plant().mass_matrix(q)
    }
    fn mass_matrix_grad(&self, q: &[f64]) -> Vec<DMatrix<f64>> {
        self.plant().mass_matrix_grad(q)
    }
    fn mass_matrix_hess(&self, q: &[f64]) -> Vec<DMatrix<f64>> {
        self.plant().mass_matrix_hess(q)
    }
    fn potential(&self, q: &[f64]) -> f64 {
        self.plant().potential(q)
    }
    fn potential_grad(&self, q: &[f64]) -> DVector<f64> {
        self.plant().potential_grad(q)
    }
    fn potential_hess(&self, q: &[f64]) -> DMatrix<f64> {
        self.plant().potential_hess(q)
    }
    fn damping(&self) -> &DMatrix<f64> {
        self.plant().damping()
    }
}

/// Physical data the plant models cannot run with.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SystemError {
    #[error("physical parameter {name} = {value} must be a positive finite number")]
    Parameter { name: &'static str, value: f64 },
    #[error("damping D must be {n}×{n}")]
    DampingSize { n: usize },
    #[error("damping D has a non-finite entry")]
    DampingNonFinite,
    #[error("damping D must be symmetric")]
    DampingAsymmetric,
    #[error("damping D must be positive semidefinite (smallest eigenvalue {min_eig:.3e})")]
    DampingIndefinite { min_eig: f64 },
}
