//! What the explorer animates is what its check judged: once a check has
//! passed, the animated neural closed loop is the checked model's, from
//! the stated initial state at the check's step, so after a few seconds of
//! animation its state is the one the core's simulation of that model
//! reaches (it would not be if the animation ran another model, as it once
//! did: a wheel spinning away beside "Check passed"). Before any check the
//! neural plant waits where it starts.

mod common;

use std::time::{Duration, Instant};

use common::{harness, paused, steps};
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use nidapbc_core::closed_loop::Controller;
use nidapbc_core::model::simulate_neural;
use nidapbc_core::sim::SimConfig;
use nidapbc_explorer::under::UnderExplorer;
use nidapbc_explorer::ExplorerApp;

/// Animated time compared, s.
const COMPARE_AFTER_S: f64 = 4.0;

fn under<'h>(harness: &'h Harness<'_, ExplorerApp>) -> &'h UnderExplorer {
    harness
        .state()
        .state
        .session
        .mode
        .under()
        .expect("the underactuated mode is open")
}

fn close(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| (x - y).abs() <= 1e-9 * (1.0 + x.abs().max(y.abs())))
}

/// The state the core reaches from `x0` after the steps `t_s` holds.
fn steps_of(t_s: f64, dt_s: f64) -> SimConfig {
    let steps = (t_s / dt_s).round();
    SimConfig {
        dt_s,
        t_end_s: steps * dt_s,
        torque_limit: None,
        record_every: 1,
    }
}

#[test]
fn the_wheel_animates_the_model_its_check_passed() {
    let mut harness = harness(paused());
    harness.run_steps(1);
    harness.get_by_label("Inertia-wheel pendulum").click();
    harness.run_steps(2);
    // Training: no check yet, so the neural wheel waits at its start.
    harness.run_steps(20);
    let training = under(&harness);
    assert!(training.report.is_none(), "no check this early");
    assert!(!training.closed_loop.checked, "the neural loop waits");
    assert_eq!(
        training.closed_loop.neural.x, training.closed_loop.x0,
        "the waiting neural plant stays at its start"
    );
    let mut frames = 0;
    while under(&harness).check_passed().is_none() && frames < 3000 {
        harness.run_steps(10);
        frames += 10;
    }
    let wheel = under(&harness);
    assert_eq!(wheel.check_passed(), Some(true), "the wheel's check passes");
    assert!(
        wheel.closed_loop.checked,
        "the animation runs the checked model"
    );
    let model = wheel.model.clone().expect("a model");
    let x0 = wheel.closed_loop.x0.clone();
    let report = &wheel.report.as_ref().expect("a report").report;
    let case = report
        .cases
        .iter()
        .find(|case| case.x0 == x0)
        .expect("the animation starts from one of the check's states");
    assert!(case.passed, "the check brings that state to x*");
    // The animation restarted with the checked model: run it a while.
    let start = Instant::now();
    while under(&harness).closed_loop.t_s < COMPARE_AFTER_S {
        harness.run_steps(1);
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the animation advances"
        );
    }
    let closed_loop = &under(&harness).closed_loop;
    let sim = steps_of(closed_loop.t_s, nidapbc_explorer::under::closed_loop::DT_S);
    let runs = nidapbc_core::check::under::simulate(
        &model,
        Controller::Neural,
        std::slice::from_ref(&x0),
        &sim,
    );
    let reached = runs[0].x.last().expect("a state");
    assert!(
        close(&closed_loop.neural.x, reached),
        "after {:.2} s the animated wheel is at {:?}, the checked model's run at {reached:?}",
        closed_loop.t_s,
        closed_loop.neural.x
    );
    let status: serde_json::Value = serde_json::from_str(&nidapbc_explorer::status::status_json(
        &harness.state().state,
    ))
    .expect("status JSON");
    assert_eq!(status["under"]["check_passed"], true, "the status says so");
    assert!(
        harness
            .query_all_by_label_contains("checked model")
            .next()
            .is_some(),
        "the panel says which model moves"
    );
}

#[test]
fn the_pendulum_animates_the_model_of_the_live_check() {
    let mut harness = harness(paused());
    harness.run_steps(1);
    // The neural pendulum runs the model of the check there is (a check of
    // the untrained model fails on its grid and ends within a frame or
    // two): none before one.
    let state = &harness.state().state;
    assert_eq!(
        state.session.animation.checked_at_step,
        state.session.analysis.metrics.as_ref().map(|m| m.at_step),
        "the animation follows the check"
    );
    harness.state_mut().state.set_running(true);
    let start = Instant::now();
    loop {
        harness.run_steps(5);
        let state = &harness.state().state;
        let passed = state
            .session
            .analysis
            .metrics
            .as_ref()
            .is_some_and(|m| m.report.passed);
        if passed {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(240),
            "the live check passes"
        );
    }
    // Exported while training polishes on: the model the check passed.
    let state = &harness.state().state;
    let passed = state.session.analysis.metrics.clone().expect("a check");
    match state.export_model() {
        Some(nidapbc_core::family::AnyModel::Full(model)) => {
            assert_eq!(model.theta, passed.theta, "the export is the checked model");
        }
        _ => panic!("a full-actuated model to export"),
    }
    harness.state_mut().state.set_running(false);
    // The final model is checked (its check replaces the passing one if it
    // passes too); the animation follows the check shown.
    let start = Instant::now();
    loop {
        harness.run_steps(2);
        let state = &harness.state().state;
        let at_step = state.session.analysis.metrics.as_ref().map(|m| m.at_step);
        let final_checked = state.session.analysis.checked_step == Some(steps(&harness));
        if final_checked && state.session.animation.checked_at_step == at_step {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the final model is checked"
        );
    }
    let state = &harness.state().state;
    let check = state.session.analysis.metrics.clone().expect("a check");
    assert_eq!(state.session.animation.checked_at_step, Some(check.at_step));
    let mut model = state.session.trainer.as_ref().expect("a trainer").model();
    model.theta.clone_from(&check.theta);
    let x0 = state.session.animation.x0.clone();
    let start = Instant::now();
    while harness.state().state.session.animation.t_s < COMPARE_AFTER_S {
        harness.run_steps(1);
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the animation advances"
        );
    }
    let animation = &harness.state().state.session.animation;
    assert_eq!(
        animation.checked_at_step,
        Some(check.at_step),
        "no newer check restarted it"
    );
    let sim = steps_of(animation.t_s, nidapbc_explorer::animation::DT_S);
    let run = simulate_neural(&mut model.evaluator(), &x0, &sim);
    let reached = run.x.last().expect("a state");
    assert!(
        close(&animation.neural.x, reached),
        "after {:.2} s the animated pendulum is at {:?}, the checked model's run at {reached:?}",
        animation.t_s,
        animation.neural.x
    );
    assert_the_design_change_is_re_solved_and_timed(&mut harness);
}

/// A design change (`J1` 1.0 → 0.8, as a script would through
/// `set_design`): the neural pendulum waits for the new design's check,
/// which passes (warm), and the status says when and how soon.
fn assert_the_design_change_is_re_solved_and_timed(harness: &mut Harness<'_, ExplorerApp>) {
    let design = harness.state().state.settings.design.clone();
    let changed = nidapbc_explorer::share::design_with(&design, r#"{"j1": 0.8}"#).expect("valid");
    harness.state_mut().state.set_design(changed);
    harness.state_mut().state.set_running(true);
    harness.run_steps(2);
    assert_eq!(
        harness.state().state.session.animation.checked_at_step,
        None,
        "the old check judged another design: the neural pendulum waits"
    );
    let start = Instant::now();
    while harness
        .state()
        .state
        .session
        .design_change
        .and_then(|c| c.solved_after_s)
        .is_none()
    {
        harness.run_steps(5);
        assert!(
            start.elapsed() < Duration::from_secs(240),
            "the new design's live check passes"
        );
    }
    let status: serde_json::Value = serde_json::from_str(&nidapbc_explorer::status::status_json(
        &harness.state().state,
    ))
    .expect("status JSON");
    let solved = status["solved_after_change_s"].as_f64().expect("timed");
    assert!(
        solved > 0.0 && status["design_changed_at_s"].as_f64().is_some(),
        "the status reports the change and the solve: {status}"
    );
    assert!(
        harness.state().state.session.quiet_sent,
        "training goes on quietly once solved"
    );
    assert!(
        harness
            .query_all_by_label_contains("after the design change")
            .next()
            .is_some(),
        "the diagnostics say it prominently"
    );
}
