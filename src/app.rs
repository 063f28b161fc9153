//! The eframe app: the explorer's state and what drawing caches, one
//! frame at a time ([`ExplorerApp::ui_root`], which eframe and the UI
//! tests both call), and the native window.

use egui::Ui;
use web_time::Instant;

use crate::state::{ExplorerState, Settings};
#[cfg(not(target_arch = "wasm32"))]
use crate::status;
#[cfg(target_arch = "wasm32")]
use crate::web;
use crate::{files, layout, lessons_panel, plant_editor_panel};

/// The eframe app: the state plus what drawing caches (textures).
pub struct ExplorerApp {
    pub state: ExplorerState,
    views: layout::Views,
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
            views: layout::Views::default(),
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
        self.state.tick(frame_dt_s);
        let ctx = ui.ctx().clone();
        files::dialogs_ui(&ctx, &mut self.state);
        lessons_panel::teaching_windows_ui(&ctx, &mut self.state);
        plant_editor_panel::plant_editor_ui(&ctx, &mut self.state);
        layout::root_ui(ui, &mut self.state, &mut self.views);
        self.state.session.meters.ui_ms = now.elapsed().as_secs_f64() * 1000.0;
        #[cfg(not(target_arch = "wasm32"))]
        self.write_status_log();
        ui.ctx().request_repaint();
    }

    #[cfg(not(target_arch = "wasm32"))]
    fn write_status_log(&mut self) {
        use std::io::Write;
        let Some((file, last)) = self.status_log.as_mut() else {
            return;
        };
        if last.elapsed().as_secs_f64() >= 1.0 {
            *last = Instant::now();
            if writeln!(file, "{}", status::status_json(&self.state)).is_err() {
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
            .map(|m| nidapbc_core::weights::full::to_json(&m));
        // The underactuated mode paused the paper's session: what persists
        // is that session as the user left it.
        let running_now = self.state.settings.running;
        if let Some(under) = self.state.session.mode.under() {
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
