//! Where the engine runs, behind one interface: in the frame (the UI
//! tests, and the fallback when no worker starts), on a native thread
//! (`nidapbc gui`) or in a Web Worker (the browser). The state sends every
//! one the same [`Command`]s and reads the same [`Snapshot`]s.

use web_time::Duration;

use nidapbc_session::engine::Engine;
use nidapbc_session::protocol::{Command, Snapshot};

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
}

/// What a poll found.
#[derive(Default)]
pub struct Polled {
    pub snapshots: Vec<Snapshot>,
    /// The thread or worker stopped or failed to start: why, in words.
    pub stopped: Option<String>,
}

pub enum Driver {
    Frame(Box<Engine>),
    #[cfg(not(target_arch = "wasm32"))]
    Thread(nidapbc_session::thread::EngineThread),
    #[cfg(target_arch = "wasm32")]
    Worker(crate::worker_client::WorkerClient),
}

impl Default for Driver {
    fn default() -> Self {
        Driver::Frame(Box::default())
    }
}

impl Driver {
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
    pub fn send(&mut self, command: Command) {
        match self {
            Driver::Frame(engine) => engine.handle(command),
            #[cfg(not(target_arch = "wasm32"))]
            Driver::Thread(thread) => {
                let _: bool = thread.send(command);
            }
            #[cfg(target_arch = "wasm32")]
            Driver::Worker(worker) => worker.send(command),
        }
    }

    /// In the frame: trains for `train` and analyses for `analysis`;
    /// returns the steps. Elsewhere the engine works by itself: nothing.
    pub fn work_in_frame(&mut self, train: Duration, analysis: Duration) -> u64 {
        match self {
            Driver::Frame(engine) => engine.work(train, analysis),
            #[allow(unreachable_patterns)]
            _ => 0,
        }
    }

    /// The snapshots that arrived (in the frame: one, now).
    pub fn poll(&mut self) -> Polled {
        match self {
            Driver::Frame(engine) => Polled {
                snapshots: vec![engine.snapshot()],
                stopped: None,
            },
            #[cfg(not(target_arch = "wasm32"))]
            Driver::Thread(thread) => {
                let polled = thread.poll();
                Polled {
                    snapshots: polled.snapshots,
                    stopped: polled.stopped,
                }
            }
            #[cfg(target_arch = "wasm32")]
            Driver::Worker(worker) => worker.poll(),
        }
    }
}
