//! What the UI tests share: a harness that drives the whole app, and
//! readings of its trainer.

// Each test file uses its own part of this: what one leaves unused is
// dead code there and not in another, so no `expect` fits (inner
// attributes are exempt from `allow_attributes`).
#![allow(dead_code, reason = "each test file uses its own part of this")]

use egui_kittest::Harness;
use nidapbc_explorer::trainer_view::TrainerView;
use nidapbc_explorer::{ExplorerApp, ExplorerState, Settings};

/// The app with these settings in a 1400 × 900 window, one `ui_root` per
/// frame.
pub fn harness(settings: Settings) -> Harness<'static, ExplorerApp> {
    harness_from(ExplorerState::new(settings))
}

/// The app from `state` in the same window.
pub fn harness_from(state: ExplorerState) -> Harness<'static, ExplorerApp> {
    Harness::builder()
        .with_size(egui::vec2(1400.0, 900.0))
        .with_accessibility_check(false)
        .build_ui_state(
            |ui, app: &mut ExplorerApp| app.ui_root(ui),
            ExplorerApp::from_state(state),
        )
}

/// The default settings, paused, with a small training budget.
pub fn paused() -> Settings {
    Settings {
        running: false,
        train_budget_ms: 4.0,
        ..Settings::default()
    }
}

/// The app's trainer, if it has one.
pub fn maybe_trainer<'h>(harness: &'h Harness<'_, ExplorerApp>) -> Option<&'h TrainerView> {
    harness.state().state.session.trainer.as_ref()
}

pub fn trainer<'h>(harness: &'h Harness<'_, ExplorerApp>) -> &'h TrainerView {
    maybe_trainer(harness).expect("a trainer")
}

/// Training steps so far.
pub fn steps(harness: &Harness<'_, ExplorerApp>) -> u64 {
    trainer(harness).steps()
}

/// The last total loss (NaN without a trainer).
pub fn total_loss(harness: &Harness<'_, ExplorerApp>) -> f64 {
    maybe_trainer(harness).map_or(f64::NAN, |t| t.last_terms().total)
}
