//! The plant families and the one place the faces dispatch on them. A
//! family is a method: the paper's fully actuated Neural IDA-PBC (`H_a`,
//! `R_a` learned; [`crate::model`], [`crate::train`]) or the underactuated
//! one (`V_d`, and `M_d`, `J2` where learned; [`crate::under`]). Each
//! supplies a design, a model, a trainer, a solved check and a baseline;
//! everything above the mathematics (the analyses through
//! [`ClosedLoop`], the weights file, the engine, the CLI) works on
//! [`AnyModel`].

use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use crate::basin::{basin_map, BasinConfig, BasinMap};
use crate::check::full::{check, CheckConfig};
use crate::check::under::UnderCheckConfig;
use crate::check::AnyReport;
use crate::closed_loop::{ClosedLoop, Controller};
use crate::model::TrainedModel;
use crate::region::{region_estimate, RegionConfig, RegionReport};
use crate::robust::config::{RobustConfig, RobustError};
use crate::robust::monte_carlo::{Margin, RobustReport, Study};
use crate::robust::real_plant::NominalPlant;
use crate::sim::{BatchSimulation, SimConfig, Trajectory};
use crate::under::model::UnderModel;

/// Which method a plant is designed with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// Every coordinate actuated (`G = I`): the paper's method.
    FullyActuated,
    /// Fewer inputs than coordinates: the matching PDEs (SPEC §9).
    Underactuated,
}

impl Family {
    pub fn label(self) -> &'static str {
        match self {
            Family::FullyActuated => "fully actuated",
            Family::Underactuated => "underactuated",
        }
    }
}

/// A trained model of either family.
#[derive(Clone, Debug, PartialEq)]
pub enum AnyModel {
    /// The paper's fully actuated plants.
    Full(Box<TrainedModel>),
    /// An underactuated plant.
    Under(Box<UnderModel>),
}

/// `H_d`, `∇H_d` and `u` at one state (what `nidapbc eval` writes).
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    pub h_d: f64,
    pub h_d_grad: DVector<f64>,
    pub u: DVector<f64>,
}

impl AnyModel {
    pub fn family(&self) -> Family {
        match self {
            AnyModel::Full(_) => Family::FullyActuated,
            AnyModel::Under(_) => Family::Underactuated,
        }
    }

    /// The plant's name in words.
    pub fn title(&self) -> String {
        match self {
            AnyModel::Full(model) => match model.dof() {
                1 => "Simple pendulum".into(),
                _ => "Double pendulum".into(),
            },
            AnyModel::Under(model) => model.plant.title(),
        }
    }

    /// The state dimension `2n`.
    pub fn state_dim(&self) -> usize {
        match self {
            AnyModel::Full(model) => model.state_dim(),
            AnyModel::Under(model) => model.state_dim(),
        }
    }

    /// The number of inputs `m`.
    pub fn input_count(&self) -> usize {
        match self {
            AnyModel::Full(model) => model.plant().input_count(),
            AnyModel::Under(model) => model.plant().input_count(),
        }
    }

    pub fn x_star(&self) -> Vec<f64> {
        match self {
            AnyModel::Full(model) => model.x_star(),
            AnyModel::Under(model) => model.x_star(),
        }
    }

    /// The solved check's initial states.
    pub fn initial_states(&self) -> Vec<Vec<f64>> {
        match self {
            AnyModel::Full(model) => model.initial_states(),
            AnyModel::Under(model) => model.initial_states(),
        }
    }

    /// The solved check with the family's default settings.
    pub fn check(&self) -> AnyReport {
        match self {
            AnyModel::Full(model) => AnyReport::Full(Box::new(check(
                model,
                &CheckConfig::default_for(model.dof()),
            ))),
            AnyModel::Under(model) => AnyReport::Under(Box::new(crate::check::under::check(
                model,
                &UnderCheckConfig::default_for(&model.plant),
            ))),
        }
    }

    /// The check's closed-loop settings (step, horizon) for this model.
    pub fn check_sim(&self) -> SimConfig {
        match self {
            AnyModel::Full(model) => CheckConfig::default_for(model.dof()).sim,
            AnyModel::Under(model) => UnderCheckConfig::default_for(&model.plant).sim,
        }
    }

    /// `H_d`, `∇H_d` and `u` of the neural controller at one state
    /// (`2n` values).
    pub fn evaluate(&self, x: &[f64]) -> Evaluation {
        match self {
            AnyModel::Full(model) => {
                let mut evaluator = model.evaluator();
                let energy = evaluator.desired_energy(x);
                let u = evaluator.control_from_grad(x, &energy.h_d_grad);
                Evaluation {
                    h_d: energy.h_d,
                    h_d_grad: energy.h_d_grad,
                    u,
                }
            }
            AnyModel::Under(model) => {
                let mut evaluator = model.evaluator();
                let laws = model.laws(&mut evaluator, Controller::Neural, x);
                let (u, h_d, grad) =
                    laws.first()
                        .copied()
                        .unwrap_or((f64::NAN, f64::NAN, [f64::NAN; 4]));
                Evaluation {
                    h_d,
                    h_d_grad: DVector::from_column_slice(&grad),
                    u: DVector::from_element(1, u),
                }
            }
        }
    }

    /// Closed-loop runs of `controller` from `x0s` (batched).
    pub fn simulate(
        &self,
        controller: Controller,
        x0s: &[Vec<f64>],
        config: &SimConfig,
    ) -> Vec<Trajectory> {
        let mut batch = BatchSimulation::new(x0s, config);
        match self {
            AnyModel::Full(model) => {
                crate::closed_loop::advance(model.as_ref(), controller, &mut batch, usize::MAX)
            }
            AnyModel::Under(model) => {
                crate::closed_loop::advance(model.as_ref(), controller, &mut batch, usize::MAX)
            }
        };
        batch.into_trajectories()
    }

    /// The basins over a slice, neural against baseline.
    pub fn basin_map(&self, config: &BasinConfig) -> BasinMap {
        match self {
            AnyModel::Full(model) => basin_map(model.as_ref(), config),
            AnyModel::Under(model) => basin_map(model.as_ref(), config),
        }
    }

    /// The Lyapunov region estimates, neural and baseline; why not, where
    /// the grid is unaffordable ([`crate::region::affordable`]).
    pub fn region_estimate(&self, torque_limit: Option<f64>) -> Result<RegionReport, String> {
        Ok(match self {
            AnyModel::Full(model) => {
                crate::region::affordable(2 * model.dof())?;
                region_estimate(
                    model.as_ref(),
                    &RegionConfig::default_for(model.as_ref(), torque_limit),
                )
            }
            AnyModel::Under(model) => region_estimate(
                model.as_ref(),
                &RegionConfig::default_for(model.as_ref(), torque_limit),
            ),
        })
    }

    /// The plant the controller was designed for (what a robustness study
    /// perturbs).
    pub fn nominal_plant(&self) -> NominalPlant<'_> {
        match self {
            AnyModel::Full(model) => NominalPlant::Full(&model.system),
            AnyModel::Under(model) => NominalPlant::Under(&model.plant),
        }
    }

    /// A robustness study's defaults for this model: the check's horizon
    /// and step, and its input limit (a plant file's) as the actuator's.
    pub fn robust_config(&self) -> RobustConfig {
        let sim = self.check_sim();
        let mut config = RobustConfig::new(sim.t_end_s, sim.dt_s);
        config.mismatch.torque_limit = sim.torque_limit;
        config
    }

    /// The robustness study (docs/METHOD.md §12): the configured mismatch,
    /// the sweep, the margins.
    pub fn robust(&self, config: RobustConfig) -> Result<RobustReport, RobustError> {
        match self {
            AnyModel::Full(model) => {
                Study::new(model.as_ref(), self.nominal_plant(), config)?.run()
            }
            AnyModel::Under(model) => {
                Study::new(model.as_ref(), self.nominal_plant(), config)?.run()
            }
        }
    }

    /// The robustness margins alone (no table, no sweep), neural and
    /// baseline, and the runs they took.
    pub fn robust_margins(
        &self,
        config: RobustConfig,
    ) -> Result<(Margin, Margin, usize), RobustError> {
        match self {
            AnyModel::Full(model) => {
                Study::new(model.as_ref(), self.nominal_plant(), config)?.margins()
            }
            AnyModel::Under(model) => {
                Study::new(model.as_ref(), self.nominal_plant(), config)?.margins()
            }
        }
    }
}
