//! Lesson 10, the model is not the machine: the closed loop runs on a real
//! plant (parameters drawn within ±δ, a digital controller with encoders)
//! and what moves is the core's digital loop of the checked model on that
//! plant; the robustness sweep of the loop arrives once the live check has
//! passed and the diagnostics show it; turning the real plant off runs the
//! model's plant again.

mod common;

use std::time::{Duration, Instant};

use common::{harness, paused, steps};
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use nidapbc_core::robust::digital::LiveLoop;
use nidapbc_explorer::animation::DT_S;
use nidapbc_explorer::lessons::LESSONS;
use nidapbc_explorer::ExplorerApp;

fn wait_for(
    harness: &mut Harness<'_, ExplorerApp>,
    what: &str,
    done: impl Fn(&Harness<'_, ExplorerApp>) -> bool,
) {
    let start = Instant::now();
    while !done(harness) {
        harness.run_steps(1);
        // The engine trains on its thread meanwhile.
        std::thread::sleep(Duration::from_millis(10));
        assert!(start.elapsed() < Duration::from_secs(300), "{what}");
    }
}

#[test]
fn lesson_ten_runs_the_checked_model_on_a_real_plant() {
    let mut harness = harness(paused());
    harness.run_steps(1);
    let index = LESSONS.len() - 1;
    assert_eq!(LESSONS[index].title, "The model is not the machine");
    // The engine on a thread, as in the browser's worker.
    harness.state_mut().state.train_off_ui_thread();
    harness.state_mut().state.start_lesson(index);
    harness.run_steps(2);
    let real = harness.state().state.settings.real_plant.clone();
    assert_eq!(real.map(|r| r.delta), Some(0.05), "the lesson's mismatch");
    wait_for(&mut harness, "the live check passes", |h| {
        h.state()
            .state
            .session
            .analysis
            .metrics
            .as_ref()
            .is_some_and(|m| m.report.passed)
    });
    wait_for(&mut harness, "the robustness sweep arrives", |h| {
        h.state().state.session.analysis.robustness.is_some()
    });
    let live = harness
        .state()
        .state
        .session
        .analysis
        .robustness
        .clone()
        .expect("a sweep");
    let report = live.report.expect("the sweep ran");
    assert_eq!(report.evaluations.len(), 6, "δ = 0 … 50 %");
    let nominal = &report.evaluations[0];
    assert!(
        nominal.delta == 0.0 && nominal.neural.runs > 0 && nominal.baseline.runs > 0,
        "both controllers on the nominal plant: {nominal:?}"
    );
    assert!(
        report.neural_margin.is_some() && report.baseline_margin.is_some(),
        "margins read off the sweep"
    );
    harness.run_steps(2);
    assert!(
        harness
            .query_all_by_label_contains("Robustness (real plant)")
            .next()
            .is_some(),
        "the diagnostics show the sweep"
    );
    assert!(
        harness
            .query_all_by_label_contains("the controllers keep the model")
            .next()
            .is_some(),
        "the closed loop says which plant it runs"
    );
    assert_the_animation_is_the_checked_models_digital_loop(&mut harness);
    // Off: the model's plant again (the runs restart without a loop).
    harness.state_mut().state.set_real_plant(None);
    harness.run_steps(2);
    assert!(harness
        .state()
        .state
        .session
        .animation
        .real_loop()
        .is_none());
    let status: serde_json::Value = serde_json::from_str(&nidapbc_explorer::status::status_json(
        &harness.state().state,
    ))
    .expect("status JSON");
    assert!(status["real_plant"].is_null(), "{}", status["real_plant"]);
}

/// Training paused, the final model checked: after 4 s of animation the
/// neural pendulum is where the core's digital loop of that model on the
/// animation's real plant is.
fn assert_the_animation_is_the_checked_models_digital_loop(harness: &mut Harness<'_, ExplorerApp>) {
    // The final model's check; the animation follows it.
    harness.state_mut().state.set_running(false);
    wait_for(harness, "the final model is checked", |h| {
        let state = &h.state().state;
        let at_step = state.session.analysis.metrics.as_ref().map(|m| m.at_step);
        at_step == Some(steps(h)) && state.session.animation.checked_at_step == at_step
    });
    let start = Instant::now();
    while harness.state().state.session.animation.t_s < 4.0 {
        harness.run_steps(1);
        std::thread::sleep(Duration::from_millis(5));
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the animation advances"
        );
    }
    let state = &harness.state().state;
    let animation = &state.session.animation;
    let check = state.session.analysis.metrics.clone().expect("a check");
    let mut model = state.session.trainer.as_ref().expect("a trainer").model();
    model.theta.clone_from(&check.theta);
    let real = animation
        .real_loop()
        .expect("a real plant")
        .as_ref()
        .expect("made")
        .clone();
    let mut evaluator = model.evaluator();
    let mut expected = LiveLoop::new(&animation.x0, 1);
    let steps_taken = (animation.t_s / DT_S).round() as usize;
    for _ in 0..steps_taken {
        expected.advance(
            DT_S,
            model.system.plant(),
            real.plant.plant(),
            &real.setup,
            |x| evaluator.control(x),
        );
    }
    assert_eq!(
        animation.neural.x,
        expected.state(),
        "after {:.2} s the animated pendulum is the checked model's digital loop on the real plant",
        animation.t_s
    );
}
