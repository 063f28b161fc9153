//! The paper's fully actuated models in the weights file (SPEC §8): the
//! system with its parameters and damping, the design, the `h_a` and
//! `r_a` networks as plain layers on unscaled `x`, the training record.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::design::{Design, Domain, ResidualPoints};
use crate::family::Family;
use crate::model::{TrainedModel, TrainingRecord};
use crate::nn::networks::{Networks, R2_EPSILON};
use crate::plant::{PaperPlant, System};
use crate::plant_file::PlantFile;
use crate::train::loss::LossTerms;
use crate::weights::common::{
    check_network, family_of, file_plant_of, invalid, matrix_from_rows, param, read_header,
    rows_from_matrix, FileNetwork, FileTraining, WeightsError, FORMAT, VERSION,
};

#[derive(Serialize, Deserialize)]
struct FileSystem {
    name: String,
    params: Map<String, Value>,
    damping: Vec<Vec<f64>>,
    /// `G = I` (fully actuated), written for other tools; checked on
    /// reading (files before it existed have none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    input_matrix: Option<Vec<Vec<f64>>>,
    /// A plant file's description (`name` = `file`): its formulas and
    /// parameters, all a reader needs to evaluate the plant.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    plant: Option<PlantFile>,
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
struct WeightsFile {
    format: String,
    version: u64,
    system: FileSystem,
    design: FileDesign,
    h_a: FileNetwork,
    r_a: FileNetwork,
    training: FileTraining<LossTerms>,
}

/// Writes a model as a `neural-ida-pbc` v1 JSON document.
pub fn to_json(model: &TrainedModel) -> String {
    let (theta_h, theta_r) = model.nets.split(&model.theta);
    let params: Map<String, Value> = model
        .system
        .params()
        .into_iter()
        .map(|(k, v)| (k, Value::from(v)))
        .collect();
    let design = &model.design;
    let file = WeightsFile {
        format: FORMAT.into(),
        version: VERSION,
        system: FileSystem {
            name: model.system.name().into(),
            params,
            damping: rows_from_matrix(model.system.damping()),
            input_matrix: Some(rows_from_matrix(&DMatrix::identity(
                model.dof(),
                model.dof(),
            ))),
            // A paper plant is named; any other file carries its formulas.
            plant: (model.system.paper_plant().is_none())
                .then(|| model.system.file_plant().file().clone()),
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
        h_a: FileNetwork::of(&model.nets.h_a, theta_h, None),
        r_a: FileNetwork::of(&model.nets.r2, theta_r, Some(R2_EPSILON)),
        training: FileTraining {
            seed: model.record.seed,
            steps: model
                .record
                .adam_steps
                .saturating_add(model.record.gauss_newton_iterations)
                .saturating_add(model.record.lbfgs_iterations),
            adam_steps: model.record.adam_steps,
            gauss_newton_iterations: model.record.gauss_newton_iterations,
            lbfgs_iterations: model.record.lbfgs_iterations,
            loss: model.record.loss,
            robust: model.record.robust,
        },
    };
    // Serialising plain data to a String cannot fail; fall back to an
    // empty object rather than panic should serde_json ever change.
    serde_json::to_string_pretty(&file).unwrap_or_else(|_| "{}".into())
}

/// Reads a fully actuated model's `neural-ida-pbc` v1 document; every
/// problem is named, nothing panics.
pub fn from_json(text: &str) -> Result<TrainedModel, WeightsError> {
    let (value, name) = read_header(text)?;
    if family_of(&value, &name) == Some(Family::Underactuated) {
        return Err(WeightsError::OtherFamily(
            name,
            "an underactuated",
            "fully actuated",
        ));
    }
    from_value(value)
}

/// The plant of a `file` system: its description, with `params` (when
/// given) in force.
fn file_system(system: &FileSystem) -> Result<System, WeightsError> {
    let plant = file_plant_of(system.plant.as_ref(), &system.params)?;
    System::from_file(plant).map_err(|e| invalid("system.plant", e.to_string()))
}

/// One of the paper's plants by its name, with the file's parameters (each
/// of the shipped file's, positive and finite).
fn paper_system(name: &str, params: &Map<String, Value>) -> Result<System, WeightsError> {
    let paper =
        PaperPlant::of_name(name).ok_or_else(|| WeightsError::UnknownSystem(name.into()))?;
    let shipped = System::paper(paper);
    let values = shipped
        .params()
        .into_iter()
        .map(|(parameter, _)| Ok((parameter.clone(), param(params, &parameter)?)))
        .collect::<Result<Vec<_>, WeightsError>>()?;
    let damping = shipped.damping().clone();
    shipped
        .with_values(&values, damping)
        .map_err(|e| invalid("system.params", e.to_string()))
}

/// [`from_json`] of a document whose header has been read.
pub(crate) fn from_value(value: Value) -> Result<TrainedModel, WeightsError> {
    let file: WeightsFile =
        serde_json::from_value(value).map_err(|e| invalid("document", e.to_string()))?;
    file.training.check_counts()?;

    let damping_rows = &file.system.damping;
    let mut system = match file.system.name.as_str() {
        "file" => file_system(&file.system)?,
        name => paper_system(name, &file.system.params)?,
    };
    let n = system.dof();
    system
        .set_damping(matrix_from_rows("system.damping", damping_rows, n)?)
        .map_err(|e| invalid("system.damping", e.to_string()))?;
    if let Some(rows) = &file.system.input_matrix {
        if matrix_from_rows("system.input_matrix", rows, n)? != DMatrix::identity(n, n) {
            return Err(WeightsError::Inconsistent(
                "system.input_matrix of a fully actuated plant must be the identity".into(),
            ));
        }
    }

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
            gauss_newton_iterations: file.training.gauss_newton_iterations,
            lbfgs_iterations: file.training.lbfgs_iterations,
            loss: file.training.loss,
            robust: file.training.robust,
        },
    })
}
