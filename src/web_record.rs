//! "Record" in the browser: `window.nidapbcRecorder` of web/record.js,
//! called from Rust. Imports nothing of the app (the widgets call it).

use wasm_bindgen::{JsCast, JsValue};

fn js_error(e: JsValue) -> String {
    e.as_string().unwrap_or_else(|| format!("{e:?}"))
}

/// `window.nidapbcRecorder` (web/record.js), if the page has it.
fn recorder() -> Result<JsValue, String> {
    let window = web_sys::window().ok_or("no window")?;
    js_sys::Reflect::get(&window, &JsValue::from_str("nidapbcRecorder"))
        .ok()
        .filter(|r| r.is_object())
        .ok_or_else(|| "the page has no recorder".to_string())
}

fn call(name: &str, args: &[JsValue]) -> Result<JsValue, String> {
    let recorder = recorder()?;
    let function: js_sys::Function = js_sys::Reflect::get(&recorder, &JsValue::from_str(name))
        .map_err(js_error)?
        .dyn_into()
        .map_err(|_| format!("the recorder has no {name}"))?;
    let list = js_sys::Array::new();
    for arg in args {
        list.push(arg);
    }
    function.apply(&recorder, &list).map_err(js_error)
}

/// Starts recording the canvas rectangle `[x, y, w, h]` (physical
/// pixels) as WebM at `fps`.
pub fn record_start(rect: [f64; 4], fps: f64) -> Result<(), String> {
    let args: Vec<JsValue> = rect
        .iter()
        .chain([&fps])
        .map(|v| JsValue::from_f64(*v))
        .collect();
    let message = call("start", &args)?.as_string().unwrap_or_default();
    if message.is_empty() {
        Ok(())
    } else {
        Err(message)
    }
}

/// Stops recording; the file downloads when it is complete.
pub fn record_stop() -> Result<(), String> {
    call("stop", &[JsValue::TRUE]).map(|_| ())
}

/// Seconds recorded so far, if recording.
pub fn recording_seconds() -> Option<f64> {
    let seconds = call("recording", &[]).ok()?.as_f64()?;
    (seconds >= 0.0).then_some(seconds)
}
