//! The underactuated loss curve: each term of SPEC §9's loss against the
//! Gauss–Newton iteration, log scale.

use egui::{Color32, Ui};
use egui_plot::{Legend, Line, Plot, PlotPoints};

use nidapbc_core::under::model::UnderTerms;

use super::super::widgets::outline_plot;
use super::UnderExplorer;

/// Most points drawn per curve.
const MAX_POINTS: usize = 1000;

type Pick = fn(&UnderTerms) -> f64;

const TERMS: [(&str, Pick, Color32); 7] = [
    ("total", |t| t.total, Color32::WHITE),
    (
        "potential",
        |t| t.potential,
        Color32::from_rgb(255, 100, 100),
    ),
    ("kinetic", |t| t.kinetic, Color32::from_rgb(80, 220, 220)),
    ("eq", |t| t.eq, Color32::from_rgb(255, 200, 60)),
    ("lyap", |t| t.lyap, Color32::from_rgb(190, 120, 255)),
    ("scale", |t| t.scale, Color32::from_rgb(120, 220, 120)),
    ("linear", |t| t.linear, Color32::from_rgb(255, 140, 200)),
];

pub fn loss_ui(ui: &mut Ui, under: &UnderExplorer) {
    ui.strong("Loss (log10) per term").on_hover_text(
        "potential: the potential matching PDE squared over the collocation points; kinetic: the kinetic PDE (learned M_d only); eq: V_d(q*) and grad V_d(q*); lyap: Hess V_d(q*) short of c; scale: M_d11(q*) (a plant file: all of M_d(q*)) off its fixed value (learned M_d only); linear: the potential PDE to first order at q* (a plant file's learned M_d)",
    );
    let history = under.history();
    if history.is_empty() {
        ui.label("No loss yet: training starts.");
        return;
    }
    let stride = history.len().div_ceil(MAX_POINTS).max(1);
    let learned = under.design.learns_inertia();
    let linear = learned && under.design.weights.linear > 0.0;
    let cell = ui.max_rect();
    let plot = Plot::new("under_loss_plot")
        .show_background(false)
        .width(cell.width())
        .height((cell.bottom() - ui.cursor().top()).max(80.0))
        .legend(Legend::default())
        .x_axis_label("iteration")
        .y_axis_formatter(|mark, _| format!("1e{:.0}", mark.value))
        .allow_scroll(false)
        .show(ui, |plot_ui| {
            for (name, pick, color) in TERMS {
                if (!learned && matches!(name, "kinetic" | "scale"))
                    || (!linear && name == "linear")
                {
                    continue;
                }
                let points: PlotPoints<'_> = history
                    .iter()
                    .step_by(stride)
                    .chain(history.last())
                    .map(|h| [h.iteration as f64, pick(&h.terms).max(1e-14).log10()])
                    .collect();
                let width = if name == "total" { 2.0 } else { 1.2 };
                plot_ui.line(Line::new(name, points).color(color).width(width));
            }
        });
    outline_plot(ui, plot.response.rect);
}
