//! The explorer app (egui/eframe), natively and on wasm32: trains a Neural
//! IDA-PBC controller live (in a Web Worker, on a native thread, or in the
//! frame within a time budget) and shows what it learns. State (`state`
//! and what it holds: `driver`, `trainer_view`, `analysis`, `presets`,
//! `slice`, `budget`, `meters`, `notices`, `inbox`, `animation`; `status`)
//! is kept apart from drawing (the `*_panel` modules, `files`, `widgets`);
//! see ARCHITECTURE.md.

pub mod analysis;
pub mod animation;
pub mod budget;
pub mod controls_panel;
pub mod diagnostics_panel;
pub mod driver;
pub mod files;
pub mod inbox;
pub mod landscape_panel;
pub mod lessons;
pub mod lessons_panel;
pub mod loss_panel;
pub mod meters;
pub mod method_window;
pub mod notices;
pub mod pendulum_panel;
pub mod presets;
pub mod region_contour;
pub mod share;
/// The landscape's choices (defined beside the analyses, in the session).
pub mod slice {
    pub use nidapbc_session::slice::{MapKind, Slice};
}
pub mod state;
pub mod status;
pub mod trainer_view;
pub mod under;
#[cfg(target_arch = "wasm32")]
pub mod web;
pub mod widgets;
#[cfg(target_arch = "wasm32")]
pub mod worker_client;

use egui::Ui;
use web_time::Instant;

use crate::widgets::{in_cell, unfilled};

pub use presets::{Preset, PRESETS};
pub use state::{ExplorerState, Settings};

/// The eframe app: the state plus what drawing caches (textures).
pub struct ExplorerApp {
    pub state: ExplorerState,
    landscape: landscape_panel::LandscapeView,
    under_view: under::layout::UnderView,
    last_frame: Option<Instant>,
    /// Where `nidapbc gui --status-log` writes the status once a second.
    #[cfg(not(target_arch = "wasm32"))]
    status_log: Option<(std::fs::File, Instant)>,
}

impl ExplorerApp {
    /// An app with these settings and no storage (tests, first start).
    pub fn from_settings(settings: Settings) -> Self {
        Self::from_state(ExplorerState::new(settings))
    }

    pub fn from_state(state: ExplorerState) -> Self {
        Self {
            state,
            landscape: landscape_panel::LandscapeView::default(),
            under_view: under::layout::UnderView::default(),
            last_frame: None,
            #[cfg(not(target_arch = "wasm32"))]
            status_log: None,
        }
    }

    /// Called by eframe: restores the persisted state, then a design in the
    /// URL (a shared link) wins over it.
    pub fn new(cc: &eframe::CreationContext<'_>) -> Self {
        cc.egui_ctx.set_theme(egui::Theme::Dark);
        let restored = cc
            .storage
            .and_then(|storage| eframe::get_value::<ExplorerState>(storage, eframe::APP_KEY))
            .map(ExplorerState::restore);
        #[allow(unused_mut)]
        let mut state = restored.unwrap_or_default();
        #[cfg(target_arch = "wasm32")]
        web::apply_shared_link(&mut state);
        // Training leaves the UI thread: a Web Worker or a native thread.
        state.train_off_ui_thread();
        Self::from_state(state)
    }

    /// Draws one frame into `ui` and does the frame's work. eframe and the
    /// UI tests both call this.
    pub fn ui_root(&mut self, ui: &mut Ui) {
        let now = Instant::now();
        let frame_dt_s = self
            .last_frame
            .map_or(0.0, |t| now.duration_since(t).as_secs_f64());
        self.last_frame = Some(now);
        if let Some(under) = self.state.session.under.as_mut() {
            under.tick(frame_dt_s);
            // The paper's engine is paused; its messages are still read.
            self.state.sync();
            under::layout::under_root_ui(ui, &mut self.state, &mut self.under_view);
        } else {
            self.paper_ui(ui, frame_dt_s);
        }
        self.state.session.meters.ui_ms = now.elapsed().as_secs_f64() * 1000.0;
        #[cfg(not(target_arch = "wasm32"))]
        self.write_status_log();
        ui.ctx().request_repaint();
    }

    /// The paper's plants: one frame of the fully actuated explorer.
    fn paper_ui(&mut self, ui: &mut Ui, frame_dt_s: f64) {
        self.state.tick(frame_dt_s);

        let ctx = ui.ctx().clone();
        files::dialogs_ui(&ctx, &mut self.state);
        lessons_panel::teaching_windows_ui(&ctx, &mut self.state);
        egui::Panel::left("controls")
            .frame(unfilled(egui::Frame::side_top_panel(ui.style())))
            .resizable(true)
            .default_size(300.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| {
                    ui.heading(egui::RichText::new("Neural IDA-PBC Explorer").strong());
                    controls_panel::controls_ui(ui, &mut self.state);
                });
            });
        egui::Panel::right("diagnostics")
            .frame(unfilled(egui::Frame::side_top_panel(ui.style())))
            .resizable(true)
            .default_size(330.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| {
                    diagnostics_panel::diagnostics_ui(ui, &mut self.state);
                });
            });
        egui::CentralPanel::default()
            .frame(unfilled(egui::Frame::central_panel(ui.style())))
            .show(ui, |ui| {
                let full = ui.available_rect_before_wrap();
                let gap = 8.0;
                let top_h = (full.height() * 0.5 - gap / 2.0).max(100.0);
                let half_w = (full.width() - gap) / 2.0;
                let cell = |x: f32, y: f32, w: f32, h: f32| {
                    egui::Rect::from_min_size(full.min + egui::vec2(x, y), egui::vec2(w, h))
                };
                let bottom_y = top_h + gap;
                let bottom_h = (full.height() - bottom_y).max(100.0);
                let state = &mut self.state;
                let landscape = &mut self.landscape;
                in_cell(ui, cell(0.0, 0.0, half_w, top_h), "landscape", |ui| {
                    landscape_panel::landscape_ui(ui, state, landscape);
                });
                in_cell(ui, cell(half_w + gap, 0.0, half_w, top_h), "loss", |ui| {
                    loss_panel::loss_ui(ui, state);
                });
                in_cell(
                    ui,
                    cell(0.0, bottom_y, half_w, bottom_h),
                    "pendulums",
                    |ui| {
                        pendulum_panel::pendulums_ui(ui, state);
                    },
                );
                in_cell(
                    ui,
                    cell(half_w + gap, bottom_y, half_w, bottom_h),
                    "time_plots",
                    |ui| {
                        pendulum_panel::time_plots_ui(ui, state);
                    },
                );
                ui.allocate_rect(full, egui::Sense::hover());
            });
    }

    #[cfg(not(target_arch = "wasm32"))]
    fn write_status_log(&mut self) {
        use std::io::Write;
        let Some((file, last)) = self.status_log.as_mut() else {
            return;
        };
        if last.elapsed().as_secs_f64() >= 1.0 {
            *last = Instant::now();
            if writeln!(file, "{}", self.state.status_json()).is_err() {
                // A full disk or a closed file ends the log, not the app.
                self.status_log = None;
            }
        }
    }
}

impl eframe::App for ExplorerApp {
    fn ui(&mut self, ui: &mut Ui, frame: &mut eframe::Frame) {
        self.state.session.meters.frame_cpu_ms =
            frame.info().cpu_usage.map(|s| f64::from(s) * 1000.0);
        self.ui_root(ui);
        #[cfg(target_arch = "wasm32")]
        web::settle_requests(&mut self.state);
    }

    fn clear_color(&self, visuals: &egui::Visuals) -> [f32; 4] {
        visuals.panel_fill.to_normalized_gamma_f32()
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        self.state.saved_weights = self
            .state
            .model()
            .map(|m| nidapbc_core::weights::to_json(&m));
        // The underactuated mode paused the paper's session: what persists
        // is that session as the user left it.
        let running_now = self.state.settings.running;
        if let Some(under) = &self.state.session.under {
            self.state.settings.running = under.paper_was_running;
        }
        eframe::set_value(storage, eframe::APP_KEY, &self.state);
        self.state.settings.running = running_now;
    }

    fn auto_save_interval(&self) -> std::time::Duration {
        std::time::Duration::from_secs(10)
    }

    #[cfg(target_arch = "wasm32")]
    fn as_any_mut(&mut self) -> Option<&mut dyn std::any::Any> {
        Some(&mut *self)
    }
}

/// Opens the explorer in a native window; `status_log` receives the status
/// JSON once a second.
#[cfg(not(target_arch = "wasm32"))]
pub fn run_native(status_log: Option<std::fs::File>) -> Result<(), String> {
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("Neural IDA-PBC Explorer")
            .with_app_id("neural-ida-pbc-explorer")
            .with_inner_size([1400.0, 860.0]),
        ..Default::default()
    };
    eframe::run_native(
        "Neural IDA-PBC Explorer",
        options,
        Box::new(|cc| {
            let mut app = ExplorerApp::new(cc);
            app.status_log = status_log.map(|file| (file, Instant::now()));
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| format!("could not open the explorer window: {e}"))
}
