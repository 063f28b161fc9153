//! Training for robustness (docs/METHOD.md §12): the loss over the nominal
//! plant and its perturbed copies is the mean of the plants' own losses
//! (the equilibrium at `x*` the nominal plant's), its Gauss–Newton rows are
//! the exact gradient of it, another worker rebuilds the same loss from
//! its setup, and a robust run trains and records its settings.

mod common;

use nidapbc_core::design::{Design, ValidDesign};
use nidapbc_core::nn::networks::Networks;
use nidapbc_core::plant::System;
use nidapbc_core::robust::config::RobustError;
use nidapbc_core::robust::real_plant::training_variants;
use nidapbc_core::train::collocation::sample_domain;
use nidapbc_core::train::config::{RobustTraining, TrainConfig};
use nidapbc_core::train::gauss_newton::rows_per_point;
use nidapbc_core::train::loss::{Loss, LossTerms, TermWeights};
use nidapbc_core::train::parts::LossSetup;
use nidapbc_core::train::trainer::Trainer;

const POINTS: usize = 128;

fn robust(variants: usize) -> RobustTraining {
    RobustTraining {
        delta: 0.3,
        variants,
        seed: 1,
    }
}

/// Small networks with `H_a`'s output bias raised so that `H_d > 0` at
/// every point (the `max{0, −H_d}` hinge of the equilibrium term off: the
/// equilibrium term is then the nominal plant's at `x*` alone).
fn setup(system: &System) -> (Design, Networks, Vec<f64>, Vec<f64>) {
    let design = Design::default_for(system);
    let (nets, theta) = common::small_networks_positive(system.dof(), &design);
    let x = sample_domain(&design, POINTS, 3);
    (design, nets, theta, x)
}

fn per_point_terms(terms: &LossTerms) -> [f64; 5] {
    [
        terms.damping,
        terms.harmonic,
        terms.lyap,
        terms.matching,
        terms.comp,
    ]
}

#[test]
fn the_robust_loss_is_the_mean_of_the_plants_losses() {
    for system in [System::pendulum(), System::double_pendulum()] {
        let (design, nets, theta, x) = setup(&system);
        let variants = training_variants(&system, &robust(2), POINTS).expect("variants");
        assert_eq!(variants.len(), 2);
        assert!(
            variants.iter().all(|v| v.params() != system.params()),
            "every copy differs from the nominal plant"
        );
        // The equilibrium's weight off for the gradient: its `x*` part is
        // the nominal plant's alone, compared on its own below.
        let weights = TermWeights {
            eq: 0.0,
            ..TermWeights::default()
        };
        let mut robust_loss = Loss::with_variants(
            system.clone(),
            design.clone(),
            nets.clone(),
            x.clone(),
            variants.clone(),
        );
        robust_loss.term_weights = weights;
        let mut robust_grad = vec![0.0; theta.len()];
        let robust_terms = robust_loss.evaluate(&theta, Some(&mut robust_grad));

        let plants: Vec<System> = std::iter::once(system.clone()).chain(variants).collect();
        let mut mean_terms = [0.0; 5];
        let mut mean_grad = vec![0.0; theta.len()];
        let mut nominal_eq = None;
        for plant in &plants {
            let mut loss = Loss::new(plant.clone(), design.clone(), nets.clone(), x.clone());
            loss.term_weights = weights;
            let mut grad = vec![0.0; theta.len()];
            let terms = loss.evaluate(&theta, Some(&mut grad));
            nominal_eq.get_or_insert(terms.eq);
            for (mean, value) in mean_terms.iter_mut().zip(per_point_terms(&terms)) {
                *mean += value / plants.len() as f64;
            }
            for (mean, value) in mean_grad.iter_mut().zip(&grad) {
                *mean += value / plants.len() as f64;
            }
        }
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1e-300);
        for (name, (ours, mean)) in ["damping", "harmonic", "lyap", "matching", "comp"]
            .iter()
            .zip(per_point_terms(&robust_terms).iter().zip(mean_terms))
        {
            assert!(close(*ours, mean), "{name}: {ours} vs the mean {mean}");
        }
        assert!(
            robust_terms.matching > 0.0,
            "the matching term is exercised"
        );
        assert_eq!(
            Some(robust_terms.eq),
            nominal_eq,
            "the equilibrium at x* is the nominal plant's"
        );
        let scale = mean_grad.iter().fold(0.0_f64, |m, g| m.max(g.abs()));
        for (i, (ours, mean)) in robust_grad.iter().zip(&mean_grad).enumerate() {
            assert!(
                (ours - mean).abs() <= 1e-12 * scale,
                "∂/∂θ{i}: {ours} vs the mean {mean}"
            );
        }
    }
}

#[test]
fn the_robust_gauss_newton_rows_are_the_exact_gradient() {
    for system in [System::pendulum(), System::double_pendulum()] {
        let (design, nets, theta, x) = setup(&system);
        let variants = training_variants(&system, &robust(3), POINTS).expect("variants");
        let mut loss = Loss::with_variants(system.clone(), design, nets, x, variants);
        loss.term_weights = TermWeights {
            damping: 0.0,
            harmonic: 0.0,
            lyap: 0.0,
            ..TermWeights::default()
        };
        let n = system.dof();
        // The rows of the nominal plant and of three copies, and those at x*.
        let expected = 4 * POINTS * rows_per_point(n) + 2 * n + 1;
        common::assert_rows_are_the_exact_gradient(&mut loss, &theta, expected);
    }
}

#[test]
fn another_worker_builds_the_same_robust_loss() {
    let system = System::double_pendulum();
    let (design, nets, theta, x) = setup(&system);
    let variants = training_variants(&system, &robust(2), POINTS).expect("variants");
    let mut loss = Loss::with_variants(system, design, nets, x, variants);
    let mut rebuilt = LossSetup::of(&loss).build();
    assert_eq!(rebuilt.variants(), loss.variants());
    assert_eq!(rebuilt.points(), loss.points());
    let (mut grad, mut rebuilt_grad) = (vec![0.0; theta.len()], vec![0.0; theta.len()]);
    let terms = loss.evaluate(&theta, Some(&mut grad));
    let rebuilt_terms = rebuilt.evaluate(&theta, Some(&mut rebuilt_grad));
    assert_eq!(terms, rebuilt_terms);
    assert_eq!(grad, rebuilt_grad);
}

#[test]
fn bad_robust_settings_are_refused_by_name() {
    let system = System::pendulum();
    let refuse = |robust: RobustTraining, points: usize| {
        training_variants(&system, &robust, points).expect_err("refused")
    };
    for delta in [0.0, 1.0, -0.2, f64::NAN] {
        let error = refuse(RobustTraining { delta, ..robust(4) }, POINTS);
        assert!(matches!(error, RobustError::Delta(_)), "{delta}: {error}");
    }
    assert!(matches!(
        refuse(robust(0), POINTS),
        RobustError::Variants(0)
    ));
    assert!(matches!(
        refuse(robust(33), POINTS),
        RobustError::Variants(33)
    ));
    let error = refuse(robust(4), 500);
    assert!(
        error.to_string().contains("multiple of 128"),
        "names the block: {error}"
    );
}

/// A robust run trains (Gauss–Newton over the nominal plant and its
/// copies), records its settings in its configuration, and its loss falls.
#[test]
fn a_robust_run_trains_on_every_copy() {
    let system = System::pendulum();
    let design = Design::default_for(&system);
    let mut config = TrainConfig::default_for(&system);
    config.robust = Some(robust(4));
    let design = ValidDesign::new(system, design).expect("the default design");
    let mut trainer = Trainer::new(design, config);
    assert_eq!(trainer.loss_setup().variants.len(), 4);
    trainer.run_for_at_most(std::time::Duration::from_secs(60), 120);
    let start = trainer.history().first().map(|h| h.terms.total);
    let end = trainer.history().last().map(|h| h.terms.total);
    assert!(
        matches!((start, end), (Some(a), Some(b)) if b < 0.1 * a),
        "the loss falls: {start:?} -> {end:?}"
    );
    assert_eq!(trainer.config().robust, Some(robust(4)));
    assert_eq!(
        trainer.model().record.robust,
        Some(robust(4)),
        "the model (and its file) records how it was trained"
    );
}
