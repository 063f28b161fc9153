//! The real plant and the digital loop (docs/METHOD.md §12): perturbed
//! parameters change the dynamics, the digital loop without mismatch,
//! quantisation or delay at a high rate follows the continuous run, the
//! encoders quantise, a large mismatch fails some draw, the early stop
//! agrees with runs to the horizon, and a study is the same for a seed
//! and for any number of threads.

mod common;

use nalgebra::DMatrix;

use common::trained_steps;
use nidapbc_core::closed_loop::{ClosedLoop, Controller};
use nidapbc_core::family::AnyModel;
use nidapbc_core::model::TrainedModel;
use nidapbc_core::plant::System;
use nidapbc_core::plant_file::shipped;
use nidapbc_core::robust::config::{CoordinateKind, Mismatch, RobustConfig, RobustError};
use nidapbc_core::robust::digital::{run_digital, LiveLoop, LoopSetup};
use nidapbc_core::robust::monte_carlo::{quantile, Study};
use nidapbc_core::robust::real_plant::{holding_input, NominalPlant};
use nidapbc_core::sim::SimConfig;
use nidapbc_core::under::plant::UnderPlant;

fn pendulum_model() -> TrainedModel {
    trained_steps(System::pendulum(), 128, 40)
}

/// A study's settings for a test: few draws, short horizon.
fn small_config(samples: usize, delta: f64) -> RobustConfig {
    let mut config = RobustConfig::new(10.0, 0.01);
    config.samples = samples;
    config.mismatch.delta = delta;
    config
}

fn setup_for(model: &TrainedModel, config: &RobustConfig) -> LoopSetup {
    let nominal = NominalPlant::Full(&model.system);
    LoopSetup {
        record: true,
        stop_early: false,
        ..LoopSetup::of(nominal, config, &model.design.q_star)
    }
}

#[test]
fn perturbed_parameters_and_damping_change_the_dynamics() {
    let system = System::pendulum();
    let nominal = NominalPlant::Full(&system);
    let names: Vec<String> = nominal.params().into_iter().map(|(n, _)| n).collect();
    assert_eq!(names, ["m", "l", "g"], "the pendulum's parameters");
    let extra = DMatrix::from_element(1, 1, 0.3);
    let real = nominal
        .perturbed(&[1.2, 1.0, 0.9], Some(&extra))
        .expect("a plant");
    let params = real.params();
    assert!((params[0].1 - 1.2).abs() < 1e-15, "m scaled: {params:?}");
    assert!(
        (params[2].1 - 9.81 * 0.9).abs() < 1e-12,
        "g scaled: {params:?}"
    );
    assert!(
        (real.plant().damping()[(0, 0)] - 0.3).abs() < 1e-15,
        "D + D_extra"
    );
    let x = [1.0, 0.5];
    let (before, after) = (
        system.plant().dynamics(&x, &[0.0]),
        real.plant().dynamics(&x, &[0.0]),
    );
    assert!(
        (before[1] - after[1]).abs() > 0.1,
        "ṗ changes: {before} against {after}"
    );
    assert!((before[0] - after[0]).abs() > 0.05, "q̇ = p/(m l²) changes");
    // Refused: a factor that is not positive and finite, a D_extra that is
    // not PSD or of the wrong size, an unknown name.
    for bad in [[0.0, 1.0, 1.0], [-1.0, 1.0, 1.0], [f64::NAN, 1.0, 1.0]] {
        assert!(
            matches!(
                nominal.perturbed(&bad, None),
                Err(RobustError::Factor { .. })
            ),
            "{bad:?} refused"
        );
    }
    let indefinite = DMatrix::from_element(1, 1, -0.1);
    assert!(matches!(
        nominal.perturbed(&[1.0; 3], Some(&indefinite)),
        Err(RobustError::Damping(_))
    ));
    assert!(matches!(
        nominal.perturbed(&[1.0; 3], Some(&DMatrix::zeros(2, 2))),
        Err(RobustError::Damping(_))
    ));
    let unknown = Mismatch {
        factors: vec![("mass".into(), 1.1)],
        ..Mismatch::default()
    };
    assert!(matches!(
        nominal.fixed_factors(&unknown),
        Err(RobustError::UnknownParameter { .. })
    ));
}

#[test]
fn every_family_perturbs_and_names_its_linear_coordinates() {
    let wheel = UnderPlant::inertia_wheel();
    let nominal = NominalPlant::Under(&wheel);
    let real = nominal.perturbed(&[1.0, 1.0, 1.5], None).expect("a wheel");
    let x = [0.4, 0.0, 0.0, 0.0];
    let (a, b) = (
        wheel.plant().dynamics(&x, &[0.0]),
        real.plant().dynamics(&x, &[0.0]),
    );
    assert!(
        (a[2] * 1.5 - b[2]).abs() < 1e-12,
        "m3 × 1.5 scales the gravity torque"
    );
    assert_eq!(nominal.coordinate_kinds(), [CoordinateKind::Angle; 2]);
    let beam = UnderPlant::ball_beam();
    assert_eq!(
        NominalPlant::Under(&beam).coordinate_kinds(),
        [CoordinateKind::Linear, CoordinateKind::Angle],
        "the ball's position is a length"
    );
    let cart = UnderPlant::from_file(shipped("cart_pole").expect("shipped")).expect("a plant");
    let nominal = NominalPlant::Under(&cart);
    assert_eq!(
        nominal.coordinate_kinds(),
        [CoordinateKind::Linear, CoordinateKind::Angle],
        "the cart is a length"
    );
    let factors: Vec<f64> = nominal
        .params()
        .iter()
        .map(|(name, _)| if name == "mp" { 2.0 } else { 1.0 })
        .collect();
    let real = nominal.perturbed(&factors, None).expect("a cart-pole");
    let x = [0.0, 0.3, 0.0, 0.0];
    let (a, b) = (
        cart.plant().dynamics(&x, &[0.0]),
        real.plant().dynamics(&x, &[0.0]),
    );
    assert!(
        (a[3] * 2.0 - b[3]).abs() < 1e-9,
        "the pole's gravity torque doubles: {a} {b}"
    );
    let double = System::double_pendulum();
    assert_eq!(
        NominalPlant::Full(&double).coordinate_kinds(),
        [CoordinateKind::Angle; 2]
    );
}

#[test]
fn a_fast_exact_digital_loop_follows_the_continuous_run() {
    let model = pendulum_model();
    let mut config = small_config(1, 0.0);
    config.digital.encoder_cpr = None;
    config.digital.rate_hz = 4000.0;
    config.t_end_s = 2.0;
    let setup = setup_for(&model, &config);
    assert_eq!(setup.substeps(), 1, "one RK4 step per sample");
    let x0s = model.initial_states();
    let continuous_config = SimConfig {
        dt_s: 1.0 / 4000.0,
        t_end_s: 2.0,
        ..SimConfig::default()
    };
    let any = AnyModel::Full(Box::new(model.clone()));
    for controller in [Controller::Neural, Controller::Baseline] {
        let digital = run_digital(&model, controller, &model.system, &x0s, &setup);
        let continuous = any.simulate(controller, &x0s, &continuous_config);
        let mut worst: f64 = 0.0;
        for (d, c) in digital.iter().zip(&continuous) {
            let d = d.trajectory.as_ref().expect("recorded");
            assert_eq!(d.x.len(), c.x.len(), "the same sample times");
            for (a, b) in d.x.iter().zip(&c.x) {
                let scale = b.iter().fold(1.0, |m: f64, v| m.max(v.abs()));
                worst = worst.max(nidapbc_core::sim::distance(a, b) / scale);
            }
        }
        assert!(
            worst < 2e-3,
            "{controller:?}: the 4 kHz loop stays within {worst:.2e} of the continuous run"
        );
        // A slow loop is another loop: the comparison can tell.
        let mut slow_config = config.clone();
        slow_config.digital.rate_hz = 20.0;
        let slow = run_digital(
            &model,
            controller,
            &model.system,
            &x0s,
            &setup_for(&model, &slow_config),
        );
        let apart = slow
            .iter()
            .zip(&continuous)
            .map(|(s, c)| {
                let end = c.x.last().expect("a state");
                let s = s.trajectory.as_ref().expect("recorded");
                nidapbc_core::sim::distance(s.x.last().expect("a state"), end)
            })
            .fold(0.0, f64::max);
        assert!(
            apart > 10.0 * worst,
            "{controller:?}: 20 Hz ends {apart:.2e} away"
        );
    }
}

#[test]
fn the_encoders_quantise_what_the_controller_sees() {
    let model = pendulum_model();
    let mut config = small_config(1, 0.0);
    config.digital.encoder_cpr = Some(8);
    config.t_end_s = 0.05;
    let setup = setup_for(&model, &config);
    let step = std::f64::consts::TAU / 8.0;
    for q in [0.1, 1.0, -2.9, 3.3] {
        let read = setup.quantise(&[q])[0];
        assert!(
            ((read / step) - (read / step).round()).abs() < 1e-12,
            "a whole count"
        );
        assert!((read - q).abs() <= 0.5 * step + 1e-12, "the nearest count");
    }
    // At rest a third of a count off q* = π/2 (a count of 8 per turn):
    // the baseline sees q*, so it applies exactly the holding torque.
    let x0 = vec![model.design.q_star[0] + step / 3.0, 0.0];
    let coarse = run_digital(
        &model,
        Controller::Baseline,
        &model.system,
        std::slice::from_ref(&x0),
        &setup,
    );
    let u_star = holding_input(model.system.plant(), &model.design.q_star)[0];
    let first = coarse[0].trajectory.as_ref().expect("recorded").u[0][0];
    assert_eq!(first, u_star, "quantised: the torque at q*");
    config.digital.encoder_cpr = None;
    let exact = run_digital(
        &model,
        Controller::Baseline,
        &model.system,
        &[x0],
        &setup_for(&model, &config),
    );
    let first = exact[0].trajectory.as_ref().expect("recorded").u[0][0];
    assert!(
        (first - u_star).abs() > 0.5,
        "exact angles see the offset: {first} against {u_star}"
    );
    // A linear coordinate goes by its own resolution.
    let beam = UnderPlant::ball_beam();
    let mut beam_setup = setup.clone();
    beam_setup.kinds = NominalPlant::Under(&beam).coordinate_kinds();
    beam_setup.digital.linear_resolution_m = 0.01;
    let read = beam_setup.quantise(&[0.123, 0.123]);
    assert!((read[0] - 0.12).abs() < 1e-12, "0.01 m counts: {read:?}");
    assert!((read[1] - 0.0).abs() < 1e-12, "8 counts per turn: {read:?}");
}

#[test]
fn a_delayed_loop_applies_nothing_over_its_first_period() {
    let model = pendulum_model();
    let mut config = small_config(1, 0.0);
    config.digital.delay = true;
    config.t_end_s = 0.05;
    let setup = setup_for(&model, &config);
    let runs = run_digital(
        &model,
        Controller::Baseline,
        &model.system,
        &model.initial_states(),
        &setup,
    );
    for run in &runs {
        let u = &run.trajectory.as_ref().expect("recorded").u;
        assert_eq!(u[0], vec![0.0], "nothing before the first result");
        assert!(u[1][0] != 0.0, "the first result one period late");
    }
}

#[test]
fn a_large_mismatch_fails_some_draw_and_the_margin_lies_below_it() {
    let model = pendulum_model();
    let mut config = small_config(12, 0.5);
    config.t_end_s = 20.0;
    let study = Study::new(&model, NominalPlant::Full(&model.system), config).expect("valid");
    let all: Vec<usize> = (0..12).collect();
    let nominal = study
        .outcomes(Controller::Baseline, 0.0, &all)
        .expect("runs");
    assert!(
        nominal.iter().flatten().all(|r| r.succeeded),
        "the baseline holds the nominal pendulum at x* through the loop"
    );
    let large = study
        .outcomes(Controller::Baseline, 0.5, &all)
        .expect("runs");
    let failed = large
        .iter()
        .filter(|d| d.iter().any(|r| !r.succeeded))
        .count();
    assert!(failed > 0, "±50 % fails some draw");
    let report = study.run().expect("a report");
    let margin = report.baseline_margin.expect("the margin");
    let failed_at = margin.failed_at.expect("some draw fails");
    assert!(
        0.0 < margin.delta && margin.delta < failed_at && failed_at <= 0.5,
        "the margin {margin:?} lies below the failing δ"
    );
    // Every draw at the margin succeeds; some draw fails where it says.
    let mut config = small_config(12, 0.5);
    config.t_end_s = 20.0;
    let again = Study::new(&model, NominalPlant::Full(&model.system), config).expect("valid");
    let runs = again
        .outcomes(Controller::Baseline, margin.delta, &all)
        .expect("runs");
    assert!(
        runs.iter().flatten().all(|r| r.succeeded),
        "all succeed at the margin"
    );
    let runs = again
        .outcomes(Controller::Baseline, failed_at, &all)
        .expect("runs");
    assert!(
        runs.iter().flatten().any(|r| !r.succeeded),
        "one fails above it"
    );
}

#[test]
fn stopping_early_settles_the_same_outcomes_as_the_full_horizon() {
    let model = pendulum_model();
    let all: Vec<usize> = (0..10).collect();
    for delta in [0.002, 0.05, 0.3] {
        let mut config = small_config(10, delta);
        config.t_end_s = 20.0;
        let early = Study::new(&model, NominalPlant::Full(&model.system), config.clone())
            .expect("valid")
            .outcomes(Controller::Baseline, delta, &all)
            .expect("runs");
        config.stop_early = false;
        let full = Study::new(&model, NominalPlant::Full(&model.system), config)
            .expect("valid")
            .outcomes(Controller::Baseline, delta, &all)
            .expect("runs");
        let (mut stopped, mut total) = (0, 0);
        for (e, f) in early.iter().flatten().zip(full.iter().flatten()) {
            assert_eq!(
                e.succeeded, f.succeeded,
                "δ = {delta}: the same outcome from {:?}",
                e.x0
            );
            // The tail is completed at the last block's mean: a quantised
            // loop's intermittent chatter makes that a few per cent off.
            assert!(
                (e.cost - f.cost).abs() <= 0.05 * f.cost,
                "δ = {delta}: cost {} against {}",
                e.cost,
                f.cost
            );
            stopped += usize::from(e.stopped_at_s.is_some());
            total += 1;
        }
        assert!(
            stopped * 2 > total,
            "δ = {delta}: most runs end early ({stopped} of {total})"
        );
    }
}

#[test]
fn a_study_is_the_same_for_a_seed_and_for_any_number_of_threads() {
    let model = pendulum_model();
    let mut config = small_config(6, 0.2);
    config.sweep = vec![0.0, 0.1];
    let study = |config: RobustConfig, threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a pool");
        pool.install(|| {
            Study::new(&model, NominalPlant::Full(&model.system), config)
                .expect("valid")
                .run()
                .expect("a report")
        })
    };
    let one = study(config.clone(), 1);
    let two = study(config.clone(), 2);
    assert_eq!(one, two, "1 thread and 2 threads");
    assert_eq!(one, study(config.clone(), 2), "the same seed twice");
    let mut other = config;
    other.seed = 7;
    let other = study(other, 2);
    assert_ne!(one.at, other.at, "another seed, other draws");
}

#[test]
fn bad_settings_are_refused_by_name() {
    let model = pendulum_model();
    let cases: Vec<(RobustConfig, &str)> = {
        let base = small_config(4, 0.2);
        let with = |f: &dyn Fn(&mut RobustConfig)| {
            let mut c = base.clone();
            f(&mut c);
            c
        };
        vec![
            (with(&|c| c.mismatch.delta = 1.0), "δ"),
            (with(&|c| c.mismatch.delta = -0.1), "δ"),
            (with(&|c| c.mismatch.delta = f64::NAN), "δ"),
            (with(&|c| c.samples = 0), "draws"),
            (with(&|c| c.digital.rate_hz = 0.0), "rate"),
            (with(&|c| c.digital.rate_hz = -5.0), "rate"),
            (with(&|c| c.digital.rate_hz = f64::INFINITY), "rate"),
            (with(&|c| c.digital.encoder_cpr = Some(0)), "count"),
            (
                with(&|c| c.mismatch.torque_limit = Some(-1.0)),
                "torque limit",
            ),
            (
                with(&|c| c.mismatch.factors = vec![("m".into(), 0.0)]),
                "factor",
            ),
            (
                with(&|c| c.mismatch.factors = vec![("zz".into(), 1.5)]),
                "no parameter zz",
            ),
            (with(&|c| c.tolerance = 0.0), "tolerance"),
            (with(&|c| c.rho = -1.0), "ρ"),
            (with(&|c| c.t_end_s = 1e9), "samples per run"),
            (
                with(&|c| c.mismatch.extra_damping = Some(DMatrix::from_element(1, 1, -1.0))),
                "damping",
            ),
        ]
    };
    for (config, word) in cases {
        let result = Study::new(&model, NominalPlant::Full(&model.system), config);
        let message = result.err().map(|e| e.to_string()).unwrap_or_default();
        assert!(message.contains(word), "refused with '{word}': '{message}'");
    }
}

#[test]
fn quantiles_are_nearest_rank() {
    let mut values = vec![5.0, f64::INFINITY, 1.0, 3.0, 2.0, 4.0, 7.0, 6.0, 9.0, 8.0];
    assert_eq!(quantile(&mut values, 0.5), 5.0, "median");
    assert_eq!(quantile(&mut values, 0.9), 9.0, "p90");
    assert_eq!(
        quantile(&mut values, 1.0),
        f64::INFINITY,
        "a blow-up is the worst"
    );
    assert!(quantile(&mut [], 0.5).is_nan(), "nothing");
}

/// The explorer's closed loop on a real plant, stepped in frames of a
/// sixtieth of a second, is the recorded digital run: the same state at
/// every sample reached and the same held input (encoders, a delay, a
/// torque limit, a perturbed plant, both controllers).
#[test]
fn a_live_loop_stepped_in_frames_is_the_recorded_digital_run() {
    let model = pendulum_model();
    let mut config = small_config(1, 0.2);
    config.digital.delay = true;
    config.mismatch.torque_limit = Some(8.0);
    let setup = setup_for(&model, &config);
    let study = Study::new(&model, NominalPlant::Full(&model.system), config).expect("valid");
    let real = study.real_plant(0, 0.2).expect("a draw");
    let x0 = model.initial_states()[1].clone();
    for controller in [Controller::Neural, Controller::Baseline] {
        let recorded = run_digital(
            &model,
            controller,
            real.plant(),
            std::slice::from_ref(&x0),
            &setup,
        );
        let trajectory = recorded[0].trajectory.as_ref().expect("recorded");
        let mut live = LiveLoop::new(&x0, 1);
        let mut law = model.law(controller);
        let mut frames = 0;
        while live.t_s(&setup) < 3.0 {
            live.advance(
                1.0 / 60.0,
                model.system.plant(),
                real.plant(),
                &setup,
                |x| law.controls(x).remove(0),
            );
            frames += 1;
            let k = (live.t_s(&setup) / setup.period_s()).round() as usize;
            assert_eq!(
                live.state(),
                trajectory.x[k].as_slice(),
                "{controller:?}: frame {frames}, sample {k}"
            );
            assert_eq!(
                live.input(),
                trajectory.u[k - 1].as_slice(),
                "{controller:?}: input at {k}"
            );
        }
        assert!(!live.blew_up(), "{controller:?}: the loop runs");
        assert!(frames >= 180, "{controller:?}: {frames} frames for 3 s");
    }
}

/// The sweep in pieces (the explorer's) is the study's sweep: the same
/// summaries at every δ; its margin is read off the grid, consistent with
/// the summaries.
#[test]
fn the_sweep_in_pieces_is_the_studys_sweep() {
    use nidapbc_core::job::{run_to_end, Job};
    use nidapbc_core::robust::sweep::SweepJob;
    let model = pendulum_model();
    let mut config = small_config(3, 0.0);
    config.sweep = vec![0.0, 0.01, 0.3];
    config.margin = false;
    let study = Study::new(&model, NominalPlant::Full(&model.system), config.clone())
        .expect("valid")
        .run()
        .expect("a report");
    let any = AnyModel::Full(Box::new(model));
    let mut job = SweepJob::new(any.clone(), config.clone()).expect("a job");
    let mut pieces = 0;
    while !job.advance(usize::MAX) {
        pieces += 1;
        assert!(job.progress() < 1.0, "unfinished at piece {pieces}");
    }
    // δ = 0: one draw per controller; the others every draw.
    assert_eq!(pieces + 1, 2 * (1 + 3 + 3), "one draw's runs per piece");
    let report = job.finish();
    assert_eq!(report.evaluations, study.sweep);
    let margin = report.neural_margin.clone().expect("a margin");
    let first_failure = study
        .sweep
        .iter()
        .find(|e| e.neural.draws_succeeded < e.neural.draws)
        .map(|e| e.delta);
    assert_eq!(margin.failed_at, first_failure);
    // Run to its end in one go: the same.
    assert_eq!(
        run_to_end(SweepJob::new(any.clone(), config.clone()).expect("a job")),
        report
    );
    // A bad configuration is refused before any run.
    config.digital.rate_hz = 0.0;
    assert!(
        SweepJob::new(any, config).is_err(),
        "a zero rate is refused"
    );
}
