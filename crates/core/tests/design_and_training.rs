//! Design validation, determinism, recovery from non-finite steps, and
//! simulation failures: bad input gives a clear message, never a panic.

use nalgebra::DMatrix;
use nidapbc_core::design::{Design, DesignError, ValidDesign};
use nidapbc_core::nn::networks::Networks;
use nidapbc_core::plant::System;
use nidapbc_core::sim::{simulate, SimConfig, SimFailure};
use nidapbc_core::train::config::{Optimizer, TrainConfig};
use nidapbc_core::train::events::TrainEventKind;
use nidapbc_core::train::trainer::Trainer;
use nidapbc_core::weights::full::to_json;

fn error_of(system: &System, edit: impl Fn(&mut Design)) -> DesignError {
    let mut design = Design::default_for(system);
    edit(&mut design);
    match ValidDesign::new(system.clone(), design) {
        Ok(_) => panic!("an invalid design was accepted"),
        Err(e) => e,
    }
}

#[test]
fn infeasible_designs_are_refused_with_clear_messages() {
    let pendulum = System::pendulum();
    let double = System::double_pendulum();
    let e = error_of(&pendulum, |d| d.j1 = DMatrix::from_element(1, 1, -1.0));
    assert!(matches!(e, DesignError::SingularInterconnection { .. }));
    assert!(e.to_string().contains("I + J1 is singular"), "{e}");
    let e = error_of(&double, |d| d.j1 = -DMatrix::identity(2, 2));
    assert!(
        matches!(e, DesignError::SingularInterconnection { .. }),
        "{e}"
    );
    // Singular but not -I: rows [[-1, 0], [0, 0.5]] → I + J1 = diag(0, 1.5).
    let e = error_of(&double, |d| {
        d.j1 = DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, 0.0, 0.5])
    });
    assert!(
        matches!(e, DesignError::SingularInterconnection { .. }),
        "{e}"
    );
    let e = error_of(&double, |d| {
        d.j2 = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 1.0, 0.0])
    });
    assert!(e.to_string().contains("skew-symmetric"), "{e}");
    let e = error_of(&pendulum, |d| d.g_d = DMatrix::from_element(1, 1, -5.0));
    assert!(e.to_string().contains("G_d"), "{e}");
    let e = error_of(&pendulum, |d| d.c = 0.0);
    assert!(e.to_string().contains("c must be positive"), "{e}");
    let e = error_of(&pendulum, |d| d.q_star = vec![10.0]);
    assert!(e.to_string().contains("outside the domain"), "{e}");
    let e = error_of(&pendulum, |d| d.j1 = DMatrix::from_element(1, 1, f64::NAN));
    assert!(e.to_string().contains("non-finite"), "{e}");
    let e = error_of(&double, |d| d.j1 = DMatrix::identity(1, 1));
    assert!(e.to_string().contains("wrong size"), "{e}");
    let e = error_of(&pendulum, |d| d.domain.p_max = vec![-6.0]);
    assert!(e.to_string().contains("domain"), "{e}");
    for rate in [0.0, -0.8, f64::NAN, f64::INFINITY] {
        let e = error_of(&double, |d| d.rate = Some(rate));
        assert!(matches!(e, DesignError::NonPositiveRate(_)), "{e}");
        assert!(e.to_string().contains("c_cl must be a positive"), "{e}");
    }
    let mut design = Design::default_for(&double);
    design.rate = Some(0.8);
    assert!(ValidDesign::new(double, design).is_ok());
}

#[test]
fn unreachable_designs_are_warned_about() {
    let pendulum = System::pendulum();
    let mut design = Design::default_for(&pendulum);
    assert!(
        design.warnings(&pendulum).is_empty(),
        "{:?}",
        design.warnings(&pendulum)
    );
    // a = 1 + J1 = 0.5: the transient residual reaches zero only for c ≤ 0.5
    // and the Lyapunov one for c ≤ 1/(a m l²) = 2.
    design.c = 0.6;
    let warnings = design.warnings(&pendulum);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].message.contains("transient"));
    assert!((design.transient_bound() - 0.5).abs() < 1e-12);
    assert!((design.lyapunov_bound(&pendulum).expect("bound") - 2.0).abs() < 1e-9);

    // SPEC §4: for the double pendulum with J1 = diag(1.0) the bound is 0.19.
    let double = System::double_pendulum();
    let mut design = Design::default_for(&double);
    design.j1 = DMatrix::identity(2, 2);
    let bound = design.lyapunov_bound(&double).expect("bound");
    assert!((bound - 0.19).abs() < 0.01, "bound {bound}");
    design.c = 0.4;
    assert!(design
        .warnings(&double)
        .iter()
        .any(|w| w.message.contains("f_lyap")));
    // A J1 that is not a multiple of I makes (I+J1)⁻¹M⁻¹ non-symmetric.
    design.c = 0.1;
    design.j1 = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -0.5]);
    assert!(design
        .warnings(&double)
        .iter()
        .any(|w| w.message.contains("not symmetric")));

    // The closed-loop rate: with J1 = diag(-0.5) and c = 0.4 the damping
    // leaves the heavy mode about 0.39 s⁻¹; c_cl = 0.8 needs c ≤ 0.127.
    let rate_warnings = |design: &Design| -> Vec<String> {
        design
            .warnings(&double)
            .into_iter()
            .map(|w| w.message)
            .filter(|m| m.contains("c_cl"))
            .collect()
    };
    let mut design = Design::paper_case(&double, -0.5);
    let bound = design.rate_bound(&double).expect("bound");
    assert!((bound - 0.3915).abs() < 1e-3, "bound {bound}");
    design.rate = Some(0.8);
    let warnings = rate_warnings(&design);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].contains("c ≤ 0.127"), "{warnings:?}");
    design.c = 0.1;
    assert!(rate_warnings(&design).is_empty());
    let mut design = Design::paper_case(&double, 1.0);
    design.rate = Some(0.8);
    assert!(rate_warnings(&design).is_empty());
    for j1 in [1.0, -0.5] {
        let mut design = Design::paper_case(&pendulum, j1);
        design.rate = Some(0.8);
        assert!(design.warnings(&pendulum).is_empty());
    }
}

fn short_run(seed: u64, optimizer: Optimizer) -> String {
    let system = System::double_pendulum();
    let design = Design::default_for(&system);
    let mut config = TrainConfig::default_for(&system);
    config.points = 48;
    config.seed = seed;
    config.schedule.optimizer = optimizer;
    let mut trainer = Trainer::new(ValidDesign::new(system, design).expect("valid"), config);
    trainer.run_steps(30);
    trainer.polish();
    trainer.run_steps(5);
    match optimizer {
        Optimizer::AdamLbfgs => assert!(trainer.lbfgs_iterations() > 0, "L-BFGS did not run"),
        Optimizer::GaussNewton => assert!(trainer.gn_iterations() > 0, "Gauss-Newton did not run"),
    }
    to_json(&trainer.model())
}

#[test]
fn same_seed_gives_byte_identical_weights() {
    for optimizer in Optimizer::ALL {
        let a = short_run(3, optimizer);
        let b = short_run(3, optimizer);
        assert_eq!(a, b, "{optimizer:?}");
        assert_ne!(a, short_run(4, optimizer), "{optimizer:?}");
    }
}

#[test]
fn non_finite_loss_reverts_and_reports() {
    let system = System::pendulum();
    let design = Design::default_for(&system);
    let config = TrainConfig::default_for(&system);
    let nets = Networks::new(1, &config.net, &design);
    let mut theta = nets.init(0);
    // An output weight of 1e300 makes H_d(x*)² overflow to infinity.
    let last = theta.len() - nets.r2.param_count() - 2;
    theta[last] = 1e300;
    let mut trainer = Trainer::with_weights(
        ValidDesign::new(system, design).expect("valid"),
        config,
        nets,
        theta.clone(),
    );
    let lr = trainer.learning_rate();
    trainer.run_steps(3);
    assert_eq!(
        trainer.theta(),
        &theta[..],
        "weights must be the last finite ones"
    );
    assert!(trainer.learning_rate() < lr);
    assert!(trainer.events().iter().any(|e| matches!(
        e.kind,
        TrainEventKind::RevertedNonFinite { .. }
    ) && e.message().contains("non-finite")));
}

#[test]
fn blown_up_simulation_is_reported_not_panicked() {
    let system = System::pendulum();
    // Positive feedback: the state runs away.
    let traj = simulate(
        &system,
        &[0.1, 0.0],
        &SimConfig {
            t_end_s: 50.0,
            ..SimConfig::default()
        },
        |x| nalgebra::DVector::from_element(1, 1e3 * (x[0] + x[1])),
        |_| 0.0,
    );
    assert!(
        matches!(traj.failure, Some(SimFailure::BlewUp { .. })),
        "{:?}",
        traj.failure
    );
    assert!(traj.settling_time(&[0.0, 0.0], 1e-2).is_none());
}

#[test]
fn sampling_margin_and_edge_density_do_what_they_say() {
    use nidapbc_core::train::collocation::{sample_domain, sample_domain_with, Sampling};
    let system = System::double_pendulum();
    let design = Design::default_for(&system);
    let (lower, upper) = (design.domain.lower(), design.domain.upper());
    let d = lower.len();
    let count = 4000;
    // Defaults are the plain uniform stream of Ω.
    assert_eq!(
        sample_domain_with(&design, count, 7, &Sampling::default()),
        sample_domain(&design, count, 7)
    );
    let fraction_near_faces = |x: &[f64], band: f64| {
        let near = x
            .chunks(d)
            .filter(|p| {
                (0..d).any(|i| {
                    let w = upper[i] - lower[i];
                    p[i] < lower[i] + band * w || p[i] > upper[i] - band * w
                })
            })
            .count();
        near as f64 / count as f64
    };
    let widened = sample_domain_with(
        &design,
        count,
        7,
        &Sampling {
            margin: 0.1,
            edge_fraction: 0.0,
        },
    );
    let mut outside = 0;
    for p in widened.chunks(d) {
        for i in 0..d {
            let widen = 0.05 * (upper[i] - lower[i]);
            assert!(p[i] >= lower[i] - widen && p[i] <= upper[i] + widen);
        }
        outside += usize::from((0..d).any(|i| p[i] < lower[i] || p[i] > upper[i]));
    }
    // Each coordinate leaves Ω with probability 0.1/1.1; in 4-D about 30 %.
    let share = outside as f64 / count as f64;
    assert!(
        (0.2..0.4).contains(&share),
        "{share} of the points outside Ω"
    );

    let uniform = sample_domain(&design, count, 7);
    let edges = sample_domain_with(
        &design,
        count,
        7,
        &Sampling {
            margin: 0.0,
            edge_fraction: 1.0,
        },
    );
    assert!(edges
        .chunks(d)
        .all(|p| (0..d).all(|i| p[i] >= lower[i] && p[i] <= upper[i])));
    let (u, e) = (
        fraction_near_faces(&uniform, 0.05),
        fraction_near_faces(&edges, 0.05),
    );
    assert!(e > 1.5 * u, "near the faces: arcsine {e}, uniform {u}");
}
