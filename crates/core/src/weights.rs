//! The exported weights file, JSON format `neural-ida-pbc` version 1
//! (SPEC §8): plain weights on unscaled `x`, so any other tool can rebuild
//! `H_d` and `u(x)` from the file alone. Import checks everything and names
//! what is wrong; it never panics.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use thiserror::Error;

use crate::design::{Design, Domain, ResidualPoints};
use crate::limits;
use crate::model::{TrainedModel, TrainingRecord};
use crate::nn::kernel::{Layer, Mlp};
use crate::nn::networks::{Networks, R2_EPSILON};
use crate::plant::{DoublePendulum, Pendulum, System};
use crate::train::loss::LossTerms;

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
        "unknown system '{0}' (expected 'pendulum', 'double_pendulum', 'inertia_wheel' or 'ball_beam')"
    )]
    UnknownSystem(String),
    #[error("'{0}' is an underactuated model: open it where underactuated models are read (nidapbc check reads both)")]
    Underactuated(String),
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

#[derive(Serialize, Deserialize)]
struct FileSystem {
    name: String,
    params: Map<String, Value>,
    damping: Vec<Vec<f64>>,
}

#[derive(Serialize, Deserialize)]
struct FileDomain {
    q_min: Vec<f64>,
    q_max: Vec<f64>,
    p_min: Vec<f64>,
    p_max: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
struct FileResidualPoints {
    comp: ResidualPoints,
    lyap: ResidualPoints,
}

#[derive(Serialize, Deserialize)]
struct FileDesign {
    q_star: Vec<f64>,
    j1: Vec<Vec<f64>>,
    j2: Vec<Vec<f64>>,
    c: f64,
    lambda: f64,
    g_d: Vec<Vec<f64>>,
    k_v: Vec<Vec<f64>>,
    domain: FileDomain,
    /// Extra field: where `f_comp` and `f_lyap` were evaluated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    residual_points: Option<FileResidualPoints>,
    /// Extra field: `c_cl` of the closed-loop rate residual, s⁻¹ (absent
    /// when it was off).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    rate: Option<f64>,
}

#[derive(Serialize, Deserialize)]
pub(crate) struct FileNetwork {
    pub(crate) activation: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) epsilon: Option<f64>,
    pub(crate) layers: Vec<Layer>,
}

#[derive(Serialize, Deserialize)]
struct FileTraining {
    seed: u64,
    steps: u64,
    adam_steps: u64,
    lbfgs_iterations: u64,
    loss: LossTerms,
}

#[derive(Serialize, Deserialize)]
struct WeightsFile {
    format: String,
    version: u64,
    system: FileSystem,
    design: FileDesign,
    h_a: FileNetwork,
    r_a: FileNetwork,
    training: FileTraining,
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

/// Writes a model as a `neural-ida-pbc` v1 JSON document.
pub fn to_json(model: &TrainedModel) -> String {
    let (theta_h, theta_r) = model.nets.split(&model.theta);
    let params: Map<String, Value> = model
        .system
        .params()
        .into_iter()
        .map(|(k, v)| (k.to_string(), Value::from(v)))
        .collect();
    let design = &model.design;
    let file = WeightsFile {
        format: FORMAT.into(),
        version: VERSION,
        system: FileSystem {
            name: model.system.name().into(),
            params,
            damping: rows_from_matrix(model.system.damping()),
        },
        design: FileDesign {
            q_star: design.q_star.clone(),
            j1: rows_from_matrix(&design.j1),
            j2: rows_from_matrix(&design.j2),
            c: design.c,
            lambda: design.lambda,
            g_d: rows_from_matrix(&design.g_d),
            k_v: rows_from_matrix(&design.k_v),
            domain: FileDomain {
                q_min: design.domain.q_min.clone(),
                q_max: design.domain.q_max.clone(),
                p_min: design.domain.p_min.clone(),
                p_max: design.domain.p_max.clone(),
            },
            residual_points: Some(FileResidualPoints {
                comp: design.comp_points,
                lyap: design.lyap_points,
            }),
            rate: design.rate,
        },
        h_a: FileNetwork {
            activation: "tanh".into(),
            epsilon: None,
            layers: model.nets.h_a.folded_layers(theta_h),
        },
        r_a: FileNetwork {
            activation: "tanh".into(),
            epsilon: Some(R2_EPSILON),
            layers: model.nets.r2.folded_layers(theta_r),
        },
        training: FileTraining {
            seed: model.record.seed,
            steps: model
                .record
                .adam_steps
                .saturating_add(model.record.lbfgs_iterations),
            adam_steps: model.record.adam_steps,
            lbfgs_iterations: model.record.lbfgs_iterations,
            loss: model.record.loss,
        },
    };
    // Serialising plain data to a String cannot fail; fall back to an
    // empty object rather than panic should serde_json ever change.
    serde_json::to_string_pretty(&file).unwrap_or_else(|_| "{}".into())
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

/// The training record's counts: each within [`limits::MAX_STEP_COUNT`]
/// and `steps = adam_steps + lbfgs_iterations` (checked arithmetic).
fn check_training_counts(training: &FileTraining) -> Result<(), WeightsError> {
    for (name, value) in [
        ("training.steps", training.steps),
        ("training.adam_steps", training.adam_steps),
        ("training.lbfgs_iterations", training.lbfgs_iterations),
    ] {
        limits::check_step_count(name, value).map_err(|e| invalid(name, e.to_string()))?;
    }
    match training.adam_steps.checked_add(training.lbfgs_iterations) {
        Some(sum) if sum == training.steps => Ok(()),
        Some(sum) => Err(WeightsError::Inconsistent(format!(
            "training.steps = {} but adam_steps + lbfgs_iterations = {sum}",
            training.steps
        ))),
        None => Err(invalid(
            "training.lbfgs_iterations",
            "adam_steps + lbfgs_iterations overflows",
        )),
    }
}

/// Reads a `neural-ida-pbc` v1 document.
pub fn from_json(text: &str) -> Result<TrainedModel, WeightsError> {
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
        .and_then(Value::as_str);
    if let Some(name) = name.filter(|n| crate::under::file::is_underactuated_name(n)) {
        return Err(WeightsError::Underactuated(name.to_string()));
    }
    let file: WeightsFile =
        serde_json::from_value(value).map_err(|e| invalid("document", e.to_string()))?;
    check_training_counts(&file.training)?;

    let damping_rows = &file.system.damping;
    let mut system = match file.system.name.as_str() {
        "pendulum" => System::Pendulum(Pendulum {
            m: param(&file.system.params, "m")?,
            l: param(&file.system.params, "l")?,
            g: param(&file.system.params, "g")?,
            damping: DMatrix::zeros(1, 1),
        }),
        "double_pendulum" => System::DoublePendulum(DoublePendulum {
            m1: param(&file.system.params, "m1")?,
            m2: param(&file.system.params, "m2")?,
            l1: param(&file.system.params, "l1")?,
            l2: param(&file.system.params, "l2")?,
            g: param(&file.system.params, "g")?,
            damping: DMatrix::zeros(2, 2),
        }),
        other => return Err(WeightsError::UnknownSystem(other.into())),
    };
    let n = system.dof();
    *system.damping_mut() = matrix_from_rows("system.damping", damping_rows, n)?;

    let fd = &file.design;
    let defaults = Design::default_for(&system);
    let design = Design {
        q_star: fd.q_star.clone(),
        j1: matrix_from_rows("design.j1", &fd.j1, n)?,
        j2: matrix_from_rows("design.j2", &fd.j2, n)?,
        c: fd.c,
        lambda: fd.lambda,
        g_d: matrix_from_rows("design.g_d", &fd.g_d, n)?,
        k_v: matrix_from_rows("design.k_v", &fd.k_v, n)?,
        domain: Domain {
            q_min: fd.domain.q_min.clone(),
            q_max: fd.domain.q_max.clone(),
            p_min: fd.domain.p_min.clone(),
            p_max: fd.domain.p_max.clone(),
        },
        comp_points: fd
            .residual_points
            .as_ref()
            .map_or(defaults.comp_points, |r| r.comp),
        lyap_points: fd
            .residual_points
            .as_ref()
            .map_or(defaults.lyap_points, |r| r.lyap),
        rate: fd.rate,
    };
    design
        .validate(&system)
        .map_err(|e| WeightsError::Inconsistent(format!("design: {e}")))?;

    let (h_a, theta_h) = check_network("h_a", &file.h_a, 2 * n, 1)?;
    let (r2, theta_r) = check_network("r_a", &file.r_a, 2 * n, n * (n + 1) / 2)?;
    let epsilon = file.r_a.epsilon.unwrap_or(R2_EPSILON);
    if epsilon != R2_EPSILON {
        return Err(invalid(
            "r_a.epsilon",
            format!("{epsilon} is not supported (this tool uses {R2_EPSILON})"),
        ));
    }
    let mut theta = theta_h;
    theta.extend(theta_r);
    Ok(TrainedModel {
        system,
        design,
        nets: Networks { h_a, r2 },
        theta,
        record: TrainingRecord {
            seed: file.training.seed,
            adam_steps: file.training.adam_steps,
            lbfgs_iterations: file.training.lbfgs_iterations,
            loss: file.training.loss,
        },
    })
}

/// A weights file of either kind.
#[derive(Clone, Debug, PartialEq)]
pub enum AnyModel {
    /// The paper's fully actuated plants.
    Full(Box<TrainedModel>),
    /// An underactuated plant (SPEC §9).
    Under(Box<crate::under::model::UnderModel>),
}

/// Reads a `neural-ida-pbc` v1 document of either kind (the system's name
/// decides).
pub fn from_json_any(text: &str) -> Result<AnyModel, WeightsError> {
    match from_json(text) {
        Ok(model) => Ok(AnyModel::Full(Box::new(model))),
        Err(WeightsError::Underactuated(_)) => {
            crate::under::file::from_json(text).map(|m| AnyModel::Under(Box::new(m)))
        }
        Err(e) => Err(e),
    }
}
