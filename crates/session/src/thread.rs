//! The engine on a native background thread (`nidapbc gui`): commands and
//! snapshots cross by channel, as they cross to a Web Worker by message.

use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender, TryRecvError};
use std::thread::JoinHandle;

use web_time::Instant;

use crate::engine::{Engine, Pace};
use crate::protocol::{Command, Snapshot};

/// The thread and its two channels; dropping it stops the thread.
pub struct EngineThread {
    commands: Sender<Command>,
    snapshots: Receiver<Snapshot>,
    _thread: JoinHandle<()>,
}

/// What [`EngineThread::poll`] found.
pub struct Polled {
    pub snapshots: Vec<Snapshot>,
    /// The thread has stopped (it panicked): why, in words.
    pub stopped: Option<String>,
}

impl EngineThread {
    pub fn spawn() -> Result<Self, String> {
        let (command_tx, command_rx) = mpsc::channel();
        let (snapshot_tx, snapshot_rx) = mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("nidapbc-engine".into())
            .spawn(move || run(&command_rx, &snapshot_tx))
            .map_err(|e| format!("could not start the training thread: {e}"))?;
        Ok(Self {
            commands: command_tx,
            snapshots: snapshot_rx,
            _thread: thread,
        })
    }

    /// Sends a command; `false` if the thread has stopped.
    pub fn send(&self, command: Command) -> bool {
        self.commands.send(command).is_ok()
    }

    /// Every snapshot that arrived.
    pub fn poll(&self) -> Polled {
        let mut snapshots = Vec::new();
        loop {
            match self.snapshots.try_recv() {
                Ok(snapshot) => snapshots.push(snapshot),
                Err(TryRecvError::Empty) => {
                    return Polled {
                        snapshots,
                        stopped: None,
                    }
                }
                Err(TryRecvError::Disconnected) => {
                    return Polled {
                        snapshots,
                        stopped: Some("the training thread stopped (it panicked)".into()),
                    }
                }
            }
        }
    }
}

/// The thread's loop: commands as they come, work at [`Pace`], a snapshot
/// after every command and at least every [`Pace::SNAPSHOT`]. Ends when
/// the UI drops its end.
fn run(commands: &Receiver<Command>, snapshots: &Sender<Snapshot>) {
    let mut engine = Engine::new();
    let mut last_snapshot = Instant::now();
    loop {
        let mut changed = false;
        loop {
            match commands.try_recv() {
                Ok(command) => {
                    engine.handle(command);
                    changed = true;
                }
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => return,
            }
        }
        if !engine.work_slice() {
            match commands.recv_timeout(Pace::IDLE_WAIT) {
                Ok(command) => {
                    engine.handle(command);
                    changed = true;
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return,
            }
        }
        if changed || last_snapshot.elapsed() >= Pace::SNAPSHOT {
            last_snapshot = Instant::now();
            if snapshots.send(engine.snapshot()).is_err() {
                return;
            }
        }
    }
}
