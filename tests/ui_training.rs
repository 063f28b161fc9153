//! UI tests of the explorer's training controls, driven by widget labels.

mod common;

use common::{harness, paused, steps, total_loss, trainer};
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use nidapbc_core::train::config::Optimizer;
use nidapbc_explorer::{ExplorerApp, Settings};

fn slider<'h>(harness: &'h Harness<'_, ExplorerApp>, label: &'h str) -> egui_kittest::Node<'h> {
    harness.get_by_role_and_label(egui::accesskit::Role::Slider, label)
}

#[test]
fn training_advances_and_the_loss_falls() {
    let mut harness = harness(paused());
    harness.run_steps(2);
    assert_eq!(steps(&harness), 0, "paused at start");
    let initial = total_loss(&harness);

    harness.get_by_label("Train").click();
    harness.run_steps(40);
    let after = steps(&harness);
    assert!(after >= 40, "one step per frame at least, got {after}");
    assert!(harness.state().state.settings.running);
    let trained = total_loss(&harness);
    assert!(
        trained < 0.8 * initial,
        "loss should fall: {initial:.4e} -> {trained:.4e}"
    );

    harness.get_by_label("Pause").click();
    harness.run_steps(2);
    let paused_at = steps(&harness);
    harness.run_steps(3);
    assert_eq!(steps(&harness), paused_at, "no training while paused");

    harness.get_by_label("Step").click();
    harness.run_steps(1);
    assert_eq!(steps(&harness), paused_at + 1, "a single step");

    harness.get_by_label("Reset").click();
    harness.run_steps(1);
    assert_eq!(steps(&harness), 0, "reset re-initialises");
    assert_eq!(total_loss(&harness), initial, "same seed, same start");
}

#[test]
fn a_slider_change_reaches_the_trainer() {
    let mut harness = harness(paused());
    harness.run_steps(1);
    slider(&harness, "c").set_value_accesskit(0.3);
    harness.run_steps(2);
    assert_eq!(harness.state().state.settings.design.c, 0.3);
    assert_eq!(
        trainer(&harness).design().c,
        0.3,
        "the trainer trains the new design"
    );

    slider(&harness, "J1").set_value_accesskit(1.0);
    harness.run_steps(2);
    assert_eq!(trainer(&harness).design().j1[(0, 0)], 1.0);
}

#[test]
fn an_infeasible_design_is_refused_with_a_message() {
    let mut harness = harness(paused());
    harness.run_steps(1);
    slider(&harness, "J1").set_value_accesskit(-1.0);
    harness.run_steps(2);
    let state = &harness.state().state;
    let error = state.session.design_error.clone().expect("refused");
    assert!(error.contains("I + J1 is singular"), "{error}");
    let trainer = state.session.trainer.as_ref().expect("old trainer kept");
    assert_eq!(trainer.design().j1[(0, 0)], -0.5);
    assert!(harness.query_by_label_contains("Refused").is_some());
}

#[test]
fn presets_switch_system_and_design() {
    let mut harness = harness(paused());
    harness.run_steps(1);
    harness
        .get_by_label("Double pendulum, J1 = diag(1.0), c = 0.15")
        .click();
    harness.run_steps(2);
    let state = &harness.state().state;
    assert_eq!(state.settings.system.dof(), 2);
    assert_eq!(state.settings.design.c, 0.15);
    assert_eq!(state.settings.design.j1[(1, 1)], 1.0);
    let status: serde_json::Value =
        serde_json::from_str(&nidapbc_explorer::status::status_json(state))
            .expect("status is JSON");
    assert_eq!(status["system"], "double_pendulum");
    assert!(status["loss"]["total"].as_f64().is_some());
    for key in ["steps", "elapsed_s", "fps", "design"] {
        assert!(!status[key].is_null(), "status has {key}");
    }
}

#[test]
fn slow_frames_get_a_longer_training_budget() {
    use nidapbc_explorer::budget::SLOW_FRAME_BUDGET_MS;
    use nidapbc_explorer::ExplorerState;
    let mut state = ExplorerState::new(Settings {
        train_budget_ms: 2.0,
        ..Settings::default()
    });
    // A frame that took 200 ms (software rendering): training may take as
    // long as the rest of the frame, capped.
    state.tick(0.2);
    let slow = state.session.meters.train_ms;
    assert!(
        slow >= SLOW_FRAME_BUDGET_MS,
        "trained {slow:.1} ms on a slow frame"
    );
    // Switched off, the same frames keep the 2 ms budget: one step may
    // overrun it, but not by the 38 ms the adaptation would add. Measured
    // over many frames, by the meter and by the trainer's own clock, with
    // small steps (128 points) and a bound halfway between the budget and
    // what the adaptation gives: a loaded CI machine (measured: 12 ms a
    // frame at full size, load 7 on 2 cores) stays below it, an ignored
    // switch (40 ms a frame) does not.
    state.settings.adapt_to_slow_frames = false;
    let mut small = state.settings.config.clone();
    small.points = 128;
    state.set_config(small);
    const FRAMES: u64 = 20;
    const BOUND_MS: f64 = (2.0 + SLOW_FRAME_BUDGET_MS) / 2.0;
    let trained = |state: &ExplorerState| {
        let trainer = state.session.trainer.as_ref().expect("a trainer");
        (trainer.steps(), trainer.elapsed_s())
    };
    let (steps_before, elapsed_before) = trained(&state);
    let mut meter_ms = Vec::new();
    for _ in 0..FRAMES {
        state.tick(0.2);
        meter_ms.push(state.session.meters.train_ms);
    }
    let (steps_after, elapsed_after) = trained(&state);
    let frames = FRAMES as f64;
    let meter_mean_ms = meter_ms.iter().sum::<f64>() / frames;
    let trainer_mean_ms = (elapsed_after - elapsed_before) * 1000.0 / frames;
    assert!(
        meter_mean_ms < BOUND_MS,
        "trained {meter_mean_ms:.1} ms a frame on a 2 ms budget: {meter_ms:.1?}"
    );
    assert!(
        trainer_mean_ms < BOUND_MS,
        "the trainer counted {trainer_mean_ms:.1} ms a frame on a 2 ms budget"
    );
    let advanced = steps_after - steps_before;
    assert!(
        advanced >= FRAMES,
        "a step a frame at least: {advanced} steps in {FRAMES} frames"
    );
}

#[test]
fn training_time_follows_the_rest_of_the_frame() {
    use nidapbc_explorer::budget::{FRAME_TARGET_MS, MIN_TRAIN_MS, SLOW_FRAME_BUDGET_MS};
    use nidapbc_explorer::ExplorerState;
    let mut state = ExplorerState::new(Settings {
        train_budget_ms: 8.0,
        running: false,
        ..Settings::default()
    });
    state.session.meters.train_ms = 8.0;
    let mut budget = |frame_ms: f64, cpu_ms: Option<f64>| {
        state.session.meters.frame_cpu_ms = cpu_ms;
        state.train_budget_ms(frame_ms / 1000.0)
    };
    // Without eframe's CPU measurement (first frame): the setting.
    assert_eq!(budget(16.7, None), 8.0);
    // The rest of the frame took 10 ms of CPU: 60 fps leaves 5 ms.
    assert_eq!(budget(16.7, Some(18.0)), FRAME_TARGET_MS - 10.0);
    // A light frame: the setting caps it.
    assert_eq!(budget(16.7, Some(10.0)), 8.0);
    // A heavy one: training still advances.
    assert_eq!(budget(33.3, Some(28.0)), MIN_TRAIN_MS);
    // 33 ms only because it waited for vsync: not slow (no 30 fps lock-in).
    assert_eq!(budget(33.3, Some(18.0)), 5.0);
    // Drawing is slow outside our CPU time (software WebGL): train longer.
    assert_eq!(budget(150.0, Some(23.0)), SLOW_FRAME_BUDGET_MS);
    // Our own CPU is slow: as long as the rest of the frame took.
    assert_eq!(budget(38.0, Some(38.0)), 30.0);
    // Switched off: the setting, whatever the frame.
    state.settings.adapt_to_slow_frames = false;
    state.session.meters.frame_cpu_ms = Some(18.0);
    assert_eq!(state.train_budget_ms(0.15), 8.0);

    // Background analysis: a little beside training, more when paused.
    use nidapbc_explorer::budget::{ANALYSIS_MS, SLOW_FRAME_ANALYSIS_MS};
    state.settings.adapt_to_slow_frames = true;
    state.session.meters.frame_cpu_ms = Some(18.0);
    assert_eq!(state.analysis_budget_ms(0.0167), SLOW_FRAME_ANALYSIS_MS);
    state.settings.running = true;
    assert_eq!(state.analysis_budget_ms(0.0167), ANALYSIS_MS);
    assert_eq!(state.analysis_budget_ms(0.15), SLOW_FRAME_ANALYSIS_MS);
}

#[test]
fn quick_size_makes_the_double_pendulum_light_and_full_restores_it() {
    let mut harness = harness(paused());
    harness.run_steps(2);
    harness.get_by_label("Double pendulum").click();
    harness.run_steps(2);
    let config = |harness: &Harness<'_, ExplorerApp>| {
        let trainer = trainer(harness);
        (
            trainer.config().points,
            trainer.config().net.hidden.clone(),
            trainer.system().dof(),
        )
    };
    // Gauss-Newton's full size is the paper's 3x20 on 1,024 points.
    assert_eq!(config(&harness), (1024, vec![20, 20, 20], 2));

    harness.get_by_label("quick (3x20, 256 points)").click();
    harness.run_steps(2);
    assert_eq!(config(&harness), (256, vec![20, 20, 20], 2));
    harness.get_by_label("Step").click();
    harness.run_steps(2);
    assert_eq!(steps(&harness), 1, "the quick trainer trains");

    harness.get_by_label("full (3x20, 1024 points)").click();
    harness.run_steps(2);
    assert_eq!(config(&harness), (1024, vec![20, 20, 20], 2));

    // L-BFGS at the full size brings its own full size (3x32), and back.
    harness.get_by_label("L-BFGS").click();
    harness.run_steps(2);
    assert_eq!(config(&harness), (1024, vec![32, 32, 32], 2));
    assert_eq!(
        trainer(&harness).config().schedule.optimizer,
        Optimizer::AdamLbfgs
    );
    harness.get_by_label("Gauss-Newton").click();
    harness.run_steps(2);
    assert_eq!(config(&harness), (1024, vec![20, 20, 20], 2));
    assert_eq!(
        trainer(&harness).config().schedule.optimizer,
        Optimizer::GaussNewton
    );
}

#[test]
fn the_torque_limit_control_saturates_both_runs() {
    let mut harness = harness(paused());
    harness.run_steps(1);
    harness.get_by_label("torque limit").click();
    harness.run_steps(2);
    let state = &harness.state().state;
    assert_eq!(state.settings.torque_limit, Some(15.0), "the default limit");
    assert_eq!(state.session.animation.torque_limit, Some(15.0));
    // A limit the pendulum needs more than: every recorded torque sits
    // within it, and some on it.
    harness.state_mut().state.set_torque_limit(Some(2.0));
    // The neural pendulum moves once a live check has judged its model
    // (here the untrained one: training is paused).
    let start = std::time::Instant::now();
    while harness
        .state()
        .state
        .session
        .animation
        .checked_at_step
        .is_none()
    {
        harness.state_mut().state.tick(0.0);
        assert!(
            start.elapsed() < std::time::Duration::from_secs(60),
            "a live check of the paused model arrives"
        );
    }
    harness.state_mut().state.restart_animation();
    for _ in 0..30 {
        harness.state_mut().state.tick(0.05);
    }
    let animation = &harness.state().state.session.animation;
    for run in [&animation.neural, &animation.baseline] {
        assert!(run.samples.len() > 5, "both runs recorded samples");
        for sample in &run.samples {
            assert!(
                sample.u.iter().all(|u| u.abs() <= 2.0 + 1e-12),
                "{:?}",
                sample.u
            );
        }
    }
    let (neural, baseline) = animation.saturated_share();
    assert!(neural > 0.0 && baseline > 0.0, "{neural} {baseline}");
    // Off again: no limit anywhere.
    harness.get_by_label("torque limit").click();
    harness.run_steps(2);
    assert_eq!(harness.state().state.settings.torque_limit, None);
    assert_eq!(harness.state().state.session.animation.torque_limit, None);
}

#[test]
fn the_basin_view_and_the_region_estimate_reach_the_state() {
    use nidapbc_session::slice::MapKind;
    let mut harness = harness(paused());
    harness.run_steps(1);
    harness.get_by_label("torque limit").click();
    harness.run_steps(1);
    harness.get_by_label("basins").click();
    harness.run_steps(1);
    assert_eq!(harness.state().state.settings.map_kind, MapKind::Basin);
    // The engine computes them in the background, a little every frame.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(300);
    let ready = |harness: &Harness<'_, ExplorerApp>| {
        let analysis = &harness.state().state.session.analysis;
        let basin = analysis.map.as_ref().is_some_and(|m| m.basin.is_some());
        let region = analysis
            .region
            .as_ref()
            .is_some_and(|r| r.torque_limit == Some(15.0));
        basin && region
    };
    while !ready(&harness) && std::time::Instant::now() < deadline {
        harness.step();
    }
    assert!(ready(&harness), "the basins and the region estimate arrive");
    harness.run_steps(2);
    let analysis = &harness.state().state.session.analysis;
    let basin = analysis
        .map
        .as_ref()
        .and_then(|m| m.basin.as_ref())
        .expect("basins");
    assert_eq!(basin.neural.len(), basin.per_axis * basin.per_axis);
    // 15 N·m holds the pendulum (9.81 N·m of gravity at x*): the baseline
    // reaches x* from most of the slice.
    let (_, baseline) = basin.fractions();
    assert!(baseline > 0.5, "{baseline}");
    let region = analysis.region.as_ref().expect("region");
    assert!(region.report.baseline.level > region.report.baseline.star_level);
    assert!(harness.query_by_label_contains("Basins at step").is_some());
    assert!(harness
        .query_by_label_contains("Lyapunov region estimate")
        .is_some());
    // Back to the energy: the maps leave the basins out again.
    harness.get_by_label("H_d").click();
    harness.run_steps(1);
    assert_eq!(harness.state().state.settings.map_kind, MapKind::Energy);
}

#[test]
fn the_closed_loop_rate_control_reaches_the_trainer() {
    let mut harness = harness(paused());
    harness.run_steps(1);
    assert_eq!(trainer(&harness).design().rate, None, "off by default");
    harness.get_by_label("closed-loop rate").click();
    harness.run_steps(3);
    assert_eq!(harness.state().state.settings.design.rate, Some(1.0));
    assert_eq!(trainer(&harness).design().rate, Some(1.0));
    // It is part of the loss now: the rate residual has a value.
    let before = trainer(&harness).model();
    harness.get_by_label("Step").click();
    harness.run_steps(3);
    let view = trainer(&harness);
    let after = view.model();
    let terms = view.last_terms();
    let lambda = view.design().lambda;
    let sum = terms.damping
        + terms.harmonic
        + terms.eq
        + terms.lyap
        + terms.matching
        + lambda * terms.comp
        + terms.rate;
    assert!(
        (terms.total - sum).abs() <= 1e-12 * terms.total.abs().max(1.0),
        "the total includes the rate term: {terms:?}"
    );
    // The hinge max{0, c_cl + ρ}, ρ = max Re σ(F_d ∇²H_d)(x*), computed
    // apart from the loss, of the weights the step's loss was taken at
    // (those before the step, or the accepted ones after it).
    let hinge = |model: &nidapbc_core::model::TrainedModel| {
        let mut evaluator = model.evaluator();
        let x_star = model.design.x_star();
        let product = evaluator.f_d(&x_star) * evaluator.desired_energy(&x_star).h_d_hess;
        let rho = product
            .complex_eigenvalues()
            .iter()
            .map(|e| e.re)
            .fold(f64::NEG_INFINITY, f64::max);
        (1.0 + rho).max(0.0)
    };
    let (hinge_before, hinge_after) = (hinge(&before), hinge(&after));
    assert!(
        [hinge_before, hinge_after]
            .iter()
            .any(|h| (terms.rate - h).abs() <= 1e-9 * (1.0 + h)),
        "the rate term {} is the hinge of the weights before ({hinge_before}) or after ({hinge_after}) the step",
        terms.rate
    );
    harness.get_by_label("closed-loop rate").click();
    harness.run_steps(3);
    assert_eq!(trainer(&harness).design().rate, None);
}
