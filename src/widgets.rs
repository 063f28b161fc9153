//! Small drawing helpers every panel uses.

use egui::Ui;

/// Text for the default egui fonts, which lack some mathematical signs
/// that the core's messages use.
pub fn plain(text: &str) -> String {
    text.replace("⁻¹", "^-1")
        .replace('∇', "grad ")
        .replace('⪰', ">=")
        .replace('‖', "|")
        .replace('⚠', "!")
        .replace('≈', "~")
}

/// Outlines a plot drawn without its background fill (see
/// `ExplorerApp::ui_root`).
pub fn outline_plot(ui: &Ui, rect: egui::Rect) {
    ui.painter().rect_stroke(
        rect,
        2.0,
        ui.visuals().widgets.noninteractive.bg_stroke,
        egui::StrokeKind::Inside,
    );
}
