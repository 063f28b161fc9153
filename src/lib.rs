//! The explorer app (egui/eframe), natively and on wasm32: trains a Neural
//! IDA-PBC controller live (in a Web Worker, on a native thread, or in the
//! frame within a time budget) and shows what it learns. State (`state`
//! and what it holds: `driver`, `mode`, `trainer_view`, `analysis`,
//! `presets`, `slice`, `budget`, `meters`, `notices`, `inbox`,
//! `animation`, `under`; `status`) is kept apart from drawing (`layout`,
//! the `*_panel` modules, `files`, `widgets`); `app` is the eframe app
//! around both. See ARCHITECTURE.md.

pub mod analysis;
pub mod animation;
pub mod app;
pub mod budget;
pub mod controls_panel;
pub mod diagnostics_panel;
pub mod driver;
pub mod files;
pub mod image_export;
pub mod inbox;
#[cfg(target_arch = "wasm32")]
pub mod js_api;
pub mod landscape_panel;
pub mod layout;
pub mod lessons;
pub mod lessons_panel;
pub mod loss_panel;
pub mod meters;
pub mod method_window;
pub mod mode;
pub mod notices;
pub mod pendulum_panel;
pub mod plant_draft;
pub mod plant_editor_panel;
pub mod presets;
pub mod real_plant;
pub mod real_plant_ui;
pub mod region_contour;
pub mod share;
pub mod state;
pub mod status;
pub mod trainer_view;
pub mod under;
#[cfg(target_arch = "wasm32")]
pub mod web;
#[cfg(target_arch = "wasm32")]
pub mod web_record;
pub mod widgets;
#[cfg(target_arch = "wasm32")]
pub mod worker_client;

#[cfg(not(target_arch = "wasm32"))]
pub use app::run_native;
pub use app::ExplorerApp;
pub use presets::{Preset, PRESETS};
pub use state::{ExplorerState, Settings};
