//! Where the underactuated engine runs, behind one interface, as for the
//! paper's plants (`crate::driver`): in the frame (the UI tests, and the
//! fallback), on a native thread (`nidapbc gui`) or in a Web Worker named
//! `under` (the browser). Each answers [`UnderSnapshot`]s.

use web_time::Duration;

use nidapbc_session::under::{UnderCommand, UnderEngine, UnderSnapshot};

use crate::driver::Place;

pub enum UnderDriver {
    Frame(Box<UnderEngine>),
    #[cfg(not(target_arch = "wasm32"))]
    Thread(nidapbc_session::under::UnderThread),
    #[cfg(target_arch = "wasm32")]
    Worker(crate::worker_client::WorkerPort<UnderCommand, nidapbc_session::under::UnderReply>),
}

impl Default for UnderDriver {
    fn default() -> Self {
        UnderDriver::Frame(Box::default())
    }
}

impl UnderDriver {
    /// Off the UI thread: a thread natively, a worker in the browser; the
    /// frame if that fails (with the reason).
    pub fn off_ui_thread() -> (Self, Option<String>) {
        #[cfg(not(target_arch = "wasm32"))]
        let started = nidapbc_session::under::UnderThread::spawn().map(UnderDriver::Thread);
        #[cfg(target_arch = "wasm32")]
        let started = crate::worker_client::WorkerPort::start(nidapbc_session::worker::UNDER_NAME)
            .map(UnderDriver::Worker);
        match started {
            Ok(driver) => (driver, None),
            Err(reason) => (UnderDriver::default(), Some(reason)),
        }
    }

    pub fn place(&self) -> Place {
        match self {
            UnderDriver::Frame(_) => Place::Frame,
            #[cfg(not(target_arch = "wasm32"))]
            UnderDriver::Thread(_) => Place::Thread,
            #[cfg(target_arch = "wasm32")]
            UnderDriver::Worker(_) => Place::Worker,
        }
    }

    /// Sends a command (in the frame: carries it out now).
    pub fn send(&mut self, command: UnderCommand) {
        match self {
            UnderDriver::Frame(engine) => engine.handle(command),
            #[cfg(not(target_arch = "wasm32"))]
            UnderDriver::Thread(thread) => {
                // A stopped thread is noticed by the next poll.
                let _: bool = thread.send(&command);
            }
            #[cfg(target_arch = "wasm32")]
            UnderDriver::Worker(worker) => worker.send(command),
        }
    }

    /// The snapshots since the last poll (in the frame: the work of
    /// `budget`, then one), or why the thread or worker is gone.
    pub fn poll(&mut self, budget: Duration) -> Result<Vec<UnderSnapshot>, String> {
        match self {
            UnderDriver::Frame(engine) => {
                if engine.is_busy() {
                    engine.work_slice(budget);
                }
                Ok(vec![engine.snapshot()])
            }
            #[cfg(not(target_arch = "wasm32"))]
            UnderDriver::Thread(thread) => thread.poll(),
            #[cfg(target_arch = "wasm32")]
            UnderDriver::Worker(worker) => {
                let (replies, stopped) = worker.poll(None);
                if let Some(reason) = stopped {
                    return Err(reason);
                }
                Ok(replies
                    .into_iter()
                    .filter_map(|reply| match reply {
                        nidapbc_session::under::UnderReply::Snapshot(s) => Some(*s),
                        nidapbc_session::under::UnderReply::Ready => None,
                    })
                    .collect())
            }
        }
    }
}
