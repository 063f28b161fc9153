//! The one layout of the explorer, for every mode and every width: side by
//! side on a laptop or a projector (controls left, the check right, and in
//! the middle the landscape, the loss, the animation and its time plots),
//! stacked and collapsible on a tablet or a phone. [`panel_ui`] is the one
//! place that draws the active mode's panel.

use egui::Ui;

use crate::landscape_panel::LandscapeView;
use crate::mode::{ActiveMode, Arrangement};
use crate::state::ExplorerState;
use crate::under::animation::UnderAnimationView;
use crate::under::landscape::UnderLandscapeView;
use crate::widgets::{in_cell, unfilled};
use crate::{controls_panel, diagnostics_panel, landscape_panel, loss_panel, pendulum_panel};

/// The panels of the one layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Panel {
    Controls,
    Diagnostics,
    Landscape,
    Loss,
    Animation,
    TimePlots,
}

impl Panel {
    /// The panels in the order a narrow screen stacks them.
    pub const STACKED: [Panel; 6] = [
        Panel::Controls,
        Panel::Animation,
        Panel::Landscape,
        Panel::Loss,
        Panel::TimePlots,
        Panel::Diagnostics,
    ];

    pub fn title(self) -> &'static str {
        match self {
            Panel::Controls => "Design and training",
            Panel::Diagnostics => "Solved check and diagnostics",
            Panel::Landscape => "Landscape",
            Panel::Loss => "Loss",
            Panel::Animation => "Closed loop",
            Panel::TimePlots => "Time plots",
        }
    }
}

/// What the panels keep between frames (textures, drags).
#[derive(Default)]
pub struct Views {
    pub landscape: LandscapeView,
    pub under_landscape: UnderLandscapeView,
    pub under_animation: UnderAnimationView,
}

/// Draws `panel` of the active mode.
pub fn panel_ui(ui: &mut Ui, state: &mut ExplorerState, views: &mut Views, panel: Panel) {
    if panel == Panel::Controls {
        match &state.session.mode {
            ActiveMode::Paper => controls_panel::controls_ui(ui, state),
            ActiveMode::Under(_) => crate::under::controls::controls_ui(ui, state),
        }
        return;
    }
    if let ActiveMode::Under(under) = &mut state.session.mode {
        let under = under.as_mut();
        match panel {
            Panel::Diagnostics => crate::under::diagnostics::diagnostics_ui(ui, under),
            Panel::Landscape => {
                crate::under::landscape::landscape_ui(ui, under, &mut views.under_landscape);
            }
            Panel::Loss => crate::under::loss::loss_ui(ui, under),
            Panel::Animation => {
                crate::under::animation::animation_ui(ui, under, &mut views.under_animation);
            }
            Panel::TimePlots => crate::under::animation::time_plots_ui(ui, under),
            Panel::Controls => {}
        }
        return;
    }
    match panel {
        Panel::Diagnostics => diagnostics_panel::diagnostics_ui(ui, state),
        Panel::Landscape => landscape_panel::landscape_ui(ui, state, &mut views.landscape),
        Panel::Loss => loss_panel::loss_ui(ui, state),
        Panel::Animation => pendulum_panel::pendulums_ui(ui, state),
        Panel::TimePlots => pendulum_panel::time_plots_ui(ui, state),
        Panel::Controls => {}
    }
}

/// Draws the whole window: the title, then the panels as the width allows.
pub fn root_ui(ui: &mut Ui, state: &mut ExplorerState, views: &mut Views) {
    let arrangement = Arrangement::for_width(ui.available_width());
    state.session.arrangement = arrangement;
    match arrangement {
        Arrangement::SideBySide => side_by_side_ui(ui, state, views),
        Arrangement::Stacked => {
            state.session.column_widths = None;
            stacked_ui(ui, state, views);
        }
    }
}

fn heading_ui(ui: &mut Ui, state: &ExplorerState) {
    ui.heading(egui::RichText::new("Neural IDA-PBC Explorer").strong());
    if let Some(under) = state.session.mode.under() {
        ui.label(egui::RichText::new(format!("Underactuated: {}", under.plant.title())).strong());
    }
}

fn side_by_side_ui(ui: &mut Ui, state: &mut ExplorerState, views: &mut Views) {
    let controls = egui::Panel::left("controls")
        .frame(unfilled(egui::Frame::side_top_panel(ui.style())))
        .resizable(true)
        .default_size(300.0)
        .show(ui, |ui| {
            // Full width: a scroll area that hugs its labels shrinks the
            // resizable panel, which keeps its last width, to its widest
            // word (the underactuated check's column fell to ~110 px).
            egui::ScrollArea::vertical()
                .auto_shrink([false, true])
                .show(ui, |ui| {
                    heading_ui(ui, state);
                    panel_ui(ui, state, views, Panel::Controls);
                });
        });
    let diagnostics = egui::Panel::right("diagnostics")
        .frame(unfilled(egui::Frame::side_top_panel(ui.style())))
        .resizable(true)
        .default_size(340.0)
        .show(ui, |ui| {
            egui::ScrollArea::vertical()
                .auto_shrink([false, true])
                .show(ui, |ui| {
                    panel_ui(ui, state, views, Panel::Diagnostics);
                });
        });
    state.session.column_widths = Some((
        controls.response.rect.width(),
        diagnostics.response.rect.width(),
    ));
    egui::CentralPanel::default()
        .frame(unfilled(egui::Frame::central_panel(ui.style())))
        .show(ui, |ui| {
            let full = ui.available_rect_before_wrap();
            let gap = 8.0;
            let top_h = (full.height() * 0.5 - gap / 2.0).max(100.0);
            let half_w = (full.width() - gap) / 2.0;
            let bottom_y = top_h + gap;
            let bottom_h = (full.height() - bottom_y).max(100.0);
            let cells = [
                (Panel::Landscape, 0.0, 0.0, half_w, top_h),
                (Panel::Loss, half_w + gap, 0.0, half_w, top_h),
                (Panel::Animation, 0.0, bottom_y, half_w, bottom_h),
                (Panel::TimePlots, half_w + gap, bottom_y, half_w, bottom_h),
            ];
            for (panel, x, y, w, h) in cells {
                let rect = egui::Rect::from_min_size(full.min + egui::vec2(x, y), egui::vec2(w, h));
                in_cell(ui, rect, panel.title(), |ui| {
                    panel_ui(ui, state, views, panel);
                });
            }
            ui.allocate_rect(full, egui::Sense::hover());
        });
}

/// One column: every panel under a collapsible heading, plots at a fixed
/// height that fits a phone held upright.
fn stacked_ui(ui: &mut Ui, state: &mut ExplorerState, views: &mut Views) {
    egui::CentralPanel::default()
        .frame(unfilled(egui::Frame::central_panel(ui.style())))
        .show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                heading_ui(ui, state);
                let width = ui.available_width();
                let plot_h = (width * 0.85).clamp(220.0, 420.0);
                for panel in Panel::STACKED {
                    let open =
                        matches!(panel, Panel::Controls | Panel::Animation | Panel::Landscape);
                    egui::CollapsingHeader::new(panel.title())
                        .default_open(open)
                        .show(ui, |ui| match panel {
                            Panel::Controls | Panel::Diagnostics => {
                                panel_ui(ui, state, views, panel);
                            }
                            _ => {
                                let (rect, _) = ui.allocate_exact_size(
                                    egui::vec2(width, plot_h),
                                    egui::Sense::hover(),
                                );
                                in_cell(ui, rect, panel.title(), |ui| {
                                    panel_ui(ui, state, views, panel);
                                });
                            }
                        });
                }
            });
        });
}
