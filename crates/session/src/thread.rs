//! An engine on a native background thread (`nidapbc gui`, the tests):
//! commands and snapshots cross by channel as the postcard bytes that cross
//! to a Web Worker, so the tests exercise the wire format. One wrapper for
//! every [`Stepped`] engine.

use std::marker::PhantomData;
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender, TryRecvError};
use std::thread::JoinHandle;

use web_time::{Duration, Instant};

use crate::helper::{Helper, HelperPool};
use crate::protocol::{decode, encode, HelperCommand, HelperReply};
use crate::stepped::{Outcome, Pace, Polled, Reply, Stepped};

/// The thread and its two channels; dropping it stops the thread.
pub struct EngineThread<E: Stepped> {
    commands: Sender<Vec<u8>>,
    replies: Receiver<Vec<u8>>,
    _thread: JoinHandle<()>,
    _engine: PhantomData<fn() -> E>,
}

impl<E: Stepped> EngineThread<E> {
    pub fn spawn() -> Result<Self, String> {
        let (command_tx, command_rx) = mpsc::channel::<Vec<u8>>();
        let (reply_tx, reply_rx) = mpsc::channel::<Vec<u8>>();
        let thread = std::thread::Builder::new()
            .name(format!("nidapbc-{}", E::NAME))
            .spawn(move || run::<E>(&command_rx, &reply_tx))
            .map_err(|e| format!("could not start the training thread: {e}"))?;
        Ok(Self {
            commands: command_tx,
            replies: reply_rx,
            _thread: thread,
            _engine: PhantomData,
        })
    }

    /// Sends a command; `false` if the thread has stopped.
    pub fn send(&self, command: &E::Command) -> bool {
        encode(command)
            .ok()
            .is_some_and(|bytes| self.commands.send(bytes).is_ok())
    }

    /// Every snapshot that arrived, and why the thread is gone if it is.
    pub fn poll(&self) -> Polled<E::Snapshot> {
        let mut polled = Polled::default();
        loop {
            match self.replies.try_recv() {
                Ok(bytes) => match decode::<Reply<E::Snapshot>>(&bytes) {
                    Ok(Reply::Snapshot(snapshot)) => polled.snapshots.push(*snapshot),
                    Ok(Reply::Ready) => {}
                    Err(reason) => polled.stopped = Some(reason),
                },
                Err(TryRecvError::Empty) => return polled,
                Err(TryRecvError::Disconnected) => {
                    polled.stopped = Some("the training thread stopped (it panicked)".into());
                    return polled;
                }
            }
        }
    }
}

/// The thread's loop: commands as they come, work in slices, a snapshot
/// after every command and at least every [`Pace::SNAPSHOT`]. Ends when
/// the UI drops its end.
fn run<E: Stepped>(commands: &Receiver<Vec<u8>>, replies: &Sender<Vec<u8>>) {
    let mut engine = E::default();
    let send = |engine: &mut E| {
        encode(&Reply::Snapshot(Box::new(engine.snapshot())))
            .ok()
            .is_some_and(|bytes| replies.send(bytes).is_ok())
    };
    let handle = |engine: &mut E, bytes: Vec<u8>| match decode::<E::Command>(&bytes) {
        Ok(command) => {
            engine.handle(command);
            true
        }
        Err(_) => false,
    };
    if encode(&Reply::<E::Snapshot>::Ready)
        .ok()
        .is_none_or(|bytes| replies.send(bytes).is_err())
    {
        return;
    }
    let mut last_snapshot = Instant::now();
    loop {
        let mut changed = false;
        loop {
            match commands.try_recv() {
                Ok(bytes) => changed |= handle(&mut engine, bytes),
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => return,
            }
        }
        match engine.work_slice() {
            Outcome::Busy => {}
            Outcome::Waiting => std::thread::sleep(Duration::from_micros(200)),
            Outcome::Idle => match commands.recv_timeout(Pace::IDLE_WAIT) {
                Ok(bytes) => changed |= handle(&mut engine, bytes),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return,
            },
        }
        if changed || last_snapshot.elapsed() >= Pace::SNAPSHOT {
            last_snapshot = Instant::now();
            if !send(&mut engine) {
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
