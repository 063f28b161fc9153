//! Loss curves: every residual of SPEC §4 against the step, log scale.

use egui::{Color32, Ui};
use egui_plot::{HoverPosition, Legend, Line, Plot, PlotPoints, VLine};

use nidapbc_core::train::events::TrainEvent;
use nidapbc_core::train::loss::{LossTerms, Residual};

use super::state::ExplorerState;
use super::widgets::outline_plot;

/// Most points drawn per curve (longer histories are thinned).
const MAX_POINTS: usize = 1500;

/// A curve: a residual, or the total (`None`), and its colour.
type Term = (Option<Residual>, Color32);

const TERMS: [Term; 9] = [
    (None, Color32::WHITE),
    (Some(Residual::Damping), Color32::from_rgb(102, 170, 255)),
    (Some(Residual::Harmonic), Color32::from_rgb(80, 220, 220)),
    (Some(Residual::Eq), Color32::from_rgb(255, 200, 60)),
    (Some(Residual::Lyap), Color32::from_rgb(190, 120, 255)),
    (Some(Residual::Matching), Color32::from_rgb(255, 100, 100)),
    (Some(Residual::Comp), Color32::from_rgb(120, 220, 120)),
    (Some(Residual::Rate), Color32::from_rgb(255, 150, 220)),
    (Some(Residual::Rest), Color32::from_rgb(255, 170, 90)),
];

fn term_name(term: Option<Residual>) -> &'static str {
    term.map_or("total", Residual::name)
}

/// What a curve measures, for its hover text.
fn term_meaning(term: Option<Residual>) -> &'static str {
    match term {
        None => "the loss training minimises: damping + harmonic + eq + lyap + matching + λ comp (+ rate, when the design sets c_cl; + rest, when trained for robustness)",
        Some(Residual::Damping) => {
            "modes of F_d that decay slower than e^(−c t): the transient margin c not met"
        }
        Some(Residual::Harmonic) => {
            "oscillation left in the closed loop (imaginary parts of the eigenvalues of F_d)"
        }
        Some(Residual::Eq) => {
            "H_d(x*)² + |∇H_d(x*)|² + H_d below zero somewhere: x* not a stationary point of H_d at level zero. The solved check asks only |∇H_d(x*)| < 1e-3 (Diagnostics), so this curve may stay near 1e-4 (H_d(x*)²) at a pass"
        }
        Some(Residual::Lyap) => {
            "eigenvalues of the Hessian of H_d below c: H_d not convex enough for x* to be a strict minimum"
        }
        Some(Residual::Matching) => {
            "(I + J1) ∂H_d/∂p − ∂H/∂p squared: how far the controller is from existing"
        }
        Some(Residual::Comp) => {
            "∂H_d/∂q away from the stiffness G_d (q − q*); it counts λ times in the total"
        }
        Some(Residual::Rate) => {
            "the slowest mode of the closed loop linearised at x* decays slower than e^(−c_cl t) (off unless the design sets c_cl)"
        }
        Some(Residual::Rest) => {
            "how far the nominal law's rest point moves on the perturbed copies of the plant (rad², off unless trained for robustness)"
        }
    }
}

/// The marker's name after the optimiser's title.
const MARKER_SUFFIX: &str = " from here";

/// The hover text of a curve or marker called `name`.
fn hover_meaning(name: &str) -> Option<&'static str> {
    TERMS
        .iter()
        .find(|(term, _)| term_name(*term) == name)
        .map(|(term, _)| term_meaning(*term))
        .or_else(|| {
            name.ends_with(MARKER_SUFFIX)
                .then_some("Adam's warm-up of the H_a weights ended here; Adam goes on training R2")
        })
}

fn term_value(term: Option<Residual>, terms: &LossTerms) -> f64 {
    term.map_or(terms.total, |r| r.of(terms))
}

/// Steps where the optimiser after Adam (L-BFGS or Gauss-Newton) takes
/// over from it (the plot's "… from here" markers): the switch, and any
/// later one after a design or configuration change sent training back to
/// Adam, or a polish.
pub fn lbfgs_markers(events: &[TrainEvent]) -> Vec<f64> {
    events
        .iter()
        .filter(|e| e.leaves_adam())
        .map(|e| e.step as f64)
        .collect()
}

pub fn loss_ui(ui: &mut Ui, state: &ExplorerState) {
    ui.strong("Loss (log10) per residual").on_hover_text(
        "Each residual of the loss against the training step, on a log scale: one grid line down is ten times smaller. White is the total. A residual is zero when its condition holds at the collocation points (Method, section 4); one that stops falling far above zero is a condition the design cannot meet (Diagnostics says which). Hover a curve for what it measures",
    );
    let Some(trainer) = &state.session.trainer else {
        ui.label("No trainer: fix the design first.");
        return;
    };
    let history = trainer.history();
    let stride = history.len().div_ceil(MAX_POINTS).max(1);
    let markers = lbfgs_markers(trainer.events());
    // The optimiser that takes over from Adam (Gauss-Newton or L-BFGS).
    let marker_name = format!(
        "{}{MARKER_SUFFIX}",
        trainer.config().schedule.optimizer.title()
    );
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
                "{plot_name}\nstep {:.0}: {:.3e}\n{}",
                position.x,
                10f64.powf(position.y),
                hover_meaning(plot_name).unwrap_or_default()
            )),
            HoverPosition::Elsewhere { .. } => None,
        })
        .allow_scroll(false)
        .show(ui, |plot_ui| {
            let rate_on = trainer.design().rate.is_some();
            let rest_on = trainer.config().robust.is_some();
            for (term, color) in TERMS {
                if (term == Some(Residual::Rate) && !rate_on)
                    || (term == Some(Residual::Rest) && !rest_on)
                {
                    continue;
                }
                let points: PlotPoints<'_> = history
                    .iter()
                    .step_by(stride)
                    .chain(history.last())
                    .map(|h| [h.step as f64, term_value(term, &h.terms).max(1e-12).log10()])
                    .collect();
                let width = if term.is_none() { 2.0 } else { 1.2 };
                plot_ui.line(Line::new(term_name(term), points).color(color).width(width));
            }
            for step in markers {
                plot_ui.vline(VLine::new(marker_name.as_str(), step).color(Color32::GRAY));
            }
        });
    outline_plot(ui, plot.response.rect);
}

#[cfg(test)]
mod tests {
    use super::lbfgs_markers;
    use nidapbc_core::design::{Design, ValidDesign};
    use nidapbc_core::plant::System;
    use nidapbc_core::train::config::{Optimizer, TrainConfig};
    use nidapbc_core::train::events::PhaseKind;
    use nidapbc_core::train::trainer::Trainer;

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
