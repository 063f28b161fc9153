//! Where an engine runs, behind one interface, for every engine
//! ([`Stepped`]): in the frame (the UI tests, and the fallback when no
//! worker starts), on a native thread (`nidapbc gui`) or in a Web Worker
//! (the browser). The state sends each the same commands and reads the
//! same snapshots.

use web_time::Duration;

use nidapbc_session::stepped::{Polled, Stepped};

/// Where training runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Place {
    /// In the frame, on the UI thread, within a time budget per frame.
    Frame,
    /// On a native background thread.
    Thread,
    /// In a Web Worker.
    Worker,
}

impl Place {
    pub fn label(self) -> &'static str {
        match self {
            Place::Frame => "main thread",
            Place::Thread => "thread",
            Place::Worker => "worker",
        }
    }

    /// Off the UI thread: a thread natively, a worker in the browser.
    pub fn off_ui_thread() -> Self {
        if cfg!(target_arch = "wasm32") {
            Place::Worker
        } else {
            Place::Thread
        }
    }
}

pub enum Driver<E: Stepped> {
    Frame(Box<E>),
    #[cfg(not(target_arch = "wasm32"))]
    Thread(nidapbc_session::thread::EngineThread<E>),
    #[cfg(target_arch = "wasm32")]
    Worker(crate::worker_client::WorkerPort<E>),
}

impl<E: Stepped> Default for Driver<E> {
    fn default() -> Self {
        Driver::Frame(Box::default())
    }
}

impl<E: Stepped> Driver<E> {
    /// An engine at `place`, or why it could not start there.
    pub fn start(place: Place) -> Result<Self, String> {
        match place {
            Place::Frame => Ok(Self::default()),
            #[cfg(not(target_arch = "wasm32"))]
            Place::Thread => nidapbc_session::thread::EngineThread::spawn().map(Driver::Thread),
            #[cfg(target_arch = "wasm32")]
            Place::Worker => crate::worker_client::WorkerPort::start().map(Driver::Worker),
            other => Err(format!("no {} on this platform", other.label())),
        }
    }

    pub fn place(&self) -> Place {
        match self {
            Driver::Frame(_) => Place::Frame,
            #[cfg(not(target_arch = "wasm32"))]
            Driver::Thread(_) => Place::Thread,
            #[cfg(target_arch = "wasm32")]
            Driver::Worker(_) => Place::Worker,
        }
    }

    /// In a worker: the module that starts the worker, for its helpers.
    pub fn helper_script(&self) -> Option<String> {
        match self {
            #[cfg(target_arch = "wasm32")]
            Driver::Worker(worker) => Some(worker.script().to_string()),
            _ => None,
        }
    }

    /// Sends a command (in the frame: carries it out now). A thread or
    /// worker that has stopped is noticed by the next [`Self::poll`].
    pub fn send(&mut self, command: E::Command) {
        match self {
            Driver::Frame(engine) => engine.handle(command),
            #[cfg(not(target_arch = "wasm32"))]
            Driver::Thread(thread) => {
                let _: bool = thread.send(&command);
            }
            #[cfg(target_arch = "wasm32")]
            Driver::Worker(worker) => worker.send(command),
        }
    }

    /// In the frame: trains for `train` and analyses for `analysis`;
    /// returns the steps. Elsewhere the engine works by itself: nothing.
    pub fn work_in_frame(&mut self, train: Duration, analysis: Duration) -> u64 {
        match self {
            Driver::Frame(engine) => engine.work_in_frame(train, analysis),
            _ => 0,
        }
    }

    /// The snapshots that arrived (in the frame: one, now).
    pub fn poll(&mut self) -> Polled<E::Snapshot> {
        match self {
            Driver::Frame(engine) => Polled {
                snapshots: vec![engine.snapshot()],
                stopped: None,
            },
            #[cfg(not(target_arch = "wasm32"))]
            Driver::Thread(thread) => thread.poll(),
            #[cfg(target_arch = "wasm32")]
            Driver::Worker(worker) => worker.poll(),
        }
    }
}
