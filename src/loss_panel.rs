//! Loss curves: every residual of SPEC §4 against the step, log scale.

use egui::{Color32, Ui};
use egui_plot::{HoverPosition, Legend, Line, Plot, PlotPoints, VLine};

use nidapbc_core::train::loss::{LossTerms, Residual};
use nidapbc_core::train::trainer::TrainEvent;

use super::state::ExplorerState;
use super::widgets::outline_plot;

/// Most points drawn per curve (longer histories are thinned).
const MAX_POINTS: usize = 1500;

/// A curve: a residual, or the total (`None`), and its colour.
type Term = (Option<Residual>, Color32);

const TERMS: [Term; 7] = [
    (None, Color32::WHITE),
    (Some(Residual::Damping), Color32::from_rgb(102, 170, 255)),
    (Some(Residual::Harmonic), Color32::from_rgb(80, 220, 220)),
    (Some(Residual::Eq), Color32::from_rgb(255, 200, 60)),
    (Some(Residual::Lyap), Color32::from_rgb(190, 120, 255)),
    (Some(Residual::Matching), Color32::from_rgb(255, 100, 100)),
    (Some(Residual::Comp), Color32::from_rgb(120, 220, 120)),
];

fn term_name(term: Option<Residual>) -> &'static str {
    term.map_or("total", Residual::name)
}

fn term_value(term: Option<Residual>, terms: &LossTerms) -> f64 {
    term.map_or(terms.total, |r| r.of(terms))
}

/// Steps where L-BFGS takes over from Adam (the plot's "L-BFGS from
/// here" markers): the switch, and any later one after a design or
/// configuration change sent training back to Adam, or a polish.
pub fn lbfgs_markers(events: &[TrainEvent]) -> Vec<f64> {
    events
        .iter()
        .filter(|e| e.leaves_adam())
        .map(|e| e.step as f64)
        .collect()
}

pub fn loss_ui(ui: &mut Ui, state: &ExplorerState) {
    ui.strong("Loss (log10) per residual");
    let Some(trainer) = &state.session.trainer else {
        ui.label("No trainer: fix the design first.");
        return;
    };
    let history = trainer.history();
    let stride = history.len().div_ceil(MAX_POINTS).max(1);
    let markers = lbfgs_markers(trainer.events());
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
            for (term, color) in TERMS {
                let points: PlotPoints = history
                    .iter()
                    .step_by(stride)
                    .chain(history.last())
                    .map(|h| [h.step as f64, term_value(term, &h.terms).max(1e-12).log10()])
                    .collect();
                let width = if term.is_none() { 2.0 } else { 1.2 };
                plot_ui.line(Line::new(term_name(term), points).color(color).width(width));
            }
            for step in markers {
                plot_ui.vline(VLine::new("L-BFGS from here", step).color(Color32::GRAY));
            }
        });
    outline_plot(ui, plot.response.rect);
}

#[cfg(test)]
mod tests {
    use super::lbfgs_markers;
    use nidapbc_core::design::{Design, ValidDesign};
    use nidapbc_core::plant::System;
    use nidapbc_core::train::trainer::{Optimizer, PhaseKind, TrainConfig, Trainer};

    /// A tiny pendulum trained past the Adam → L-BFGS switch gets one
    /// marker, at the switch (the marker once looked for a text the
    /// trainer no longer wrote, and never drew).
    #[test]
    fn the_lbfgs_marker_is_at_the_switch() {
        let system = System::pendulum();
        let design = ValidDesign::new(system.clone(), Design::default_for(&system)).expect("valid");
        let mut config = TrainConfig::default_for(&system);
        config.points = 32;
        config.net.hidden = vec![6, 6];
        config.schedule.optimizer = Optimizer::AdamLbfgs;
        config.schedule.min_adam_steps = 5;
        config.schedule.max_adam_steps = 10;
        let mut trainer = Trainer::new(design, config);
        assert!(lbfgs_markers(trainer.events()).is_empty());
        while trainer.phase_kind() == PhaseKind::Adam {
            trainer.step();
        }
        assert_eq!(trainer.phase_kind(), PhaseKind::Lbfgs);
        assert_eq!(lbfgs_markers(trainer.events()), vec![10.0]);
        trainer.run_steps(5);
        assert!(trainer.lbfgs_iterations() > 0);
        let markers = lbfgs_markers(trainer.events());
        assert_eq!(markers, vec![10.0], "restarts are not switches");
        let last = trainer.history().last().expect("history").step as f64;
        assert!(
            markers[0] < last,
            "the marker lies inside the plotted steps"
        );
    }
}
