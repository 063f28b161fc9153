//! The engine on a native background thread (`nidapbc gui`): commands and
//! snapshots cross by channel, as they cross to a Web Worker by message.

use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender, TryRecvError};
use std::thread::JoinHandle;

use web_time::{Duration, Instant};

use crate::engine::{Engine, Outcome, Pace};
use crate::helper::{Helper, HelperPool};
use crate::protocol::{decode, encode, Command, HelperCommand, HelperReply, Snapshot};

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
        let outcome = engine.work_slice();
        if outcome == Outcome::Waiting {
            std::thread::sleep(Duration::from_micros(200));
        } else if outcome == Outcome::Idle {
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

/// Helpers on native threads, speaking the workers' wire format (postcard
/// bytes), so that tests exercise exactly what crosses between workers.
/// (Natively the engine does not need them: rayon shares the work.)
pub struct ThreadHelpers {
    senders: Vec<Sender<Vec<u8>>>,
    replies: Receiver<(usize, Vec<u8>)>,
    failure: Option<String>,
    _threads: Vec<JoinHandle<()>>,
}

impl ThreadHelpers {
    pub fn spawn(count: usize) -> Result<Self, String> {
        let (reply_tx, reply_rx) = mpsc::channel();
        let mut senders = Vec::new();
        let mut threads = Vec::new();
        for index in 0..count {
            let (tx, rx) = mpsc::channel::<Vec<u8>>();
            let replies = reply_tx.clone();
            let thread = std::thread::Builder::new()
                .name(format!("nidapbc-helper-{index}"))
                .spawn(move || {
                    let mut helper = Helper::default();
                    while let Ok(bytes) = rx.recv() {
                        let replies_out = match decode::<HelperCommand>(&bytes) {
                            Ok(command) => helper.handle(command),
                            Err(reason) => vec![HelperReply::Refused { work_id: 0, reason }],
                        };
                        for reply in replies_out {
                            match encode(&reply) {
                                Ok(bytes) => {
                                    if replies.send((index, bytes)).is_err() {
                                        return;
                                    }
                                }
                                Err(_) => return,
                            }
                        }
                    }
                })
                .map_err(|e| format!("could not start a helper thread: {e}"))?;
            senders.push(tx);
            threads.push(thread);
        }
        Ok(Self {
            senders,
            replies: reply_rx,
            failure: None,
            _threads: threads,
        })
    }
}

impl HelperPool for ThreadHelpers {
    fn count(&self) -> usize {
        self.senders.len()
    }

    fn send(&mut self, helper: usize, command: &HelperCommand) {
        let sent = encode(command)
            .ok()
            .and_then(|bytes| self.senders.get(helper)?.send(bytes).ok());
        if sent.is_none() {
            self.failure = Some(format!("helper {helper} is gone"));
        }
    }

    fn replies(&mut self) -> Vec<(usize, HelperReply)> {
        let mut out = Vec::new();
        while let Ok((helper, bytes)) = self.replies.try_recv() {
            match decode::<HelperReply>(&bytes) {
                Ok(reply) => out.push((helper, reply)),
                Err(reason) => self.failure = Some(reason),
            }
        }
        out
    }

    fn failure(&mut self) -> Option<String> {
        self.failure.take()
    }
}
