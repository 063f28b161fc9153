//! The browser side: starting eframe's web runner on the page's canvas, the
//! JS surface (`status()`, `export_weights()`, `load_preset()`,
//! `train_steps()`, …), downloads, the file picker and the design in the
//! URL fragment. The trainer worker's page end is `worker_client`.

use std::cell::RefCell;

use wasm_bindgen::closure::Closure;
use wasm_bindgen::{JsCast, JsValue};

use nidapbc_core::train::config::Optimizer;

use super::driver::Place;
use super::inbox::{Inbox, IncomingFile};
use super::notices::Level;
use super::presets::{Preset, PRESETS};
use super::share::SharedDesign;
use super::state::ExplorerState;
use super::ExplorerApp;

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
    if let Some(preset) = super::presets::UnderPreset::find(name) {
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

thread_local! {
    /// `train_steps` promises waiting for their steps, by request id.
    static WAITING: RefCell<Vec<(u64, js_sys::Function)>> = const { RefCell::new(Vec::new()) };
}

/// A promise that resolves (with the status JSON) once exactly `count`
/// more training steps have run; training is paused meanwhile and after.
pub fn train_steps(count: u64) -> js_sys::Promise {
    let id = with_state(|state| state.train_steps(count));
    js_sys::Promise::new(&mut |resolve, reject| match id {
        Some(id) => WAITING.with(|waiting| waiting.borrow_mut().push((id, resolve))),
        None => {
            let _: Result<JsValue, JsValue> = reject.call1(
                &JsValue::NULL,
                &JsValue::from_str("the app is not running yet"),
            );
        }
    })
}

/// Resolves the promises of finished `train_steps` requests; called every
/// frame.
pub fn settle_requests(state: &mut ExplorerState) {
    if state.session.completed_requests.is_empty() {
        return;
    }
    let completed = std::mem::take(&mut state.session.completed_requests);
    let status = JsValue::from_str(&crate::status::status_json(state));
    WAITING.with(|waiting| {
        waiting.borrow_mut().retain(|(id, resolve)| {
            if completed.contains(id) {
                let _: Result<JsValue, JsValue> = resolve.call1(&JsValue::NULL, &status);
                false
            } else {
                true
            }
        });
    });
}

/// Where training runs: 0 workers (the page's main thread, in the frame)
/// or `count` Web Workers (the trainer and `count - 1` helpers that share
/// its steps). Returns an empty string on success.
pub fn set_workers(count: u32) -> String {
    if count > super::state::MAX_WORKERS {
        return format!("{count} workers: at most {}", super::state::MAX_WORKERS);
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

pub fn set_training(running: bool) -> bool {
    with_state(|state| state.set_running(running)).is_some()
}

pub fn preset_names() -> String {
    let names: Vec<&str> = PRESETS.iter().map(|p| p.id).collect();
    serde_json::to_string(&names).unwrap_or_default()
}

/// Applies a design from `#design=…`, if the URL has one.
pub fn apply_shared_link(state: &mut ExplorerState) {
    let Some(hash) = web_sys::window().and_then(|w| w.location().hash().ok()) else {
        return;
    };
    match super::presets::UnderPreset::from_fragment(&hash) {
        Ok(Some(preset)) => return state.open_underactuated(&preset),
        Ok(None) => {}
        Err(message) => return state.notice(Level::Error, message),
    }
    match super::share::lesson_from_fragment(&hash) {
        Ok(Some(index)) => return state.start_lesson(index),
        Ok(None) => {}
        Err(message) => return state.notice(Level::Error, message),
    }
    match SharedDesign::from_fragment(&hash) {
        Ok(Some(shared)) => {
            let mut settings = state.settings.clone();
            shared.apply_to(&mut settings);
            state.load_settings(settings);
            state.notice(Level::Info, "Design loaded from the link".into());
        }
        Ok(None) => {}
        Err(message) => state.notice(Level::Error, message),
    }
}

/// Puts the fragment in the address bar; returns the full link.
pub fn set_fragment(fragment: &str) -> Result<String, String> {
    let window = web_sys::window().ok_or("no window")?;
    let location = window.location();
    let base = format!(
        "{}{}",
        location.origin().map_err(js_error)?,
        location.pathname().map_err(js_error)?
    );
    let link = format!("{base}#{fragment}");
    window
        .history()
        .map_err(js_error)?
        .replace_state_with_url(&JsValue::NULL, "", Some(&link))
        .map_err(js_error)?;
    Ok(link)
}

fn js_error(e: JsValue) -> String {
    e.as_string().unwrap_or_else(|| format!("{e:?}"))
}

/// Offers `text` as a file download.
pub fn download(file_name: &str, text: &str) -> Result<(), String> {
    let document = web_sys::window()
        .and_then(|w| w.document())
        .ok_or("no document")?;
    let parts = js_sys::Array::new();
    parts.push(&JsValue::from_str(text));
    let options = web_sys::BlobPropertyBag::new();
    options.set_type("application/json");
    let blob =
        web_sys::Blob::new_with_str_sequence_and_options(&parts, &options).map_err(js_error)?;
    let url = web_sys::Url::create_object_url_with_blob(&blob).map_err(js_error)?;
    let anchor: web_sys::HtmlAnchorElement = document
        .create_element("a")
        .map_err(js_error)?
        .dyn_into()
        .map_err(|_| "not an anchor".to_string())?;
    anchor.set_href(&url);
    anchor.set_download(file_name);
    anchor.click();
    web_sys::Url::revoke_object_url(&url).map_err(js_error)?;
    Ok(())
}

/// Opens the browser's file picker; the chosen file arrives in `inbox`.
pub fn pick_file(inbox: Inbox) -> Result<(), String> {
    let document = web_sys::window()
        .and_then(|w| w.document())
        .ok_or("no document")?;
    let input: web_sys::HtmlInputElement = document
        .create_element("input")
        .map_err(js_error)?
        .dyn_into()
        .map_err(|_| "not an input".to_string())?;
    input.set_type("file");
    input.set_accept(".json,application/json");
    let picked = input.clone();
    let on_change = Closure::once(move || {
        let Some(file) = picked.files().and_then(|files| files.get(0)) else {
            return;
        };
        let name = file.name();
        let promise = file.text();
        wasm_bindgen_futures::spawn_local(async move {
            let contents = wasm_bindgen_futures::JsFuture::from(promise)
                .await
                .map_err(js_error)
                .and_then(|v| v.as_string().ok_or_else(|| "not text".to_string()));
            inbox.borrow_mut().push(IncomingFile { name, contents });
        });
    });
    input.set_onchange(Some(on_change.as_ref().unchecked_ref()));
    on_change.forget();
    input.click();
    Ok(())
}
