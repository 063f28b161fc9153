//! The underactuated plants of SPEC §9: two degrees of freedom, one input.
//!
//! Each is a plant file (`plants/`: the inertia-wheel pendulum, the ball
//! and beam, the cart-pole, the acrobot, or a user's), a
//! [`MechanicalSystem`] (so `H`, `∇H`, `∇²H` come exactly from `M(q)`,
//! `V(q)` and their derivatives, and the closed loop is integrated by the
//! project's one RK4), with its input matrix `G` and its left annihilator
//! `G⊥` (`G⊥ G = 0`).

use nalgebra::{DMatrix, Matrix2, Vector2};
use serde::{Deserialize, Serialize};

use crate::plant::{validate_damping, MechanicalSystem, SystemError};
use crate::plant_file::FilePlant;

/// An underactuated plant: a plant file with two coordinates, one input
/// (constant `G`) and `q* = 0` ([`UnderPlant::from_file`] checks). Written
/// as `{"name": "file", "plant": {…}}`, the shape of the enum it was when
/// some plants were hand-written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(from = "UnderPlantRepr", into = "UnderPlantRepr")]
pub struct UnderPlant {
    plant: Box<FilePlant>,
}

/// [`UnderPlant`]'s JSON: tagged by `name`, whose one value is `file`.
#[derive(Serialize, Deserialize)]
#[serde(tag = "name", rename_all = "snake_case")]
enum UnderPlantRepr {
    File { plant: Box<FilePlant> },
}

impl From<UnderPlantRepr> for UnderPlant {
    fn from(repr: UnderPlantRepr) -> Self {
        let UnderPlantRepr::File { plant } = repr;
        Self { plant }
    }
}

impl From<UnderPlant> for UnderPlantRepr {
    fn from(plant: UnderPlant) -> Self {
        UnderPlantRepr::File { plant: plant.plant }
    }
}

impl UnderPlant {
    /// The inertia-wheel pendulum of SPEC §9 (`plants/inertia_wheel.toml`,
    /// with the paper's constant `M_d` as its suggested design).
    pub fn inertia_wheel() -> Self {
        Self::shipped("inertia_wheel")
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
        Ok(UnderPlant {
            plant: Box::new(plant),
        })
    }
    /// The name used in files: `file` (a plant file; [`Self::title`] is
    /// its own name).
    pub fn name(&self) -> &'static str {
        "file"
    }
    /// The name used on the command line and in the explorer: the file's.
    pub fn title(&self) -> String {
        self.plant.name().to_owned()
    }
    pub fn plant(&self) -> &dyn MechanicalSystem {
        self.plant.as_ref()
    }
    /// The plant file.
    pub fn file_plant(&self) -> &FilePlant {
        &self.plant
    }
    /// `G` as a 2-vector (`m = 1`).
    pub fn g(&self) -> Vector2<f64> {
        let g = self.plant.input_matrix();
        Vector2::new(g[(0, 0)], g[(1, 0)])
    }
    /// The plant's LQR at `x* = 0` with the check's weights `Q = I`,
    /// `R = 1` (docs/METHOD.md §11): the baseline of a plant file without a
    /// known solution, shown beside an analytic one, and the loop the
    /// learned `M_d`'s start linearises to.
    pub fn lqr(&self) -> Result<crate::lqr::Lqr, crate::lqr::LqrError> {
        let (q_weight, r_weight) = crate::lqr::default_weights(4, 1);
        crate::lqr::Lqr::design(self.plant(), &[0.0, 0.0], q_weight, r_weight)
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
        self.plant.parameters().to_vec()
    }
    /// Sets a physical parameter by its file name; false if unknown or if
    /// the file refuses the value.
    pub fn set_param(&mut self, name: &str, value: f64) -> bool {
        match self.plant.with_parameter(name, value) {
            Ok(changed) => {
                *self.plant = changed;
                true
            }
            Err(_) => false,
        }
    }
    /// Sets the natural damping `D` (2 × 2); the file refuses one that is
    /// not symmetric positive semidefinite.
    pub fn set_damping(&mut self, damping: DMatrix<f64>) -> Result<(), SystemError> {
        *self.plant = self
            .plant
            .with_damping(&damping)
            .map_err(|e| SystemError::File(e.to_string()))?;
        Ok(())
    }
    /// `D` 2×2 symmetric PSD (the file was validated when it was read: its
    /// parameters may be of any sign).
    pub fn validate(&self) -> Result<(), SystemError> {
        validate_damping(self.plant().damping(), 2)
    }
}

/// An underactuated LQR's closed loop `A − BK` (4 × 4).
pub fn lqr_closed_loop(lqr: &crate::lqr::Lqr) -> nalgebra::Matrix4<f64> {
    nalgebra::Matrix4::from_iterator(lqr.closed_loop().iter().copied())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The JSON shape of the enum it was (`{"name": "file", "plant": …}`),
    /// which the engine's messages and shared state carry, reads back to
    /// the same plant; another name is refused.
    #[test]
    fn an_underactuated_plant_is_written_as_a_named_plant_file() {
        let mut wheel = UnderPlant::inertia_wheel();
        assert!(wheel.set_param("m3", 7.5));
        let json = serde_json::to_value(&wheel).expect("writes");
        assert_eq!(json["name"], "file");
        assert_eq!(json["plant"]["name"], "Inertia-wheel pendulum");
        let back: UnderPlant = serde_json::from_value(json.clone()).expect("reads");
        assert_eq!(back, wheel);
        assert_eq!(back.params(), wheel.params());
        let mut other = json;
        other["name"] = "inertia_wheel".into();
        assert!(serde_json::from_value::<UnderPlant>(other).is_err());
    }
}
