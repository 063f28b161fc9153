//! What every family's weights file shares: the header (`format`,
//! `version`), the errors, the networks as plain layers with their sizes,
//! the matrices as rows, the training record's counts, and the checks that
//! refuse a damaged file before anything is built from it.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use thiserror::Error;

use crate::family::Family;
use crate::limits;
use crate::nn::kernel::{Layer, Mlp};

pub const FORMAT: &str = "neural-ida-pbc";
pub const VERSION: u64 = 1;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum WeightsError {
    #[error("not valid JSON: {0}")]
    Json(String),
    #[error("not a neural-ida-pbc weights file: {0}")]
    Foreign(String),
    #[error("unsupported neural-ida-pbc version {0} (this tool reads version 1)")]
    Version(String),
    #[error(
        "unknown system '{0}' (expected 'pendulum', 'double_pendulum', 'file' (a plant file), 'inertia_wheel' or 'ball_beam')"
    )]
    UnknownSystem(String),
    #[error("'{0}' is a {1} model, not a {2} one")]
    OtherFamily(String, &'static str, &'static str),
    #[error("invalid field {field}: {message}")]
    Invalid { field: String, message: String },
    #[error("inconsistent file: {0}")]
    Inconsistent(String),
}

pub(crate) fn invalid(field: &str, message: impl Into<String>) -> WeightsError {
    WeightsError::Invalid {
        field: field.to_string(),
        message: message.into(),
    }
}

/// The family of a document by its `system.name`, if that names a plant;
/// a plant file (`file`) by its networks (an underactuated model has `v_d`).
pub(crate) fn family_of(document: &Value, name: &str) -> Option<Family> {
    match name {
        "pendulum" | "double_pendulum" => Some(Family::FullyActuated),
        "file" if document.get("v_d").is_some() => Some(Family::Underactuated),
        "file" => Some(Family::FullyActuated),
        "inertia_wheel" | "ball_beam" => Some(Family::Underactuated),
        _ => None,
    }
}

/// The document as JSON, its header checked; and its `system.name`.
pub(crate) fn read_header(text: &str) -> Result<(Value, String), WeightsError> {
    let value: Value = serde_json::from_str(text).map_err(|e| WeightsError::Json(e.to_string()))?;
    let object = value
        .as_object()
        .ok_or_else(|| WeightsError::Foreign("the document is not a JSON object".into()))?;
    match object.get("format").and_then(Value::as_str) {
        Some(FORMAT) => {}
        Some(other) => return Err(WeightsError::Foreign(format!("format is '{other}'"))),
        None => return Err(WeightsError::Foreign("it has no \"format\" field".into())),
    }
    match object.get("version") {
        Some(v) if v.as_u64() == Some(VERSION) => {}
        Some(v) => return Err(WeightsError::Version(v.to_string())),
        None => return Err(WeightsError::Version("(missing)".into())),
    }
    let name = object
        .get("system")
        .and_then(|system| system.get("name"))
        .and_then(Value::as_str)
        .ok_or_else(|| invalid("system.name", "missing, or not a string"))?
        .to_string();
    Ok((value, name))
}

/// A network as plain layers on unscaled inputs.
#[derive(Serialize, Deserialize)]
pub(crate) struct FileNetwork {
    pub(crate) activation: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) epsilon: Option<f64>,
    /// `[inputs, hidden…, outputs]` (files before it existed have none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) sizes: Option<Vec<usize>>,
    pub(crate) layers: Vec<Layer>,
}

impl FileNetwork {
    /// `mlp` with its parameters, the scaling folded in.
    pub(crate) fn of(mlp: &Mlp, params: &[f64], epsilon: Option<f64>) -> Self {
        Self {
            activation: "tanh".into(),
            epsilon,
            sizes: Some(mlp.sizes.clone()),
            layers: mlp.folded_layers(params),
        }
    }
}

/// How a model was trained, in every family's file: the seed, the steps,
/// a count per optimiser under its own name, and the loss per term.
#[derive(Serialize, Deserialize)]
pub(crate) struct FileTraining<L> {
    pub(crate) seed: u64,
    /// Adam steps + Gauss–Newton iterations + L-BFGS iterations.
    pub(crate) steps: u64,
    #[serde(default)]
    pub(crate) adam_steps: u64,
    /// Absent in files written before it existed (a Gauss–Newton run of
    /// the paper's plants then counted its iterations as L-BFGS ones).
    #[serde(default)]
    pub(crate) gauss_newton_iterations: u64,
    #[serde(default)]
    pub(crate) lbfgs_iterations: u64,
    pub(crate) loss: L,
    /// Robust training's settings (absent: the nominal plant alone; the
    /// underactuated family has none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) robust: Option<crate::train::config::RobustTraining>,
}

impl<L> FileTraining<L> {
    /// Each count within [`limits::MAX_STEP_COUNT`], and `steps` their sum
    /// (checked arithmetic).
    pub(crate) fn check_counts(&self) -> Result<(), WeightsError> {
        for (name, value) in [
            ("training.steps", self.steps),
            ("training.adam_steps", self.adam_steps),
            (
                "training.gauss_newton_iterations",
                self.gauss_newton_iterations,
            ),
            ("training.lbfgs_iterations", self.lbfgs_iterations),
        ] {
            limits::check_step_count(name, value).map_err(|e| invalid(name, e.to_string()))?;
        }
        let sum = self
            .adam_steps
            .checked_add(self.gauss_newton_iterations)
            .and_then(|s| s.checked_add(self.lbfgs_iterations));
        match sum {
            Some(sum) if sum == self.steps => Ok(()),
            Some(sum) => Err(WeightsError::Inconsistent(format!(
                "training.steps = {} but adam_steps + gauss_newton_iterations + lbfgs_iterations = {sum}",
                self.steps
            ))),
            None => Err(invalid(
                "training.lbfgs_iterations",
                "adam_steps + gauss_newton_iterations + lbfgs_iterations overflows",
            )),
        }
    }
}

pub(crate) fn rows_from_matrix(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

pub(crate) fn matrix_from_rows(
    field: &str,
    rows: &[Vec<f64>],
    n: usize,
) -> Result<DMatrix<f64>, WeightsError> {
    if rows.len() != n || rows.iter().any(|r| r.len() != n) {
        return Err(invalid(field, format!("must be a {n}×{n} matrix")));
    }
    Ok(DMatrix::from_fn(n, n, |i, j| rows[i][j]))
}

/// A `file` system's plant: its embedded description, with `params`
/// (when given) in force.
pub(crate) fn file_plant_of(
    description: Option<&crate::plant_file::PlantFile>,
    params: &Map<String, Value>,
) -> Result<crate::plant_file::FilePlant, WeightsError> {
    let description = description
        .cloned()
        .ok_or_else(|| invalid("system.plant", "a file system must carry its plant"))?;
    let plant = crate::plant_file::FilePlant::new(description)
        .map_err(|e| invalid("system.plant", e.to_string()))?;
    let values = params
        .iter()
        .map(|(name, value)| {
            let value = value
                .as_f64()
                .ok_or_else(|| invalid(&format!("system.params.{name}"), "must be a number"))?;
            Ok((name.clone(), value))
        })
        .collect::<Result<Vec<_>, WeightsError>>()?;
    plant
        .with_parameters(&values)
        .map_err(|e| invalid("system.params", e.to_string()))
}

pub(crate) fn param(params: &Map<String, Value>, name: &str) -> Result<f64, WeightsError> {
    let field = format!("system.params.{name}");
    let value = params
        .get(name)
        .ok_or_else(|| invalid(&field, "missing"))?
        .as_f64()
        .ok_or_else(|| invalid(&field, "not a number"))?;
    if !value.is_finite() || value <= 0.0 {
        return Err(invalid(&field, "must be a positive finite number"));
    }
    Ok(value)
}

/// The network a file holds, checked: tanh, within the limits, at least
/// one hidden layer, `inputs` and `outputs` wide, and its `sizes` (if
/// written) those of its layers.
pub(crate) fn check_network(
    field: &str,
    net: &FileNetwork,
    inputs: usize,
    outputs: usize,
) -> Result<(Mlp, Vec<f64>), WeightsError> {
    if net.activation != "tanh" {
        return Err(invalid(
            &format!("{field}.activation"),
            format!("'{}' is not supported (only 'tanh')", net.activation),
        ));
    }
    check_layer_sizes(field, &net.layers)?;
    let (mlp, params) = Mlp::from_layers(&net.layers)
        .map_err(|e| invalid(&format!("{field}.layers"), e.to_string()))?;
    if mlp.layer_count() < 2 {
        return Err(invalid(
            &format!("{field}.layers"),
            "needs at least one hidden layer",
        ));
    }
    if mlp.input_dim() != inputs {
        return Err(WeightsError::Inconsistent(format!(
            "{field} takes {} inputs but the system's state has {inputs}",
            mlp.input_dim()
        )));
    }
    if mlp.output_dim() != outputs {
        return Err(WeightsError::Inconsistent(format!(
            "{field} has {} outputs, expected {outputs}",
            mlp.output_dim()
        )));
    }
    if let Some(sizes) = net.sizes.as_ref().filter(|s| **s != mlp.sizes) {
        return Err(WeightsError::Inconsistent(format!(
            "{field}.sizes is {sizes:?} but its layers are {:?}",
            mlp.sizes
        )));
    }
    Ok((mlp, params))
}

/// Refuses a network deeper or wider than [`limits`] allows before any
/// matrix is built from it.
fn check_layer_sizes(field: &str, layers: &[Layer]) -> Result<(), WeightsError> {
    let layers_field = format!("{field}.layers");
    if layers.len() > limits::MAX_HIDDEN_DEPTH + 1 {
        return Err(invalid(
            &layers_field,
            format!(
                "{} layers ({} hidden) is above the limit of {} hidden layers",
                layers.len(),
                layers.len() - 1,
                limits::MAX_HIDDEN_DEPTH
            ),
        ));
    }
    for (i, layer) in layers.iter().enumerate() {
        let widths = std::iter::once(layer.weight.len())
            .chain(layer.weight.iter().map(Vec::len))
            .chain(std::iter::once(layer.bias.len()))
            .filter(|&w| w > 0);
        limits::check_widths(&format!("{layers_field}[{i}]"), widths)
            .map_err(|e| invalid(&format!("{layers_field}[{i}]"), e.to_string()))?;
    }
    Ok(())
}
