//! The page's end of a Web Worker: starts it, queues commands until it is
//! ready, and collects its snapshots and its death. One [`WorkerPort`] for
//! every engine ([`Stepped`]); all run from the same `trainer_worker`
//! binary, the worker's name saying which engine it is.
//!
//! The worker's files (`trainer_worker.js`, `trainer_worker_bg.wasm`) have
//! fixed names (Trunk does not hash worker files, trunk-rs/trunk#405), so
//! the worker is started from a small module that imports them with the
//! page's build id in the URL: a new build never meets a cached old
//! worker. The build id is the hash Trunk gave the explorer's own wasm.

use std::cell::RefCell;
use std::rc::Rc;

use js_sys::{Array, Uint8Array};
use wasm_bindgen::closure::Closure;
use wasm_bindgen::{JsCast, JsValue};
use web_time::{Duration, Instant};

use nidapbc_session::protocol::{decode, encode};
use nidapbc_session::stepped::{Polled, Reply, Stepped};

/// A worker that has not said `Ready` within this is taken as failed.
const START_TIMEOUT: Duration = Duration::from_secs(30);
/// A ready engine sends a snapshot at least every 150 ms (its heartbeat);
/// one silent for this long has died (a worker closed or terminated fires
/// no event).
const SILENCE_TIMEOUT: Duration = Duration::from_secs(5);

struct Mailbox<R> {
    replies: Vec<R>,
    failure: Option<String>,
    last_message: Option<Instant>,
}

impl<R> Default for Mailbox<R> {
    fn default() -> Self {
        Self {
            replies: Vec::new(),
            failure: None,
            last_message: None,
        }
    }
}

/// One worker running the engine `E` (postcard bytes each way).
pub struct WorkerPort<E: Stepped> {
    worker: web_sys::Worker,
    mailbox: Rc<RefCell<Mailbox<Reply<E::Snapshot>>>>,
    ready: bool,
    queued: Vec<E::Command>,
    started: Instant,
    /// The module that starts the worker (helpers start from it too).
    script: String,
    script_url: String,
    _on_message: Closure<dyn FnMut(web_sys::MessageEvent)>,
    _on_error: Closure<dyn FnMut(web_sys::Event)>,
}

impl<E: Stepped> WorkerPort<E> {
    /// Starts the `trainer_worker` binary as the worker of `E`.
    pub fn start() -> Result<Self, String> {
        let name = E::NAME;
        let (base, build_id) = worker_base_and_build_id()?;
        let source = format!(
            "import init from '{base}trainer_worker.js?build={build_id}';\n\
             await init({{ module_or_path: '{base}trainer_worker_bg.wasm?build={build_id}' }});\n"
        );
        let parts = Array::of1(&JsValue::from_str(&source));
        // (The helpers' blob is made from the same source in the worker.)
        let options = web_sys::BlobPropertyBag::new();
        options.set_type("text/javascript");
        let blob =
            web_sys::Blob::new_with_str_sequence_and_options(&parts, &options).map_err(js_error)?;
        let script_url = web_sys::Url::create_object_url_with_blob(&blob).map_err(js_error)?;
        let worker_options = web_sys::WorkerOptions::new();
        worker_options.set_type(web_sys::WorkerType::Module);
        worker_options.set_name(name);
        let worker = web_sys::Worker::new_with_options(&script_url, &worker_options)
            .map_err(|e| format!("the browser refused the worker: {}", js_error(e)))?;

        let mailbox = Rc::new(RefCell::new(Mailbox::<Reply<E::Snapshot>>::default()));
        let inbox = mailbox.clone();
        let on_message = Closure::<dyn FnMut(web_sys::MessageEvent)>::new(
            move |event: web_sys::MessageEvent| {
                let bytes = Uint8Array::new(&event.data()).to_vec();
                let mut mailbox = inbox.borrow_mut();
                mailbox.last_message = Some(Instant::now());
                match decode::<Reply<E::Snapshot>>(&bytes) {
                    Ok(reply) => mailbox.replies.push(reply),
                    Err(message) => mailbox.failure = Some(message),
                }
            },
        );
        worker.set_onmessage(Some(on_message.as_ref().unchecked_ref()));
        let inbox = mailbox.clone();
        let on_error = Closure::<dyn FnMut(web_sys::Event)>::new(move |event: web_sys::Event| {
            let message = event
                .dyn_ref::<web_sys::ErrorEvent>()
                .map(|e| e.message())
                .filter(|m| !m.is_empty())
                .unwrap_or_else(|| "it failed to load or crashed".to_string());
            inbox.borrow_mut().failure = Some(message);
        });
        worker.set_onerror(Some(on_error.as_ref().unchecked_ref()));
        Ok(Self {
            worker,
            mailbox,
            ready: false,
            queued: Vec::new(),
            started: Instant::now(),
            script: source,
            script_url,
            _on_message: on_message,
            _on_error: on_error,
        })
    }

    pub fn send(&mut self, command: E::Command) {
        if self.ready {
            self.post(&command);
        } else {
            // Messages sent before the worker listens would be lost.
            self.queued.push(command);
        }
    }

    fn post(&mut self, command: &E::Command) {
        let result = encode(command).and_then(|bytes| {
            let array = Uint8Array::from(&bytes[..]);
            let transfer = Array::of1(&array.buffer());
            self.worker
                .post_message_with_transfer(&array, &transfer)
                .map_err(js_error)
        });
        if let Err(message) = result {
            self.mailbox.borrow_mut().failure = Some(message);
        }
    }

    /// The snapshots that arrived (`Ready` taken here), and why the worker
    /// is gone if it is.
    pub fn poll(&mut self) -> Polled<E::Snapshot> {
        let silence = SILENCE_TIMEOUT;
        let (replies, failure, last_message) = {
            let mut mailbox = self.mailbox.borrow_mut();
            (
                std::mem::take(&mut mailbox.replies),
                mailbox.failure.take(),
                mailbox.last_message,
            )
        };
        let mut snapshots = Vec::new();
        for reply in replies {
            match reply {
                Reply::Ready => {
                    self.ready = true;
                    for command in std::mem::take(&mut self.queued) {
                        self.post(&command);
                    }
                }
                Reply::Snapshot(snapshot) => snapshots.push(*snapshot),
            }
        }
        let stopped = failure.or_else(|| {
            if !self.ready && self.started.elapsed() > START_TIMEOUT {
                Some(format!(
                    "it did not start within {} s",
                    START_TIMEOUT.as_secs()
                ))
            } else if self.ready {
                last_message
                    .is_some_and(|t| t.elapsed() > silence)
                    .then(|| {
                        format!(
                            "it stopped answering ({} s without a message)",
                            silence.as_secs()
                        )
                    })
            } else {
                None
            }
        });
        Polled { snapshots, stopped }
    }

    pub fn script(&self) -> &str {
        &self.script
    }

    /// Whether the worker has said it is ready.
    pub fn is_ready(&self) -> bool {
        self.ready
    }
}

impl<E: Stepped> Drop for WorkerPort<E> {
    fn drop(&mut self) {
        self.worker.terminate();
        let _: Result<(), JsValue> = web_sys::Url::revoke_object_url(&self.script_url);
    }
}

/// The directory the explorer's files are served from, and the hash Trunk
/// gave the explorer's wasm (the build id; the time of day if none).
fn worker_base_and_build_id() -> Result<(String, String), String> {
    let window = web_sys::window().ok_or("no window")?;
    let document = window.document().ok_or("no document")?;
    let wasm_href = document
        .query_selector("link[rel=preload][href$='_bg.wasm']")
        .ok()
        .flatten()
        .and_then(|link| link.get_attribute("href"));
    let location_href = window.location().href().map_err(js_error)?;
    let page = web_sys::Url::new(&location_href).map_err(js_error)?;
    let (base, build_id) = match wasm_href {
        Some(href) => {
            let url = web_sys::Url::new_with_base(&href, &location_href).map_err(js_error)?;
            let path = url.pathname();
            let dir_end = path.rfind('/').map_or(0, |i| i + 1);
            let file = &path[dir_end..];
            let build_id = file
                .trim_end_matches("_bg.wasm")
                .rsplit('-')
                .next()
                .unwrap_or(file)
                .to_string();
            (format!("{}{}", url.origin(), &path[..dir_end]), build_id)
        }
        None => {
            let path = page.pathname();
            let dir_end = path.rfind('/').map_or(0, |i| i + 1);
            (
                format!("{}{}", page.origin(), &path[..dir_end]),
                format!("{}", js_sys::Date::now() as u64),
            )
        }
    };
    Ok((base, build_id))
}

fn js_error(e: JsValue) -> String {
    e.as_string()
        .or_else(|| {
            e.dyn_ref::<js_sys::Error>()
                .map(|e| String::from(e.message()))
        })
        .unwrap_or_else(|| format!("{e:?}"))
}
