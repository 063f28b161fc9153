//! Underactuated models in the `neural-ida-pbc` v1 weights file (SPEC §8
//! extended): the same header, a `system` with the plant's `params`,
//! `damping` and `input_matrix`, an underactuated `design`, the `v_d`
//! network and, when `M_d` is learned, the `shape` network (outputs
//! `L11, L21, L22, j1, j2`, `M_d = L Lᵀ + εI` with `epsilon` given), all as
//! plain layers on unscaled `q`. Files of the paper's plants read as before.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::under::design::{UnderDesign, M_D_EPSILON};
use crate::under::model::{UnderModel, UnderNetworks, UnderRecord, SHAPE_OUTPUTS};
use crate::under::plant::{BallBeam, InertiaWheel, UnderPlant};
use crate::weights::{
    check_network, invalid, matrix_from_rows, param, rows_from_matrix, FileNetwork, WeightsError,
    FORMAT, VERSION,
};

/// Whether a file's system name is one of the underactuated plants.
pub fn is_underactuated_name(name: &str) -> bool {
    matches!(name, "inertia_wheel" | "ball_beam")
}

#[derive(Serialize, Deserialize)]
struct FileSystem {
    name: String,
    params: Map<String, Value>,
    damping: Vec<Vec<f64>>,
    /// `G` (2 × 1), written for other tools; checked on reading.
    input_matrix: Vec<Vec<f64>>,
}

#[derive(Serialize, Deserialize)]
struct FileTraining {
    seed: u64,
    iterations: u64,
    /// The final loss (`null` when it was not finite).
    loss: Option<f64>,
}

#[derive(Serialize, Deserialize)]
struct UnderFile {
    format: String,
    version: u64,
    system: FileSystem,
    design: UnderDesign,
    v_d: FileNetwork,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    shape: Option<FileNetwork>,
    training: FileTraining,
}

fn network(mlp: &crate::nn::kernel::Mlp, params: &[f64], epsilon: Option<f64>) -> FileNetwork {
    FileNetwork {
        activation: "tanh".into(),
        epsilon,
        layers: mlp.folded_layers(params),
    }
}

/// Writes an underactuated model as a `neural-ida-pbc` v1 document.
pub fn to_json(model: &UnderModel) -> String {
    let (theta_v, theta_s) = model.nets.split(&model.theta);
    let params: Map<String, Value> = model
        .plant
        .params()
        .into_iter()
        .map(|(k, v)| (k.to_string(), Value::from(v)))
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
        },
        design: model.design.clone(),
        v_d: network(&model.nets.v_d, theta_v, None),
        shape: model
            .nets
            .shape
            .as_ref()
            .map(|shape| network(shape, theta_s, Some(M_D_EPSILON))),
        training: FileTraining {
            seed: model.record.seed,
            iterations: model.record.iterations,
            loss: model.record.loss.is_finite().then_some(model.record.loss),
        },
    };
    // Serialising plain data cannot fail; a non-finite loss is written as null.
    serde_json::to_string_pretty(&file).unwrap_or_default()
}

/// Reads an underactuated `neural-ida-pbc` v1 document; every problem is
/// named, nothing panics.
pub fn from_json(text: &str) -> Result<UnderModel, WeightsError> {
    let value: Value = serde_json::from_str(text).map_err(|e| WeightsError::Json(e.to_string()))?;
    match value.get("format").and_then(Value::as_str) {
        Some(FORMAT) => {}
        Some(other) => return Err(WeightsError::Foreign(format!("format is '{other}'"))),
        None => return Err(WeightsError::Foreign("it has no \"format\" field".into())),
    }
    if value.get("version").and_then(Value::as_u64) != Some(VERSION) {
        let v = value
            .get("version")
            .map_or("(missing)".into(), Value::to_string);
        return Err(WeightsError::Version(v));
    }
    let file: UnderFile =
        serde_json::from_value(value).map_err(|e| invalid("document", e.to_string()))?;
    let p = &file.system.params;
    let mut plant = match file.system.name.as_str() {
        "inertia_wheel" => UnderPlant::InertiaWheel(InertiaWheel {
            i1: param(p, "i1")?,
            i2: param(p, "i2")?,
            m3: param(p, "m3")?,
            damping: DMatrix::zeros(2, 2),
        }),
        "ball_beam" => UnderPlant::BallBeam(BallBeam {
            l: param(p, "l")?,
            g: param(p, "g")?,
            damping: DMatrix::zeros(2, 2),
        }),
        other => return Err(WeightsError::UnknownSystem(other.into())),
    };
    *plant.damping_mut() = matrix_from_rows("system.damping", &file.system.damping, 2)?;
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
    file.design
        .validate(&plant)
        .map_err(|e| WeightsError::Inconsistent(format!("design: {e}")))?;
    let (v_d, mut theta) = check_network("v_d", &file.v_d, 2, 1)?;
    let shape = match (&file.shape, file.design.learns_inertia()) {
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
        design: file.design,
        nets: UnderNetworks { v_d, shape },
        theta,
        record: UnderRecord {
            seed: file.training.seed,
            iterations: file.training.iterations,
            loss: file.training.loss.unwrap_or(f64::NAN),
        },
    })
}
