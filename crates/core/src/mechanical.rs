//! The one seam every plant goes through (SPEC §1, §9): a plant supplies
//! `M(q)`, `U(q)`, `D` and `G` and their q-derivatives; the exact `H`,
//! `∇H` and `∇²H` (including the q-dependence of `M(q)⁻¹`) are assembled
//! generically here. Its own file so that the plants written in Rust
//! (`crate::plant`, `crate::under::plant`) and those read from files
//! (`crate::plant_file`) depend on it and not on each other.

use nalgebra::{DMatrix, DVector};

/// `H`, `∇H` and `∇²H` of a plant at one state `x = (q, p)`.
#[derive(Clone, Debug, PartialEq)]
pub struct EnergyDerivatives {
    pub h: f64,
    /// `∂H/∂x`, length 2n, ordered `(q, p)`.
    pub h_grad: DVector<f64>,
    /// `∂²H/∂x²`, 2n × 2n.
    pub h_hess: DMatrix<f64>,
}

/// `M(q)`, `U(q)` and their q-derivatives at one configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigurationTerms {
    pub m: DMatrix<f64>,
    /// `∂M/∂q_i`, one matrix per coordinate.
    pub m_grad: Vec<DMatrix<f64>>,
    /// `∂²M/∂q_i∂q_j`, row-major `i * n + j`.
    pub m_hess: Vec<DMatrix<f64>>,
    pub u: f64,
    pub u_grad: DVector<f64>,
    pub u_hess: DMatrix<f64>,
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

    /// `M`, `U` and their first and second q-derivatives at one `q` (a
    /// plant that computes them in one pass overrides this).
    fn configuration_terms(&self, q: &[f64]) -> ConfigurationTerms {
        ConfigurationTerms {
            m: self.mass_matrix(q),
            m_grad: self.mass_matrix_grad(q),
            m_hess: self.mass_matrix_hess(q),
            u: self.potential(q),
            u_grad: self.potential_grad(q),
            u_hess: self.potential_hess(q),
        }
    }

    /// `M`, `∂M/∂q_i` and `∇U` at one `q` (what `∇H` needs).
    fn first_order_terms(&self, q: &[f64]) -> (DMatrix<f64>, Vec<DMatrix<f64>>, DVector<f64>) {
        (
            self.mass_matrix(q),
            self.mass_matrix_grad(q),
            self.potential_grad(q),
        )
    }

    /// Exact `H`, `∇H`, `∇²H` at `x = (q, p)`.
    fn energy(&self, x: &[f64]) -> EnergyDerivatives {
        let n = self.dof();
        let (q, p) = x.split_at(n);
        let p = DVector::from_column_slice(p);
        let ConfigurationTerms {
            m,
            m_grad: dm,
            m_hess: ddm,
            u,
            u_grad,
            u_hess,
        } = self.configuration_terms(q);
        // M is SPD for every physical parameter set; fall back to the
        // identity would hide a bug, so a singular M yields NaN and the
        // callers' finiteness checks report it.
        let m_inv = m
            .clone()
            .try_inverse()
            .unwrap_or_else(|| DMatrix::from_element(n, n, f64::NAN));
        let v = &m_inv * &p; // q̇ = M⁻¹ p

        let h = 0.5 * p.dot(&v) + u;
        let mut h_grad = DVector::zeros(2 * n);
        let mut h_hess = DMatrix::zeros(2 * n, 2 * n);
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
        let (m, m_grad, u_grad) = self.first_order_terms(q);
        let m_inv = m
            .try_inverse()
            .unwrap_or_else(|| DMatrix::from_element(n, n, f64::NAN));
        let v = &m_inv * &p;
        let mut grad = DVector::zeros(2 * n);
        for (i, mi) in m_grad.iter().enumerate() {
            grad[i] = -0.5 * v.dot(&(mi * &v)) + u_grad[i];
            grad[n + i] = v[i];
        }
        grad
    }
}
