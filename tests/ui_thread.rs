//! The explorer with training on a background thread, as `nidapbc gui`
//! runs it: the UI keeps drawing while snapshots arrive late, and nothing
//! that mixes the settings (already changed) with the trainer's snapshot
//! (not yet) may break.

mod common;

use std::time::{Duration, Instant};

use common::{harness_from, paused};
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use nidapbc_explorer::driver::Place;
use nidapbc_explorer::{ExplorerApp, ExplorerState};

fn threaded_harness() -> Harness<'static, ExplorerApp> {
    let mut state = ExplorerState::new(paused());
    state.train_off_ui_thread();
    assert_eq!(
        state.training_place(),
        Place::Thread,
        "training left the UI thread"
    );
    harness_from(state)
}

/// Frames until `done` holds (the thread answers within milliseconds).
fn frames_until(harness: &mut Harness<'_, ExplorerApp>, done: impl Fn(&ExplorerState) -> bool) {
    let start = Instant::now();
    while !done(&harness.state().state) {
        harness.run_steps(1);
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the thread never answered"
        );
    }
}

#[test]
fn presets_switch_while_the_thread_trains() {
    let mut harness = threaded_harness();
    harness.run_steps(1);
    harness.get_by_label("Train").click();
    frames_until(&mut harness, |s| {
        s.session.trainer.as_ref().is_some_and(|t| t.steps() >= 5)
    });
    // Each click changes the settings at once and the trainer a few
    // frames later; every frame in between draws both.
    for label in [
        "Double pendulum, J1 = diag(-0.5)",
        "Pendulum, J1 = 1.0",
        "Double pendulum, J1 = diag(1.0), c = 0.15",
        "Pendulum, J1 = -0.5",
    ] {
        harness.get_by_label(label).click();
        harness.run_steps(1);
        let dof = harness.state().state.settings.system.dof();
        frames_until(&mut harness, |s| {
            s.session
                .trainer
                .as_ref()
                .is_some_and(|t| t.system().dof() == dof && t.steps() >= 3)
        });
    }
    let state = &harness.state().state;
    assert_eq!(
        state.training_place(),
        Place::Thread,
        "training left the UI thread"
    );
    assert_eq!(
        state
            .session
            .trainer
            .as_ref()
            .map(|t| t.design().j1[(0, 0)]),
        Some(-0.5)
    );
    let status: serde_json::Value =
        serde_json::from_str(&nidapbc_explorer::status::status_json(state))
            .expect("status is JSON");
    assert_eq!(status["training_on"], "thread");
}

#[test]
fn train_steps_on_the_thread_gives_the_frames_weights() {
    // The same steps in the frame and on the thread: identical files.
    let in_frame = {
        let mut state = ExplorerState::new(paused());
        let id = state.train_steps(12);
        let start = Instant::now();
        while !state.session.completed_requests.contains(&id) {
            state.tick(0.016);
            assert!(start.elapsed() < Duration::from_secs(60));
        }
        state.export_weights().expect("a model")
    };
    let mut state = ExplorerState::new(paused());
    state.train_off_ui_thread();
    let id = state.train_steps(12);
    let start = Instant::now();
    while !state.session.completed_requests.contains(&id) {
        state.tick(0.016);
        std::thread::sleep(Duration::from_millis(2));
        assert!(start.elapsed() < Duration::from_secs(60));
    }
    assert_eq!(state.session.trainer.as_ref().map(|t| t.steps()), Some(12));
    assert_eq!(state.export_weights().expect("a model"), in_frame);
}

#[test]
fn the_underactuated_engine_runs_on_its_thread_too() {
    let mut harness = threaded_harness();
    harness.run_steps(1);
    harness.get_by_label("Inertia-wheel pendulum").click();
    harness.run_steps(1);
    let under = |s: &ExplorerState| {
        s.session
            .mode
            .under()
            .map(|u| (u.place_label(), u.check_passed()))
    };
    assert_eq!(under(&harness.state().state).map(|u| u.0), Some("thread"));
    let start = Instant::now();
    while under(&harness.state().state).and_then(|u| u.1).is_none() {
        harness.run_steps(1);
        std::thread::sleep(Duration::from_millis(5));
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no check from the thread"
        );
    }
    assert_eq!(under(&harness.state().state).and_then(|u| u.1), Some(true));
    let state = &harness.state().state;
    let wheel = state.session.mode.under().expect("open");
    // The frame did no training: the thread did.
    assert_eq!(wheel.train_ms, 0.0);
    assert!(wheel.model.is_some(), "the model crossed from the thread");
    assert!(harness.query_by_label("Check passed: solved").is_some());
}

/// A script imports a weights file of another plant and sets a design in
/// the same frame (as `import_weights` then `set_design` do) while the
/// thread trains: the design
/// applies to the imported model, warm, and the change is timed; before,
/// the trainer view (still the old plant's) made it restart from the seed.
#[test]
fn a_design_set_right_after_an_import_retrains_the_imported_model() {
    use nidapbc_core::design::{Design, ValidDesign};
    use nidapbc_core::plant::System;
    use nidapbc_core::train::config::TrainConfig;
    use nidapbc_core::train::trainer::Trainer;

    let system = System::double_pendulum();
    let design = Design::default_for(&system);
    let mut config = TrainConfig::default_for(&system);
    config.points = 48;
    config.seed = 7;
    let mut trainer = Trainer::new(
        ValidDesign::new(system.clone(), design.clone()).expect("valid"),
        config,
    );
    trainer.run_steps(3);
    let imported = trainer.model();
    let text = nidapbc_core::weights::full::to_json(&imported);

    let mut harness = threaded_harness();
    frames_until(&mut harness, |state| state.session.trainer.is_some());
    assert_eq!(common::trainer(&harness).system().name(), "pendulum");
    let changed = nidapbc_explorer::share::design_with(&design, r#"{"j1": 0.8}"#).expect("valid");
    let state = &mut harness.state_mut().state;
    state
        .import_weights("double.json", &text)
        .expect("imported");
    assert!(
        state.session.analysis.metrics.is_none(),
        "the old plant's check is not shown as the imported model's"
    );
    state.set_design(changed.clone());
    assert!(
        state.session.design_change.is_some(),
        "the change is timed as a warm change"
    );
    frames_until(&mut harness, |state| {
        state
            .session
            .trainer
            .as_ref()
            .is_some_and(|view| (view.design().j1[(0, 0)] - 0.8).abs() < 1e-12)
    });
    let view = common::trainer(&harness);
    assert_eq!(view.system(), &system);
    // Paused: the networks are the imported ones, not a fresh seed's.
    let states = [0.3, -1.0, 1.5, 0.0, 2.0, 2.5, -0.7, 4.0];
    let h_d_on_screen = view.model().evaluator().h_d_values(&states);
    let h_d_imported = imported.evaluator().h_d_values(&states);
    for (a, b) in h_d_on_screen.iter().zip(&h_d_imported) {
        assert!((a - b).abs() <= 1e-9 * (1.0 + a.abs()), "{a} vs {b}");
    }
}
