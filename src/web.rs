//! The browser side the app itself uses: downloads, the file picker, the
//! design and lessons in the URL fragment, and the settling of
//! `train_steps()` promises. The page's JS surface is `js_api`; the
//! worker's page end is `worker_client`.

use std::cell::RefCell;

use wasm_bindgen::closure::Closure;
use wasm_bindgen::{JsCast, JsValue};

use super::inbox::{Inbox, IncomingFile};
use super::notices::Level;

use super::share::SharedDesign;
use super::state::ExplorerState;

thread_local! {
    /// `train_steps` promises waiting for their steps, by request id.
    static WAITING: RefCell<Vec<(u64, js_sys::Function)>> = const { RefCell::new(Vec::new()) };
}

/// `resolve` is called with the status once request `id` has finished.
pub fn wait_for_request(id: u64, resolve: js_sys::Function) {
    WAITING.with(|waiting| waiting.borrow_mut().push((id, resolve)));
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

/// Offers `text` as a JSON file download.
pub fn download(file_name: &str, text: &str) -> Result<(), String> {
    download_as(file_name, text, "application/json")
}

/// Offers `bytes` as a file download of the MIME type `mime`.
pub fn download_bytes(file_name: &str, bytes: &[u8], mime: &str) -> Result<(), String> {
    let array = js_sys::Uint8Array::from(bytes);
    download_parts(file_name, &JsValue::from(array), mime)
}

/// Offers `text` as a file download of the MIME type `mime`.
pub fn download_as(file_name: &str, text: &str, mime: &str) -> Result<(), String> {
    download_parts(file_name, &JsValue::from_str(text), mime)
}

/// A download of one blob part (a string or a byte array).
fn download_parts(file_name: &str, part: &JsValue, mime: &str) -> Result<(), String> {
    let document = web_sys::window()
        .and_then(|w| w.document())
        .ok_or("no document")?;
    let parts = js_sys::Array::new();
    parts.push(part);
    let options = web_sys::BlobPropertyBag::new();
    options.set_type(mime);
    let blob = web_sys::Blob::new_with_buffer_source_sequence_and_options(&parts, &options)
        .map_err(js_error)?;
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
    input.set_accept(".json,.toml,application/json");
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
