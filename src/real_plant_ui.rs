//! The real plant: its settings under the closed loop (a mismatch δ and
//! a draw, the digital controller's rate, encoders and delay) and, in the
//! diagnostics, the robustness sweep of that loop computed by the engine
//! (success and cost against δ, neural against baseline, and the margin).

use egui::{Color32, ComboBox, DragValue, RichText, Ui};
use egui_plot::{Legend, Line, Plot, PlotPoints, Points};

use nidapbc_core::robust::monte_carlo::{ControllerSummary, Margin};

use super::real_plant::{RealPlantSettings, MAX_DELTA, RATE_HZ};
use super::state::ExplorerState;

const NEURAL_COLOR: Color32 = Color32::from_rgb(255, 110, 80);
const BASELINE_COLOR: Color32 = Color32::from_rgb(140, 180, 255);
/// The encoder resolutions offered, counts per revolution (`None`: exact).
const ENCODERS: [Option<u32>; 5] = [None, Some(1024), Some(4096), Some(16_384), Some(65_536)];

const REAL_PLANT_HOVER: &str = "The model is not the machine: with this on, both pendulums run on a real plant whose every physical parameter is the model's times 1 + δξ (ξ drawn in [−1, 1] per parameter; New draw draws again), through a digital controller: the control is computed at the sample rate from the encoders' readings (angles quantised to the counts per revolution, velocities by differences of the readings, momenta from the model's M), held between samples, optionally one sample late. Both controllers keep the nominal model. Without integral action a mismatch moves the rest point off x*";

fn encoder_label(cpr: Option<u32>) -> String {
    cpr.map_or("exact angles".to_string(), |c| format!("{c} counts/rev"))
}

/// The real plant's settings, one or two short lines under the closed
/// loop (the panel is narrow at 1280×720).
pub fn real_plant_ui(ui: &mut Ui, state: &mut ExplorerState) {
    let current = state.settings.real_plant.clone();
    let mut wanted = current.clone();
    ui.horizontal(|ui| {
        let mut on = wanted.is_some();
        ui.checkbox(&mut on, "real plant").on_hover_text(REAL_PLANT_HOVER);
        if on != wanted.is_some() {
            wanted = on.then(|| current.clone().unwrap_or_default());
        }
        let Some(real) = wanted.as_mut() else {
            return;
        };
        let mut percent = real.delta * 100.0;
        ui.add(
            DragValue::new(&mut percent)
                .range(0.0..=MAX_DELTA * 100.0)
                .speed(0.1)
                .fixed_decimals(1)
                .prefix("mismatch ±")
                .suffix(" %"),
        )
        .on_hover_text("δ: every physical parameter of the real plant is the model's times 1 + δξ, ξ in [−1, 1] (drag, or click to type)");
        real.delta = (percent / 100.0).clamp(0.0, MAX_DELTA);
        if ui
            .button("New draw")
            .on_hover_text("Draws the parameters' directions ξ again")
            .clicked()
        {
            real.draw = real.draw.wrapping_add(1);
        }
    });
    if let Some(real) = wanted.as_mut() {
        ui.horizontal(|ui| digital_ui(ui, real));
    }
    if wanted != current {
        state.set_real_plant(wanted);
    }
    if state.settings.real_plant.is_some() {
        match state.session.animation.real_loop() {
            Some(Ok(real)) => {
                ui.small(format!(
                    "real plant: {} · the controllers keep the model",
                    real.describe_factors()
                ))
                .on_hover_text(REAL_PLANT_HOVER);
            }
            Some(Err(reason)) => {
                ui.colored_label(
                    Color32::from_rgb(255, 110, 90),
                    format!("No real plant: {reason}"),
                );
            }
            None => {}
        }
    }
}

/// The digital controller: sample rate, encoders, delay.
fn digital_ui(ui: &mut Ui, real: &mut RealPlantSettings) {
    ui.add(
        DragValue::new(&mut real.digital.rate_hz)
            .range(RATE_HZ)
            .speed(5.0)
            .suffix(" Hz"),
    )
    .on_hover_text("The controller's sample rate (zero-order hold in between)");
    ComboBox::from_id_salt("encoder")
        .selected_text(encoder_label(real.digital.encoder_cpr))
        .show_ui(ui, |ui| {
            for cpr in ENCODERS {
                ui.selectable_value(&mut real.digital.encoder_cpr, cpr, encoder_label(cpr));
            }
        })
        .response
        .on_hover_text("Encoder resolution of every angle (a length: 0.1 mm per count)");
    ui.checkbox(&mut real.digital.delay, "delay")
        .on_hover_text("The control computed at one sample reaches the plant at the next");
}

fn margin_text(name: &str, margin: Option<&Margin>) -> String {
    match margin {
        None => format!("{name}: no sweep"),
        Some(Margin {
            failed_at: Some(f), ..
        }) if *f == 0.0 => format!("{name}: some run fails on the nominal plant itself (δ = 0)"),
        Some(Margin {
            delta,
            failed_at: Some(f),
        }) => format!(
            "{name}: every draw succeeds up to δ = {:.0} %, some fails at {:.0} %",
            delta * 100.0,
            f * 100.0
        ),
        Some(Margin {
            delta,
            failed_at: None,
        }) => format!(
            "{name}: every draw succeeds up to δ = {:.0} %",
            delta * 100.0
        ),
    }
}

const ROBUSTNESS_HOVER: &str = "The closed loop of the real plant's settings (rate, encoders, delay, torque limit) on seeded draws of the plant at each mismatch δ, from every initial state of the solved check: a run succeeds if it reaches x* within the check's tolerance and stays. Left: the share of runs that succeed; right: the median cost Σ T_s (‖x − x*‖² + ρ‖u − u*‖²) (log10). The margin is read off these points (nidapbc robust bisects it, with more draws). A sample of draws, not a worst case";

/// The robustness sweep of the real plant's loop, in the diagnostics.
pub fn robustness_ui(ui: &mut Ui, state: &ExplorerState) {
    let Some(real) = &state.settings.real_plant else {
        return;
    };
    ui.separator();
    ui.strong("Robustness (real plant)")
        .on_hover_text(ROBUSTNESS_HOVER);
    if let Some(progress) = state.session.analysis.robustness_progress() {
        ui.add(egui::ProgressBar::new(progress as f32).text("simulating draws…"))
            .on_hover_text(
                "Computed in the background between the other analyses, on a snapshot of the model",
            );
    }
    let request = real.robustness_request(state.settings.torque_limit);
    let Some(live) = state
        .session
        .analysis
        .robustness
        .as_ref()
        .filter(|live| live.request == request)
    else {
        ui.label("Computed once the live check passes (of a controller that works on its model).");
        return;
    };
    let report = match &live.report {
        Ok(report) => report,
        Err(reason) => {
            ui.colored_label(Color32::from_rgb(255, 110, 90), reason);
            return;
        }
    };
    ui.small(format!(
        "model at step {}, {} draws per δ, took {:.1} s",
        live.at_step, request.draws, live.took_s
    ));
    for (name, margin, color) in [
        ("neural", report.neural_margin.as_ref(), NEURAL_COLOR),
        ("baseline", report.baseline_margin.as_ref(), BASELINE_COLOR),
    ] {
        ui.label(
            RichText::new(margin_text(name, margin))
                .color(color)
                .small(),
        )
        .on_hover_text(ROBUSTNESS_HOVER);
    }
    let series = |pick: fn(&ControllerSummary) -> f64, neural: bool| -> Vec<[f64; 2]> {
        report
            .evaluations
            .iter()
            .map(|e| {
                let summary = if neural { &e.neural } else { &e.baseline };
                [e.delta * 100.0, pick(summary)]
            })
            .collect()
    };
    let success = |s: &ControllerSummary| 100.0 * s.success_fraction();
    let cost = |s: &ControllerSummary| s.cost_median.max(1e-12).log10();
    let width = (ui.available_width() / 2.0 - 4.0).max(80.0);
    ui.horizontal(|ui| {
        for (id, pick, y_label) in [
            (
                "robust_success",
                success as fn(&ControllerSummary) -> f64,
                "runs reaching x* (%)",
            ),
            ("robust_cost", cost, "median cost (log10)"),
        ] {
            Plot::new(id)
                .width(width)
                .height(130.0)
                .show_background(false)
                .allow_scroll(false)
                .allow_drag(false)
                .legend(Legend::default())
                .x_axis_label("δ (%)")
                .y_axis_label(y_label)
                .show(ui, |plot_ui| {
                    for (name, neural, color) in [
                        ("neural", true, NEURAL_COLOR),
                        ("baseline", false, BASELINE_COLOR),
                    ] {
                        let points = series(pick, neural);
                        plot_ui
                            .line(Line::new(name, PlotPoints::from(points.clone())).color(color));
                        plot_ui.points(
                            Points::new(name, PlotPoints::from(points))
                                .color(color)
                                .radius(2.5),
                        );
                    }
                })
                .response
                .on_hover_text(ROBUSTNESS_HOVER);
        }
    });
}
