//! The explorer's own binary: the entry point Trunk builds for the browser
//! (wasm32) and a native window elsewhere. On wasm it also exports the small
//! JS surface (`status()`, `export_weights()`, `load_preset(name)`) that
//! Trunk's loader exposes as `window.wasmBindings`.

#[cfg(not(target_arch = "wasm32"))]
fn main() -> std::process::ExitCode {
    match nidapbc_explorer::run_native(None) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            std::process::ExitCode::FAILURE
        }
    }
}

#[cfg(target_arch = "wasm32")]
fn main() {
    nidapbc_explorer::js_api::start();
}

#[cfg(target_arch = "wasm32")]
mod js {
    use wasm_bindgen::prelude::wasm_bindgen;

    /// Training status as JSON: steps, elapsed_s, fps, system, design, loss, …
    #[wasm_bindgen]
    pub fn status() -> String {
        nidapbc_explorer::js_api::status()
    }

    /// The current weights as a SPEC §8 JSON document (the same as the download).
    #[wasm_bindgen]
    pub fn export_weights() -> String {
        nidapbc_explorer::js_api::export_weights()
    }

    /// Applies one of the paper's presets and restarts training from the
    /// seed (paused if `train` is `false`; it trains if omitted). Returns
    /// an empty string on success, else the error message.
    #[wasm_bindgen]
    pub fn load_preset(name: &str, train: Option<bool>) -> String {
        nidapbc_explorer::js_api::load_preset(name, train.unwrap_or(true))
    }

    /// The optimiser after Adam: `gauss-newton` or `adam-lbfgs`. Returns an
    /// empty string on success, else the error message.
    #[wasm_bindgen]
    pub fn set_optimizer(name: &str) -> String {
        nidapbc_explorer::js_api::set_optimizer(name)
    }

    /// Imports a weights file's text as "Import weights" would; returns
    /// `""` or why it is refused.
    #[wasm_bindgen]
    pub fn import_weights(text: &str) -> String {
        nidapbc_explorer::js_api::import_weights(text)
    }

    /// Applies a partial design as the sliders would (`{"j1": 0.8}`,
    /// `{"c": 0.3, "lambda": 0.5}`: the shared link's keys and forms);
    /// returns `""` or why it is refused. `status()` then reports
    /// `design_changed_at_s` and, once the live check passes,
    /// `solved_after_change_s`.
    #[wasm_bindgen]
    pub fn set_design(json: &str) -> String {
        nidapbc_explorer::js_api::set_design(json)
    }

    /// Types `text` into the plant editor's field `key` (a plant-file key);
    /// returns `""` if the fields now describe a valid plant, or the error
    /// shown under the field.
    #[wasm_bindgen]
    pub fn edit_plant(key: &str, text: &str) -> String {
        nidapbc_explorer::js_api::edit_plant(key, text)
    }

    /// The plant editor's "Use this plant": `""` or why not.
    #[wasm_bindgen]
    pub fn use_edited_plant() -> String {
        nidapbc_explorer::js_api::use_edited_plant()
    }

    /// Starts (`true`) or pauses (`false`) training; `false` if the app is
    /// not running yet.
    #[wasm_bindgen]
    pub fn set_training(running: bool) -> bool {
        nidapbc_explorer::js_api::set_training(running)
    }

    /// Pauses training, then runs exactly `count` steps; the promise
    /// resolves with the status JSON when they are done.
    #[wasm_bindgen]
    pub fn train_steps(count: u32) -> js_sys::Promise {
        nidapbc_explorer::js_api::train_steps(u64::from(count))
    }

    /// Where training runs: 0 (the page's main thread) or `count` Web
    /// Workers that share each step (the default: one per core but one,
    /// at most 4). Returns an empty string on success, else the error
    /// message.
    #[wasm_bindgen]
    pub fn set_workers(count: u32) -> String {
        nidapbc_explorer::js_api::set_workers(count)
    }

    /// Runs the closed loop on a real plant (a JSON object of `delta`,
    /// `draw`, `rate_hz`, `encoder_cpr`, `delay`; the keys left out keep
    /// their values) or on the model's plant (`null`); returns `""` or the
    /// error.
    #[wasm_bindgen]
    pub fn set_real_plant(json: &str) -> String {
        nidapbc_explorer::js_api::set_real_plant(json)
    }

    /// The names `load_preset` accepts, as a JSON list.
    #[wasm_bindgen]
    pub fn preset_names() -> String {
        nidapbc_explorer::js_api::preset_names()
    }

    /// The training-step and Gauss–Newton benchmarks of `nidapbc bench`,
    /// run in this browser on its main thread (one core, as the native
    /// single-thread rows): one JSON row per line (both systems, the step
    /// at N = 256 and 1024, then the parts of one Gauss–Newton iteration
    /// at the defaults; blocks the page for a few seconds).
    #[wasm_bindgen]
    pub fn bench() -> String {
        use nidapbc_core::plant::System;
        let mut rows = Vec::new();
        for system in [System::pendulum(), System::double_pendulum()] {
            for points in [256, 1024] {
                rows.push(nidapbc_core::bench::step_benchmark(&system, points, 15).to_json_line());
            }
            for row in nidapbc_core::bench::gauss_newton_benchmark(&system, 5) {
                rows.push(row.to_json_line());
            }
        }
        rows.join("\n")
    }
}
