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

use crate::plant_file::FilePlant;

pub use crate::mechanical::{ConfigurationTerms, EnergyDerivatives, MechanicalSystem};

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
    /// The generic `∇H` without its matrices (the closed loops' hot path:
    /// every RK4 stage): the same operations in the same order, so the
    /// same bits (`tests/plant_file.rs` compares).
    fn energy_grad(&self, x: &[f64]) -> DVector<f64> {
        let inertia = self.m * self.l * self.l;
        // `M⁻¹ p`, as the generic path's 1 × 1 inverse and product.
        let velocity = if inertia == 0.0 {
            f64::NAN
        } else {
            x[1] * (1.0 / inertia)
        };
        // `−½ vᵀ (∂M/∂q) v + ∂U/∂q` with `∂M/∂q = 0`: `∂U/∂q` (NaN
        // with `v`, as `0 · ∞` is in the generic path).
        let force = self.m * self.g * self.l * x[0].sin();
        let q_part = if velocity.is_finite() {
            force
        } else {
            f64::NAN
        };
        DVector::from_column_slice(&[q_part, velocity])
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

/// A fully actuated plant, as one serialisable value: the paper's two
/// (hand-written, the fast path; `plants/` holds their files, tested
/// equal) or any plant file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "name", rename_all = "snake_case")]
pub enum System {
    Pendulum(Pendulum),
    DoublePendulum(DoublePendulum),
    /// A fully actuated plant file (`G = I`, n ≤ 4).
    File {
        plant: Box<FilePlant>,
    },
}

impl System {
    pub fn pendulum() -> Self {
        System::Pendulum(Pendulum::default())
    }
    pub fn double_pendulum() -> Self {
        System::DoublePendulum(DoublePendulum::default())
    }
    /// A fully actuated plant file as a system (an underactuated one is
    /// refused: it goes to the underactuated method).
    pub fn from_file(plant: FilePlant) -> Result<Self, SystemError> {
        if plant.is_underactuated() {
            return Err(SystemError::Underactuated {
                name: plant.name().to_owned(),
            });
        }
        Ok(System::File {
            plant: Box::new(plant),
        })
    }
    /// The kind used in files and on the command line (`file` for a plant
    /// file; [`System::title`] is its own name).
    pub fn name(&self) -> &'static str {
        match self {
            System::Pendulum(_) => "pendulum",
            System::DoublePendulum(_) => "double_pendulum",
            System::File { .. } => "file",
        }
    }
    /// The plant's name for people.
    pub fn title(&self) -> String {
        match self {
            System::Pendulum(_) => "Simple pendulum".into(),
            System::DoublePendulum(_) => "Double pendulum".into(),
            System::File { plant } => plant.name().to_owned(),
        }
    }
    /// The plant file behind a file system.
    pub fn file_plant(&self) -> Option<&FilePlant> {
        match self {
            System::File { plant } => Some(plant),
            _ => None,
        }
    }
    /// The coordinates' names.
    pub fn coordinate_names(&self) -> Vec<String> {
        match self {
            System::Pendulum(_) => vec!["q".into()],
            System::DoublePendulum(_) => vec!["q1".into(), "q2".into()],
            System::File { plant } => plant.coordinates().to_vec(),
        }
    }
    pub fn plant(&self) -> &dyn MechanicalSystem {
        match self {
            System::Pendulum(p) => p,
            System::DoublePendulum(p) => p,
            System::File { plant } => plant.as_ref(),
        }
    }
    pub fn dof(&self) -> usize {
        self.plant().dof()
    }
    /// Physical parameters by name, as written to the weights file.
    pub fn params(&self) -> Vec<(String, f64)> {
        match self {
            System::Pendulum(p) => named_params(&[("m", p.m), ("l", p.l), ("g", p.g)]),
            System::DoublePendulum(p) => named_params(&[
                ("m1", p.m1),
                ("m2", p.m2),
                ("l1", p.l1),
                ("l2", p.l2),
                ("g", p.g),
            ]),
            System::File { plant } => plant.parameters().to_vec(),
        }
    }
    pub fn damping(&self) -> &DMatrix<f64> {
        self.plant().damping()
    }
    /// Sets the natural damping `D` (checked by [`System::validate`]; a
    /// plant file checks it at once and keeps its `D` if it is refused).
    pub fn set_damping(&mut self, damping: DMatrix<f64>) -> Result<(), SystemError> {
        match self {
            System::Pendulum(p) => p.damping = damping,
            System::DoublePendulum(p) => p.damping = damping,
            System::File { plant } => {
                validate_damping(&damping, plant.dof())?;
                **plant = plant
                    .with_damping(&damping)
                    .map_err(|e| SystemError::File(e.to_string()))?;
            }
        }
        Ok(())
    }
    /// Checks that every physical parameter is finite and positive and `D`
    /// is symmetric PSD (a plant file was checked when it was read).
    pub fn validate(&self) -> Result<(), SystemError> {
        if self.file_plant().is_some() {
            return Ok(());
        }
        for (name, value) in self.params() {
            if !value.is_finite() || value <= 0.0 {
                return Err(SystemError::Parameter { name, value });
            }
        }
        validate_damping(self.damping(), self.dof())
    }
}

/// `D` is `n × n`, finite, symmetric and positive semidefinite.
/// Parameters named as the weights file writes them.
pub(crate) fn named_params(pairs: &[(&str, f64)]) -> Vec<(String, f64)> {
    pairs
        .iter()
        .map(|(name, value)| ((*name).to_owned(), *value))
        .collect()
}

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
    fn configuration_terms(&self, q: &[f64]) -> ConfigurationTerms {
        self.plant().configuration_terms(q)
    }
    fn first_order_terms(&self, q: &[f64]) -> (DMatrix<f64>, Vec<DMatrix<f64>>, DVector<f64>) {
        self.plant().first_order_terms(q)
    }
    fn energy(&self, x: &[f64]) -> EnergyDerivatives {
        self.plant().energy(x)
    }
    fn energy_grad(&self, x: &[f64]) -> DVector<f64> {
        self.plant().energy_grad(x)
    }
    fn hamiltonian(&self, x: &[f64]) -> f64 {
        self.plant().hamiltonian(x)
    }
}

/// Physical data the plant models cannot run with.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SystemError {
    #[error("physical parameter {name} = {value} must be a positive finite number")]
    Parameter { name: String, value: f64 },
    #[error("{name} is underactuated (fewer inputs than coordinates): it takes the underactuated method")]
    Underactuated { name: String },
    #[error("{name} cannot take the underactuated method: {why}")]
    UnderactuatedShape { name: String, why: String },
    #[error("{0}")]
    File(String),
    #[error("damping D must be {n}×{n}")]
    DampingSize { n: usize },
    #[error("damping D has a non-finite entry")]
    DampingNonFinite,
    #[error("damping D must be symmetric")]
    DampingAsymmetric,
    #[error("damping D must be positive semidefinite (smallest eigenvalue {min_eig:.3e})")]
    DampingIndefinite { min_eig: f64 },
}
