//! The one engine contract: commands in, work in slices, snapshots out.
//! The paper's [`crate::engine::Engine`] and the underactuated
//! [`crate::under::UnderEngine`] implement [`Stepped`]; one thread wrapper
//! ([`crate::thread::EngineThread`]), one Web Worker loop
//! (`crate::worker`) and one explorer driver run either, so a new plant
//! family brings an engine and nothing around it.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use web_time::Duration;

use crate::helper::HelperPool;

/// What [`Stepped::work_slice`] leaves to do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// More work: call again at once.
    Busy,
    /// Training waits for the helpers' parts: call again when they answer.
    Waiting,
    /// Nothing to do: wait for commands ([`Pace::IDLE_WAIT`]).
    Idle,
}

/// How an engine off the UI thread (a worker, a thread) is paced by what
/// runs it: a snapshot at least every [`Pace::SNAPSHOT`] (also the
/// heartbeat that tells the UI it is alive), and [`Pace::IDLE_WAIT`]
/// between looks for commands when there is nothing to do.
pub struct Pace;

impl Pace {
    pub const SNAPSHOT: Duration = Duration::from_millis(150);
    pub const IDLE_WAIT: Duration = Duration::from_millis(30);
    /// How often a trainer waiting for helpers looks again by itself.
    pub const HELPER_POLL: Duration = Duration::from_millis(50);
}

/// An engine: the UI sends it commands and draws from its snapshots,
/// wherever it runs (the frame, a native thread, a Web Worker). Its
/// results never depend on where it runs or how its work is sliced.
pub trait Stepped: Default + 'static {
    type Command: Serialize + DeserializeOwned + 'static;
    type Snapshot: Serialize + DeserializeOwned + 'static;

    /// The worker's name in the browser (and the thread's natively).
    const NAME: &'static str;

    /// Carries out one command; one that cannot be carried out says why in
    /// the next snapshot.
    fn handle(&mut self, command: Self::Command);

    /// One piece of work at the engine's own pace, and what to do next.
    fn work_slice(&mut self) -> Outcome;

    /// Work in the UI's frame: trains for about `train`, then analyses for
    /// up to `analysis`; returns the training steps completed.
    fn work_in_frame(&mut self, train: Duration, analysis: Duration) -> u64;

    /// What changed since the last snapshot, and the state as a whole.
    fn snapshot(&mut self) -> Self::Snapshot;

    /// A command that asks for helper workers: how many workers in all,
    /// and the module that starts them.
    fn helpers_wanted(_command: &Self::Command) -> Option<(u32, String)> {
        None
    }

    /// Trains with `helpers` from now on (`None`: alone).
    fn set_helpers(&mut self, _helpers: Option<Box<dyn HelperPool>>) {}
}

/// What an engine sends back: `Ready` once it listens, then snapshots.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Reply<S> {
    Ready,
    Snapshot(Box<S>),
}

/// What a poll of a thread or worker found.
#[derive(Debug)]
pub struct Polled<S> {
    pub snapshots: Vec<S>,
    /// The thread or worker stopped or failed to start: why, in words.
    pub stopped: Option<String>,
}

impl<S> Default for Polled<S> {
    fn default() -> Self {
        Self {
            snapshots: Vec::new(),
            stopped: None,
        }
    }
}
