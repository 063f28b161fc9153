//! The Gauss–Newton rows against the loss: `2Jᵀr` is the exact gradient of
//! the squared part, the Jacobian agrees with central differences of the
//! rows, the step survives a failed factorisation, and (with the trainer)
//! a GN-trained pendulum passes SPEC §7, bit-identically on any threads.

mod common;

use nidapbc_core::design::{Design, ResidualPoints};
use nidapbc_core::plant::System;
use nidapbc_core::train::collocation::sample_domain;
use nidapbc_core::train::gauss_newton::{
    damping_scale, gram, predicted_reduction, residual_rows, rows_per_point, solve, Damping,
    GramBuild, Rows, RowsBuild,
};
use nidapbc_core::train::loss::{Loss, Residual, TermWeights};

/// A small loss, with the output bias of `H_a` raised so that `H_d > 0`
/// at every point (the `max{0, −H_d}` hinge inactive).
fn small_loss(system: System, points: ResidualPoints) -> (Loss, Vec<f64>) {
    let mut design = Design::default_for(&system);
    design.comp_points = points;
    design.lyap_points = points;
    design.lambda = 1.3;
    let (nets, theta) = common::small_networks_positive(system.dof(), &design);
    let x = sample_domain(&design, 10, 3);
    let mut loss = Loss::new(system, design, nets, x);
    loss.term_weights = TermWeights {
        damping: 0.0,
        harmonic: 0.0,
        lyap: 0.0,
        ..TermWeights::default()
    };
    (loss, theta)
}

fn cases() -> Vec<(System, ResidualPoints)> {
    let mut out = vec![];
    for system in [System::pendulum(), System::double_pendulum()] {
        for points in [ResidualPoints::ZeroMomentum, ResidualPoints::Collocation] {
            out.push((system.clone(), points));
        }
    }
    out
}

#[test]
fn jt_r_is_the_exact_gradient_of_the_squared_part() {
    for (system, points) in cases() {
        let (mut loss, theta) = small_loss(system, points);
        let n = loss.system().dof();
        let expected = 10 * rows_per_point(n) + 2 * n + 1;
        common::assert_rows_are_the_exact_gradient(&mut loss, &theta, expected);
    }
}

#[test]
fn jacobian_columns_match_central_differences_of_the_rows() {
    for (system, points) in cases() {
        let (loss, theta) = small_loss(system, points);
        let n_h = loss.nets().h_a.param_count();
        let theta_h = theta[..n_h].to_vec();
        let rows = residual_rows(&loss, &theta_h);
        let m = rows.count();
        let h = 1e-5;
        let mut worst: f64 = 0.0;
        for col in 0..n_h {
            let mut plus = theta_h.clone();
            plus[col] += h;
            let mut minus = theta_h.clone();
            minus[col] -= h;
            let (rp, rm) = (residual_rows(&loss, &plus), residual_rows(&loss, &minus));
            for row in 0..m {
                let fd = (rp.residuals[row] - rm.residuals[row]) / (2.0 * h);
                let ours = rows.jacobian[row * n_h + col];
                let err = (fd - ours).abs() / ours.abs().max(1.0);
                worst = worst.max(err);
                assert!(err < 1e-6, "row {row} col {col}: {ours} vs fd {fd}");
            }
        }
        assert!(worst < 1e-6);
    }
}

#[test]
fn gram_is_jt_j_by_the_definition() {
    // 178 weights: blocks of 64, 64 and 50 columns.
    let (loss, theta) = small_loss(System::double_pendulum(), ResidualPoints::ZeroMomentum);
    let n_h = loss.nets().h_a.param_count();
    let rows = residual_rows(&loss, &theta[..n_h]);
    let jtj = gram(&rows);
    assert_eq!(jtj.dim(), n_h);
    let m = rows.count();
    let mut worst: f64 = 0.0;
    for i in 0..n_h {
        for j in 0..n_h {
            let exact: f64 = (0..m)
                .map(|k| rows.jacobian[k * n_h + i] * rows.jacobian[k * n_h + j])
                .sum();
            let err = (jtj.get(i, j) - exact).abs() / exact.abs().max(1.0);
            worst = worst.max(err);
        }
    }
    assert!(worst < 1e-12, "worst relative error {worst:e}");
    let v: Vec<f64> = (0..n_h).map(|i| (i as f64).sin()).collect();
    let product = jtj.times(&v);
    for (i, got) in product.iter().enumerate() {
        let exact: f64 = (0..n_h).map(|j| jtj.get(i, j) * v[j]).sum();
        assert!((got - exact).abs() <= 1e-10 * exact.abs().max(1.0));
    }
}

#[test]
fn rows_and_gram_built_in_slices_are_bit_identical() {
    for (system, points) in cases() {
        let (loss, theta) = small_loss(system, points);
        let n_h = loss.nets().h_a.param_count();
        let whole = residual_rows(&loss, &theta[..n_h]);
        let mut build = RowsBuild::new(&loss);
        let mut slices = 0;
        while !build.is_done() {
            build.advance(&loss, &theta[..n_h], 3);
            slices += 1;
        }
        assert_eq!(slices, 4, "10 points, 3 a slice");
        let sliced = build.finish();
        assert_eq!(sliced.residuals, whole.residuals);
        assert_eq!(sliced.jacobian, whole.jacobian);

        let jtj = gram(&whole);
        let mut build = GramBuild::new(n_h);
        while !build.is_done() {
            build.advance(&whole, 1);
        }
        let sliced = build.finish();
        for i in 0..n_h {
            for j in 0..n_h {
                assert_eq!(sliced.get(i, j).to_bits(), jtj.get(i, j).to_bits());
            }
        }
    }
}

#[test]
fn gauss_newton_step_reduces_the_squared_part() {
    let (mut loss, theta) = small_loss(System::double_pendulum(), ResidualPoints::ZeroMomentum);
    let n_h = loss.nets().h_a.param_count();
    let mut grad = vec![0.0; theta.len()];
    let before = loss.evaluate(&theta, Some(&mut grad)).total;
    let rows = residual_rows(&loss, &theta[..n_h]);
    let jtj = gram(&rows);
    let d = damping_scale(&jtj);
    let g = &grad[..n_h];
    let delta = solve(&jtj, d, g, 1e-3).expect("damped system factorises");
    let pred = predicted_reduction(&jtj, g, &delta);
    let mut next = theta.clone();
    for (t, s) in next.iter_mut().zip(delta.iter()) {
        *t += s;
    }
    let after = loss.evaluate(&next, None).total;
    assert!(
        pred > 0.0 && after < before,
        "{before} -> {after} (predicted {pred})"
    );
}

#[test]
fn failed_factorisation_raises_mu_and_recovers() {
    // Rank-deficient J (two equal columns, one zero column), μ = 0.
    let rows = Rows {
        residuals: vec![1.0, -1.0, 0.5],
        jacobian: vec![1.0, 1.0, 0.0, 2.0, 2.0, 0.0, 0.5, 0.5, 0.0],
        params: 3,
    };
    let jtj = gram(&rows);
    let d = damping_scale(&jtj);
    let g = [1.0, -1.0, 0.0];
    let mut damping = Damping { mu: 0.0, nu: 2.0 };
    assert!(solve(&jtj, d, &g, damping.mu).is_none());
    let mut tries = 0;
    let delta = loop {
        damping.reject();
        tries += 1;
        assert!(damping.mu.is_finite() && damping.mu > 0.0);
        if let Some(delta) = solve(&jtj, d, &g, damping.mu) {
            break delta;
        }
        assert!(tries < 60, "μ never made the system factorisable");
    };
    assert!(delta.iter().all(|v| v.is_finite()));
    damping.accept(0.9);
    assert!(damping.mu.is_finite() && damping.mu > 0.0 && damping.nu == 2.0);
}

/// The closed-loop rate is a hinge: it has no rows (they are those of the
/// rate off, bit for bit) and enters the step through the loss's exact
/// gradient, `g = 2Jᵀr + ∂f_rate/∂θ_Ha`, and the energy part the gain ratio
/// compares, `Σr² + f_rate`.
#[test]
fn the_rate_enters_gauss_newton_through_the_gradient_only() {
    for (system, points) in cases() {
        let (loss_off, mut theta) = small_loss(system.clone(), points);
        // Off the centre of Ω's degenerate point of an odd network
        // (see tests/gradients.rs).
        let mut rng = nidapbc_core::nn::rng::seeded_rng(4);
        for v in theta.iter_mut() {
            *v += 0.3 * (nidapbc_core::nn::rng::uniform01(&mut rng) - 0.5);
        }
        let mut design = loss_off.design().clone();
        design.rate = Some(40.0);
        let x = loss_off.points();
        let make = |weights: TermWeights| {
            let mut loss = Loss::new(
                system.clone(),
                design.clone(),
                loss_off.nets().clone(),
                x.clone(),
            );
            loss.term_weights = weights;
            loss
        };
        // Weighted up so that its share of g is as large as the squares'.
        let rate_weight = 1e4;
        let mut loss = make(TermWeights {
            rate: rate_weight,
            ..loss_off.term_weights
        });
        let n_h = loss.nets().h_a.param_count();
        let mut grad = vec![0.0; theta.len()];
        let terms = loss.evaluate(&theta, Some(&mut grad));
        assert!(terms.rate > 0.0, "the hinge is active");
        let rows = residual_rows(&loss, &theta[..n_h]);
        let rows_off = residual_rows(&loss_off, &theta[..n_h]);
        assert_eq!(rows.residuals, rows_off.residuals);
        assert_eq!(rows.jacobian, rows_off.jacobian);
        let squares = rows.sum_of_squares();
        let energy = terms.total - rate_weight * terms.rate;
        assert!(
            (squares - energy).abs() <= 1e-12 * energy,
            "{squares} vs {energy}"
        );
        let mut rate_grad = vec![0.0; theta.len()];
        make(TermWeights {
            rate: rate_weight,
            ..TermWeights::only(Residual::Rate)
        })
        .evaluate(&theta, Some(&mut rate_grad));
        let jt_r = rows.jt_r();
        let scale = grad[..n_h].iter().fold(0.0_f64, |m, g| m.max(g.abs()));
        let rate_scale = rate_grad[..n_h].iter().fold(0.0_f64, |m, g| m.max(g.abs()));
        assert!(
            rate_scale > 0.1 * scale,
            "the rate moves H_a: {rate_scale:.2e} of {scale:.2e}"
        );
        for i in 0..n_h {
            let err = (2.0 * jt_r[i] + rate_grad[i] - grad[i]).abs() / scale;
            assert!(err <= 1e-10, "param {i}: {err:.2e}");
        }
    }
}

mod trained {
    use nidapbc_core::check::full::{check, CheckConfig};
    use nidapbc_core::design::{Design, ValidDesign};
    use nidapbc_core::plant::System;
    use nidapbc_core::train::config::{Optimizer, TrainConfig};
    use nidapbc_core::train::events::PhaseKind;
    use nidapbc_core::train::trainer::Trainer;
    use nidapbc_core::weights::full::to_json;

    fn gn_trainer(seed: u64, points: usize) -> Trainer {
        let system = System::pendulum();
        let design = Design::paper_case(&system, 1.0);
        let mut config = TrainConfig::default_for(&system);
        config.seed = seed;
        config.points = points;
        config.schedule.optimizer = Optimizer::GaussNewton;
        Trainer::new(ValidDesign::new(system, design).expect("valid"), config)
    }

    /// The pendulum J1 = -0.5 (the case Marquardt's scaling stalled on)
    /// from the shipped defaults, until SPEC §7 holds: it must, within
    /// 150 Gauss–Newton iterations and without L-BFGS.
    #[test]
    fn gauss_newton_trained_pendulum_passes_the_check() {
        let system = System::pendulum();
        let design = Design::paper_case(&system, -0.5);
        let mut config = TrainConfig::default_for(&system);
        assert_eq!(config.schedule.optimizer, Optimizer::GaussNewton);
        config.seed = 5;
        let mut trainer = Trainer::new(ValidDesign::new(system, design).expect("valid"), config);
        let outcome = super::common::solve_within(&mut trainer, 150);
        assert!(
            outcome.passed,
            "matching RMS {:.3e} after {} GN iterations",
            outcome.report.matching_relative_rms,
            trainer.gn_iterations()
        );
        assert!(trainer.gn_iterations() > 0);
        assert_eq!(trainer.lbfgs_iterations(), 0);
        // An independent check of the weights the outcome describes.
        assert!(check(&trainer.model(), &CheckConfig::default_for(1)).passed);
    }

    /// Gauss–Newton holds `∇H_d(x*)` at zero (the constrained step and
    /// its corrections, docs/METHOD.md §4): from the shipped defaults
    /// (seed 0, where the plain step left it at 1.4e-3–7e-3 from iteration
    /// 28 to 44 and the check waited for iteration 48), once the first
    /// steps are in it is far below the check's 1e-3 while the matching
    /// error is still falling.
    #[test]
    fn gauss_newton_holds_the_equilibrium_at_every_step() {
        let mut trainer = gn_trainer(0, TrainConfig::default_for(&System::pendulum()).points);
        let config = CheckConfig::default_for(1);
        let mut worst: f64 = 0.0;
        while trainer.gn_iterations() < 30 {
            assert!(trainer.step(), "training ended early");
            let iterations = trainer.gn_iterations();
            if iterations >= 8
                && iterations.is_multiple_of(4)
                && trainer.phase_kind() == PhaseKind::GaussNewton
            {
                let report = check(&trainer.model(), &config);
                worst = worst.max(report.grad_norm_at_star);
            }
        }
        assert!(
            worst < 1e-4,
            "|∇H_d(x*)| reached {worst:.3e} after 8 iterations"
        );
    }

    /// The solve stops where the step cadence says, whatever the clock:
    /// at the first scheduled Gauss–Newton count whose check passes, with
    /// the weights a plain run has there. (The cadence was in training
    /// seconds: the same `nidapbc train` stopped at steps 148–152.)
    #[test]
    fn the_solve_stops_at_the_first_scheduled_passing_step() {
        use nidapbc_core::check::full::passes;
        use nidapbc_core::solve::CheckCadence;
        let points = TrainConfig::default_for(&System::pendulum()).points;
        let mut solved = gn_trainer(1, points);
        let outcome = super::common::solve_within(&mut solved, 200);
        assert!(outcome.passed, "seed 1 solves");
        let cadence = CheckCadence::default();
        let mut plain = gn_trainer(1, points);
        let config = CheckConfig::default_for(1);
        let mut next = cadence.next_after(PhaseKind::GaussNewton, 0);
        let mut scheduled = Vec::new();
        loop {
            assert!(plain.step(), "training ended before the solve's stop");
            if plain.phase_kind() != PhaseKind::GaussNewton || plain.gn_iterations() < next {
                continue;
            }
            scheduled.push(plain.gn_iterations());
            next = cadence.next_after(PhaseKind::GaussNewton, plain.gn_iterations());
            if passes(&plain.model(), &config).is_some() {
                break;
            }
        }
        assert_eq!(
            plain.steps(),
            outcome.steps,
            "checked at GN iterations {scheduled:?}"
        );
        assert_eq!(
            outcome.checks as usize,
            scheduled.len(),
            "one check per scheduled count"
        );
        assert_eq!(
            plain.model().theta,
            solved.model().theta,
            "the same weights"
        );
    }

    fn short_run(threads: usize) -> String {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            // 300 points: three loss blocks, so the threads really split work.
            let mut trainer = gn_trainer(2, 300);
            trainer.run_steps(40);
            trainer.polish();
            trainer.run_steps(8);
            assert_eq!(
                trainer.phase_kind(),
                PhaseKind::GaussNewton,
                "Gauss–Newton after the warm-up"
            );
            to_json(&trainer.model())
        })
    }

    /// The explorer's way (`run_for` with a budget that ends after every
    /// slice) and the CLI's (`step`) train the same weights.
    #[test]
    fn slices_of_an_iteration_give_the_weights_of_whole_iterations() {
        let mut whole = gn_trainer(2, 300);
        whole.run_steps(40);
        whole.polish();
        whole.run_steps(6);
        let mut sliced = gn_trainer(2, 300);
        sliced.run_steps(40);
        sliced.polish();
        let mut slices = 0;
        while sliced.gn_iterations() < 6 {
            sliced.run_for(std::time::Duration::ZERO);
            slices += 1;
        }
        assert!(slices > 6 * 3, "{slices} slices for 6 iterations");
        assert_eq!(to_json(&whole.model()), to_json(&sliced.model()));
    }

    /// Pendulum J1 = 1.0: the shipped loss leaves the closed loop at x*
    /// decaying at about 1 s⁻¹; asked for 2 s⁻¹ (below the 2.6 s⁻¹ that
    /// c leaves the damping), Gauss–Newton with Adam on R2 meets it while
    /// the matching residual stays small, the same on one thread or two.
    #[test]
    fn gauss_newton_meets_a_closed_loop_rate() {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            pool.install(|| {
                let system = System::pendulum();
                let mut design = Design::paper_case(&system, 1.0);
                design.rate = Some(2.0);
                let valid = ValidDesign::new(system.clone(), design).expect("valid");
                assert!(valid.warnings().is_empty(), "{:?}", valid.warnings());
                let mut config = TrainConfig::default_for(&system);
                config.points = 256;
                let mut trainer = Trainer::new(valid, config);
                trainer.run_steps(1);
                let first = trainer.last_terms();
                while trainer.gn_iterations() < 120 && trainer.step() {}
                (first, trainer.last_terms(), to_json(&trainer.model()))
            })
        };
        let (first, last, weights) = run(2);
        assert!(first.rate > 0.5, "the rate starts unmet: {first:?}");
        assert!(last.rate < 1e-3, "{last:?}");
        assert!(last.matching < 1e-4, "{last:?}");
        assert_eq!(weights, run(1).2);
    }

    #[test]
    fn gauss_newton_is_bit_identical_for_any_thread_count() {
        let one = short_run(1);
        assert_eq!(one, short_run(2));
        assert_eq!(one, short_run(3));
    }
}
