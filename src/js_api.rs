//! The page's JS surface (`window.wasmBindings`: `status()`,
//! `export_weights()`, `load_preset()`, `train_steps()`, …), over the
//! running app, and the start of eframe's web runner on the page's canvas.

use std::cell::RefCell;

use wasm_bindgen::JsCast;
use wasm_bindgen::JsValue;

use nidapbc_core::train::config::Optimizer;

use crate::app::ExplorerApp;
use crate::driver::Place;
use crate::presets::{Preset, PRESETS};
use crate::state::ExplorerState;
use crate::web::wait_for_request;

thread_local! {
    static RUNNER: RefCell<Option<eframe::WebRunner>> = const { RefCell::new(None) };
}

const CANVAS_ID: &str = "the_canvas_id";

/// Starts the app on the page's canvas.
pub fn start() {
    eframe::WebLogger::init(log::LevelFilter::Warn).ok();
    let runner = eframe::WebRunner::new();
    RUNNER.with(|cell| *cell.borrow_mut() = Some(runner.clone()));
    wasm_bindgen_futures::spawn_local(async move {
        let canvas = web_sys::window()
            .and_then(|w| w.document())
            .and_then(|d| d.get_element_by_id(CANVAS_ID))
            .and_then(|e| e.dyn_into::<web_sys::HtmlCanvasElement>().ok());
        let Some(canvas) = canvas else {
            show_error("the page has no canvas with id the_canvas_id");
            return;
        };
        create_webgl2_context(&canvas);
        let result = runner
            .start(
                canvas,
                eframe::WebOptions::default(),
                Box::new(|cc| Ok(Box::new(ExplorerApp::new(cc)))),
            )
            .await;
        match result {
            Ok(()) => hide_loading(),
            Err(e) => show_error(&format!("the explorer failed to start: {e:?}")),
        }
    });
}

/// Creates the canvas's WebGL2 context before eframe asks for it, so that
/// eframe gets this one: no multisampling (egui anti-aliases its own
/// shapes), no depth buffer, opaque. WebGL's defaults (4× MSAA, depth)
/// cost every pixel four samples plus a resolve per frame, which software
/// WebGL pays in full. If it fails, eframe creates its default context.
fn create_webgl2_context(canvas: &web_sys::HtmlCanvasElement) {
    let attributes = web_sys::WebGlContextAttributes::new();
    attributes.set_antialias(false);
    attributes.set_depth(false);
    attributes.set_stencil(false);
    attributes.set_alpha(false);
    attributes.set_power_preference(web_sys::WebGlPowerPreference::HighPerformance);
    if canvas
        .get_context_with_context_options("webgl2", &attributes)
        .ok()
        .flatten()
        .is_none()
    {
        log::warn!("no WebGL2 context with the explorer's options; eframe picks its own");
    }
}

fn hide_loading() {
    if let Some(el) = web_sys::window()
        .and_then(|w| w.document())
        .and_then(|d| d.get_element_by_id("loading"))
    {
        el.remove();
    }
}

fn show_error(message: &str) {
    if let Some(el) = web_sys::window()
        .and_then(|w| w.document())
        .and_then(|d| d.get_element_by_id("loading"))
    {
        el.set_text_content(Some(message));
    }
}

/// Runs `f` on the app's state if the app is running and not busy.
fn with_state<T>(f: impl FnOnce(&mut ExplorerState) -> T) -> Option<T> {
    RUNNER.with(|cell| {
        let runner = cell.borrow();
        let mut app = runner.as_ref()?.app_mut::<ExplorerApp>()?;
        Some(f(&mut app.state))
    })
}

pub fn status() -> String {
    with_state(|state| crate::status::status_json(state))
        .unwrap_or_else(|| r#"{"error":"the app is not running yet"}"#.to_string())
}

pub fn export_weights() -> String {
    with_state(|state| state.export_weights().unwrap_or_default()).unwrap_or_default()
}

pub fn load_preset(name: &str, train: bool) -> String {
    // The underactuated plants open their own mode (always training).
    if let Some(preset) = crate::presets::UnderPreset::find(name) {
        return match with_state(|state| state.open_underactuated(&preset)) {
            Some(()) => String::new(),
            None => "the app is not running yet".to_string(),
        };
    }
    let Some(preset) = Preset::find(name) else {
        let names: Vec<&str> = PRESETS.iter().map(|p| p.id).collect();
        return format!(
            "unknown preset '{name}' (expected one of {})",
            names.join(", ")
        );
    };
    match with_state(|state| state.load_preset_running(&preset, train)) {
        Some(()) => String::new(),
        None => "the app is not running yet".to_string(),
    }
}

pub fn set_optimizer(name: &str) -> String {
    let Some(optimizer) = Optimizer::ALL
        .into_iter()
        .find(|o| o.label() == name.trim())
    else {
        let names: Vec<&str> = Optimizer::ALL.iter().map(|o| o.label()).collect();
        return format!(
            "unknown optimizer '{name}' (expected one of {})",
            names.join(", ")
        );
    };
    match with_state(|state| state.set_optimizer(optimizer)) {
        Some(()) => String::new(),
        None => "the app is not running yet".to_string(),
    }
}

/// A promise that resolves (with the status JSON) once exactly `count`
/// more training steps have run; training is paused meanwhile and after.
pub fn train_steps(count: u64) -> js_sys::Promise {
    let id = with_state(|state| state.train_steps(count));
    js_sys::Promise::new(&mut |resolve, reject| match id {
        Some(id) => wait_for_request(id, resolve),
        None => {
            let _: Result<JsValue, JsValue> = reject.call1(
                &JsValue::NULL,
                &JsValue::from_str("the app is not running yet"),
            );
        }
    })
}

/// Where training runs: 0 workers (the page's main thread, in the frame)
/// or `count` Web Workers (the trainer and `count - 1` helpers that share
/// its steps). Returns an empty string on success.
pub fn set_workers(count: u32) -> String {
    if count > crate::state::MAX_WORKERS {
        return format!("{count} workers: at most {}", crate::state::MAX_WORKERS);
    }
    let place = if count == 0 {
        Place::Frame
    } else {
        Place::Worker
    };
    match with_state(|state| {
        state.set_training_place(place);
        if count > 0 {
            state.set_worker_count(count);
        }
        state.training_place() == place
    }) {
        Some(true) => String::new(),
        Some(false) => "the worker could not start (see the notices)".to_string(),
        None => "the app is not running yet".to_string(),
    }
}

/// Imports a weights file's text as "Import weights" would; returns `""`
/// or why it is refused (the current model then stays).
pub fn import_weights(text: &str) -> String {
    with_state(|state| {
        state
            .import_weights("the file", text)
            .err()
            .unwrap_or_default()
    })
    .unwrap_or_else(|| "the app is not running yet".to_string())
}

/// Applies a partial design (`{"j1": 0.8}`, `{"c": 0.3, "lambda": 0.5}`:
/// the shared link's keys and forms, `crate::share::design_with`) as the
/// sliders would; returns `""` or why it is refused.
pub fn set_design(json: &str) -> String {
    with_state(|state| {
        let design = match crate::share::design_with(&state.settings.design, json) {
            Ok(design) => design,
            Err(message) => return message,
        };
        state.set_design(design);
        state.session.design_error.clone().unwrap_or_default()
    })
    .unwrap_or_else(|| "the app is not running yet".to_string())
}

/// Runs the closed loop on a real plant (`{"delta": 0.05, "rate_hz": 200,
/// "encoder_cpr": 4096, "delay": false, "draw": 1}`, any of the keys; the
/// others keep their values) or on the model's plant (`null`), as the
/// "real plant" controls would; returns `""` or the error.
pub fn set_real_plant(json: &str) -> String {
    with_state(|state| {
        match crate::real_plant::real_plant_from_json(state.settings.real_plant.as_ref(), json) {
            Ok(real) => {
                state.set_real_plant(real);
                String::new()
            }
            Err(message) => message,
        }
    })
    .unwrap_or_else(|| "the app is not running yet".to_string())
}

/// Types `text` into the plant editor's field `key` (a plant-file key:
/// `energy.potential`, `parameters.k`, `domain.q_star[0]`, …), opening the
/// editor on the current plant first if it is closed; returns `""` when the
/// fields now describe a valid plant, or the error the editor shows
/// ("energy.potential, column 31: unknown name `q_rest`").
pub fn edit_plant(key: &str, text: &str) -> String {
    with_state(|state| {
        if state.session.plant_editor.is_none() {
            state.open_plant_editor();
        }
        let Some(draft) = state.session.plant_editor.as_mut() else {
            return "the plant editor did not open".to_string();
        };
        if let Err(message) = draft.set_field(key, text) {
            return message;
        }
        draft
            .checked
            .as_ref()
            .err()
            .map(ToString::to_string)
            .unwrap_or_default()
    })
    .unwrap_or_else(|| "the app is not running yet".to_string())
}

/// "Use this plant" of the plant editor: `""`, or why not (no editor, an
/// error standing, an underactuated plant its method cannot take).
pub fn use_edited_plant() -> String {
    with_state(|state| {
        let Some(draft) = state.session.plant_editor.as_ref() else {
            return "the plant editor is not open".to_string();
        };
        match &draft.checked {
            Ok(plant) => {
                let plant = plant.clone();
                match state.use_plant(plant) {
                    // As the button does: the editor closes on the plant used.
                    Ok(()) => {
                        state.session.plant_editor = None;
                        String::new()
                    }
                    Err(why) => why,
                }
            }
            Err(e) => e.to_string(),
        }
    })
    .unwrap_or_else(|| "the app is not running yet".to_string())
}

pub fn set_training(running: bool) -> bool {
    with_state(|state| state.set_running(running)).is_some()
}

pub fn preset_names() -> String {
    let names: Vec<&str> = PRESETS.iter().map(|p| p.id).collect();
    serde_json::to_string(&names).unwrap_or_default()
}
