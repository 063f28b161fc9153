//! Underactuated models in the `neural-ida-pbc` v1 weights file (SPEC §8
//! extended): the same header, a `system` with the plant's `params`,
//! `damping` and `input_matrix`, an underactuated `design` with its `q*`,
//! the `v_d` network and, when `M_d` is learned, the `shape` network
//! (outputs `L11, L21, L22, j1, j2`, `M_d = L Lᵀ + εI` with `epsilon`
//! given), all as plain layers on unscaled `q`, and the training record
//! every family writes.

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::family::Family;
use crate::plant_file::PlantFile;
use crate::under::design::{UnderDesign, M_D_EPSILON};
use crate::under::model::{UnderModel, UnderNetworks, UnderRecord, UnderTerms, SHAPE_OUTPUTS};
use crate::under::plant::UnderPlant;
use crate::weights::common::{
    check_network, family_of, file_plant_of, invalid, matrix_from_rows, param, read_header,
    rows_from_matrix, FileNetwork, FileTraining, WeightsError, FORMAT, VERSION,
};

#[derive(Serialize, Deserialize)]
struct FileSystem {
    name: String,
    params: Map<String, Value>,
    damping: Vec<Vec<f64>>,
    /// `G` (2 × 1), written for other tools; checked on reading.
    input_matrix: Vec<Vec<f64>>,
    /// A plant file's description (`name` = `file`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    plant: Option<PlantFile>,
}

/// The loss terms as written: `null` where a term was not finite.
#[derive(Serialize, Deserialize)]
struct FileTerms {
    potential: Option<f64>,
    kinetic: Option<f64>,
    eq: Option<f64>,
    lyap: Option<f64>,
    scale: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    linear: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    floor: Option<f64>,
    total: Option<f64>,
}

impl FileTerms {
    fn of(terms: &UnderTerms) -> Self {
        let finite = |v: f64| v.is_finite().then_some(v);
        Self {
            potential: finite(terms.potential),
            kinetic: finite(terms.kinetic),
            eq: finite(terms.eq),
            lyap: finite(terms.lyap),
            scale: finite(terms.scale),
            linear: (terms.linear != 0.0)
                .then_some(terms.linear)
                .filter(|v| v.is_finite()),
            floor: (terms.floor != 0.0)
                .then_some(terms.floor)
                .filter(|v| v.is_finite()),
            total: finite(terms.total),
        }
    }

    fn terms(&self) -> UnderTerms {
        let value = |v: Option<f64>| v.unwrap_or(f64::NAN);
        UnderTerms {
            potential: value(self.potential),
            kinetic: value(self.kinetic),
            eq: value(self.eq),
            lyap: value(self.lyap),
            scale: value(self.scale),
            linear: self.linear.unwrap_or(0.0),
            floor: self.floor.unwrap_or(0.0),
            total: value(self.total),
        }
    }
}

/// The design as written: the design and its `q*` (always the origin for
/// these plants; files before it existed have none).
#[derive(Serialize, Deserialize)]
struct FileDesign {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    q_star: Option<Vec<f64>>,
    #[serde(flatten)]
    design: UnderDesign,
}

#[derive(Serialize, Deserialize)]
struct UnderFile {
    format: String,
    version: u64,
    system: FileSystem,
    design: FileDesign,
    v_d: FileNetwork,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    shape: Option<FileNetwork>,
    training: FileTraining<FileTerms>,
}

/// Writes an underactuated model as a `neural-ida-pbc` v1 document.
pub fn to_json(model: &UnderModel) -> String {
    let (theta_v, theta_s) = model.nets.split(&model.theta);
    let params: Map<String, Value> = model
        .plant
        .params()
        .into_iter()
        .map(|(k, v)| (k, Value::from(v)))
        .collect();
    let g = model.plant.g();
    let file = UnderFile {
        format: FORMAT.into(),
        version: VERSION,
        system: FileSystem {
            name: model.plant.name().into(),
            params,
            damping: rows_from_matrix(model.plant.plant().damping()),
            input_matrix: vec![vec![g[0]], vec![g[1]]],
            plant: Some(model.plant.file_plant().file().clone()),
        },
        design: FileDesign {
            q_star: Some(model.design.q_star().to_vec()),
            design: model.design.clone(),
        },
        v_d: FileNetwork::of(&model.nets.v_d, theta_v, None),
        shape: model
            .nets
            .shape
            .as_ref()
            .map(|shape| FileNetwork::of(shape, theta_s, Some(M_D_EPSILON))),
        training: FileTraining {
            seed: model.record.seed,
            steps: model.record.gauss_newton_iterations,
            adam_steps: 0,
            gauss_newton_iterations: model.record.gauss_newton_iterations,
            lbfgs_iterations: 0,
            loss: FileTerms::of(&model.record.loss),
            robust: None,
        },
    };
    // Serialising plain data cannot fail; a non-finite loss is written as null.
    serde_json::to_string_pretty(&file).unwrap_or_default()
}

/// Reads an underactuated `neural-ida-pbc` v1 document; every problem is
/// named, nothing panics.
pub fn from_json(text: &str) -> Result<UnderModel, WeightsError> {
    let (value, name) = read_header(text)?;
    if family_of(&value, &name) == Some(Family::FullyActuated) {
        return Err(WeightsError::OtherFamily(
            name,
            "a fully actuated",
            "underactuated",
        ));
    }
    from_value(value)
}

/// A training record as files before the common record wrote it:
/// `iterations` and the total `loss` alone.
fn upgrade_old_training(value: &mut Value) {
    let Some(training) = value.get_mut("training").and_then(Value::as_object_mut) else {
        return;
    };
    if training.contains_key("steps") {
        return;
    }
    let iterations = training.remove("iterations").unwrap_or(Value::from(0));
    let total = training.remove("loss").unwrap_or(Value::Null);
    training.insert("steps".into(), iterations.clone());
    training.insert("gauss_newton_iterations".into(), iterations);
    training.insert("loss".into(), serde_json::json!({ "total": total }));
}

/// The ball and beam of a file written when it was hand-written (`name` =
/// `ball_beam`, parameters `l`, `g`, the known solution's `k_p` as the
/// design's baseline gain): its shipped file with those numbers.
fn ball_beam_before_its_file(
    params: &Map<String, Value>,
    k_p: f64,
) -> Result<UnderPlant, WeightsError> {
    let mut plant = UnderPlant::ball_beam();
    for (name, value) in [
        ("l", param(params, "l")?),
        ("g", param(params, "g")?),
        ("kp", k_p),
    ] {
        if !plant.set_param(name, value) {
            return Err(invalid(
                &format!("system.params.{name}"),
                format!("{value} is refused by the ball and beam's file"),
            ));
        }
    }
    Ok(plant)
}

/// The inertia-wheel pendulum of a file written when it was hand-written
/// (`name` = `inertia_wheel`, parameters `i1`, `i2`, `m3`): its shipped
/// file with those numbers.
fn wheel_before_its_file(params: &Map<String, Value>) -> Result<UnderPlant, WeightsError> {
    let mut plant = UnderPlant::inertia_wheel();
    for name in ["i1", "i2", "m3"] {
        let value = param(params, name)?;
        if !plant.set_param(name, value) {
            return Err(invalid(
                &format!("system.params.{name}"),
                format!("{value} is refused by the inertia-wheel pendulum's file"),
            ));
        }
    }
    Ok(plant)
}

/// [`from_json`] of a document whose header has been read.
pub(crate) fn from_value(mut value: Value) -> Result<UnderModel, WeightsError> {
    upgrade_old_training(&mut value);
    let file: UnderFile =
        serde_json::from_value(value).map_err(|e| invalid("document", e.to_string()))?;
    file.training.check_counts()?;
    if file.training.adam_steps != 0 || file.training.lbfgs_iterations != 0 {
        return Err(WeightsError::Inconsistent(
            "an underactuated model is trained by Gauss–Newton alone".into(),
        ));
    }
    let p = &file.system.params;
    let mut plant = match file.system.name.as_str() {
        "inertia_wheel" => wheel_before_its_file(p)?,
        "ball_beam" => ball_beam_before_its_file(p, file.design.design.baseline_gain)?,
        "file" => UnderPlant::from_file(file_plant_of(file.system.plant.as_ref(), p)?)
            .map_err(|e| invalid("system.plant", e.to_string()))?,
        other => return Err(WeightsError::UnknownSystem(other.into())),
    };
    let damping = matrix_from_rows("system.damping", &file.system.damping, 2)?;
    // A plant file keeps its own formulas unless the file's D differs.
    if *plant.plant().damping() != damping {
        plant
            .set_damping(damping)
            .map_err(|e| invalid("system.damping", e.to_string()))?;
    }
    let g = plant.g();
    let written = &file.system.input_matrix;
    if written.len() != 2 || written.iter().any(|r| r.len() != 1) {
        return Err(invalid("system.input_matrix", "must be a 2×1 matrix"));
    }
    if (written[0][0] - g[0]).abs() > 1e-12 || (written[1][0] - g[1]).abs() > 1e-12 {
        return Err(WeightsError::Inconsistent(format!(
            "system.input_matrix is not the {}'s G = ({}, {})ᵀ",
            plant.title(),
            g[0],
            g[1]
        )));
    }
    let design = file.design.design;
    if let Some(q_star) = &file.design.q_star {
        if q_star.as_slice() != design.q_star() {
            return Err(invalid(
                "design.q_star",
                format!("must be {:?} for this plant", design.q_star()),
            ));
        }
    }
    design
        .validate(&plant)
        .map_err(|e| WeightsError::Inconsistent(format!("design: {e}")))?;
    let (v_d, mut theta) = check_network("v_d", &file.v_d, 2, 1)?;
    let shape = match (&file.shape, design.learns_inertia()) {
        (Some(net), true) => {
            if net.epsilon.unwrap_or(M_D_EPSILON) != M_D_EPSILON {
                return Err(invalid(
                    "shape.epsilon",
                    format!("only {M_D_EPSILON} is supported"),
                ));
            }
            let (shape, theta_s) = check_network("shape", net, 2, SHAPE_OUTPUTS)?;
            theta.extend(theta_s);
            Some(shape)
        }
        (None, false) => None,
        (Some(_), false) => {
            return Err(WeightsError::Inconsistent(
                "a shape network but the design does not learn M_d".into(),
            ))
        }
        (None, true) => {
            return Err(WeightsError::Inconsistent(
                "the design learns M_d but the file has no shape network".into(),
            ))
        }
    };
    Ok(UnderModel {
        plant,
        design,
        nets: UnderNetworks { v_d, shape },
        theta,
        record: UnderRecord {
            seed: file.training.seed,
            gauss_newton_iterations: file.training.gauss_newton_iterations,
            loss: file.training.loss.terms(),
        },
    })
}
