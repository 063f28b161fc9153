//! The underactuated plants of SPEC §9: two degrees of freedom, one input.
//!
//! Each implements [`MechanicalSystem`] (so `H`, `∇H`, `∇²H` come exactly
//! from `M(q)`, `V(q)` and their derivatives, and the closed loop is
//! integrated by the project's one RK4) and adds its input matrix `G` and
//! its left annihilator `G⊥` (`G⊥ G = 0`). The ball and beam, the
//! cart-pole and the acrobot are plant files (`plants/`); the
//! inertia-wheel pendulum is still written out here.

use nalgebra::{DMatrix, DVector, Matrix2, Vector2};
use serde::{Deserialize, Serialize};

use crate::plant::{named_params, validate_damping, MechanicalSystem, SystemError};
use crate::plant_file::FilePlant;

/// Inertia-wheel pendulum: `q1` pendulum angle from upright, `q2` wheel
/// angle; the motor between them gives `G = (−1, 1)ᵀ`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InertiaWheel {
    /// Pendulum (with the wheel's mass) inertia about the pivot, kg·m².
    pub i1: f64,
    /// Wheel inertia, kg·m².
    pub i2: f64,
    /// Gravity torque scale `m g l` of the pendulum, N·m (`V = m3 (cos q1 − 1)`).
    pub m3: f64,
    /// Natural damping `D` (2 × 2), N·m·s.
    pub damping: DMatrix<f64>,
}

impl Default for InertiaWheel {
    /// The paper values of SPEC §9.
    fn default() -> Self {
        Self {
            i1: 0.1,
            i2: 0.2,
            m3: 10.0,
            damping: DMatrix::zeros(2, 2),
        }
    }
}

impl MechanicalSystem for InertiaWheel {
    fn dof(&self) -> usize {
        2
    }
    fn mass_matrix(&self, _q: &[f64]) -> DMatrix<f64> {
        DMatrix::from_row_slice(2, 2, &[self.i1, 0.0, 0.0, self.i2])
    }
    fn mass_matrix_grad(&self, _q: &[f64]) -> Vec<DMatrix<f64>> {
        vec![DMatrix::zeros(2, 2); 2]
    }
    fn mass_matrix_hess(&self, _q: &[f64]) -> Vec<DMatrix<f64>> {
        vec![DMatrix::zeros(2, 2); 4]
    }
    fn potential(&self, q: &[f64]) -> f64 {
        self.m3 * (q[0].cos() - 1.0)
    }
    fn potential_grad(&self, q: &[f64]) -> DVector<f64> {
        DVector::from_column_slice(&[-self.m3 * q[0].sin(), 0.0])
    }
    fn potential_hess(&self, q: &[f64]) -> DMatrix<f64> {
        DMatrix::from_row_slice(2, 2, &[-self.m3 * q[0].cos(), 0.0, 0.0, 0.0])
    }
    fn damping(&self) -> &DMatrix<f64> {
        &self.damping
    }
    fn input_count(&self) -> usize {
        1
    }
    fn input_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_column_slice(2, 1, &[-1.0, 1.0])
    }
    fn input_force(&self, u: &[f64], i: usize) -> f64 {
        if i == 0 {
            -u[0]
        } else {
            u[0]
        }
    }
}

/// The underactuated plants, as one serialisable value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "name", rename_all = "snake_case")]
pub enum UnderPlant {
    InertiaWheel(InertiaWheel),
    /// A plant file with two coordinates, one input (constant `G`) and
    /// `q* = 0` ([`UnderPlant::from_file`] checks).
    File {
        plant: Box<FilePlant>,
    },
}

impl UnderPlant {
    pub fn inertia_wheel() -> Self {
        UnderPlant::InertiaWheel(InertiaWheel::default())
    }
    /// The ball and beam of SPEC §9 (`plants/ball_beam.toml`, with Ortega
    /// et al.'s solution as its known baseline).
    pub fn ball_beam() -> Self {
        Self::shipped("ball_beam")
    }
    /// A shipped underactuated plant by its short name. The shipped files
    /// are compiled in and tested to load and to take this method
    /// (`tests/plant_file.rs`), so this cannot fail at run time.
    fn shipped(name: &str) -> Self {
        crate::plant_file::shipped(name)
            .and_then(|plant| Self::from_file(plant).ok())
            .unwrap_or_else(|| unreachable!("{name} is shipped"))
    }
    /// An underactuated plant file as a plant of this method: two
    /// coordinates, one input and `q* = 0` (the method's designs and the
    /// check are written for the origin); anything else is refused, named.
    pub fn from_file(plant: FilePlant) -> Result<Self, SystemError> {
        let refuse = |why: String| {
            Err(SystemError::UnderactuatedShape {
                name: plant.name().to_owned(),
                why,
            })
        };
        if plant.dof() != 2 || plant.input_count() != 1 {
            return refuse(format!(
                "it has {} coordinates and {} inputs; the underactuated method takes 2 and 1",
                plant.dof(),
                plant.input_count()
            ));
        }
        if plant.q_star().iter().any(|q| *q != 0.0) {
            return refuse(format!(
                "its q* is {:?}; write the coordinates so that the equilibrium is q* = 0",
                plant.q_star()
            ));
        }
        let (q_min, q_max) = plant.q_range();
        if q_min.iter().chain(q_max).any(|q| !q.is_finite())
            || q_min.iter().any(|lo| *lo >= 0.0)
            || q_max.iter().any(|hi| *hi <= 0.0)
        {
            return refuse("its q_range must contain q* = 0 inside every interval".into());
        }
        Ok(UnderPlant::File {
            plant: Box::new(plant),
        })
    }
    /// The name used in files (`file` for a plant file; [`Self::title`] is
    /// its own name).
    pub fn name(&self) -> &'static str {
        match self {
            UnderPlant::InertiaWheel(_) => "inertia_wheel",
            UnderPlant::File { .. } => "file",
        }
    }
    /// The name used on the command line and in the explorer.
    pub fn title(&self) -> String {
        match self {
            UnderPlant::InertiaWheel(_) => "inertia-wheel pendulum".into(),
            UnderPlant::File { plant } => plant.name().to_owned(),
        }
    }
    pub fn plant(&self) -> &dyn MechanicalSystem {
        match self {
            UnderPlant::InertiaWheel(p) => p,
            UnderPlant::File { plant } => plant.as_ref(),
        }
    }
    /// Whether the baseline is the LQR at `x*`: a plant file that gives no
    /// known solution (`[baseline]`); the other plants have an analytic one.
    pub fn baseline_is_lqr(&self) -> bool {
        self.file_plant()
            .is_some_and(|file| file.baseline().is_none())
    }

    /// The plant file, for a file's plant.
    pub fn file_plant(&self) -> Option<&FilePlant> {
        match self {
            UnderPlant::File { plant } => Some(plant),
            _ => None,
        }
    }
    /// `G` as a 2-vector (`m = 1`).
    pub fn g(&self) -> Vector2<f64> {
        match self {
            UnderPlant::InertiaWheel(_) => Vector2::new(-1.0, 1.0),
            UnderPlant::File { plant } => {
                let g = plant.input_matrix();
                Vector2::new(g[(0, 0)], g[(1, 0)])
            }
        }
    }
    /// `G⊥` (1 × 2, `G⊥ G = 0`) as a 2-vector: `(G₂, −G₁)`.
    pub fn g_perp(&self) -> Vector2<f64> {
        let g = self.g();
        Vector2::new(g[1], -g[0])
    }
    /// `M(q)`.
    pub fn mass(&self, q: &[f64]) -> Matrix2<f64> {
        let m = self.plant().mass_matrix(q);
        Matrix2::new(m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)])
    }
    /// `∂M/∂q_i`.
    pub(crate) fn mass_grad(&self, q: &[f64]) -> [Matrix2<f64>; 2] {
        let dm = self.plant().mass_matrix_grad(q);
        let fixed = |m: &DMatrix<f64>| Matrix2::new(m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)]);
        [fixed(&dm[0]), fixed(&dm[1])]
    }
    /// `∇V(q)`.
    pub(crate) fn potential_grad(&self, q: &[f64]) -> Vector2<f64> {
        let g = self.plant().potential_grad(q);
        Vector2::new(g[0], g[1])
    }
    /// `∇²V(q)`.
    pub(crate) fn potential_hess(&self, q: &[f64]) -> Matrix2<f64> {
        let h = self.plant().potential_hess(q);
        Matrix2::new(h[(0, 0)], h[(0, 1)], h[(1, 0)], h[(1, 1)])
    }
    /// Physical parameters by name, as written to the weights file.
    pub fn params(&self) -> Vec<(String, f64)> {
        match self {
            UnderPlant::InertiaWheel(p) => {
                named_params(&[("i1", p.i1), ("i2", p.i2), ("m3", p.m3)])
            }
            UnderPlant::File { plant } => plant.parameters().to_vec(),
        }
    }
    /// Sets a physical parameter by its file name; false if unknown (or,
    /// for a plant file, if the file refuses the value).
    pub fn set_param(&mut self, name: &str, value: f64) -> bool {
        if let UnderPlant::File { plant } = self {
            return match plant.with_parameter(name, value) {
                Ok(changed) => {
                    **plant = changed;
                    true
                }
                Err(_) => false,
            };
        }
        let slot = match (self, name) {
            (UnderPlant::InertiaWheel(p), "i1") => &mut p.i1,
            (UnderPlant::InertiaWheel(p), "i2") => &mut p.i2,
            (UnderPlant::InertiaWheel(p), "m3") => &mut p.m3,
            _ => return false,
        };
        *slot = value;
        true
    }
    /// Sets the natural damping `D` (2 × 2); a plant file refuses one that
    /// is not symmetric positive semidefinite.
    pub fn set_damping(&mut self, damping: DMatrix<f64>) -> Result<(), SystemError> {
        match self {
            UnderPlant::InertiaWheel(p) => p.damping = damping,
            UnderPlant::File { plant } => {
                **plant = plant
                    .with_damping(&damping)
                    .map_err(|e| SystemError::File(e.to_string()))?;
            }
        }
        Ok(())
    }
    /// Every parameter finite and positive, `D` 2×2 symmetric PSD (a plant
    /// file was validated when it was read: its parameters may be of any
    /// sign).
    pub fn validate(&self) -> Result<(), SystemError> {
        if self.file_plant().is_some() {
            return validate_damping(self.plant().damping(), 2);
        }
        for (name, value) in self.params() {
            if !value.is_finite() || value <= 0.0 {
                return Err(SystemError::Parameter {
                    name: name.to_owned(),
                    value,
                });
            }
        }
        validate_damping(self.plant().damping(), 2)
    }
}
