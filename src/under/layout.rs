//! How the underactuated mode fills the window: controls on the left, the
//! check on the right, and in the middle the landscape, the loss, the
//! animation and its time plots.

use egui::Ui;

use super::super::state::ExplorerState;
use super::super::widgets::{in_cell, unfilled};
use super::animation::{self, UnderAnimationView};
use super::controls;
use super::diagnostics;
use super::landscape::{self, UnderLandscapeView};
use super::loss;

/// What the mode's panels keep between frames (textures, the drag).
#[derive(Default)]
pub struct UnderView {
    pub landscape: UnderLandscapeView,
    pub animation: UnderAnimationView,
}

/// Draws the mode (the state's `session.under` must be set; else nothing).
pub fn under_root_ui(ui: &mut Ui, state: &mut ExplorerState, view: &mut UnderView) {
    egui::Panel::left("under_controls")
        .frame(unfilled(egui::Frame::side_top_panel(ui.style())))
        .resizable(true)
        .default_size(300.0)
        .show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                ui.heading(egui::RichText::new("Neural IDA-PBC Explorer").strong());
                let title = state.session.under.as_ref().map(|u| u.plant.title());
                if let Some(title) = title {
                    ui.label(egui::RichText::new(format!("Underactuated: {title}")).strong());
                }
                controls::controls_ui(ui, state);
            });
        });
    let Some(under) = state.session.under.as_mut() else {
        return;
    };
    egui::Panel::right("under_diagnostics")
        .frame(unfilled(egui::Frame::side_top_panel(ui.style())))
        .resizable(true)
        .default_size(360.0)
        .show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                diagnostics::diagnostics_ui(ui, under);
            });
        });
    egui::CentralPanel::default()
        .frame(unfilled(egui::Frame::central_panel(ui.style())))
        .show(ui, |ui| {
            let full = ui.available_rect_before_wrap();
            let gap = 8.0;
            let top_h = (full.height() * 0.45 - gap / 2.0).max(100.0);
            let landscape_w = (full.width() - gap) * 0.62;
            let half_w = (full.width() - gap) / 2.0;
            let cell = |x: f32, y: f32, w: f32, h: f32| {
                egui::Rect::from_min_size(full.min + egui::vec2(x, y), egui::vec2(w, h))
            };
            let bottom_y = top_h + gap;
            let bottom_h = (full.height() - bottom_y).max(100.0);
            in_cell(
                ui,
                cell(0.0, 0.0, landscape_w, top_h),
                "under_landscape",
                |ui| {
                    landscape::landscape_ui(ui, under, &mut view.landscape);
                },
            );
            in_cell(
                ui,
                cell(
                    landscape_w + gap,
                    0.0,
                    full.width() - landscape_w - gap,
                    top_h,
                ),
                "under_loss",
                |ui| loss::loss_ui(ui, under),
            );
            in_cell(
                ui,
                cell(0.0, bottom_y, half_w, bottom_h),
                "under_animation",
                |ui| {
                    animation::animation_ui(ui, under, &mut view.animation);
                },
            );
            in_cell(
                ui,
                cell(half_w + gap, bottom_y, half_w, bottom_h),
                "under_time_plots",
                |ui| animation::time_plots_ui(ui, under),
            );
            ui.allocate_rect(full, egui::Sense::hover());
        });
}
