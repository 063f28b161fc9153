//! The page's end of a Web Worker: starts it, queues commands until it is
//! ready, and collects its replies and its death. Two run from the same
//! `trainer_worker` binary: the trainer (the paper's plants,
//! [`WorkerClient`]) and the underactuated engine (a [`WorkerPort`] named
//! `under`).
//!
//! The worker's files (`trainer_worker.js`, `trainer_worker_bg.wasm`) have
//! fixed names (Trunk does not hash worker files, trunk-rs/trunk#405), so
//! the worker is started from a small module that imports them with the
//! page's build id in the URL: a new build never meets a cached old
//! worker. The build id is the hash Trunk gave the explorer's own wasm.

use std::cell::RefCell;
use std::rc::Rc;

use js_sys::{Array, Uint8Array};
use serde::de::DeserializeOwned;
use serde::Serialize;
use wasm_bindgen::closure::Closure;
use wasm_bindgen::{JsCast, JsValue};
use web_time::{Duration, Instant};

use nidapbc_session::protocol::{decode, encode, Command, Reply};
use nidapbc_session::under::UnderReply;

use crate::driver::Polled;

/// A worker that has not said `Ready` within this is taken as failed.
const START_TIMEOUT: Duration = Duration::from_secs(30);
/// A ready trainer sends a snapshot at least every 150 ms; one silent for
/// this long has died (a worker closed or terminated fires no event).
const SILENCE_TIMEOUT: Duration = Duration::from_secs(5);

/// A reply that says the worker listens.
pub trait ReadyReply {
    fn is_ready(&self) -> bool;
}

impl ReadyReply for Reply {
    fn is_ready(&self) -> bool {
        matches!(self, Reply::Ready)
    }
}

impl ReadyReply for UnderReply {
    fn is_ready(&self) -> bool {
        matches!(self, UnderReply::Ready)
    }
}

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

/// One worker speaking commands `C` and replies `R` (postcard bytes).
pub struct WorkerPort<C, R> {
    worker: web_sys::Worker,
    mailbox: Rc<RefCell<Mailbox<R>>>,
    ready: bool,
    queued: Vec<C>,
    started: Instant,
    /// The module that starts the worker (helpers start from it too).
    script: String,
    script_url: String,
    _on_message: Closure<dyn FnMut(web_sys::MessageEvent)>,
    _on_error: Closure<dyn FnMut(web_sys::Event)>,
}

impl<C: Serialize, R: DeserializeOwned + ReadyReply + 'static> WorkerPort<C, R> {
    /// Starts the `trainer_worker` binary as a worker named `name`.
    pub fn start(name: &str) -> Result<Self, String> {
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

        let mailbox = Rc::new(RefCell::new(Mailbox::<R>::default()));
        let inbox = mailbox.clone();
        let on_message = Closure::<dyn FnMut(web_sys::MessageEvent)>::new(
            move |event: web_sys::MessageEvent| {
                let bytes = Uint8Array::new(&event.data()).to_vec();
                let mut mailbox = inbox.borrow_mut();
                mailbox.last_message = Some(Instant::now());
                match decode::<R>(&bytes) {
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

    pub fn send(&mut self, command: C) {
        if self.ready {
            self.post(&command);
        } else {
            // Messages sent before the worker listens would be lost.
            self.queued.push(command);
        }
    }

    fn post(&mut self, command: &C) {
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

    /// The replies that arrived (`Ready` taken here), and why the worker
    /// is gone if it is; `silence` is how long a ready worker may say
    /// nothing before it counts as dead (`None`: it may idle silently).
    pub fn poll(&mut self, silence: Option<Duration>) -> (Vec<R>, Option<String>) {
        let (replies, failure, last_message) = {
            let mut mailbox = self.mailbox.borrow_mut();
            (
                std::mem::take(&mut mailbox.replies),
                mailbox.failure.take(),
                mailbox.last_message,
            )
        };
        let mut out = Vec::new();
        for reply in replies {
            if reply.is_ready() {
                self.ready = true;
                for command in std::mem::take(&mut self.queued) {
                    self.post(&command);
                }
            } else {
                out.push(reply);
            }
        }
        let stopped = failure.or_else(|| {
            if !self.ready && self.started.elapsed() > START_TIMEOUT {
                Some(format!(
                    "it did not start within {} s",
                    START_TIMEOUT.as_secs()
                ))
            } else if let Some(silence) = silence.filter(|_| self.ready) {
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
        (out, stopped)
    }

    pub fn script(&self) -> &str {
        &self.script
    }

    /// Whether the worker has said it is ready.
    pub fn is_ready(&self) -> bool {
        self.ready
    }
}

impl<C, R> Drop for WorkerPort<C, R> {
    fn drop(&mut self) {
        self.worker.terminate();
        let _: Result<(), JsValue> = web_sys::Url::revoke_object_url(&self.script_url);
    }
}

/// The trainer worker (the paper's plants).
pub struct WorkerClient(WorkerPort<Command, Reply>);

impl WorkerClient {
    /// Starts the trainer worker.
    pub fn start() -> Result<Self, String> {
        WorkerPort::start("trainer").map(WorkerClient)
    }

    pub fn send(&mut self, command: Command) {
        self.0.send(command);
    }

    pub fn poll(&mut self) -> Polled {
        let (replies, stopped) = self.0.poll(Some(SILENCE_TIMEOUT));
        let snapshots = replies
            .into_iter()
            .filter_map(|reply| match reply {
                Reply::Snapshot(snapshot) => Some(*snapshot),
                Reply::Ready => None,
            })
            .collect();
        Polled { snapshots, stopped }
    }

    pub fn script(&self) -> &str {
        self.0.script()
    }

    /// Whether the worker has said it is ready.
    pub fn is_ready(&self) -> bool {
        self.0.is_ready()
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
