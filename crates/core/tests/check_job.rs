//! The SPEC §7 check and the closed-loop simulation run in pieces (as the
//! explorer runs them, a little per frame) give exactly what one call gives.

mod common;

use nidapbc_core::check::full::{check, CheckConfig, CheckJob};
use nidapbc_core::job::Job;
use nidapbc_core::model::simulate_neural;
use nidapbc_core::plant::System;
use nidapbc_core::sim::{simulate, SimConfig, Simulation};

#[test]
fn simulation_in_pieces_equals_one_call() {
    let model = common::trained_schedule(System::pendulum(), 128, 300, 50);
    let x0 = [3.0, -1.5];
    let config = SimConfig {
        t_end_s: 4.0,
        record_every: 3,
        ..SimConfig::default()
    };
    let mut evaluator = model.evaluator();
    let whole = simulate_neural(&mut evaluator, &x0, &config);

    let mut control = model.evaluator();
    let mut energy = model.evaluator();
    let mut run = Simulation::new(&x0, &config);
    let mut pieces = 0;
    // Uneven piece sizes, so pieces end both on and off recorded steps.
    for size in [1usize, 7, 2, 13].iter().cycle() {
        pieces += 1;
        let finished = run.advance(
            &model.system,
            *size,
            |x| control.control(x),
            |x| nidapbc_core::model::neural_energy(&mut energy, x),
        );
        if finished {
            break;
        }
        assert!(run.progress() < 1.0);
    }
    assert!(pieces > 10);
    assert_eq!(run.progress(), 1.0);
    assert_eq!(run.into_trajectory(), whole);
    assert_eq!(whole.t_s.len(), 400 / 3 + 2);
}

#[test]
fn blow_up_in_a_later_piece_is_reported() {
    let system = System::pendulum();
    let config = SimConfig {
        t_end_s: 50.0,
        ..SimConfig::default()
    };
    let runaway = |x: &[f64]| nalgebra::DVector::from_element(1, 1e3 * (x[0] + x[1]));
    let whole = simulate(&system, &[0.1, 0.0], &config, runaway, |_| 0.0);
    let mut run = Simulation::new(&[0.1, 0.0], &config);
    while !run.advance(&system, 5, runaway, |_| 0.0) {}
    assert!(whole.failure.is_some());
    assert_eq!(run.trajectory(), &whole);
}

#[test]
fn check_job_reports_what_check_reports_and_unfinished_runs_fail() {
    let model = common::trained_schedule(System::pendulum(), 128, 300, 50);
    let config = CheckConfig {
        grid_per_axis: 21,
        ..CheckConfig::default_for(1)
    };
    let report = check(&model, &config);

    let mut job = CheckJob::new(model.clone(), config.clone());
    let mut pieces = 0;
    let mut last_progress = 0.0;
    while !job.advance(10) {
        pieces += 1;
        let progress = job.progress();
        assert!(progress >= last_progress && progress <= 1.0);
        last_progress = progress;
    }
    assert!(pieces > 100, "{pieces} pieces");
    assert_eq!(job.finish(), report);
    assert_eq!(report.grid_points, 21 * 21);
    assert_eq!(report.closed_loop.len(), config.initial_offsets.len());
    // The baseline really is simulated: it reaches x* from every case.
    assert!(report
        .closed_loop
        .iter()
        .all(|case| case.baseline_final_error < 1e-2));

    // Stopped halfway, the closed loop cannot count as passed.
    let mut job = CheckJob::new(model, config);
    while job.progress() < 0.5 {
        job.advance(10);
    }
    let partial = job.finish();
    assert!(!partial.closed_loop_ok);
    assert!(!partial.passed);
}

/// The baseline's linearised closed loop at x* is a critically damped
/// spring: λ² + (K_v/m l²) λ + G_d/(m l²) with K_v = 2 √(G_d m l²), so its
/// slowest mode is −√(G_d/(m l²)) = −√5 s⁻¹ for the pendulum's defaults.
#[test]
fn the_check_reports_the_closed_loop_rate_at_x_star() {
    let model = common::trained_steps(nidapbc_core::plant::System::pendulum(), 64, 2);
    let report = nidapbc_core::check::full::check(
        &model,
        &nidapbc_core::check::full::CheckConfig::default_for(1),
    );
    assert!(
        (report.baseline_rate_at_star + 5f64.sqrt()).abs() < 1e-6,
        "{}",
        report.baseline_rate_at_star
    );
    // The neural rate is max Re σ(F_d ∇²H_d) at x*, computed here apart.
    let mut evaluator = model.evaluator();
    let x_star = model.design.x_star();
    let product = evaluator.f_d(&x_star) * evaluator.desired_energy(&x_star).h_d_hess;
    let slowest = product
        .complex_eigenvalues()
        .iter()
        .map(|e| e.re)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        (report.rate_at_star - slowest).abs() <= 1e-9 * (1.0 + slowest.abs()),
        "the reported rate {} is the slowest mode {slowest}",
        report.rate_at_star
    );
    assert!(report
        .lines()
        .iter()
        .any(|l| l.contains("closed-loop rate at x*")));
}

/// The explorer's live check ends after the grid once one of its criteria
/// fails (the runs could not make it pass) and says so; a model that
/// passes the grid gets the whole check, identical to `check`'s.
#[test]
fn a_live_check_skips_the_runs_once_its_grid_fails() {
    use nidapbc_core::job::run_to_end;
    let config = CheckConfig {
        grid_per_axis: 21,
        ..CheckConfig::default_for(1)
    };
    let barely = common::trained_steps(System::pendulum(), 64, 2);
    let whole = check(&barely, &config);
    assert!(!(whole.matching_ok && whole.equilibrium_ok && whole.lyapunov_ok));
    assert!(!whole.closed_loop_skipped);
    assert_eq!(whole.closed_loop.len(), config.initial_offsets.len());
    let live = run_to_end(CheckJob::live(barely, config.clone()));
    assert!(live.closed_loop_skipped);
    assert!(live.closed_loop.is_empty());
    assert!(!live.closed_loop_ok && !live.passed);
    // The grid's part is the same check.
    assert_eq!(live.matching_relative_rms, whole.matching_relative_rms);
    assert_eq!(live.grad_norm_at_star, whole.grad_norm_at_star);
    assert_eq!(live.points_not_above_star, whole.points_not_above_star);
    assert_eq!(
        (live.matching_ok, live.equilibrium_ok, live.lyapunov_ok),
        (whole.matching_ok, whole.equilibrium_ok, whole.lyapunov_ok)
    );
    assert!(live.lines().iter().any(|l| l.contains("not run")));
    assert!(!live.verdict().passed);

    // Solved (by the default check, whose settings these are: the step it
    // stops at depends on the check's timing).
    let mut trainer = common::default_trainer(System::pendulum(), 1024);
    assert!(common::solve_within(&mut trainer, 200).passed);
    let solved = trainer.model();
    let config = CheckConfig::default_for(1);
    let live = run_to_end(CheckJob::live(solved.clone(), config.clone()));
    assert!(live.passed && !live.closed_loop_skipped);
    assert_eq!(live, check(&solved, &config));
}
