//! The explorer app (egui/eframe), natively and on wasm32.

/// Opens the explorer in a native window.
#[cfg(not(target_arch = "wasm32"))]
pub fn run_native() -> Result<(), String> {
    Err("the explorer is not built yet".into())
}
