//! What a teacher needs to see: design feasibility, warnings, trainer
//! events, and the SPEC §7 metrics computed live in the background.

use egui::{Color32, RichText, Ui};

use nidapbc_core::check::{CheckReport, GRADIENT_TOLERANCE, MATCHING_TOLERANCE};

use super::notices::Level;
use super::state::ExplorerState;
use super::widgets::plain;

const PASS: Color32 = Color32::from_rgb(90, 200, 110);
const FAIL: Color32 = Color32::from_rgb(255, 110, 90);
const WARN: Color32 = Color32::from_rgb(255, 190, 60);

fn mark(ui: &mut Ui, ok: bool, text: String) {
    let (word, color) = if ok { ("PASS", PASS) } else { ("FAIL", FAIL) };
    ui.horizontal_wrapped(|ui| {
        ui.label(RichText::new(word).color(color).strong().monospace());
        ui.label(text);
    });
}

pub fn diagnostics_ui(ui: &mut Ui, state: &mut ExplorerState) {
    ui.heading("Diagnostics");
    notices_ui(ui, state);
    ui.separator();
    feasibility_ui(ui, state);
    ui.separator();
    live_check_ui(ui, state);
}

/// Messages for the user, and a button to clear them.
fn notices_ui(ui: &mut Ui, state: &mut ExplorerState) {
    for notice in &state.session.notices {
        let color = match notice.level {
            Level::Info => ui.visuals().text_color(),
            Level::Error => FAIL,
        };
        ui.label(RichText::new(plain(&notice.text)).color(color));
    }
    if !state.session.notices.is_empty() && ui.small_button("Clear messages").clicked() {
        state.clear_notices();
    }
}

/// Whether the design is accepted, the trainer's warnings and events.
fn feasibility_ui(ui: &mut Ui, state: &ExplorerState) {
    ui.strong("Design feasibility");
    match &state.session.design_error {
        Some(error) => {
            ui.label(RichText::new(plain(&format!("Refused: {error}"))).color(FAIL));
            ui.label(
                "Training is paused until the design is feasible; the last feasible model is kept.",
            );
        }
        None => {
            ui.label(RichText::new("Feasible: I + J1 is invertible").color(PASS));
        }
    }
    if let Some(trainer) = &state.session.trainer {
        for warning in trainer.warnings() {
            ui.label(RichText::new(plain(&format!("Warning: {}", warning.message))).color(WARN));
        }
        if !trainer.events().is_empty() {
            ui.separator();
            ui.strong("Training events");
            for event in trainer.events().iter().rev().take(4) {
                ui.small(plain(&format!("step {}: {event}", event.step)));
            }
        }
    }
}

/// The SPEC §7 metrics of the live check, criterion by criterion.
fn live_check_ui(ui: &mut Ui, state: &mut ExplorerState) {
    ui.horizontal(|ui| {
        ui.strong("Solved check (live)");
        let mut enabled = state.session.analysis.metrics_enabled;
        ui.checkbox(&mut enabled, "run");
        if enabled != state.session.analysis.metrics_enabled {
            state.set_live_check(enabled);
        }
    });
    if let Some(progress) = state.session.analysis.metrics_progress() {
        ui.add(egui::ProgressBar::new(progress as f32).text("computing on a snapshot…"));
    }
    let Some(live) = &state.session.analysis.metrics else {
        ui.label("Not computed yet.");
        return;
    };
    let m = &live.report;
    ui.small(format!(
        "model at step {}, {} grid points, took {:.1} s",
        live.at_step, m.grid_points, live.took_s
    ));
    mark(
        ui,
        m.matching_ok,
        format!(
            "matching RMS {:.2e} (< {MATCHING_TOLERANCE:.0e}); {:.2e} off the faces of Ω",
            m.matching_relative_rms, m.matching_interior_relative_rms
        ),
    );
    mark(
        ui,
        m.equilibrium_ok,
        format!(
            "|grad H_d(x*)| = {:.2e} (< {GRADIENT_TOLERANCE:.0e}), minimiser {:.1} cells from x*",
            m.grad_norm_at_star, m.minimiser_offset_cells
        ),
    );
    mark(
        ui,
        m.lyapunov_ok,
        format!(
            "strict minimum at x* ({} points not above), λ_min of the Hessian at x* = {:.2e}; Hessian >= 0 on {:.0}% of the grid",
            m.points_not_above_star,
            m.hessian_min_eig_at_star,
            100.0 * m.psd_fraction
        ),
    );
    mark(
        ui,
        m.closed_loop_ok,
        format!(
            "closed loop: {}/{} runs reach x*",
            m.closed_loop.iter().filter(|c| c.passed).count(),
            m.closed_loop.len()
        ),
    );
    settling_ui(ui, m);
    let verdict = if m.passed {
        RichText::new("All criteria of the solved check pass")
            .color(PASS)
            .strong()
    } else {
        RichText::new("Not solved yet").color(FAIL).strong()
    };
    ui.label(verdict);
}

/// Settling time and peak torque per closed-loop run, neural vs baseline.
fn settling_ui(ui: &mut Ui, m: &CheckReport) {
    let fmt_t = |t: Option<f64>| t.map_or("never".to_string(), |t| format!("{t:.1} s"));
    egui::CollapsingHeader::new("Settling time and peak torque: neural vs baseline")
        .default_open(true)
        .show(ui, |ui| {
            egui::Grid::new("settling").striped(true).show(ui, |ui| {
                ui.small("x0");
                ui.small("neural");
                ui.small("baseline");
                ui.small("peak |u| neural / baseline");
                ui.end_row();
                for case in &m.closed_loop {
                    let x0: Vec<String> = case.x0.iter().map(|v| format!("{v:.2}")).collect();
                    ui.small(x0.join(", "));
                    let color = if case.passed { PASS } else { FAIL };
                    ui.label(
                        RichText::new(fmt_t(case.settling_time_s))
                            .color(color)
                            .small(),
                    );
                    ui.small(fmt_t(case.baseline_settling_time_s));
                    ui.small(format!(
                        "{:.1} / {:.1} N·m",
                        case.peak_torque, case.baseline_peak_torque
                    ));
                    ui.end_row();
                }
            });
        });
}
