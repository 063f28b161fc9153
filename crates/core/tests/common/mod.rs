//! What the core's tests share (the CLI's tests include this file too):
//! short trained models from the shipped defaults.

// Each test file uses its own part of this: what one leaves unused is
// dead code there and not in another, so no `expect` fits (inner
// attributes are exempt from `allow_attributes`).
#![allow(dead_code, reason = "each test file uses its own part of this")]

use nidapbc_core::design::{Design, ValidDesign};
use nidapbc_core::model::TrainedModel;
use nidapbc_core::plant::System;
use nidapbc_core::train::config::{Optimizer, TrainConfig};
use nidapbc_core::train::trainer::Trainer;

/// A trainer for the system's default design on `points` collocation
/// points, everything else as shipped.
pub fn default_trainer(system: System, points: usize) -> Trainer {
    let design = Design::default_for(&system);
    let mut config = TrainConfig::default_for(&system);
    config.points = points;
    Trainer::new(
        ValidDesign::new(system, design).expect("the default design is valid"),
        config,
    )
}

/// The default design after `steps` training steps on `points` points: a
/// barely trained model, for tests that need weights of some kind.
pub fn trained_steps(system: System, points: usize, steps: u64) -> TrainedModel {
    let mut trainer = default_trainer(system, points);
    trainer.run_steps(steps);
    trainer.model()
}

/// The default design trained to the end of a shortened schedule of the
/// paper's optimisers: at most `adam_steps` Adam steps, then at most
/// `lbfgs_iterations` of L-BFGS.
pub fn trained_schedule(
    system: System,
    points: usize,
    adam_steps: u64,
    lbfgs_iterations: u64,
) -> TrainedModel {
    let design = Design::default_for(&system);
    let mut config = TrainConfig::default_for(&system);
    config.points = points;
    config.schedule.optimizer = Optimizer::AdamLbfgs;
    config.schedule.max_adam_steps = adam_steps;
    config.schedule.max_lbfgs_iterations = lbfgs_iterations;
    let mut trainer = Trainer::new(
        ValidDesign::new(system, design).expect("the default design is valid"),
        config,
    );
    while trainer.step() {}
    trainer.model()
}

/// The worst relative error of an underactuated trainer's exact loss
/// gradient against central differences of its loss, at its weights.
pub fn worst_under_gradient_error(trainer: &mut nidapbc_core::under::train::UnderTrainer) -> f64 {
    let theta = trainer.model().theta;
    let grad = trainer.gradient(&theta);
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for j in 0..theta.len() {
        let (mut plus, mut minus) = (theta.clone(), theta.clone());
        plus[j] += h;
        minus[j] -= h;
        let fd = (trainer.terms(&plus).total - trainer.terms(&minus).total) / (2.0 * h);
        worst = worst.max((fd - grad[j]).abs() / (1e-4 + fd.abs().max(grad[j].abs())));
    }
    worst
}
