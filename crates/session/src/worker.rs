//! The engine in a Web Worker (the `trainer_worker` binary): commands
//! arrive as messages, work runs in slices at [`Pace`], each slice a task
//! of its own so that commands get in between, and snapshots go back as
//! transferable buffers.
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

use crate::engine::{Engine, Pace};
use crate::protocol::{decode, encode, Command, Reply};

struct WorkerState {
    engine: Engine,
    scope: DedicatedWorkerGlobalScope,
    channel: MessageChannel,
    last_snapshot: Instant,
    /// A slice is queued (through the channel or a timer).
    queued: bool,
}

thread_local! {
    static STATE: RefCell<Option<WorkerState>> = const { RefCell::new(None) };
}

/// Installs the handlers and says `Ready`. Called once, by the worker's
/// `main`.
pub fn start() -> Result<(), JsValue> {
    let scope: DedicatedWorkerGlobalScope = js_sys::global().dyn_into()?;
    let channel = MessageChannel::new()?;
    let on_command = Closure::<dyn FnMut(MessageEvent)>::new(|event: MessageEvent| {
        let bytes = Uint8Array::new(&event.data()).to_vec();
        with_state(|state| {
            match decode::<Command>(&bytes) {
                Ok(command) => state.engine.handle(command),
                Err(message) => log(&format!("trainer worker: {message}")),
            }
            // The UI sees the outcome of a command at once.
            send_snapshot(state);
        });
        queue_slice(false);
    });
    scope.set_onmessage(Some(on_command.as_ref().unchecked_ref()));
    on_command.forget();
    let on_tick = Closure::<dyn FnMut(MessageEvent)>::new(|_: MessageEvent| tick());
    channel
        .port1()
        .set_onmessage(Some(on_tick.as_ref().unchecked_ref()));
    on_tick.forget();
    let state = WorkerState {
        engine: Engine::new(),
        scope,
        channel,
        last_snapshot: Instant::now(),
        queued: false,
    };
    post(&state.scope, &Reply::Ready);
    STATE.with(|cell| *cell.borrow_mut() = Some(state));
    queue_slice(false);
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
    let mut busy = false;
    with_state(|state| {
        state.queued = false;
        busy = state.engine.work_slice();
        if state.last_snapshot.elapsed() >= Pace::SNAPSHOT {
            send_snapshot(state);
        }
    });
    queue_slice(!busy);
}

/// Queues the next slice: at once, or after [`Pace::IDLE_WAIT`] when there
/// was nothing to do (the snapshots keep coming as a heartbeat).
fn queue_slice(idle: bool) {
    with_state(|state| {
        if state.queued {
            return;
        }
        state.queued = true;
        let queued = if idle {
            let callback = Closure::once_into_js(tick);
            state
                .scope
                .set_timeout_with_callback_and_timeout_and_arguments_0(
                    callback.unchecked_ref(),
                    Pace::IDLE_WAIT.as_millis() as i32,
                )
                .map(|_| ())
        } else {
            state.channel.port2().post_message(&JsValue::NULL)
        };
        if queued.is_err() {
            state.queued = false;
            log("trainer worker: could not queue the next slice");
        }
    });
}

fn send_snapshot(state: &mut WorkerState) {
    state.last_snapshot = Instant::now();
    let snapshot = state.engine.snapshot();
    post(&state.scope, &Reply::Snapshot(Box::new(snapshot)));
}

/// Posts `reply`, its buffer transferred (not copied).
fn post(scope: &DedicatedWorkerGlobalScope, reply: &Reply) {
    match encode(reply) {
        Ok(bytes) => {
            let array = Uint8Array::from(&bytes[..]);
            let transfer = Array::of1(&array.buffer());
            if scope.post_message_with_transfer(&array, &transfer).is_err() {
                log("trainer worker: could not post a message");
            }
        }
        Err(message) => log(&format!("trainer worker: {message}")),
    }
}

fn log(message: &str) {
    web_sys::console::warn_1(&JsValue::from_str(message));
}
