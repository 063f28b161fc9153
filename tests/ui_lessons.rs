//! UI tests of the guided lessons and the Method window: the lessons are
//! walked with their Next and Back buttons and each step's state checked;
//! every lesson's link loads the same settings as the walk.

mod common;

use common::{harness_from, paused, steps, total_loss, trainer};
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use nidapbc_explorer::lessons::LESSONS;
use nidapbc_explorer::share::{lesson_fragment, lesson_from_fragment};
use nidapbc_explorer::{ExplorerApp, ExplorerState, Settings};
use nidapbc_session::slice::{MapKind, Slice};

/// Frames of training where a lesson's loss must fall (4 ms each).
const TRAINING_FRAMES: usize = 40;

/// Clicks, then runs the frames a new window needs to show (the click, its
/// sizing pass, the first drawn frame).
fn click(harness: &mut Harness<'_, ExplorerApp>, label: &str) {
    harness.get_by_label(label).click();
    harness.run_steps(3);
}

fn settings(harness: &Harness<'_, ExplorerApp>) -> Settings {
    harness.state().state.settings.clone()
}

/// The open lesson's heading is on screen.
fn assert_lesson_shown(harness: &Harness<'_, ExplorerApp>, number: usize) {
    let heading = format!("Lesson {number} of {}", LESSONS.len());
    assert!(
        harness.query_by_label_contains(&heading).is_some(),
        "no '{heading}' on screen"
    );
}

/// Trains for a while and checks that the loss really falls.
fn assert_training_reduces_the_loss(harness: &mut Harness<'_, ExplorerApp>, what: &str) {
    assert!(settings(harness).running, "{what}: the lesson trains");
    let (start_steps, start_loss) = (steps(harness), total_loss(harness));
    harness.run_steps(TRAINING_FRAMES);
    let (end_steps, end_loss) = (steps(harness), total_loss(harness));
    assert!(end_steps > start_steps, "{what}: no training steps");
    assert!(
        end_loss < 0.9 * start_loss,
        "{what}: the loss should fall: {start_loss:.4e} -> {end_loss:.4e}"
    );
}

fn assert_j1_diagonal(harness: &Harness<'_, ExplorerApp>, expected: &[f64]) {
    let design = &harness.state().state.settings.design;
    for (i, value) in expected.iter().enumerate() {
        assert_eq!(design.j1[(i, i)], *value, "settings J1[{i},{i}]");
        assert_eq!(
            trainer(harness).design().j1[(i, i)],
            *value,
            "trained J1[{i},{i}]"
        );
    }
}

#[test]
fn the_lessons_walk_through_with_next_and_back() {
    let mut harness = harness_from(ExplorerState::new(paused()));
    harness.run_steps(1);
    assert!(harness.query_by_label_contains("Lesson 1 of").is_none());
    click(&mut harness, "Lessons");

    // 1: the pendulum preset, neural against baseline; it trains.
    assert_lesson_shown(&harness, 1);
    assert_eq!(settings(&harness).system.dof(), 1);
    assert_j1_diagonal(&harness, &[-0.5]);
    assert_eq!(trainer(&harness).design().c, 0.4);
    assert_eq!(settings(&harness).map_kind, MapKind::Energy);
    assert_training_reduces_the_loss(&mut harness, "lesson 1");

    // 2: J1 = 1.0, the inertia halved; it trains from the seed.
    let lesson_1_steps = steps(&harness);
    click(&mut harness, "Next");
    assert_lesson_shown(&harness, 2);
    assert_j1_diagonal(&harness, &[1.0]);
    assert_eq!(trainer(&harness).design().c, 0.4);
    assert!(steps(&harness) < lesson_1_steps, "a new run");
    assert_training_reduces_the_loss(&mut harness, "lesson 2");

    // 3: c = 1.0 beyond the Lyapunov bound 0.5: trained, warned, and the
    // loss cannot reach zero (the residuals' compromise is near 0.45).
    click(&mut harness, "Next");
    assert_lesson_shown(&harness, 3);
    assert_j1_diagonal(&harness, &[1.0]);
    assert_eq!(settings(&harness).design.c, 1.0);
    assert_eq!(trainer(&harness).design().c, 1.0);
    assert_eq!(settings(&harness).map_kind, MapKind::Lyapunov);
    assert!(harness.state().state.session.design_error.is_none());
    assert!(harness
        .query_by_label_contains("f_lyap and f_matching conflict")
        .is_some());
    harness.run_steps(TRAINING_FRAMES);
    let floor = total_loss(&harness);
    assert!(floor > 0.3, "an unreachable c leaves a loss: {floor:.3e}");

    // 4: J1 = -1 refused with its message; the J1 = -0.5 trainer is kept
    // and does not train.
    click(&mut harness, "Next");
    assert_lesson_shown(&harness, 4);
    let state = &harness.state().state;
    assert_eq!(state.settings.design.j1[(0, 0)], -1.0);
    let error = state.session.design_error.clone().expect("refused");
    assert!(error.contains("I + J1 is singular"), "{error}");
    assert_eq!(
        trainer(&harness).design().j1[(0, 0)],
        -0.5,
        "old trainer kept"
    );
    // The message in Diagnostics (the lesson's caption quotes its start).
    assert!(harness
        .query_by_label_contains("Refused: infeasible design: I + J1 is singular (det")
        .is_some());
    let kept_at = steps(&harness);
    harness.run_steps(5);
    assert_eq!(steps(&harness), kept_at, "no training on a refused design");

    // 5: the double pendulum preset, on the (q1, p1) slice; it trains.
    click(&mut harness, "Next");
    assert_lesson_shown(&harness, 5);
    assert!(harness.state().state.session.design_error.is_none());
    assert_eq!(settings(&harness).system.dof(), 2);
    assert_eq!(trainer(&harness).system().dof(), 2);
    assert_j1_diagonal(&harness, &[1.0, 1.0]);
    assert_eq!(trainer(&harness).design().c, 0.15);
    assert_eq!(settings(&harness).slice, Slice::Q1P1);
    assert_eq!(settings(&harness).map_kind, MapKind::Energy);
    assert_training_reduces_the_loss(&mut harness, "lesson 5");

    // 6: a J1 without a matching solution, warned, on the matching map.
    click(&mut harness, "Next");
    assert_lesson_shown(&harness, 6);
    assert_j1_diagonal(&harness, &[-0.5, 1.0]);
    assert_eq!(trainer(&harness).design().c, 0.15);
    assert_eq!(settings(&harness).map_kind, MapKind::Matching);
    assert_eq!(settings(&harness).slice, Slice::Q1P1);
    assert!(harness
        .query_by_label_contains("is not symmetric (relative asymmetry")
        .is_some());

    // 7: the pendulum again, on the basins map.
    click(&mut harness, "Next");
    assert_lesson_shown(&harness, 7);
    assert_eq!(settings(&harness).system.dof(), 1);
    assert_j1_diagonal(&harness, &[1.0]);
    assert_eq!(settings(&harness).map_kind, MapKind::Basin);

    // 8: a plant of one's own: the torsion-spring pendulum, a plant file,
    // in the plant editor; it trains.
    click(&mut harness, "Next");
    assert_lesson_shown(&harness, 8);
    let plant = settings(&harness).system.file_plant().clone();
    assert_eq!(plant.name(), "Pendulum on a torsion spring");
    assert!(
        trainer(&harness).system().file_plant().name() == "Pendulum on a torsion spring",
        "the trainer trains the plant file"
    );
    assert!(
        harness.state().state.session.plant_editor.is_some(),
        "the plant editor is open"
    );
    assert!(harness.query_by_label("Plant editor").is_some());
    assert!(harness.query_by_label_contains("Valid: n = 1").is_some());
    assert_training_reduces_the_loss(&mut harness, "lesson 8");

    // 9: the acrobot against LQR, in the underactuated mode, training.
    click(&mut harness, "Next");
    assert_lesson_shown(&harness, 9);
    assert_acrobot_trains(&mut harness);

    // 10: the pendulum on a real plant, back in the paper's mode.
    click(&mut harness, "Next");
    assert_lesson_shown(&harness, 10);
    assert_lesson_ten_runs_on_a_real_plant(&mut harness);

    assert_the_last_lessons_walk_back(&mut harness);
}

/// The last lesson has no next; Back goes to lesson 9 again (the
/// acrobot), and to 8, in the paper's mode and on the model's plant.
fn assert_the_last_lessons_walk_back(harness: &mut Harness<'_, ExplorerApp>) {
    click(harness, "Next");
    assert_lesson_shown(harness, 10);
    click(harness, "Back");
    assert_lesson_shown(harness, 9);
    assert_eq!(under_title(harness).as_deref(), Some("Acrobot"), "again");
    click(harness, "Back");
    assert_lesson_shown(harness, 8);
    assert_eq!(under_title(harness), None, "the underactuated mode closed");
    assert!(settings(harness).real_plant.is_none(), "the model's plant");
    assert!(settings(harness).running, "the paper's plant trains again");
}

/// Lesson 10: the pendulum `J1 = 1` trains in the paper's mode, and the
/// closed loop runs on a real plant of ±5 %, said under the panel.
fn assert_lesson_ten_runs_on_a_real_plant(harness: &mut Harness<'_, ExplorerApp>) {
    assert_eq!(under_title(harness), None, "the underactuated mode closed");
    assert_eq!(settings(harness).system.dof(), 1, "the pendulum");
    assert_j1_diagonal(harness, &[1.0]);
    assert_eq!(
        settings(harness).real_plant.as_ref().map(|r| r.delta),
        Some(0.05),
        "the lesson's mismatch"
    );
    harness.run_steps(3);
    let real = harness.state().state.session.animation.real_loop().cloned();
    assert!(
        matches!(real, Some(Ok(_))),
        "the animation's real plant: {real:?}"
    );
    assert!(
        harness
            .query_by_label_contains("the controllers keep the model")
            .is_some(),
        "the panel says which plant moves"
    );
    assert_training_reduces_the_loss(harness, "lesson 10");
}

/// The underactuated plant open, by its title (`None`: the paper's mode).
fn under_title(harness: &Harness<'_, ExplorerApp>) -> Option<String> {
    let mode = &harness.state().state.session.mode;
    mode.under().map(|under| under.plant.title())
}

/// The acrobot is open with LQR as its baseline, and Gauss-Newton iterates.
fn assert_acrobot_trains(harness: &mut Harness<'_, ExplorerApp>) {
    assert_eq!(
        under_title(harness).as_deref(),
        Some("Acrobot"),
        "the acrobot is open"
    );
    assert!(
        harness
            .query_by_label("Closed loop: neural against LQR")
            .is_some(),
        "the animation with LQR as its baseline"
    );
    let iterations = |h: &Harness<'_, ExplorerApp>| {
        h.state()
            .state
            .session
            .mode
            .under()
            .map_or(0, |u| u.iterations())
    };
    let first = iterations(harness);
    let start = std::time::Instant::now();
    while iterations(harness) < first + 3 {
        harness.run_steps(5);
        assert!(start.elapsed().as_secs() < 120, "the acrobot trains");
    }
}

/// `#lesson=N` → lesson index → the settings the walk with Next reaches.
#[test]
fn every_lesson_link_loads_the_lessons_settings() {
    let mut harness = harness_from(ExplorerState::new(paused()));
    harness.run_steps(1);
    click(&mut harness, "Lessons");
    for index in 0..LESSONS.len() {
        if index > 0 {
            click(&mut harness, "Next");
        }
        assert_lesson_shown(&harness, index + 1);
        let fragment = format!("#{}", lesson_fragment(index));
        assert_eq!(fragment, format!("#lesson={}", index + 1));
        let parsed = lesson_from_fragment(&fragment).expect("a lesson link");
        assert_eq!(parsed, Some(index), "{fragment}");
        let mut linked = ExplorerState::new(paused());
        linked.start_lesson(index);
        assert_eq!(linked.settings, settings(&harness), "{fragment}");
        assert_eq!(
            linked.session.design_error,
            harness.state().state.session.design_error,
            "{fragment}"
        );
        assert_eq!(
            linked.session.mode.under().map(|u| u.plant.title()),
            under_title(&harness),
            "{fragment}: the same mode and plant"
        );
    }
}

/// A lesson started before the first frame (by a link) shows its window.
#[test]
fn a_lesson_from_a_link_opens_its_window() {
    let mut state = ExplorerState::new(paused());
    let index = lesson_from_fragment("#lesson=4")
        .expect("a lesson link")
        .expect("lesson 4");
    state.start_lesson(index);
    let mut harness = harness_from(state);
    harness.run_steps(2);
    assert_lesson_shown(&harness, 4);
    let error = harness.state().state.session.design_error.clone();
    assert!(error.is_some_and(|e| e.contains("I + J1 is singular")));
    // Closed by its button, it stays closed; "Lessons" opens it again.
    click(&mut harness, "Lessons");
    assert!(harness.query_by_label_contains("Lesson 4 of").is_none());
    click(&mut harness, "Lessons");
    assert_lesson_shown(&harness, 4);
}

#[test]
fn the_method_window_shows_the_equations() {
    let mut harness = harness_from(ExplorerState::new(paused()));
    harness.run_steps(1);
    assert!(harness
        .query_by_label_contains("The method: Neural IDA-PBC")
        .is_none());
    click(&mut harness, "Method");
    for text in [
        "The method: Neural IDA-PBC",
        "H(q, p) = ½ p⊤ M(q)⁻¹ p + U(q)",
        "(I + J1) ∂H_d/∂p = ∂H/∂p",
        "H_d(x) = H(x) + H_a(θ; x)",
        "u(x) = −(I + J1)⊤ ∂H_d/∂q",
        "f_lyap = mean",
        "What \"solved\" means",
    ] {
        assert!(
            harness.query_by_label_contains(text).is_some(),
            "'{text}' not in the Method window"
        );
    }
    click(&mut harness, "Method");
    assert!(harness
        .query_by_label_contains("The method: Neural IDA-PBC")
        .is_none());
}
