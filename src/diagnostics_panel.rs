//! What a teacher needs to see: design feasibility, warnings, trainer
//! events, and the solved check computed live in the background.

use egui::{Color32, RichText, Ui};

use nidapbc_core::check::full::{CheckConfig, CheckReport};
use nidapbc_core::check::verdict::{FINAL_STATE_TOLERANCE, GRADIENT_TOLERANCE, MATCHING_TOLERANCE};
use nidapbc_core::region::RegionLimit;
use nidapbc_session::analysis::LiveCheck;

use super::analysis::AnalysisView;
use super::notices::Level;
use super::state::ExplorerState;
use super::widgets::plain;

const PASS: Color32 = Color32::from_rgb(90, 200, 110);
const FAIL: Color32 = Color32::from_rgb(255, 110, 90);
const WARN: Color32 = Color32::from_rgb(255, 190, 60);

/// One criterion of the solved check: PASS or FAIL, its line, and what it
/// means on hover.
fn mark(ui: &mut Ui, ok: bool, text: String, hover: &str) {
    let (word, color) = if ok { ("PASS", PASS) } else { ("FAIL", FAIL) };
    ui.horizontal_wrapped(|ui| {
        ui.label(RichText::new(word).color(color).strong().monospace())
            .on_hover_text(hover);
        ui.label(text).on_hover_text(hover);
    });
}

/// A fraction as a percentage, readable from 100 % down to 1e-6 %.
fn percent(fraction: f64) -> String {
    let value = 100.0 * fraction;
    if value == 0.0 || value.abs() >= 0.01 {
        format!("{value:.2} %")
    } else {
        format!("{value:.1e} %")
    }
}

pub fn diagnostics_ui(ui: &mut Ui, state: &mut ExplorerState) {
    ui.heading("Diagnostics").on_hover_text(
        "What can be said about the design and the model: messages, whether the design can work, what the trainer did, and the solved check",
    );
    design_change_ui(ui, state);
    notices_ui(ui, state);
    ui.separator();
    feasibility_ui(ui, state);
    ui.separator();
    live_check_ui(ui, state);
    ui.separator();
    region_ui(ui, state);
    crate::real_plant_ui::robustness_ui(ui, state);
}

/// After a design change: re-solving (for how long), or solved and how soon.
fn design_change_ui(ui: &mut Ui, state: &ExplorerState) {
    let Some(change) = state.session.design_change else {
        return;
    };
    let hover = "From the design change to the first live solved check of the new design that passes; training then goes on quietly (a quarter of the pace)";
    match change.solved_after_s {
        Some(seconds) => {
            ui.label(
                RichText::new(format!("Solved {seconds:.1} s after the design change"))
                    .color(PASS)
                    .strong()
                    .size(16.0),
            )
            .on_hover_text(hover);
        }
        None if state.session.design_error.is_none() => {
            ui.label(
                RichText::new(format!(
                    "Solving the new design… {:.1} s",
                    change.at.elapsed().as_secs_f64()
                ))
                .strong(),
            )
            .on_hover_text(hover);
        }
        None => {}
    }
}

/// What the Lyapunov region estimate says, neural against baseline.
fn region_ui(ui: &mut Ui, state: &ExplorerState) {
    ui.strong("Lyapunov region estimate")
        .on_hover_text(REGION_HOVER);
    if let Some(progress) = state.session.analysis.region_progress() {
        ui.add(egui::ProgressBar::new(progress as f32).text("estimating on a snapshot…"))
            .on_hover_text("It follows each live check, on the same kind of snapshot of the model");
    }
    let Some(live) = &state.session.analysis.region else {
        ui.label(if state.session.analysis.metrics_enabled {
            "Not estimated yet."
        } else {
            "Runs with the live check (switched off)."
        });
        return;
    };
    let limit = live
        .torque_limit
        .map_or("no torque limit".to_string(), |u| {
            format!("torque limit {u} N·m")
        });
    ui.small(format!(
        "model at step {}, {} grid points per axis, {limit}, took {:.1} s",
        live.at_step, live.report.neural.grid_per_axis, live.took_s
    ))
    .on_hover_text("Which snapshot of the model and which torque limit the estimate is of");
    for estimate in [&live.report.neural, &live.report.baseline] {
        let stop = match estimate.limited_by {
            RegionLimit::Boundary => "reaches the boundary of Ω",
            RegionLimit::EnergyIncrease => "stops where H_d would rise",
            RegionLimit::NotFinite => "stops where H_d is not finite",
        };
        let text = format!(
            "{}: level {:.3}, {} of Ω, {}/{} of the check's initial states inside, {stop}; runs from its edge: {}/{} stay inside, {}/{} reach x*",
            estimate.controller.name(),
            estimate.level,
            percent(estimate.volume_fraction),
            estimate.initial_inside,
            estimate.initial_states,
            estimate.edge_runs_stayed,
            estimate.edge_runs,
            estimate.edge_runs_settled,
            estimate.edge_runs,
        );
        let color = if estimate.verified() { PASS } else { WARN };
        ui.label(RichText::new(text).color(color).small())
            .on_hover_text(REGION_HOVER);
    }
}

const REGION_HOVER: &str = "The largest level l such that the part of {H_d ≤ l} around x* stays inside Ω and H_d does not rise along the real closed loop (dH_d/dt ≤ 0, with the torque limit if set) at any point of a grid finer than the check's, or, where it does (where matching or the torque limit falls short), is lower again 0.5 s later; then tested by closed-loop runs from its edge. Drawn over the map (red: neural; dashed white: baseline). What it does say: if the grid is fine enough, a run that starts inside stays inside and, as the damping acts on every momentum, ends at x*. What it does not prove: nothing is checked between the grid points, and the runs from the edge are samples. Outside it the controller may still work (see the basins): H_d just does not show it";

/// Messages for the user, and a button to clear them.
fn notices_ui(ui: &mut Ui, state: &mut ExplorerState) {
    for notice in &state.session.notices {
        let color = match notice.level {
            Level::Info => ui.visuals().text_color(),
            Level::Error => FAIL,
        };
        ui.label(RichText::new(plain(&notice.text)).color(color))
            .on_hover_text("A message about something you did (the last four are kept)");
    }
    if !state.session.notices.is_empty()
        && ui
            .small_button("Clear messages")
            .on_hover_text("Removes the messages above")
            .clicked()
    {
        state.clear_notices();
    }
}

/// Whether the design is accepted, the trainer's warnings and events.
fn feasibility_ui(ui: &mut Ui, state: &ExplorerState) {
    ui.strong("Design feasibility").on_hover_text(
        "Whether the design can be trained at all (I + J1 invertible, J2 skew-symmetric, G_d positive definite, x* inside Ω, …), and warnings for what it asks that the residuals cannot deliver: a c above a reachable bound, a J1 with no matching solution",
    );
    match &state.session.design_error {
        Some(error) => {
            ui.label(RichText::new(plain(&format!("Refused: {error}"))).color(FAIL))
                .on_hover_text(
                    "The design in the controls cannot work, so it is not trained: change what the message names",
                );
            ui.label(
                "Training is paused until the design is feasible; the last feasible model is kept.",
            )
            .on_hover_text(
                "The trainer, the pendulums and the maps keep the last design that was accepted, with its weights",
            );
        }
        None => {
            ui.label(RichText::new("Feasible: I + J1 is invertible").color(PASS))
                .on_hover_text(
                    "The design is accepted: I + J1 is invertible, so the matching equation can be solved for ∂H_d/∂p, and the other conditions on the design hold",
                );
        }
    }
    if let Some(trainer) = &state.session.trainer {
        for warning in trainer.warnings() {
            ui.label(RichText::new(plain(&format!("Warning: {}", warning.message))).color(WARN))
                .on_hover_text(
                    "Something the design asks that no H_d can deliver: training goes on, but the residuals named stay above zero (Method, section 4)",
                );
        }
        if !trainer.events().is_empty() {
            ui.separator();
            ui.strong("Training events").on_hover_text(
                "What the trainer did and why, newest first: optimiser switches, rejected steps, restarts after a design change",
            );
            for event in trainer.events().iter().rev().take(4) {
                ui.small(plain(&format!("step {}: {event}", event.step)))
                    .on_hover_text("The training step it happened at, and what happened");
            }
        }
    }
}

/// What became of the snapshots after a passing one: a newer pass waiting
/// for its view, or newer checks that failed.
fn newer_snapshots_ui(ui: &mut Ui, analysis: &AnalysisView, live: &LiveCheck) {
    if !live.report.passed {
        return;
    }
    if let Some(pending) = analysis.pending_step {
        ui.small(format!(
            "A newer snapshot (step {pending}) passed too: it takes over with its maps and region estimate"
        ))
        .on_hover_text("Training polishes on after a pass; a newer passing model replaces this one once the view on screen is computed for it, so that the check, the animation, the exports and the maps are of one model");
    } else if let Some(newer) = analysis.checked_step.filter(|step| *step > live.at_step) {
        ui.small(format!(
            "Newer snapshots (to step {newer}) did not pass again: the design stays solved by this one, which the animation runs"
        ))
        .on_hover_text("Training polishes on after a pass, and a criterion near its bound (|grad H_d(x*)| near 1e-3) may cross it and back: a passing check stays until a newer one passes");
    }
}

/// The solved check (docs/METHOD.md §7), computed live, criterion by
/// criterion, each named in words.
fn live_check_ui(ui: &mut Ui, state: &mut ExplorerState) {
    ui.horizontal(|ui| {
        ui.strong("Solved check (live)").on_hover_text(
            "What \"solved\" means (Method, section 7), measured in the background on a snapshot of the model: on a grid over Ω that is not the training set, and in closed-loop runs of the real plant. Solved when all four criteria pass",
        );
        let mut enabled = state.session.analysis.metrics_enabled;
        ui.checkbox(&mut enabled, "run")
            .on_hover_text("Off: no check in the background, all the spare time goes to training");
        if enabled != state.session.analysis.metrics_enabled {
            state.set_live_check(enabled);
        }
    });
    if let Some(progress) = state.session.analysis.metrics_progress() {
        ui.add(egui::ProgressBar::new(progress as f32).text("computing on a snapshot…"))
            .on_hover_text("The check runs a few milliseconds a frame on a copy of the model; the lines below are from the previous snapshot");
    }
    let Some(live) = &state.session.analysis.metrics else {
        ui.label("Not computed yet.");
        return;
    };
    let m = &live.report;
    ui.small(format!(
        "model at step {}, {} grid points, took {:.1} s",
        live.at_step, m.grid_points, live.took_s
    ))
    .on_hover_text(
        "Which snapshot of the model these results are from; a newer one is checked next",
    );
    newer_snapshots_ui(ui, &state.session.analysis, live);
    mark(
        ui,
        m.matching_ok,
        format!(
            "Matching error (RMS, relative) < {:.0} %: {}; {} off the faces of Ω",
            100.0 * MATCHING_TOLERANCE,
            percent(m.matching_relative_rms),
            percent(m.matching_interior_relative_rms)
        ),
        "How far (I + J1) ∂H_d/∂p is from ∂H/∂p over the grid, as the RMS of the difference relative to the RMS of ∂H/∂p. Below 1 %, the controller produces (nearly) the closed loop the design asked for. Off the faces: the same without the grid points on the boundary of Ω, where the error is usually largest",
    );
    mark(
        ui,
        m.equilibrium_ok,
        format!(
            "Equilibrium at x* (|grad H_d(x*)| < {GRADIENT_TOLERANCE:.0e}, minimum of H_d within one grid cell of x*): |grad H_d(x*)| = {:.2e}, minimum {:.1} cells from x*",
            m.grad_norm_at_star, m.minimiser_offset_cells
        ),
        "x* must be where H_d is flat and lowest: its gradient there nearly zero, and the grid point where H_d is smallest at most one grid cell from x*",
    );
    mark(
        ui,
        m.lyapunov_ok,
        format!(
            "Strict minimum at x* (Lyapunov): H_d above H_d(x*) at every other grid point ({} are not), Hessian at x* positive definite (λ_min = {:.2e}); Hessian ≥ 0 on {:.0} % of the grid (reported, not required)",
            m.points_not_above_star,
            m.hessian_min_eig_at_star,
            100.0 * m.psd_fraction
        ),
        "H_d is a Lyapunov function for x* when x* is its strict minimum: every other grid point higher, and the Hessian of H_d at x* positive definite. Where H_d is convex is shown but not required",
    );
    let t_end_s = CheckConfig::default_for(state.dof()).sim.t_end_s;
    if m.closed_loop_skipped {
        mark(
            ui,
            false,
            format!("Closed loop reaches x* (within {FINAL_STATE_TOLERANCE} after {t_end_s:.0} s): not run for this snapshot"),
            "A criterion above fails, so the closed-loop runs could not make this snapshot pass: they are skipped while training, and the next snapshot is checked sooner. They run as soon as the three criteria above pass",
        );
    } else {
        mark(
            ui,
            m.closed_loop_ok,
            format!(
                "Closed loop reaches x* (within {FINAL_STATE_TOLERANCE} after {t_end_s:.0} s): {}/{} runs",
                m.closed_loop.iter().filter(|c| c.passed).count(),
                m.closed_loop.len()
            ),
            "The real plant under u(x), from initial states spread over Ω (the table below), must end close to x*. This is what the other three criteria promise, checked directly",
        );
        settling_ui(ui, m);
    }
    let verdict = if m.passed {
        RichText::new("All criteria of the solved check pass")
            .color(PASS)
            .strong()
    } else {
        RichText::new("Not solved yet").color(FAIL).strong()
    };
    ui.label(verdict)
        .on_hover_text("Solved: all four criteria pass on the same snapshot of the model");
}

/// Settling time and peak torque per closed-loop run, neural vs baseline.
fn settling_ui(ui: &mut Ui, m: &CheckReport) {
    let fmt_t = |t: Option<f64>| t.map_or("never".to_string(), |t| format!("{t:.1} s"));
    egui::CollapsingHeader::new("Settling time and peak torque: neural vs baseline")
        .default_open(true)
        .show(ui, |ui| {
            egui::Grid::new("settling").striped(true).show(ui, |ui| {
                ui.small("x0")
                    .on_hover_text("The initial state (q, p) of the run");
                ui.small("neural").on_hover_text(format!(
                    "When the neural run comes within {FINAL_STATE_TOLERANCE} of x* for good (never: it does not); green if it passes"
                ));
                ui.small("baseline").on_hover_text(
                    "The same for the baseline (potential compensation, J_a = 0)",
                );
                ui.small("peak |u| neural / baseline").on_hover_text(
                    "The largest torque each controller asks for along the run: the price of its speed",
                );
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
        })
        .header_response
        .on_hover_text(
            "Each closed-loop run of the check, neural against baseline, from the same initial state",
        );
}

#[cfg(test)]
mod tests {
    /// The default fonts draw every character of the region's text.
    #[test]
    fn the_region_text_has_glyphs() {
        let line = "neural: level 0.123, 12.0 % of Ω, 2/8 of the check's initial states inside, stops where H_d would rise; runs from its edge: 16/16 stay inside, 16/16 reach x*";
        let missing = crate::widgets::missing_glyphs(
            &[super::REGION_HOVER, line],
            &egui::FontId::proportional(13.0),
        );
        assert!(missing.is_empty(), "no glyph for {missing:?}");
    }
}
