//! The robustness sweep of the current model on the real plant's loop
//! (the explorer's robustness plot and margin): a [`SweepJob`] of the core
//! run in pieces by the analyses, a quarter of their time while other
//! analyses run and all of what they leave. A sweep starts once the live
//! check has passed (the robustness of a controller that does not work on
//! its own model is not the question), and again at most every 30 s while
//! training changes the model.

use serde::{Deserialize, Serialize};
use web_time::{Duration, Instant};

use nidapbc_core::family::AnyModel;
use nidapbc_core::job::Job;
use nidapbc_core::model::TrainedModel;
use nidapbc_core::robust::config::{Digital, RobustConfig};
use nidapbc_core::robust::sweep::{SweepJob, SweepReport};

/// The mismatches of the explorer's robustness plot (δ = 0 … 50 %).
pub const ROBUSTNESS_SWEEP: [f64; 6] = [0.0, 0.02, 0.05, 0.1, 0.2, 0.5];
/// Draws of the real plant per δ (each runs every initial state of the
/// check): fewer than `nidapbc robust`'s 200, so that the plot arrives
/// within a minute in a browser.
pub const ROBUSTNESS_DRAWS: usize = 12;
/// Least time between two sweeps of a model that training changes, s.
const REFRESH_S: f64 = 30.0;

/// What a sweep is of: the real plant's loop, the draws.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustnessRequest {
    pub digital: Digital,
    /// The actuator's limit, N·m.
    pub torque_limit: Option<f64>,
    /// Draws per δ, and their seed.
    pub draws: usize,
    pub seed: u64,
}

impl RobustnessRequest {
    /// The study of `model` this request asks for: the model's horizon
    /// and step, the request's loop and draws, the explorer's sweep, no
    /// bisection.
    pub fn config_for(&self, model: &AnyModel) -> RobustConfig {
        let mut config = model.robust_config();
        config.digital = self.digital.clone();
        config.mismatch.torque_limit = self.torque_limit;
        config.mismatch.delta = 0.0;
        config.samples = self.draws;
        config.seed = self.seed;
        config.sweep = ROBUSTNESS_SWEEP.to_vec();
        config.margin = false;
        config
    }
}

/// A finished sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LiveRobustness {
    pub at_step: u64,
    pub request: RobustnessRequest,
    pub took_s: f64,
    /// The report, or why the study refused the model or a draw.
    pub report: Result<SweepReport, String>,
}

struct Running {
    job: SweepJob,
    at_step: u64,
    request: RobustnessRequest,
    started: Instant,
}

/// The sweep wanted, the one running and the latest finished.
#[derive(Default)]
pub struct Robustness {
    pub wanted: Option<RobustnessRequest>,
    pub latest: Option<LiveRobustness>,
    /// Sweeps finished so far.
    pub finished: u64,
    running: Option<Running>,
    started: Option<Instant>,
    /// Time the sweep may still take of its share, s (a piece is a whole
    /// draw's runs and may overrun a slice: the overrun is paid back).
    credit_s: f64,
}

impl Robustness {
    /// A new request (or none): a running sweep of another request stops.
    pub fn set(&mut self, request: Option<RobustnessRequest>) {
        if request != self.wanted {
            self.wanted = request;
            self.running = None;
            self.latest = None;
            self.credit_s = 0.0;
        }
    }

    /// Drops the work on an outdated model (a new design or system).
    pub fn invalidate(&mut self) {
        self.running = None;
        self.latest = None;
        self.started = None;
        self.credit_s = 0.0;
    }

    /// Progress of the running sweep in [0, 1], if one runs.
    pub fn progress(&self) -> Option<f64> {
        self.running.as_ref().map(|r| r.job.progress())
    }

    /// Whether nothing is left to do for the model at `step`: none wanted,
    /// or the latest is of it (or of an older step, not yet due again).
    /// An unsolved model (`solved` false) waits, without work.
    pub fn is_idle(&self, step: u64, solved: bool) -> bool {
        let Some(wanted) = &self.wanted else {
            return true;
        };
        if !solved && self.running.is_none() {
            return true;
        }
        self.running.is_none()
            && self
                .latest
                .as_ref()
                .is_some_and(|l| &l.request == wanted && (l.at_step == step || !self.due()))
    }

    fn due(&self) -> bool {
        self.started
            .is_none_or(|t| t.elapsed().as_secs_f64() >= REFRESH_S)
    }

    /// Starts a sweep of the model at `step` if one is wanted, the model
    /// is `solved`, and the latest is missing, of another request, or of
    /// an older step and due.
    fn start(&mut self, model: &impl Fn() -> TrainedModel, step: u64, solved: bool) {
        let Some(wanted) = &self.wanted else {
            return;
        };
        if self.running.is_some() || self.is_idle(step, solved) {
            return;
        }
        let model = AnyModel::Full(Box::new(model()));
        let config = wanted.config_for(&model);
        self.started = Some(Instant::now());
        match SweepJob::new(model, config) {
            Ok(job) => {
                self.running = Some(Running {
                    job,
                    at_step: step,
                    request: wanted.clone(),
                    started: Instant::now(),
                });
            }
            Err(e) => self.conclude(step, wanted.clone(), 0.0, Err(e.to_string())),
        }
    }

    fn conclude(
        &mut self,
        at_step: u64,
        request: RobustnessRequest,
        took_s: f64,
        report: Result<SweepReport, String>,
    ) {
        self.latest = Some(LiveRobustness {
            at_step,
            request,
            took_s,
            report,
        });
        self.finished += 1;
    }

    /// Starts a sweep if one is due (the model at `step` is `solved`: its
    /// last live check passed), then runs its pieces while its credit
    /// lasts; `share` is added to the credit (what is not spent carries
    /// over to the next call, up to one share).
    pub fn advance(
        &mut self,
        model: &impl Fn() -> TrainedModel,
        step: u64,
        share: Duration,
        solved: bool,
    ) {
        self.start(model, step, solved);
        if self.running.is_none() {
            self.credit_s = 0.0;
            return;
        }
        self.credit_s = (self.credit_s + share.as_secs_f64()).min(2.0 * share.as_secs_f64());
        while self.credit_s > 0.0 {
            let Some(running) = self.running.as_mut() else {
                break;
            };
            let piece = Instant::now();
            let done = running.job.advance(usize::MAX);
            self.credit_s -= piece.elapsed().as_secs_f64();
            if done {
                if let Some(running) = self.running.take() {
                    let took_s = running.started.elapsed().as_secs_f64();
                    let report = match running.job.error() {
                        Some(e) => Err(e.to_string()),
                        None => Ok(running.job.finish()),
                    };
                    self.conclude(running.at_step, running.request, took_s, report);
                }
            }
        }
    }
}
