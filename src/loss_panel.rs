//! Loss curves: every residual of SPEC §4 against the step, log scale.

use egui::{Color32, Ui};
use egui_plot::{HoverPosition, Legend, Line, Plot, PlotPoints, VLine};

use nidapbc_core::train::loss::LossTerms;

use super::state::ExplorerState;
use super::widgets::outline_plot;

/// Most points drawn per curve (longer histories are thinned).
const MAX_POINTS: usize = 1500;

type Term = (&'static str, fn(&LossTerms) -> f64, Color32);

const TERMS: [Term; 7] = [
    ("total", |t| t.total, Color32::WHITE),
    ("damping", |t| t.damping, Color32::from_rgb(102, 170, 255)),
    ("harmonic", |t| t.harmonic, Color32::from_rgb(80, 220, 220)),
    ("eq", |t| t.eq, Color32::from_rgb(255, 200, 60)),
    ("lyap", |t| t.lyap, Color32::from_rgb(190, 120, 255)),
    ("matching", |t| t.matching, Color32::from_rgb(255, 100, 100)),
    ("comp", |t| t.comp, Color32::from_rgb(120, 220, 120)),
];

pub fn loss_ui(ui: &mut Ui, state: &ExplorerState) {
    ui.strong("Loss (log10) per residual");
    let Some(trainer) = &state.session.trainer else {
        ui.label("No trainer: fix the design first.");
        return;
    };
    let history = &trainer.history;
    let stride = history.len().div_ceil(MAX_POINTS).max(1);
    let switch_step = trainer
        .events
        .iter()
        .find(|e| e.message.starts_with("switched to L-BFGS"))
        .map(|e| e.step as f64);
    let cell = ui.max_rect();
    let plot = Plot::new("loss_plot")
        .show_background(false)
        .width(cell.width())
        .height((cell.bottom() - ui.cursor().top()).max(80.0))
        .legend(Legend::default())
        .x_axis_label("step")
        .y_axis_formatter(|mark, _| format!("1e{:.0}", mark.value))
        .label_formatter(|hover| match hover {
            HoverPosition::NearDataPoint {
                plot_name,
                position,
                ..
            } => Some(format!(
                "{plot_name}\nstep {:.0}: {:.3e}",
                position.x,
                10f64.powf(position.y)
            )),
            HoverPosition::Elsewhere { .. } => None,
        })
        .allow_scroll(false)
        .show(ui, |plot_ui| {
            for (name, value, color) in TERMS {
                let points: PlotPoints = history
                    .iter()
                    .step_by(stride)
                    .chain(history.last())
                    .map(|h| [h.step as f64, value(&h.terms).max(1e-12).log10()])
                    .collect();
                let width = if name == "total" { 2.0 } else { 1.2 };
                plot_ui.line(Line::new(name, points).color(color).width(width));
            }
            if let Some(step) = switch_step {
                plot_ui.vline(VLine::new("L-BFGS from here", step).color(Color32::GRAY));
            }
        });
    outline_plot(ui, plot.response.rect);
}
