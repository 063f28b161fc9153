//! UI tests of the plant editor: it opens on the current plant, an error
//! typed into a formula appears under it with its column and keeps "Use
//! this plant" off, and a valid plant typed in trains; a plant file
//! dropped on the window fills the editor, a broken one is refused and
//! changes nothing.

mod common;

use common::{harness_from, paused, steps, trainer};
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use nidapbc_explorer::inbox::IncomingFile;
use nidapbc_explorer::{ExplorerApp, ExplorerState};

fn click(harness: &mut Harness<'_, ExplorerApp>, label: &str) {
    harness.get_by_label(label).click();
    harness.run_steps(3);
}

fn draft<'h>(
    harness: &'h mut Harness<'_, ExplorerApp>,
) -> &'h mut nidapbc_explorer::plant_draft::PlantDraft {
    harness
        .state_mut()
        .state
        .session
        .plant_editor
        .as_mut()
        .expect("the plant editor is open")
}

#[test]
fn a_plant_typed_in_the_editor_trains_and_its_errors_show_under_the_field() {
    let mut harness = harness_from(ExplorerState::new(paused()));
    harness.run_steps(1);
    click(&mut harness, "Plant editor…");
    assert!(
        harness.query_by_label_contains("Valid: n = 1").is_some(),
        "opens on the pendulum, valid"
    );

    // A pendulum on a torsion spring, from the pendulum: a parameter and a
    // term, with a typo first.
    {
        let draft = draft(&mut harness);
        draft.name = "Spring pendulum".into();
        draft.parameters.push(("k".into(), "3".into()));
        draft.potential = "m*g*l*(1 - cos(q)) + k/2*(q - q_rest)^2".into();
        draft.check();
    }
    harness.run_steps(2);
    assert!(
        harness
            .query_by_label_contains("energy.potential, column 31: unknown name `q_rest`")
            .is_some(),
        "the error under the potential, with its column"
    );
    assert!(
        harness.query_by_label_contains("Valid:").is_none(),
        "not valid while the error stands"
    );
    {
        let draft = draft(&mut harness);
        draft.potential = "m*g*l*(1 - cos(q)) + k/2*(q - pi/4)^2".into();
        draft.check();
    }
    harness.run_steps(2);
    assert!(harness.query_by_label_contains("Valid: n = 1").is_some());
    harness.state_mut().state.set_running(true);
    click(&mut harness, "Use this plant");
    assert!(
        harness.state().state.session.plant_editor.is_none(),
        "the editor closes on the plant it started"
    );
    let system = harness.state().state.settings.system.clone();
    assert!(system.paper_plant().is_none(), "a plant file of its own");
    let plant = system.file_plant();
    assert_eq!(plant.name(), "Spring pendulum");
    assert_eq!(
        plant.parameters().last(),
        Some(&("k".to_string(), 3.0)),
        "with the parameter typed"
    );
    assert_eq!(
        trainer(&harness).system(),
        &system,
        "the trainer trains the typed plant"
    );
    let start = steps(&harness);
    harness.run_steps(20);
    assert!(steps(&harness) > start, "and it trains");
}

#[test]
fn a_dropped_plant_file_fills_the_editor_and_a_broken_one_changes_nothing() {
    let mut harness = harness_from(ExplorerState::new(paused()));
    harness.run_steps(1);
    let before = harness.state().state.settings.clone();
    harness.state_mut().state.receive_file(IncomingFile {
        name: "broken.toml".into(),
        contents: Ok("name = \"x\"\ncoordinates = [\"q\"]\n[energy]\n".into()),
    });
    harness.run_steps(3);
    assert!(
        harness
            .query_by_label_contains("Could not read the plant file broken.toml")
            .is_some(),
        "refused with a message"
    );
    assert_eq!(harness.state().state.settings, before, "nothing changed");
    assert!(harness.state().state.session.plant_editor.is_none());

    harness.state_mut().state.receive_file(IncomingFile {
        name: "triple.toml".into(),
        contents: Ok(include_str!("../plants/triple_pendulum.toml").into()),
    });
    harness.run_steps(3);
    assert!(
        harness.query_by_label_contains("Valid: n = 3").is_some(),
        "the triple pendulum in the editor"
    );
    assert_eq!(
        harness.state().state.settings,
        before,
        "read into the editor, not yet used"
    );
}

/// The triple pendulum (a plant file, n = 3) from its button: the whole
/// window draws it (three links, slices on two chosen axes), it trains and
/// its loss falls.
#[test]
fn the_triple_pendulum_button_trains_a_three_link_plant() {
    let mut harness = harness_from(ExplorerState::new(paused()));
    harness.run_steps(1);
    click(&mut harness, "Triple pendulum");
    let system = harness.state().state.settings.system.clone();
    assert_eq!(system.dof(), 3, "three coordinates");
    assert_eq!(system.file_plant().name(), "Triple pendulum");
    assert_eq!(harness.state().state.settings.initial_state.len(), 6);
    harness.state_mut().state.set_running(true);
    harness.run_steps(3);
    let start = steps(&harness);
    let first = common::total_loss(&harness);
    harness.run_steps(40);
    assert!(steps(&harness) > start, "it trains");
    let last = common::total_loss(&harness);
    assert!(
        last.is_finite() && last < first,
        "the loss falls: {first} -> {last}"
    );
}

/// The editor takes underactuated plants: fewer inputs than coordinates
/// give a `G` to edit, a plant its method cannot take (the double pendulum
/// with one motor keeps q* = (π/2, π/2)) is refused with the reason and
/// the editor stays open, and the cart-pole typed from its shipped file
/// opens the underactuated mode and trains there; back in that mode the
/// editor opens on the plant on screen.
#[test]
fn an_underactuated_plant_from_the_editor_trains_in_the_underactuated_mode() {
    let mut harness = harness_from(ExplorerState::new(paused()));
    harness.run_steps(1);
    click(&mut harness, "Double pendulum");
    click(&mut harness, "Plant editor…");
    click(&mut harness, "1 input");
    assert!(
        harness
            .query_by_label_contains(
                "Valid: n = 2, 1 input, M(q) positive definite over Ω (underactuated)"
            )
            .is_some(),
        "a valid underactuated plant"
    );
    assert_eq!(
        draft(&mut harness).input_matrix,
        Some(vec![vec!["0".to_owned()], vec!["1".to_owned()]]),
        "G edits as an n × m grid"
    );
    let before = harness.state().state.settings.clone();
    click(&mut harness, "Use this plant");
    assert!(
        harness
            .query_by_label_contains("write the coordinates so that the equilibrium is q* = 0")
            .is_some(),
        "refused with the reason"
    );
    assert!(
        harness.state().state.session.plant_editor.is_some(),
        "still open"
    );
    assert!(harness.state().state.session.mode.under().is_none());
    assert_eq!(harness.state().state.settings, before, "nothing changed");

    // As "Start from: Cart-pole" does (the label is also a preset's).
    *draft(&mut harness) = nidapbc_explorer::plant_draft::PlantDraft::of(
        nidapbc_core::plant_file::shipped("cart_pole")
            .expect("shipped")
            .file(),
    );
    harness.run_steps(2);
    assert_eq!(draft(&mut harness).inputs(), Some(1), "the cart's force");
    click(&mut harness, "Use this plant");
    assert!(
        harness.state().state.session.plant_editor.is_none(),
        "closes"
    );
    let under = harness
        .state()
        .state
        .session
        .mode
        .under()
        .expect("the underactuated mode");
    assert_eq!(under.plant.title(), "Cart-pole");
    let start = under.iterations();
    let mut frames = 0;
    while harness
        .state()
        .state
        .session
        .mode
        .under()
        .is_some_and(|u| u.iterations() < start + 2)
        && frames < 600
    {
        harness.run_steps(5);
        frames += 5;
    }
    let under = harness.state().state.session.mode.under().expect("open");
    assert!(under.iterations() >= start + 2, "it trains");

    click(&mut harness, "Plant editor…");
    assert_eq!(
        draft(&mut harness).name,
        "Cart-pole",
        "the editor opens on the plant on screen"
    );
}
