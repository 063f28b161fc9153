//! UI test of the underactuated mode (SPEC §9): the inertia-wheel
//! pendulum trains to a passed check from its preset button, an invalid
//! M_d is refused with its reason while the last valid design stays, and
//! the ball and beam trains; then back to the paper's plants.

mod common;

use common::{harness, paused};
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use nidapbc_explorer::under::UnderExplorer;
use nidapbc_explorer::ExplorerApp;

/// Most frames to wait for the wheel's check (each trains ~6 ms).
const MAX_FRAMES_TO_PASS: usize = 1500;

fn under<'h>(harness: &'h Harness<'_, ExplorerApp>) -> &'h UnderExplorer {
    harness
        .state()
        .state
        .session
        .mode
        .under()
        .expect("the underactuated mode is open")
}

fn status(harness: &Harness<'_, ExplorerApp>) -> serde_json::Value {
    serde_json::from_str(&nidapbc_explorer::status::status_json(
        &harness.state().state,
    ))
    .expect("status JSON")
}

/// The check's column keeps its width (it shrank to its widest word,
/// about 110 px, wrapping each line of the report to 6-10 lines).
fn assert_the_check_column_keeps_its_width(harness: &Harness<'_, ExplorerApp>) {
    let column_left = harness.get_by_label("Solved check").rect().left();
    assert!(
        1400.0 - column_left >= 300.0,
        "the check's column is {:.0} px wide",
        1400.0 - column_left
    );
}

#[test]
fn the_underactuated_plants_train_from_their_presets() {
    let mut harness = harness(paused());
    harness.run_steps(1);
    assert!(
        status(&harness)["under"].is_null(),
        "no underactuated mode at start"
    );

    harness.get_by_label("Inertia-wheel pendulum").click();
    harness.run_steps(2);
    assert_eq!(under(&harness).plant.title(), "Inertia-wheel pendulum");
    let first_loss = under(&harness).first_loss();
    assert!(
        harness
            .query_by_label("Closed loop: neural against analytic")
            .is_some(),
        "the animation panel is shown"
    );

    let mut frames = 0;
    while under(&harness).check_passed() != Some(true) && frames < MAX_FRAMES_TO_PASS {
        harness.run_steps(10);
        frames += 10;
    }
    let wheel = under(&harness);
    println!(
        "wheel: passed after {frames} frames, {} iterations, {:?} s",
        wheel.iterations(),
        wheel.seconds_to_pass
    );
    assert_eq!(
        wheel.check_passed(),
        Some(true),
        "the wheel's check passes within {MAX_FRAMES_TO_PASS} frames; report: {:?}",
        wheel.report.as_ref().map(|r| r.report.lines())
    );
    assert!(
        wheel.loss() < 1e-3 * first_loss,
        "the loss fell: {first_loss:.3e} -> {:.3e}",
        wheel.loss()
    );
    let wheel_status = &status(&harness)["under"];
    assert_eq!(wheel_status["plant"], "Inertia-wheel pendulum");
    assert_eq!(wheel_status["check_passed"], true);
    assert!(wheel_status["seconds_to_pass"]
        .as_f64()
        .is_some_and(|s| s > 0.0));
    assert!(wheel.closed_loop.message.is_none(), "no blow-up");
    assert!(harness.query_by_label("Check passed: solved").is_some());
    assert_the_check_column_keeps_its_width(&harness);
    // The basins of the check, over the q-plane, replace the residual map.
    harness.get_by_label("basins").click();
    harness.run_steps(2);
    assert!(
        harness
            .query_all_by_label_contains("basins: neural")
            .next()
            .is_some(),
        "the basin map's caption gives both shares"
    );
    let report = &under(&harness).report.as_ref().expect("checked").report;
    assert_eq!(
        report.basin_neural.len(),
        report.basin_grid * report.basin_grid
    );
    // (The shares are measured, not required: far from q* the loss leaves
    // Φ(z) free, see docs/METHOD.md §9.)
    assert!(report.basin_neural.iter().any(|r| *r) && report.basin_analytic.iter().any(|r| *r));

    assert_an_indefinite_m_d_is_refused(&mut harness);

    harness.get_by_label("Ball and beam").click();
    harness.run_steps(2);
    assert_eq!(under(&harness).plant.title(), "Ball and beam");
    assert!(under(&harness).design_error.is_none());
    let start = under(&harness).first_loss();
    harness.run_steps(60);
    let beam = under(&harness);
    assert!(beam.iterations() > 0, "the ball and beam trains");
    assert!(
        beam.loss() < 0.1 * start,
        "the ball and beam's loss falls: {start:.3e} -> {:.3e}",
        beam.loss()
    );

    // The experimental learned M_d, J2 trains too (a few iterations here).
    harness.get_by_label("learned M_d, J2").click();
    harness.run_steps(3);
    let learned = under(&harness);
    assert!(learned.design.learns_inertia(), "the learned design trains");
    assert!(learned.design_error.is_none());
    let learned_start = learned.iterations();
    let learned_first_loss = learned.first_loss();
    harness.run_steps(5);
    let learned = under(&harness);
    assert!(
        learned.iterations() > learned_start,
        "the learned design goes on training"
    );
    assert!(
        learned.loss() < learned_first_loss,
        "its loss falls: {learned_first_loss:.3e} -> {:.3e}",
        learned.loss()
    );

    harness.get_by_label("Back to the paper's plants").click();
    harness.run_steps(2);
    assert!(harness.state().state.session.mode.under().is_none());
    assert!(harness.query_by_label("Pendulum, J1 = -0.5").is_some());
}

/// a1 = -1 makes M_d indefinite: refused with its reason, the last valid
/// design trains on.
fn assert_an_indefinite_m_d_is_refused(harness: &mut Harness<'_, ExplorerApp>) {
    let iterations = under(harness).iterations();
    harness
        .get_by_role_and_label(egui::accesskit::Role::SpinButton, "a1")
        .set_value_accesskit(-1.0);
    harness.run_steps(3);
    let refused = under(harness);
    let error = refused.design_error.clone().expect("the design is refused");
    assert!(error.contains("positive definite"), "the reason: {error}");
    assert!(
        harness
            .query_all_by_label_contains("must be positive definite")
            .next()
            .is_some(),
        "the reason is on screen"
    );
    assert_eq!(
        refused.design.inertia,
        nidapbc_core::under::design::UnderDesign::default_for(&refused.plant).inertia,
        "the last valid design stays"
    );
    assert_eq!(refused.iterations(), iterations, "no restart");
}

#[test]
fn a_link_names_an_underactuated_plant() {
    use nidapbc_explorer::presets::UnderPreset;
    let wheel = UnderPreset::from_fragment("#system=inertia-wheel").expect("known");
    assert_eq!(wheel.map(|p| p.id), Some("inertia-wheel"));
    let beam = UnderPreset::from_fragment("system=ball-beam").expect("known");
    assert_eq!(beam.map(|p| p.id), Some("ball-beam"));
    assert_eq!(UnderPreset::from_fragment("#lesson=2"), Ok(None));
    let cart = UnderPreset::from_fragment("#system=cart-pole").expect("known");
    assert_eq!(cart.map(|p| p.label), Some("Cart-pole"));
    let refused = UnderPreset::from_fragment("#system=segway").expect_err("unknown");
    assert!(
        refused.contains("acrobot"),
        "names the known ones: {refused}"
    );

    // Opened from the link, before any check: the check's column has the
    // width of the layout, not of its few short lines (a scroll area that
    // hugged them kept the column at its widest word, about 110 px, and the
    // report then wrapped each line to 6-10 lines).
    let mut state = nidapbc_explorer::ExplorerState::new(paused());
    state.open_underactuated(&wheel.expect("the wheel"));
    let mut harness = common::harness_from(state);
    harness.run_steps(5);
    assert_the_check_column_keeps_its_width(&harness);
}

/// An underactuated plant file dropped on the window (the cart-pole) opens
/// the underactuated mode on it, not the (fully actuated) plant editor: it
/// trains, its loss falls, and the closed loop compares with the file's
/// known solution (its check shows the LQR too).
#[test]
fn a_dropped_underactuated_plant_file_trains_in_the_underactuated_mode() {
    use nidapbc_explorer::inbox::IncomingFile;

    let mut harness = harness(paused());
    harness.run_steps(1);
    harness.state_mut().state.receive_file(IncomingFile {
        name: "cart_pole.toml".into(),
        contents: Ok(include_str!("../plants/cart_pole.toml").into()),
    });
    harness.run_steps(2);
    assert!(
        harness.state().state.session.plant_editor.is_none(),
        "not the editor"
    );
    assert_eq!(under(&harness).plant.title(), "Cart-pole");
    assert!(
        harness
            .query_by_label("Closed loop: neural against known solution")
            .is_some(),
        "the cart-pole file's baseline is its known solution"
    );
    let mut frames = 0;
    while under(&harness).iterations() < 5 && frames < 2000 {
        harness.run_steps(10);
        frames += 10;
    }
    let cart_pole = under(&harness);
    assert!(cart_pole.iterations() >= 5, "it trains");
    let (first, last) = (cart_pole.first_loss(), cart_pole.loss());
    assert!(last < first, "the loss falls: {first:e} → {last:e}");
}

/// The cart-pole and the acrobot open from their preset buttons (shipped
/// plant files), train, and are drawn (a cart on a rail, an arm) beside
/// their baselines: the cart-pole's known solution (`V_d` learned), the
/// acrobot's LQR (`M_d` learned too).
#[test]
fn the_cart_pole_and_the_acrobot_open_from_their_presets() {
    let mut harness = harness(paused());
    harness.run_steps(1);
    for (label, title, baseline, learned_m_d) in [
        ("Cart-pole", "Cart-pole", "known solution", false),
        ("Acrobot", "Acrobot", "LQR", true),
    ] {
        harness.get_by_label(label).click();
        harness.run_steps(2);
        assert_eq!(under(&harness).plant.title(), title);
        assert!(
            harness
                .query_by_label(&format!("Closed loop: neural against {baseline}"))
                .is_some(),
            "{label}: the animation with its baseline"
        );
        let first = under(&harness).iterations();
        let start = std::time::Instant::now();
        while under(&harness).iterations() < first + 3 {
            harness.run_steps(5);
            assert!(start.elapsed().as_secs() < 120, "{label} trains");
        }
        assert!(under(&harness).model.is_some(), "{label}: a model to draw");
        // The learned M_d is shown by its smallest eigenvalue over the
        // q-domain, which L Lᵀ + εI keeps at or above ε = 0.01.
        while under(&harness).maps.is_none() {
            harness.run_steps(2);
            assert!(start.elapsed().as_secs() < 120, "{label}: maps");
        }
        let maps = under(&harness).maps.as_ref().expect("maps");
        assert_eq!(maps.learned_m_d, learned_m_d, "{label}");
        if !learned_m_d {
            // The known M_d is positive definite on Ω (det = k3 cos³θ).
            assert!(
                maps.m_d_min_eig.iter().all(|v| v.is_finite() && *v > 0.0),
                "{label}: λ_min M_d"
            );
            continue;
        }
        assert!(
            maps.m_d_min_eig
                .iter()
                .all(|v| v.is_finite() && *v >= 0.01 - 1e-12),
            "{label}: λ_min M_d {:?}",
            maps.m_d_min_eig
                .iter()
                .cloned()
                .fold(f64::INFINITY, f64::min)
        );
        assert!(
            harness
                .query_all_by_label_contains("λ_min M_d (learned)")
                .next()
                .is_some(),
            "{label}: the map is titled"
        );
    }
}
