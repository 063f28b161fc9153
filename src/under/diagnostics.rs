//! The underactuated mode's right panel: the solved check of SPEC §9
//! (its report lines and pass or fail), and the design's refusal, if any.

use egui::{Color32, RichText, Ui};

use super::{display_text, UnderExplorer};

const PASS_COLOR: Color32 = Color32::from_rgb(120, 220, 120);
const FAIL_COLOR: Color32 = Color32::from_rgb(255, 120, 100);

pub fn diagnostics_ui(ui: &mut Ui, under: &UnderExplorer) {
    ui.heading("Solved check").on_hover_text(
        "What \"solved\" means here (docs/METHOD.md §9): matching on a held-out grid, a strict minimum at q*, M_d positive definite, a Hurwitz linearisation, and the real plant brought to x* from published initial states, beside the baseline. While training, the model is checked every 20 iterations and training stops at the first pass; a run that never passes is checked once more at its end",
    );
    if let Some(error) = &under.design_error {
        ui.label(
            RichText::new(display_text(&format!("Design refused: {error}"))).color(FAIL_COLOR),
        );
        ui.small("The last valid design keeps training.");
        ui.separator();
    }
    ui.small(format!("training on: {}", under.place_label()))
        .on_hover_text("Where the Gauss-Newton iterations and the check run: a Web Worker in the browser, a thread natively, the main thread in tests or when neither starts");
    if let Some(notice) = &under.driver_notice {
        ui.label(RichText::new(display_text(notice)).color(FAIL_COLOR));
    }
    if let Some(progress) = under.check_progress() {
        ui.label(format!("checking… {:.0} %", 100.0 * progress));
    }
    let Some(checked) = &under.report else {
        if !under.check_running() {
            ui.label(
                "No pass yet: the model is checked every 20 iterations while it trains (training stops at the first pass), and once more when training ends.",
            );
        }
        return;
    };
    let report = &checked.report;
    let (verdict, color) = if report.passed {
        ("Check passed: solved", PASS_COLOR)
    } else {
        ("Check failed: not solved", FAIL_COLOR)
    };
    ui.label(RichText::new(verdict).strong().color(color));
    ui.small(format!("at iteration {}", checked.at_iteration));
    if let Some(seconds) = under.seconds_to_pass {
        ui.small(format!("passed {seconds:.1} s after training started"));
    }
    ui.separator();
    for line in report.lines() {
        let color = if line.starts_with("FAIL") || line == "NOT SOLVED" {
            FAIL_COLOR
        } else {
            ui.visuals().text_color()
        };
        ui.label(
            RichText::new(display_text(&line))
                .monospace()
                .size(11.0)
                .color(color),
        );
    }
}
