//! Mechanical plants in port-Hamiltonian form (SPEC §1, §9).
//!
//! `ṗ = −∂H/∂q − D ∂H/∂p + G u`: the fully actuated plants of the paper
//! have `G = I`; the underactuated ones of SPEC §9 (`crate::under`) give an
//! `n × m` input matrix of rank `m < n`. Every plant is a plant file
//! (`crate::plant_file`, the paper's two shipped in `plants/`): its
//! formulas give `M(q)`, `U(q)` and their exact q-derivatives, from which
//! `H`, `∇H` and `∇²H` (including the q-dependence of `M(q)⁻¹`) are
//! assembled generically (`crate::mechanical`).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::plant_file::{shipped, FilePlant};

pub use crate::mechanical::{ConfigurationTerms, EnergyDerivatives, MechanicalSystem};

/// The paper's two plants (SPEC §1), shipped as `plants/pendulum.toml` and
/// `plants/double_pendulum.toml`: a [`System`] made from one of them keeps
/// the name the weights file and the command line give it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PaperPlant {
    /// Simple pendulum: `M = m l²`, `U = m g l (1 − cos q)`.
    Pendulum,
    /// Double pendulum in absolute link angles.
    DoublePendulum,
}

impl PaperPlant {
    /// The name in weights files, on the command line and in `plants/`.
    pub fn name(self) -> &'static str {
        match self {
            PaperPlant::Pendulum => "pendulum",
            PaperPlant::DoublePendulum => "double_pendulum",
        }
    }
    /// The paper's plant of that name.
    pub fn of_name(name: &str) -> Option<Self> {
        [PaperPlant::Pendulum, PaperPlant::DoublePendulum]
            .into_iter()
            .find(|plant| plant.name() == name)
    }
    /// Its shipped file, compiled.
    pub fn file(self) -> FilePlant {
        // The shipped files are compiled in and tested to load
        // (`tests/plant_file.rs`), so this cannot fail at run time.
        shipped(self.name()).unwrap_or_else(|| unreachable!("{} is shipped", self.name()))
    }
}

/// A fully actuated plant (`G = I`, n ≤ 4): a plant file, either one of
/// the paper's two (shipped in `plants/`, named as before in the weights
/// file) or any other file.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(try_from = "SystemRepr", into = "SystemRepr")]
pub struct System {
    /// Which of the paper's plants this is (its parameters and damping may
    /// differ from the shipped values); `None` for any other file.
    paper: Option<PaperPlant>,
    plant: Box<FilePlant>,
}

/// The same plant as a weights file tells it: one of the paper's by its
/// parameters and damping (its file text may differ: a damping read back
/// from a weights file is the number `0.0` where the shipped file says
/// `"0"`, and `nidapbc train --init` refused its own files), any other by
/// its file.
impl PartialEq for System {
    fn eq(&self, other: &Self) -> bool {
        match (self.paper, other.paper) {
            (Some(a), Some(b)) => {
                a == b
                    && self.plant.parameters() == other.plant.parameters()
                    && self.damping() == other.damping()
            }
            (None, None) => self.plant == other.plant,
            _ => false,
        }
    }
}

impl System {
    pub fn pendulum() -> Self {
        Self::paper(PaperPlant::Pendulum)
    }
    pub fn double_pendulum() -> Self {
        Self::paper(PaperPlant::DoublePendulum)
    }
    /// One of the paper's plants with its shipped parameters.
    pub fn paper(plant: PaperPlant) -> Self {
        System {
            paper: Some(plant),
            plant: Box::new(plant.file()),
        }
    }
    /// The same system with these parameter values (a paper plant's each
    /// positive and finite) and natural damping, compiled once.
    pub fn with_values(
        &self,
        params: &[(String, f64)],
        damping: DMatrix<f64>,
    ) -> Result<Self, SystemError> {
        if self.paper.is_some() {
            if let Some((name, value)) = params.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
                return Err(SystemError::Parameter {
                    name: name.clone(),
                    value: *value,
                });
            }
        }
        let plant = self
            .plant
            .with_parameters(params)
            .map_err(|e| SystemError::File(e.to_string()))?;
        let mut system = self.with_file_plant(plant)?;
        if &damping != system.damping() {
            system.set_damping(damping)?;
        }
        Ok(system)
    }
    /// A fully actuated plant file as a system (an underactuated one is
    /// refused: it goes to the underactuated method).
    pub fn from_file(plant: FilePlant) -> Result<Self, SystemError> {
        if plant.is_underactuated() {
            return Err(SystemError::Underactuated {
                name: plant.name().to_owned(),
            });
        }
        Ok(System {
            paper: None,
            plant: Box::new(plant),
        })
    }
    /// The kind used in files and on the command line: the paper plant's
    /// name, or `file` for any other plant file ([`System::title`] is its
    /// own name).
    pub fn name(&self) -> &'static str {
        self.paper.map_or("file", PaperPlant::name)
    }
    /// Which of the paper's plants this is, if one.
    pub fn paper_plant(&self) -> Option<PaperPlant> {
        self.paper
    }
    /// The plant's name for people.
    pub fn title(&self) -> String {
        self.plant.name().to_owned()
    }
    /// The plant file behind the system.
    pub fn file_plant(&self) -> &FilePlant {
        &self.plant
    }
    /// The same kind of system on another file (a parameter changed, the
    /// plant scaled for a robustness draw): a paper plant stays one.
    pub fn with_file_plant(&self, plant: FilePlant) -> Result<Self, SystemError> {
        let mut system = Self::from_file(plant)?;
        system.paper = self.paper;
        Ok(system)
    }
    /// The coordinates' names.
    pub fn coordinate_names(&self) -> Vec<String> {
        self.plant.coordinates().to_vec()
    }
    pub fn plant(&self) -> &dyn MechanicalSystem {
        self.plant.as_ref()
    }
    pub fn dof(&self) -> usize {
        self.plant.dof()
    }
    /// Physical parameters by name, as written to the weights file.
    pub fn params(&self) -> Vec<(String, f64)> {
        self.plant.parameters().to_vec()
    }
    /// The same system with one physical parameter changed (recompiled and
    /// checked; refused with the plant's reason, the system unchanged).
    pub fn with_parameter(&self, name: &str, value: f64) -> Result<Self, SystemError> {
        self.with_values(&[(name.to_owned(), value)], self.damping().clone())
    }
    pub fn damping(&self) -> &DMatrix<f64> {
        self.plant.damping()
    }
    /// Sets the natural damping `D` (checked at once; a refused `D` leaves
    /// the plant's own).
    pub fn set_damping(&mut self, damping: DMatrix<f64>) -> Result<(), SystemError> {
        validate_damping(&damping, self.dof())?;
        *self.plant = self
            .plant
            .with_damping(&damping)
            .map_err(|e| SystemError::File(e.to_string()))?;
        Ok(())
    }
    /// Checks that the paper plants' physical parameters are finite and
    /// positive (any plant file was checked when it was compiled).
    pub fn validate(&self) -> Result<(), SystemError> {
        if self.paper.is_some() {
            for (name, value) in self.params() {
                if !value.is_finite() || value <= 0.0 {
                    return Err(SystemError::Parameter { name, value });
                }
            }
        }
        validate_damping(self.damping(), self.dof())
    }
}

/// How a [`System`] is written (shared links, the engine's messages): a
/// paper plant by its name and numbers, any other file with its formulas,
/// as when the paper's plants were written in Rust, so links and messages
/// from before read the same.
#[derive(Serialize, Deserialize)]
#[serde(tag = "name", rename_all = "snake_case")]
enum SystemRepr {
    Pendulum {
        m: f64,
        l: f64,
        g: f64,
        damping: DMatrix<f64>,
    },
    DoublePendulum {
        m1: f64,
        m2: f64,
        l1: f64,
        l2: f64,
        g: f64,
        damping: DMatrix<f64>,
    },
    File {
        plant: Box<FilePlant>,
    },
}

impl From<System> for SystemRepr {
    fn from(system: System) -> Self {
        let value = |name: &str| {
            system
                .plant
                .parameters()
                .iter()
                .find(|(n, _)| n == name)
                .map_or(f64::NAN, |(_, v)| *v)
        };
        let damping = system.damping().clone();
        match system.paper {
            Some(PaperPlant::Pendulum) => SystemRepr::Pendulum {
                m: value("m"),
                l: value("l"),
                g: value("g"),
                damping,
            },
            Some(PaperPlant::DoublePendulum) => SystemRepr::DoublePendulum {
                m1: value("m1"),
                m2: value("m2"),
                l1: value("l1"),
                l2: value("l2"),
                g: value("g"),
                damping,
            },
            None => SystemRepr::File {
                plant: system.plant,
            },
        }
    }
}

impl TryFrom<SystemRepr> for System {
    type Error = SystemError;
    fn try_from(repr: SystemRepr) -> Result<Self, SystemError> {
        let (paper, params, damping) = match repr {
            SystemRepr::File { plant } => return System::from_file(*plant),
            SystemRepr::Pendulum { m, l, g, damping } => (
                PaperPlant::Pendulum,
                named_params(&[("m", m), ("l", l), ("g", g)]),
                damping,
            ),
            SystemRepr::DoublePendulum {
                m1,
                m2,
                l1,
                l2,
                g,
                damping,
            } => (
                PaperPlant::DoublePendulum,
                named_params(&[("m1", m1), ("m2", m2), ("l1", l1), ("l2", l2), ("g", g)]),
                damping,
            ),
        };
        System::paper(paper).with_values(&params, damping)
    }
}

/// Parameters named as the weights file writes them.
pub(crate) fn named_params(pairs: &[(&str, f64)]) -> Vec<(String, f64)> {
    pairs
        .iter()
        .map(|(name, value)| ((*name).to_owned(), *value))
        .collect()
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

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn a_paper_plant_is_written_as_when_it_was_hand_written() {
        let system = System::pendulum()
            .with_parameter("m", 1.5)
            .expect("a positive mass");
        let damping = DMatrix::from_element(1, 1, 0.25);
        let mut damped = system.clone();
        damped.set_damping(damping.clone()).expect("PSD");
        let written = serde_json::to_value(&damped).expect("serialises");
        // The shape the derived serde of the hand-written `Pendulum` gave,
        // so links and messages written before read the same.
        let before = json!({
            "name": "pendulum",
            "m": 1.5,
            "l": 1.0,
            "g": 9.81,
            "damping": serde_json::to_value(&damping).expect("matrix"),
        });
        assert_eq!(written, before, "the old shape");
        let back: System = serde_json::from_value(before).expect("reads back");
        assert_eq!(back, damped, "the same plant");
        assert_eq!(
            back.paper_plant(),
            Some(PaperPlant::Pendulum),
            "still the paper's"
        );
        assert!(
            (back.hamiltonian(&[0.3, 0.4]) - damped.hamiltonian(&[0.3, 0.4])).abs() == 0.0,
            "the same energy"
        );

        let double = System::double_pendulum();
        let written = serde_json::to_value(&double).expect("serialises");
        assert_eq!(written["name"], "double_pendulum", "named");
        for key in ["m1", "m2", "l1", "l2", "g", "damping"] {
            assert!(written.get(key).is_some(), "{key} written");
        }
        let back: System = serde_json::from_value(written).expect("reads back");
        assert_eq!(back, double, "the double pendulum reads back");
    }

    /// A plant read back from a weights file is the plant it was written
    /// from (`nidapbc train --init` refused its own files once: the paper
    /// plant rebuilt from the file's values compared unequal).
    #[test]
    fn every_shipped_plant_reads_back_as_itself() {
        for system in [System::pendulum(), System::double_pendulum()] {
            let written = serde_json::to_string(&system).expect("serialises");
            let back: System = serde_json::from_str(&written).expect("reads back");
            assert_eq!(back, system, "{written}");
        }
        let triple =
            System::from_file(crate::plant_file::shipped("triple_pendulum").expect("shipped"))
                .expect("a plant");
        let back: System =
            serde_json::from_str(&serde_json::to_string(&triple).expect("serialises"))
                .expect("reads back");
        assert_eq!(back, triple);
        assert_ne!(
            System::pendulum().with_parameter("m", 1.5).expect("valid"),
            System::pendulum(),
            "another mass is another plant"
        );
    }

    #[test]
    fn a_bad_paper_parameter_is_refused_by_name() {
        let refused = serde_json::from_value::<System>(json!({
            "name": "pendulum", "m": -1.0, "l": 1.0, "g": 9.81,
            "damping": serde_json::to_value(DMatrix::<f64>::zeros(1, 1)).expect("matrix"),
        }));
        let message = refused.expect_err("a negative mass").to_string();
        assert!(message.contains("m = -1"), "{message}");
        let system = System::pendulum();
        let message = system
            .with_parameter("k", 2.0)
            .expect_err("no such parameter")
            .to_string();
        assert!(message.contains("parameters.k"), "{message}");
    }
}
