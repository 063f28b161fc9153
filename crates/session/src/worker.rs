//! An engine in a Web Worker (the `trainer_worker` binary): one loop for
//! every [`Stepped`] engine. Commands arrive as messages, work runs in
//! slices, each slice a task of its own so that commands get in between,
//! and snapshots go back as transferable buffers, at least every
//! [`Pace::SNAPSHOT`] (the heartbeat). The worker's name says which engine
//! it runs: `trainer` (the paper's plants), `under` (the underactuated
//! ones); a worker named `helper` is a helper instead, started by the
//! trainer worker to compute parts of its work ([`crate::helper`]).
//!
//! Between slices the next one is queued through a `MessageChannel`
//! rather than `setTimeout(0)`, which browsers clamp to 4 ms after a few
//! nested calls (10 % of the time at 40 ms slices).

use std::cell::RefCell;

use js_sys::{Array, Uint8Array};
use wasm_bindgen::closure::Closure;
use wasm_bindgen::{JsCast, JsValue};
use web_sys::{DedicatedWorkerGlobalScope, MessageChannel, MessageEvent};
use web_time::Instant;

use crate::engine::Engine;
use crate::helper::{Helper, HelperPool};
use crate::protocol::{decode, encode, HelperCommand, HelperReply};
use crate::stepped::{Outcome, Pace, Reply, Stepped};
use crate::under::UnderEngine;

/// The name the trainer gives its helper workers.
const HELPER_NAME: &str = "helper";

/// An engine as the worker loop sees it, whatever its type.
trait Hosted {
    /// A command's bytes: carried out (or logged as unreadable).
    fn command(&mut self, bytes: &[u8]);
    fn work_slice(&mut self) -> Outcome;
    /// The snapshot to post now.
    fn snapshot(&mut self) -> Result<Vec<u8>, String>;
}

impl<E: Stepped> Hosted for E {
    fn command(&mut self, bytes: &[u8]) {
        match decode::<E::Command>(bytes) {
            Ok(command) => {
                if let Some((count, script)) = E::helpers_wanted(&command) {
                    let helpers = count.saturating_sub(1) as usize;
                    let pool = (helpers > 0)
                        .then(|| WorkerHelpers::start(helpers, &script))
                        .transpose();
                    match pool {
                        Ok(pool) => {
                            self.set_helpers(pool.map(|p| Box::new(p) as Box<dyn HelperPool>))
                        }
                        Err(message) => log(&format!("{} worker: no helpers: {message}", E::NAME)),
                    }
                }
                self.handle(command);
            }
            Err(message) => log(&format!("{} worker: {message}", E::NAME)),
        }
    }

    fn work_slice(&mut self) -> Outcome {
        Stepped::work_slice(self)
    }

    fn snapshot(&mut self) -> Result<Vec<u8>, String> {
        encode(&Reply::Snapshot(Box::new(Stepped::snapshot(self))))
    }
}

struct WorkerState {
    engine: Box<dyn Hosted>,
    scope: DedicatedWorkerGlobalScope,
    channel: MessageChannel,
    last_snapshot: Instant,
    /// A slice is queued through the channel.
    queued: bool,
    /// A slice is queued on a timer.
    timer: bool,
}

thread_local! {
    static STATE: RefCell<Option<WorkerState>> = const { RefCell::new(None) };
}

/// Installs the handlers and says `Ready`: a helper if the worker is
/// named `helper`, else the engine its name names. Called once, by the
/// worker's `main`.
pub fn start() -> Result<(), JsValue> {
    let scope: DedicatedWorkerGlobalScope = js_sys::global().dyn_into()?;
    let name = scope.name();
    if name == HELPER_NAME {
        return start_helper(scope);
    }
    let engine: Box<dyn Hosted> = if name == UnderEngine::NAME {
        Box::new(UnderEngine::default())
    } else {
        Box::new(Engine::default())
    };
    let channel = MessageChannel::new()?;
    let on_command = Closure::<dyn FnMut(MessageEvent)>::new(|event: MessageEvent| {
        let bytes = Uint8Array::new(&event.data()).to_vec();
        with_state(|state| {
            state.engine.command(&bytes);
            // The UI sees the outcome of a command at once.
            send_snapshot(state);
        });
        queue_slice();
    });
    scope.set_onmessage(Some(on_command.as_ref().unchecked_ref()));
    on_command.forget();
    let on_tick = Closure::<dyn FnMut(MessageEvent)>::new(|_: MessageEvent| tick());
    channel
        .port1()
        .set_onmessage(Some(on_tick.as_ref().unchecked_ref()));
    on_tick.forget();
    match encode(&Reply::<()>::Ready) {
        Ok(bytes) => post_bytes(&scope, &bytes),
        Err(message) => log(&message),
    }
    STATE.with(|cell| {
        *cell.borrow_mut() = Some(WorkerState {
            engine,
            scope,
            channel,
            last_snapshot: Instant::now(),
            queued: false,
            timer: false,
        })
    });
    queue_slice();
    Ok(())
}

fn with_state(f: impl FnOnce(&mut WorkerState)) {
    STATE.with(|cell| {
        if let Some(state) = cell.borrow_mut().as_mut() {
            f(state);
        }
    });
}

/// One slice of work, a snapshot if one is due, and the next slice.
fn tick() {
    let mut outcome = Outcome::Idle;
    with_state(|state| {
        state.queued = false;
        outcome = state.engine.work_slice();
        if state.last_snapshot.elapsed() >= Pace::SNAPSHOT {
            send_snapshot(state);
        }
    });
    match outcome {
        Outcome::Busy => queue_slice(),
        // A helper's answer queues the next slice; the timer is the
        // heartbeat and the helpers' timeout.
        Outcome::Waiting => queue_timer(Pace::HELPER_POLL),
        Outcome::Idle => queue_timer(Pace::IDLE_WAIT),
    }
}

/// Queues the next slice at once (several requests make one slice).
fn queue_slice() {
    with_state(|state| {
        if state.queued {
            return;
        }
        state.queued = true;
        if state.channel.port2().post_message(&JsValue::NULL).is_err() {
            state.queued = false;
            log("worker: could not queue the next slice");
        }
    });
}

/// A slice after `delay`, unless one is already set (an extra slice is
/// harmless: it finds the work where it is).
fn queue_timer(delay: web_time::Duration) {
    with_state(|state| {
        if state.timer {
            return;
        }
        state.timer = true;
        let callback = Closure::once_into_js(|| {
            with_state(|state| state.timer = false);
            tick();
        });
        if state
            .scope
            .set_timeout_with_callback_and_timeout_and_arguments_0(
                callback.unchecked_ref(),
                delay.as_millis() as i32,
            )
            .is_err()
        {
            log("worker: could not set a timer");
        }
    });
}

fn send_snapshot(state: &mut WorkerState) {
    state.last_snapshot = Instant::now();
    match state.engine.snapshot() {
        Ok(bytes) => post_bytes(&state.scope, &bytes),
        Err(message) => log(&format!("worker: {message}")),
    }
}

/// Posts `message`, its buffer transferred (not copied).
fn post<T: serde::Serialize>(scope: &DedicatedWorkerGlobalScope, message: &T) {
    match encode(message) {
        Ok(bytes) => post_bytes(scope, &bytes),
        Err(message) => log(&format!("worker: {message}")),
    }
}

fn post_bytes(scope: &DedicatedWorkerGlobalScope, bytes: &[u8]) {
    let array = Uint8Array::from(bytes);
    let transfer = Array::of1(&array.buffer());
    if scope.post_message_with_transfer(&array, &transfer).is_err() {
        log("worker: could not post a message");
    }
}

thread_local! {
    static HELPER: RefCell<Helper> = RefCell::new(Helper::default());
}

/// A helper: each order is carried out at once, each part posted back as
/// it is done.
fn start_helper(scope: DedicatedWorkerGlobalScope) -> Result<(), JsValue> {
    let reply_scope = scope.clone();
    let on_order = Closure::<dyn FnMut(MessageEvent)>::new(move |event: MessageEvent| {
        let bytes = Uint8Array::new(&event.data()).to_vec();
        let replies = match decode::<HelperCommand>(&bytes) {
            Ok(command) => HELPER.with(|helper| helper.borrow_mut().handle(command)),
            Err(reason) => vec![HelperReply::Refused { work_id: 0, reason }],
        };
        for reply in &replies {
            post(&reply_scope, reply);
        }
    });
    scope.set_onmessage(Some(on_order.as_ref().unchecked_ref()));
    on_order.forget();
    post(&scope, &HelperReply::Ready);
    Ok(())
}

/// The trainer's helper workers.
struct WorkerHelpers {
    workers: Vec<web_sys::Worker>,
    /// Orders waiting for a helper to say it is ready.
    queued: Vec<Vec<HelperCommand>>,
    mailbox: std::rc::Rc<RefCell<HelperMailbox>>,
    script_url: String,
    _handlers: Vec<Closure<dyn FnMut(web_sys::Event)>>,
}

#[derive(Default)]
struct HelperMailbox {
    replies: Vec<(usize, HelperReply)>,
    ready: Vec<bool>,
    failure: Option<String>,
}

impl WorkerHelpers {
    /// Starts `count` helpers from `script` (the module that loads this
    /// binary).
    fn start(count: usize, script: &str) -> Result<Self, String> {
        let parts = Array::of1(&JsValue::from_str(script));
        let options = web_sys::BlobPropertyBag::new();
        options.set_type("text/javascript");
        let blob = web_sys::Blob::new_with_str_sequence_and_options(&parts, &options)
            .map_err(|e| format!("{e:?}"))?;
        let script_url =
            web_sys::Url::create_object_url_with_blob(&blob).map_err(|e| format!("{e:?}"))?;
        let mailbox = std::rc::Rc::new(RefCell::new(HelperMailbox {
            ready: vec![false; count],
            ..HelperMailbox::default()
        }));
        let mut workers = Vec::new();
        let mut handlers = Vec::new();
        for index in 0..count {
            let worker_options = web_sys::WorkerOptions::new();
            worker_options.set_type(web_sys::WorkerType::Module);
            worker_options.set_name(HELPER_NAME);
            let worker = web_sys::Worker::new_with_options(&script_url, &worker_options)
                .map_err(|e| format!("a helper worker could not start: {e:?}"))?;
            let inbox = mailbox.clone();
            let on_reply =
                Closure::<dyn FnMut(web_sys::Event)>::new(move |event: web_sys::Event| {
                    let Some(event) = event.dyn_ref::<MessageEvent>() else {
                        return;
                    };
                    let bytes = Uint8Array::new(&event.data()).to_vec();
                    let mut mailbox = inbox.borrow_mut();
                    match decode::<HelperReply>(&bytes) {
                        Ok(HelperReply::Ready) => mailbox.ready[index] = true,
                        Ok(reply) => mailbox.replies.push((index, reply)),
                        Err(reason) => mailbox.failure = Some(reason),
                    }
                    drop(mailbox);
                    // The trainer may be waiting for this.
                    queue_slice();
                });
            worker.set_onmessage(Some(on_reply.as_ref().unchecked_ref()));
            let inbox = mailbox.clone();
            let on_error =
                Closure::<dyn FnMut(web_sys::Event)>::new(move |event: web_sys::Event| {
                    let message = event
                        .dyn_ref::<web_sys::ErrorEvent>()
                        .map(|e| e.message())
                        .filter(|m| !m.is_empty())
                        .unwrap_or_else(|| "it failed to load or crashed".to_string());
                    inbox.borrow_mut().failure = Some(format!("helper {index}: {message}"));
                    queue_slice();
                });
            worker.set_onerror(Some(on_error.as_ref().unchecked_ref()));
            workers.push(worker);
            handlers.push(on_reply);
            handlers.push(on_error);
        }
        Ok(Self {
            queued: vec![Vec::new(); count],
            workers,
            mailbox,
            script_url,
            _handlers: handlers,
        })
    }

    fn post_to(&self, helper: usize, command: &HelperCommand) {
        let Some(worker) = self.workers.get(helper) else {
            return;
        };
        let posted = encode(command).ok().and_then(|bytes| {
            let array = Uint8Array::from(&bytes[..]);
            let transfer = Array::of1(&array.buffer());
            worker.post_message_with_transfer(&array, &transfer).ok()
        });
        if posted.is_none() {
            self.mailbox.borrow_mut().failure = Some(format!("could not post to helper {helper}"));
        }
    }

    /// Sends what waited for helpers that are now ready.
    fn flush(&mut self) {
        let ready = self.mailbox.borrow().ready.clone();
        for (helper, is_ready) in ready.into_iter().enumerate() {
            if is_ready && !self.queued[helper].is_empty() {
                for command in std::mem::take(&mut self.queued[helper]) {
                    self.post_to(helper, &command);
                }
            }
        }
    }
}

impl HelperPool for WorkerHelpers {
    fn count(&self) -> usize {
        self.workers.len()
    }

    fn send(&mut self, helper: usize, command: &HelperCommand) {
        self.flush();
        let ready = self
            .mailbox
            .borrow()
            .ready
            .get(helper)
            .copied()
            .unwrap_or(false);
        if ready {
            self.post_to(helper, command);
        } else if let Some(queue) = self.queued.get_mut(helper) {
            queue.push(command.clone());
        }
    }

    fn replies(&mut self) -> Vec<(usize, HelperReply)> {
        self.flush();
        std::mem::take(&mut self.mailbox.borrow_mut().replies)
    }

    fn failure(&mut self) -> Option<String> {
        self.mailbox.borrow_mut().failure.take()
    }
}

impl Drop for WorkerHelpers {
    fn drop(&mut self) {
        for worker in &self.workers {
            worker.terminate();
        }
        let _: Result<(), JsValue> = web_sys::Url::revoke_object_url(&self.script_url);
    }
}

fn log(message: &str) {
    web_sys::console::warn_1(&JsValue::from_str(message));
}
