//! Training: Adam until a convergence tolerance, then L-BFGS (the paper's
//! schedule) or Levenberg–Marquardt ([`Optimizer::GaussNewton`], see
//! [`crate::train::gauss_newton`]) on the `H_a` weights, steppable one iteration at a time or within a time budget so
//! that a browser frame can train a little and draw. Bit-for-bit
//! deterministic for a seed; a non-finite loss or gradient reverts to the
//! last finite weights and halves the learning rate.
//!
//! The optimiser's state lives in its phase (`Phase`), so the phase and
//! the state cannot disagree; the faces read its [`PhaseKind`].

use std::cell::RefCell;
use std::rc::Rc;

use argmin::core::Problem;
use web_time::{Duration, Instant};

use crate::design::{Design, DesignError, DesignWarning, ValidDesign};
use crate::model::{TrainedModel, TrainingRecord};
use crate::nn::networks::Networks;
use crate::plant::System;
use crate::robust::real_plant::training_variants;
use crate::train::collocation::sample_domain_with;
use crate::train::config::{Optimizer, Schedule, TrainConfig};
use crate::train::events::{
    FinishReason, HistoryPoint, LbfgsCause, PhaseKind, TrainEvent, TrainEventKind,
};
use crate::train::gauss_newton::{self as gn, Damping};
use crate::train::loss::{Loss, LossTerms};
use crate::train::optim::{Adam, Lbfgs, LossProblem};
use crate::train::parts::{LossSetup, PartResult, Pending, Work};

/// The equilibrium's weight in a robust run, times the default
/// (docs/MEASUREMENTS.md, "Robustness").
pub const ROBUST_EQ_WEIGHT: f64 = 10.0;

/// Adam's state: the moments and the switch test's window.
#[derive(Debug)]
struct AdamPhase {
    adam: Adam,
    /// Best loss in the current window and the Adam step it was seen at.
    best_in_window: (u64, f64),
    window_start_loss: f64,
    /// The step's loss evaluation has been asked for.
    awaiting: bool,
}

impl AdamPhase {
    fn new(len: usize, adam_steps: u64) -> Self {
        Self {
            adam: Adam::new(len),
            best_in_window: (adam_steps, f64::INFINITY),
            window_start_loss: f64::INFINITY,
            awaiting: false,
        }
    }
}

/// L-BFGS on the H_a weights with Adam on the R2 weights alongside.
struct LbfgsPhase {
    run: Lbfgs,
    /// Adam moments of the R2 weights (kept across L-BFGS restarts).
    adam_r2: Adam,
    /// L-BFGS iterations before this run started.
    base: u64,
}

/// The normal equations at the current weights, kept while steps are
/// rejected (only `μ` changes).
struct GnModel {
    gram: gn::Gram,
    /// The damping's scale ([`gn::damping_scale`]).
    scale: f64,
    /// The loss's exact gradient over `θ_Ha` (hinges included).
    grad: Vec<f64>,
    energy: f64,
    terms: LossTerms,
}

/// Where a Gauss–Newton iteration stands. An iteration is a few slices
/// (the loss, `JᵀJ` a block of points at a time, the factorisation, the
/// trial step), so that [`Trainer::run_for`] keeps to a frame budget;
/// [`Trainer::step`] runs them all. The loss and `JᵀJ` are [`Work`] in
/// parts, which others may compute ([`Trainer::slice_shared`]). Neither
/// the slicing nor who computes the parts changes the result.
enum GnWork {
    /// Ask for the loss and its gradient at the current weights.
    Start,
    /// Waiting for them.
    AwaitStart,
    /// Waiting for `JᵀJ` at the current weights.
    AwaitGram { terms: LossTerms, grad: Vec<f64> },
    /// Factor `JᵀJ + μ s I` and solve for a trial step.
    Solve(GnModel),
    /// After a rejected trial with the closed-loop rate on: R2 has moved
    /// (Adam) and the rate depends on it, so the model's energy and
    /// gradient are taken again at the current weights (`JᵀJ` does not
    /// depend on R2 and is kept); a retry then compares like with like.
    Refresh(GnModel),
    /// Waiting for that loss.
    AwaitRefresh(GnModel),
    /// Ask for the loss at the trial step.
    Trial {
        model: GnModel,
        delta: Vec<f64>,
        predicted: f64,
    },
    /// Waiting for it; keep the step if the gain ratio is positive.
    AwaitTrial {
        model: GnModel,
        trial: Vec<f64>,
        predicted: f64,
    },
}

/// Levenberg–Marquardt on the H_a weights with Adam on the R2 weights.
struct GnPhase {
    damping: Damping,
    work: GnWork,
    adam_r2: Adam,
    /// Accepted steps in a row that reduced the loss by a negligible fraction.
    small_steps: u32,
}

/// The optimiser and the state only it uses.
enum Phase {
    Adam(AdamPhase),
    /// Boxed: the L-BFGS state is ten times Adam's.
    Lbfgs(Box<LbfgsPhase>),
    GaussNewton(Box<GnPhase>),
    Done,
}

impl Phase {
    fn kind(&self) -> PhaseKind {
        match self {
            Phase::Adam(_) => PhaseKind::Adam,
            Phase::Lbfgs(_) => PhaseKind::Lbfgs,
            Phase::GaussNewton(_) => PhaseKind::GaussNewton,
            Phase::Done => PhaseKind::Done,
        }
    }
}

/// The weights and their scratch space.
struct Weights {
    theta: Vec<f64>,
    grad: Vec<f64>,
    last_finite: Vec<f64>,
}

/// How far training has come.
#[derive(Default)]
struct Progress {
    adam_steps: u64,
    lbfgs_iterations: u64,
    gn_iterations: u64,
    /// The counts when the current design began (the schedule's limits
    /// apply to each design: a design change is a new solve, warm).
    design_base: DesignBase,
    /// L-BFGS restarts in a row that made no progress.
    failed_restarts: u32,
    /// Collocation sets drawn after the first.
    resample_count: u64,
    elapsed: Duration,
}

/// [`Progress`]'s counts when the current design began.
#[derive(Clone, Copy, Debug, Default)]
struct DesignBase {
    lbfgs_iterations: u64,
    gn_iterations: u64,
}

/// What the faces read back: the history, the events, the latest terms.
#[derive(Default)]
struct Record {
    history: Vec<HistoryPoint>,
    events: Vec<TrainEvent>,
    last_terms: LossTerms,
}

pub struct Trainer {
    design: ValidDesign,
    config: TrainConfig,
    warnings: Vec<DesignWarning>,
    nets: Networks,
    loss: Rc<RefCell<Loss>>,
    problem: Problem<LossProblem>,
    weights: Weights,
    learning_rate: f64,
    phase: Phase,
    progress: Progress,
    record: Record,
    /// The work the current step waits for.
    pending: Option<Pending>,
    /// Counts changes of the loss (new points, design, configuration).
    loss_version: u64,
    /// The damping of the last Gauss–Newton iteration (a warm restart
    /// goes on from it).
    last_damping: Option<Damping>,
}

impl Trainer {
    /// Initialises the networks from the seed.
    pub fn new(design: ValidDesign, config: TrainConfig) -> Self {
        let nets = Networks::new(design.system().dof(), &config.net, design.design());
        let mut theta = nets.init(config.seed);
        // Start R2 near critical damping of F_d (r = 2a for J1 = (a-1)I),
        // where the transient residual wants it: from Glorot's R2 ~ 0 the
        // band it may end in reaches up to heavily overdamped (slow) loops.
        let n = design.system().dof();
        let critical = 2.0 * design.design().transient_bound();
        let outputs = n * (n + 1) / 2;
        let bias_start = theta.len() - outputs;
        let mut idx = 0;
        for i in 0..n {
            for j in 0..=i {
                theta[bias_start + idx] = if i == j { critical.sqrt() } else { 0.0 };
                idx += 1;
            }
        }
        Self::with_weights(design, config, nets, theta)
    }

    /// Starts from given networks and weights (warm start, imported file).
    pub fn with_weights(
        design: ValidDesign,
        config: TrainConfig,
        nets: Networks,
        theta: Vec<f64>,
    ) -> Self {
        let warnings = design.warnings();
        let loss = Rc::new(RefCell::new(Self::new_loss(&design, &config, &nets)));
        let problem = Problem::new(LossProblem {
            loss: loss.clone(),
            theta_r2: vec![],
        });
        let len = theta.len();
        let mut trainer = Self {
            warnings,
            loss,
            problem,
            weights: Weights {
                grad: vec![0.0; len],
                last_finite: theta.clone(),
                theta,
            },
            learning_rate: config.adam.learning_rate,
            phase: Phase::Adam(AdamPhase::new(len, 0)),
            progress: Progress::default(),
            record: Record::default(),
            pending: None,
            loss_version: 0,
            last_damping: None,
            nets,
            design,
            config,
        };
        trainer.record.last_terms = trainer.evaluate_current();
        trainer
    }

    /// The loss on the run's first collocation set.
    fn new_loss(design: &ValidDesign, config: &TrainConfig, nets: &Networks) -> Loss {
        let x = sample_domain_with(
            design.design(),
            config.points,
            config.seed,
            &config.sampling,
        );
        // Robust training's copies. The faces check the settings before a
        // trainer is built (`training_variants` is what they call), so a
        // refusal cannot reach here from them.
        let variants = config.robust.as_ref().map_or_else(Vec::new, |robust| {
            training_variants(design.system(), robust).unwrap_or_default()
        });
        let mut loss = Loss::with_variants(
            design.system().clone(),
            design.design().clone(),
            nets.clone(),
            x,
            variants,
        );
        if let Some(robust) = &config.robust {
            loss.term_weights.rest = robust.weight;
            // The rest-point rows pull on ∇²H_a(x*), and through the
            // network on ∇H_a(x*): at the default weight the pendulum's
            // |∇H_d(x*)| settled at 2e-3, twice the check's bound.
            loss.term_weights.eq *= ROBUST_EQ_WEIGHT;
        }
        loss
    }

    fn loss(&self) -> std::cell::RefMut<'_, Loss> {
        self.loss.borrow_mut()
    }

    /// A fresh argmin problem over the shared loss (argmin loses its own
    /// when a line search fails).
    fn fresh_problem(&self) -> Problem<LossProblem> {
        let (_, theta_r2) = self.nets.split(&self.weights.theta);
        Problem::new(LossProblem {
            loss: self.loss.clone(),
            theta_r2: theta_r2.to_vec(),
        })
    }

    fn evaluate_current(&mut self) -> LossTerms {
        let theta = self.weights.theta.clone();
        self.loss().evaluate(&theta, None)
    }

    pub fn system(&self) -> &System {
        self.design.system()
    }
    pub fn design(&self) -> &Design {
        self.design.design()
    }
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }
    /// What the design asks for that the residuals cannot deliver.
    pub fn warnings(&self) -> &[DesignWarning] {
        &self.warnings
    }
    pub fn phase_kind(&self) -> PhaseKind {
        self.phase.kind()
    }
    pub fn adam_steps(&self) -> u64 {
        self.progress.adam_steps
    }
    pub fn lbfgs_iterations(&self) -> u64 {
        self.progress.lbfgs_iterations
    }
    /// Levenberg–Marquardt iterations (accepted or not).
    pub fn gn_iterations(&self) -> u64 {
        self.progress.gn_iterations
    }
    pub fn steps(&self) -> u64 {
        self.progress.adam_steps + self.progress.lbfgs_iterations + self.progress.gn_iterations
    }
    pub fn elapsed_s(&self) -> f64 {
        self.progress.elapsed.as_secs_f64()
    }
    /// The loss after every step.
    pub fn history(&self) -> &[HistoryPoint] {
        &self.record.history
    }
    pub fn events(&self) -> &[TrainEvent] {
        &self.record.events
    }
    /// The loss at the current weights.
    pub fn last_terms(&self) -> LossTerms {
        self.record.last_terms
    }
    pub fn theta(&self) -> &[f64] {
        &self.weights.theta
    }
    pub fn networks(&self) -> &Networks {
        &self.nets
    }
    pub fn learning_rate(&self) -> f64 {
        self.learning_rate
    }
    pub fn is_done(&self) -> bool {
        self.phase_kind() == PhaseKind::Done
    }

    /// The current weights as a model (cheap: copies ~2k numbers).
    pub fn model(&self) -> TrainedModel {
        TrainedModel {
            system: self.system().clone(),
            design: self.design().clone(),
            nets: self.nets.clone(),
            theta: self.weights.theta.clone(),
            record: TrainingRecord {
                seed: self.config.seed,
                adam_steps: self.progress.adam_steps,
                // The file counts every iteration after Adam here.
                gauss_newton_iterations: self.progress.gn_iterations,
                lbfgs_iterations: self.progress.lbfgs_iterations,
                loss: self.record.last_terms,
                robust: self.config.robust,
            },
        }
    }

    /// Changes the design and keeps training from the current weights, a
    /// new solve started warm: once past the Adam warm-up, the optimiser
    /// after Adam goes on at once (Gauss–Newton keeps its damping `μ`), and
    /// the schedule's iteration limits count from here.
    pub fn set_design(&mut self, design: Design) -> Result<(), DesignError> {
        let design = ValidDesign::new(self.system().clone(), design)?;
        self.warnings = design.warnings();
        self.design = design;
        // Weights still in their Adam warm-up are not trained yet: Adam
        // goes on with them.
        let trained = !matches!(self.phase, Phase::Adam(_));
        let damping = self.current_damping();
        self.rebuild_loss();
        if trained {
            self.warm_start_with(damping);
        }
        Ok(())
    }

    /// Starts the optimiser after Adam now, from the current weights (they
    /// were trained already: a file given with `nidapbc train --init`).
    pub fn warm_start(&mut self) {
        let damping = self.current_damping();
        self.warm_start_with(damping);
    }

    /// The Gauss–Newton damping to carry over a warm restart: the running
    /// phase's, or the last one's.
    fn current_damping(&self) -> Option<Damping> {
        match &self.phase {
            Phase::GaussNewton(state) => Some(state.damping),
            _ => self.last_damping,
        }
    }

    fn warm_start_with(&mut self, damping: Option<Damping>) {
        self.pending = None;
        self.progress.design_base = DesignBase {
            lbfgs_iterations: self.progress.lbfgs_iterations,
            gn_iterations: self.progress.gn_iterations,
        };
        self.start_after_adam(LbfgsCause::WarmStart);
        if let (Phase::GaussNewton(state), Some(damping)) = (&mut self.phase, damping) {
            state.damping = damping;
        }
    }

    /// Changes the training configuration (points, sampling, seed,
    /// optimiser settings) and keeps training from the current weights on
    /// fresh collocation points, with a fresh optimiser. The networks keep
    /// their shape: a changed `config.net` needs a new trainer.
    pub fn set_config(&mut self, config: TrainConfig) {
        self.config = config;
        self.rebuild_loss();
    }

    /// A fresh loss for the current design and configuration, back to Adam.
    fn rebuild_loss(&mut self) {
        self.loss_version += 1;
        self.loss = Rc::new(RefCell::new(Self::new_loss(
            &self.design,
            &self.config,
            &self.nets,
        )));
        self.problem = self.fresh_problem();
        self.restart_optimiser();
        self.record.last_terms = self.evaluate_current();
    }

    /// Back to Adam from the current weights (fresh moments).
    pub(crate) fn restart_optimiser(&mut self) {
        self.pending = None;
        self.learning_rate = self.config.adam.learning_rate;
        self.phase = Phase::Adam(AdamPhase::new(
            self.weights.theta.len(),
            self.progress.adam_steps,
        ));
    }

    /// Switch to L-BFGS (or Gauss–Newton, as the schedule says) now ("polish").
    pub fn polish(&mut self) {
        if !matches!(self.phase_kind(), PhaseKind::Lbfgs | PhaseKind::GaussNewton) {
            // An Adam step waiting for its loss is dropped.
            self.pending = None;
            self.start_after_adam(LbfgsCause::Polish);
        }
    }

    /// Leaves Adam for the schedule's optimiser.
    fn start_after_adam(&mut self, cause: LbfgsCause) {
        match self.config.schedule.optimizer {
            Optimizer::AdamLbfgs => self.start_lbfgs(cause, None),
            Optimizer::GaussNewton => {
                self.phase = Phase::GaussNewton(Box::new(GnPhase {
                    damping: Damping::default(),
                    work: GnWork::Start,
                    adam_r2: Adam::new(self.nets.r2.param_count()),
                    small_steps: 0,
                }));
                self.event(TrainEventKind::GaussNewtonStarted(cause));
            }
        }
    }

    /// Starts L-BFGS from the current weights; `adam_r2` carries R2's Adam
    /// moments over a restart (fresh ones otherwise).
    fn start_lbfgs(&mut self, cause: LbfgsCause, adam_r2: Option<Adam>) {
        self.problem = self.fresh_problem();
        let theta_h = self.nets.split(&self.weights.theta).0.to_vec();
        let adam_r2 = adam_r2.unwrap_or_else(|| Adam::new(self.nets.r2.param_count()));
        match Lbfgs::start(
            &mut self.problem,
            theta_h,
            self.config.schedule.lbfgs_memory,
        ) {
            Ok(run) => {
                self.phase = Phase::Lbfgs(Box::new(LbfgsPhase {
                    run,
                    adam_r2,
                    base: self.progress.lbfgs_iterations,
                }));
                self.event(TrainEventKind::LbfgsStarted(cause));
            }
            Err(e) => {
                self.event(TrainEventKind::LbfgsFailed(e));
                self.phase = Phase::Done;
            }
        }
    }

    fn event(&mut self, kind: TrainEventKind) {
        self.record.events.push(TrainEvent {
            step: self.steps(),
            kind,
        });
    }

    /// One Adam step, one L-BFGS iteration or one Gauss–Newton
    /// iteration. Returns `false` when done.
    pub fn step(&mut self) -> bool {
        loop {
            let slice = self.slice();
            if slice.completed_step || !slice.more {
                return slice.more;
            }
        }
    }

    /// One slice of work: a step's own part (its parts of [`Work`] are
    /// computed here, with the trainer's loss), or, for `JᵀJ`, one part.
    fn slice(&mut self) -> Slice {
        if let Some(pending) = self.pending.as_ref() {
            if !pending.is_complete() {
                let start = Instant::now();
                self.compute_missing();
                self.progress.elapsed += start.elapsed();
                if self.pending.as_ref().is_some_and(|p| !p.is_complete()) {
                    return Slice::part();
                }
            }
        }
        self.own_slice()
    }

    /// Computes missing parts of the pending work: every block of a loss
    /// at once (in parallel natively), one part of `JᵀJ` (a frame's worth).
    fn compute_missing(&mut self) {
        let Some(mut pending) = self.pending.take() else {
            return;
        };
        let missing = pending.missing();
        if let (Some(&first), Some(&last)) = (missing.first(), missing.last()) {
            let parts = match pending.work {
                Work::Loss { .. } => first..last + 1,
                Work::Gram { .. } => first..first + 1,
            };
            let results = pending.work.compute(&mut self.loss(), parts.clone());
            for (index, result) in parts.zip(results) {
                if pending.parts[index].is_none() {
                    pending.parts[index] = Some(result);
                }
            }
        }
        self.pending = Some(pending);
    }

    /// `Self::slice` for a caller that computes the parts of [`Work`]
    /// itself, here or elsewhere ([`Self::pending_work`],
    /// [`Self::supply`]): `None` while the work is incomplete.
    pub fn slice_shared(&mut self) -> Option<SliceDone> {
        if self.pending.as_ref().is_some_and(|p| !p.is_complete()) {
            return None;
        }
        let slice = self.own_slice();
        Some(SliceDone {
            more: slice.more,
            completed_step: slice.completed_step,
        })
    }

    /// The work the current step waits for and its missing parts.
    pub fn pending_work(&self) -> Option<(&Work, Vec<usize>)> {
        self.pending
            .as_ref()
            .filter(|p| !p.is_complete())
            .map(|p| (&p.work, p.missing()))
    }

    /// Computes part `part` of the pending work with the trainer's loss.
    pub fn compute_part(&mut self, part: usize) {
        if let Some(mut pending) = self.pending.take() {
            if pending.parts.get(part).is_some_and(Option::is_none) {
                let start = Instant::now();
                let result = pending.work.compute(&mut self.loss(), part..part + 1);
                pending.parts[part] = result.into_iter().next();
                self.progress.elapsed += start.elapsed();
            }
            self.pending = Some(pending);
        }
    }

    /// Hands in part `part` of the pending work, computed elsewhere from
    /// this loss (same [`Self::loss_version`]). A part that does not fit
    /// is refused.
    pub fn supply(&mut self, part: usize, result: PartResult) -> Result<(), String> {
        let pending = self.pending.as_mut().ok_or("no work is pending")?;
        let fits = matches!(
            (&pending.work, &result),
            (Work::Loss { .. }, PartResult::Loss(_)) | (Work::Gram { .. }, PartResult::Gram(_))
        );
        let slot = pending
            .parts
            .get_mut(part)
            .ok_or_else(|| format!("no part {part}"))?;
        if !fits {
            return Err(format!("part {part} is of another kind of work"));
        }
        if slot.is_none() {
            *slot = Some(result);
        }
        Ok(())
    }

    /// Counts changes of the loss: parts computed elsewhere must come from
    /// a copy of this version ([`Self::loss_setup`]).
    pub fn loss_version(&self) -> u64 {
        self.loss_version
    }

    /// What another worker needs to build this loss.
    pub fn loss_setup(&self) -> LossSetup {
        LossSetup::of(&self.loss.borrow())
    }

    /// Adds time spent waiting for parts computed elsewhere to the
    /// training time.
    pub fn add_elapsed(&mut self, waited: Duration) {
        self.progress.elapsed += waited;
    }

    /// Asks for `work`; the step goes on when its parts are in.
    fn request(&mut self, work: Work) {
        let pending = Pending::new(work, &self.loss.borrow());
        self.pending = Some(pending);
    }

    /// The loss (and the gradient into the weights' scratch) of the
    /// completed loss request.
    fn take_loss(&mut self) -> (LossTerms, Vec<f64>) {
        let mut grad = std::mem::take(&mut self.weights.grad);
        grad.resize(self.weights.theta.len(), 0.0);
        let terms = match self.pending.take() {
            Some(pending) => pending.loss(&self.loss.borrow(), Some(&mut grad)),
            None => LossTerms::default(),
        };
        (terms, grad)
    }

    /// The phase's own work, its parts of [`Work`] done.
    fn own_slice(&mut self) -> Slice {
        let start = Instant::now();
        // The step owns the phase's state while it runs and puts back the
        // phase it ends in.
        let slice = match std::mem::replace(&mut self.phase, Phase::Done) {
            Phase::Adam(adam) => self.adam_slice(adam),
            Phase::Lbfgs(lbfgs) => Slice::step(self.lbfgs_step(lbfgs)),
            Phase::GaussNewton(state) => self.gn_slice(state),
            Phase::Done => Slice::step(false),
        };
        self.progress.elapsed += start.elapsed();
        slice
    }

    /// Up to `count` steps.
    pub fn run_steps(&mut self, count: u64) {
        for _ in 0..count {
            if !self.step() {
                break;
            }
        }
    }

    /// Slices of work until `budget` has passed (at least one); returns
    /// the steps completed.
    pub fn run_for(&mut self, budget: Duration) -> u64 {
        self.run_for_at_most(budget, u64::MAX)
    }

    /// [`Self::run_for`], stopping after `max_steps` completed steps (a
    /// caller that wants exactly `n` steps, in pieces). With `max_steps`
    /// 0 it does nothing.
    pub fn run_for_at_most(&mut self, budget: Duration, max_steps: u64) -> u64 {
        let start = Instant::now();
        let mut done = 0;
        while done < max_steps {
            let slice = self.slice();
            if !slice.more {
                break;
            }
            if slice.completed_step {
                done += 1;
            }
            if start.elapsed() >= budget {
                break;
            }
        }
        done
    }

    fn record(&mut self, terms: LossTerms) {
        self.record.last_terms = terms;
        self.record.history.push(HistoryPoint {
            step: self.steps(),
            elapsed_s: self.progress.elapsed.as_secs_f64(),
            terms,
        });
    }

    /// An Adam step in two slices: ask for the loss and its gradient,
    /// then the update. Sets the phase it ends in.
    fn adam_slice(&mut self, mut state: AdamPhase) -> Slice {
        let schedule = self.config.schedule.clone();
        if !state.awaiting {
            let adam_steps = self.progress.adam_steps;
            if schedule.resample_every > 0
                && adam_steps > 0
                && adam_steps.is_multiple_of(schedule.resample_every)
            {
                self.resample();
            }
            self.request(Work::Loss {
                theta: self.weights.theta.clone(),
                gradient: true,
            });
            state.awaiting = true;
            self.phase = Phase::Adam(state);
            return Slice::part();
        }
        state.awaiting = false;
        self.adam_update(state, &schedule);
        Slice::step(true)
    }

    /// The rest of an Adam step, its loss in.
    fn adam_update(&mut self, mut state: AdamPhase, schedule: &Schedule) {
        let (terms, grad) = self.take_loss();
        if !terms.is_finite() || grad.iter().any(|g| !g.is_finite()) {
            self.weights.theta.clone_from(&self.weights.last_finite);
            self.learning_rate *= 0.5;
            state.adam = Adam::new(self.weights.theta.len());
            self.event(TrainEventKind::RevertedNonFinite {
                learning_rate: self.learning_rate,
            });
            self.weights.grad = grad;
            self.progress.adam_steps += 1;
            self.phase = Phase::Adam(state);
            return;
        }
        self.weights.last_finite.clone_from(&self.weights.theta);
        state.adam.update(
            &self.config.adam,
            self.learning_rate,
            &mut self.weights.theta,
            &grad,
        );
        self.weights.grad = grad;
        self.progress.adam_steps += 1;
        let adam_steps = self.progress.adam_steps;
        self.record(terms);

        if schedule.decay_every > 0 && adam_steps.is_multiple_of(schedule.decay_every) {
            self.learning_rate *= schedule.lr_decay;
        }
        // Convergence test for the switch: relative improvement of the best
        // loss over a window of steps.
        if terms.total < state.best_in_window.1 {
            state.best_in_window = (adam_steps, terms.total);
        }
        if schedule.window > 0 && adam_steps.is_multiple_of(schedule.window) {
            let improvement = (state.window_start_loss - state.best_in_window.1)
                / state.window_start_loss.abs().max(1e-300);
            let stalled = state.window_start_loss.is_finite()
                && improvement < schedule.switch_tolerance
                && adam_steps >= schedule.min_adam_steps;
            state.window_start_loss = state.best_in_window.1;
            if stalled {
                let cause = LbfgsCause::AdamStalled {
                    improvement: improvement.max(0.0),
                    window: schedule.window,
                };
                self.start_after_adam(cause);
                return;
            }
        }
        let max_adam_steps = match schedule.optimizer {
            Optimizer::AdamLbfgs => schedule.max_adam_steps,
            Optimizer::GaussNewton => schedule.max_adam_steps.min(schedule.gn_adam_steps),
        };
        if adam_steps >= max_adam_steps {
            self.start_after_adam(LbfgsCause::AdamLimit);
            return;
        }
        self.phase = Phase::Adam(state);
    }

    /// Fresh collocation points from the next seed of this run's stream.
    fn resample(&mut self) {
        self.progress.resample_count += 1;
        let seed = self
            .config
            .seed
            .wrapping_add(self.progress.resample_count.wrapping_mul(7919));
        let x = sample_domain_with(
            self.design(),
            self.config.points,
            seed,
            &self.config.sampling,
        );
        self.loss().set_points(x);
        self.loss_version += 1;
    }

    /// One L-BFGS iteration; sets the phase it ends in.
    fn lbfgs_step(&mut self, mut state: Box<LbfgsPhase>) -> bool {
        if self.problem.problem.is_none() {
            self.problem = self.fresh_problem();
        }
        let n_h = self.nets.h_a.param_count();
        let before = self.loss_of_energy_part();
        let more = state.run.step(&mut self.problem);
        if let Some((param, cost)) = state.run.current() {
            if cost.is_finite() && param.iter().all(|v| v.is_finite()) {
                self.weights.theta[..n_h].copy_from_slice(param);
            }
        }
        self.progress.lbfgs_iterations = state.base + state.run.iterations;
        let lbfgs_iterations = self.progress.lbfgs_iterations;

        // Adam on R2 with the gradient at the new point (the evaluation is
        // needed for the history anyway).
        let theta = self.weights.theta.clone();
        let mut grad = std::mem::take(&mut self.weights.grad);
        let terms = self.loss().evaluate(&theta, Some(&mut grad));
        if terms.is_finite() && grad.iter().all(|g| g.is_finite()) {
            self.weights.last_finite.clone_from(&self.weights.theta);
            state.adam_r2.update(
                &self.config.adam,
                self.learning_rate,
                &mut self.weights.theta[n_h..],
                &grad[n_h..],
            );
            if let Some(op) = self.problem.problem.as_mut() {
                op.theta_r2.copy_from_slice(&self.weights.theta[n_h..]);
            }
        } else {
            self.weights.theta.clone_from(&self.weights.last_finite);
        }
        self.weights.grad = grad;
        self.record(terms);
        // R2 sits in a narrow band near critical damping where its residual
        // has unbounded slope: keep shrinking Adam's step so it settles.
        let schedule = &self.config.schedule;
        if more && schedule.decay_every > 0 && lbfgs_iterations.is_multiple_of(schedule.decay_every)
        {
            self.learning_rate *= schedule.lr_decay;
        }

        let this_design = lbfgs_iterations - self.progress.design_base.lbfgs_iterations;
        if this_design >= self.config.schedule.max_lbfgs_iterations {
            self.event(TrainEventKind::Finished(FinishReason::IterationLimit));
            self.phase = Phase::Done;
            return false;
        }
        let every = self.config.schedule.lbfgs_resample_every;
        if every > 0 && lbfgs_iterations > state.base && lbfgs_iterations.is_multiple_of(every) {
            self.resample();
            self.progress.failed_restarts = 0;
            self.start_lbfgs(LbfgsCause::Resample, Some(state.adam_r2));
            return self.phase_kind() == PhaseKind::Lbfgs;
        }
        if !more {
            // Line searches fail near the loss's kinks; a restart with
            // fresh curvature memory starts from steepest descent again.
            let after = self.loss_of_energy_part();
            let progressed = after < before * (1.0 - 1e-9);
            self.progress.failed_restarts = if progressed {
                0
            } else {
                self.progress.failed_restarts + 1
            };
            let reason = state.run.finished.clone().unwrap_or_default();
            if self.progress.failed_restarts >= 3 {
                self.event(TrainEventKind::Finished(FinishReason::Stalled { reason }));
                self.phase = Phase::Done;
                return false;
            }
            self.start_lbfgs(
                LbfgsCause::LineSearchRestart { reason },
                Some(state.adam_r2),
            );
            return self.phase_kind() == PhaseKind::Lbfgs;
        }
        self.phase = Phase::Lbfgs(state);
        true
    }

    fn loss_of_energy_part(&self) -> f64 {
        let weights = self.loss().term_weights;
        crate::train::optim::energy_part(&self.record.last_terms, &weights)
    }
}

/// What a [`Trainer::slice_shared`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SliceDone {
    /// Training goes on.
    pub more: bool,
    /// A step (Adam, L-BFGS or Gauss–Newton iteration) was completed.
    pub completed_step: bool,
}

/// What one slice of work did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Slice {
    /// Training goes on.
    more: bool,
    /// A step (Adam, L-BFGS or Gauss–Newton iteration) was completed.
    completed_step: bool,
}

impl Slice {
    fn step(more: bool) -> Self {
        Self {
            more,
            completed_step: true,
        }
    }
    fn part() -> Self {
        Self {
            more: true,
            completed_step: false,
        }
    }
}

impl Trainer {
    /// One slice of a Levenberg–Marquardt iteration ([`GnWork`]). The
    /// normal equations are formed again only after an accepted step.
    fn gn_slice(&mut self, mut state: Box<GnPhase>) -> Slice {
        let n_h = self.nets.h_a.param_count();
        match std::mem::replace(&mut state.work, GnWork::Start) {
            GnWork::Start => {
                self.request(Work::Loss {
                    theta: self.weights.theta.clone(),
                    gradient: true,
                });
                state.work = GnWork::AwaitStart;
            }
            GnWork::AwaitStart => match self.gn_start() {
                Some(work) => state.work = work,
                None => {
                    return Slice::step(self.gn_finish(FinishReason::Stalled {
                        reason: "non-finite loss or gradient".into(),
                    }))
                }
            },
            GnWork::AwaitGram { terms, grad } => {
                let gram = match self.pending.take() {
                    Some(pending) => pending.gram(n_h),
                    None => gn::GramSum::new(n_h).finish(),
                };
                let weights = self.loss().term_weights;
                state.work = GnWork::Solve(GnModel {
                    scale: gn::damping_scale(&gram),
                    gram,
                    grad,
                    energy: crate::train::optim::energy_part(&terms, &weights),
                    terms,
                });
            }
            GnWork::Solve(model) => {
                match gn::solve_step(&model.gram, model.scale, &model.grad, state.damping.mu) {
                    Some(step) => {
                        let delta = gn::corrected(
                            &self.loss(),
                            &self.weights.theta[..n_h],
                            step,
                            &model.gram,
                            &model.grad,
                        );
                        let predicted = gn::predicted_reduction(&model.gram, &model.grad, &delta);
                        state.work = GnWork::Trial {
                            model,
                            delta,
                            predicted,
                        };
                    }
                    None => {
                        // No step at this μ: an iteration that raised it.
                        state.damping.reject();
                        let terms = model.terms;
                        state.work = GnWork::Solve(model);
                        return self.gn_iteration_done(state, terms);
                    }
                }
            }
            GnWork::Refresh(model) => {
                self.request(Work::Loss {
                    theta: self.weights.theta.clone(),
                    gradient: true,
                });
                state.work = GnWork::AwaitRefresh(model);
            }
            GnWork::AwaitRefresh(model) => state.work = self.gn_refresh(model),
            GnWork::Trial {
                model,
                delta,
                predicted,
            } => {
                let mut trial = self.weights.theta.clone();
                for (t, s) in trial[..n_h].iter_mut().zip(&delta) {
                    *t += s;
                }
                self.request(Work::Loss {
                    theta: trial.clone(),
                    gradient: true,
                });
                state.work = GnWork::AwaitTrial {
                    model,
                    trial,
                    predicted,
                };
            }
            GnWork::AwaitTrial {
                model,
                trial,
                predicted,
            } => {
                let terms = self.gn_trial(&mut state, model, trial, predicted);
                return self.gn_iteration_done(state, terms);
            }
        }
        self.phase = Phase::GaussNewton(state);
        Slice::part()
    }

    /// The loss and its gradient at the current weights are in: asks for
    /// `JᵀJ` there; `None` (back to the last finite weights) if they are
    /// not finite.
    fn gn_start(&mut self) -> Option<GnWork> {
        let n_h = self.nets.h_a.param_count();
        let (terms, grad) = self.take_loss();
        let finite = terms.is_finite() && grad.iter().all(|g| g.is_finite());
        let grad_h = grad[..n_h].to_vec();
        self.weights.grad = grad;
        if !finite {
            self.weights.theta.clone_from(&self.weights.last_finite);
            return None;
        }
        self.weights.last_finite.clone_from(&self.weights.theta);
        self.request(Work::Gram {
            theta_h: self.weights.theta[..n_h].to_vec(),
        });
        Some(GnWork::AwaitGram {
            terms,
            grad: grad_h,
        })
    }

    /// The loss at the current weights is in ([`GnWork::Refresh`]): the
    /// model with its energy and gradient, `JᵀJ` kept; or, if they are not
    /// finite, back to the last finite weights and a fresh model.
    fn gn_refresh(&mut self, mut model: GnModel) -> GnWork {
        let n_h = self.nets.h_a.param_count();
        let (terms, grad) = self.take_loss();
        let finite = terms.is_finite() && grad.iter().all(|g| g.is_finite());
        let work = if finite {
            self.weights.last_finite.clone_from(&self.weights.theta);
            let weights = self.loss().term_weights;
            model.energy = crate::train::optim::energy_part(&terms, &weights);
            model.grad = grad[..n_h].to_vec();
            model.terms = terms;
            GnWork::Solve(model)
        } else {
            self.weights.theta.clone_from(&self.weights.last_finite);
            GnWork::Start
        };
        self.weights.grad = grad;
        work
    }

    /// The loss at the trial step `θ_Ha + δ` is in: Adam on R2 there; keeps
    /// the step if the gain ratio is positive, else keeps the model for a
    /// retry at a larger μ. Returns the terms to record.
    fn gn_trial(
        &mut self,
        state: &mut GnPhase,
        model: GnModel,
        mut trial: Vec<f64>,
        predicted: f64,
    ) -> LossTerms {
        let n_h = self.nets.h_a.param_count();
        let (trial_terms, grad) = self.take_loss();
        let weights = self.loss().term_weights;
        let energy = crate::train::optim::energy_part(&trial_terms, &weights);
        let actual = model.energy - energy;
        let rho = if energy.is_finite() && predicted > 0.0 {
            actual / predicted
        } else {
            -1.0
        };
        // Adam on R2 with its gradient here. R2 enters neither the rows
        // nor, without the rate residual, the energy part, so the model
        // stays valid for a retry (see `GnWork::Refresh` for the rate).
        if trial_terms.is_finite() && grad[n_h..].iter().all(|g| g.is_finite()) {
            state.adam_r2.update(
                &self.config.adam,
                self.learning_rate,
                &mut self.weights.theta[n_h..],
                &grad[n_h..],
            );
            trial[n_h..].copy_from_slice(&self.weights.theta[n_h..]);
        }
        self.weights.grad = grad;
        if rho > 0.0 {
            state.damping.accept(rho);
            self.weights.theta = trial;
            let negligible = actual < 1e-6 * model.energy.abs();
            state.small_steps = if negligible { state.small_steps + 1 } else { 0 };
            state.work = GnWork::Start;
            trial_terms
        } else {
            state.damping.reject();
            let terms = model.terms;
            state.work = if self.design().rate.is_some() {
                GnWork::Refresh(model)
            } else {
                GnWork::Solve(model)
            };
            terms
        }
    }

    /// Ends an iteration: records it, and decides whether Gauss–Newton
    /// goes on, hands over to L-BFGS, or training ends.
    fn gn_iteration_done(&mut self, state: Box<GnPhase>, terms: LossTerms) -> Slice {
        self.progress.gn_iterations += 1;
        self.record(terms);
        self.last_damping = Some(state.damping);
        let schedule = &self.config.schedule;
        let iterations = self.progress.gn_iterations;
        if schedule.decay_every > 0 && iterations.is_multiple_of(schedule.decay_every) {
            self.learning_rate *= schedule.lr_decay;
        }
        let this_design = iterations - self.progress.design_base.gn_iterations;
        if this_design >= schedule.max_gn_iterations {
            return Slice::step(self.gn_finish(FinishReason::GaussNewtonLimit));
        }
        let stalled = if state.small_steps >= 5 {
            Some("Gauss-Newton: five accepted steps in a row each reduced the loss by less than 1e-6 of it".to_string())
        } else if state.damping.mu > 1e12 {
            Some(format!(
                "Gauss-Newton: damping μ = {:.1e}, no step reduces the loss",
                state.damping.mu
            ))
        } else {
            None
        };
        if let Some(reason) = stalled {
            // L-BFGS from here, within the L-BFGS iteration limit.
            let adam_r2 = state.adam_r2;
            self.start_lbfgs(LbfgsCause::GaussNewtonStalled { reason }, Some(adam_r2));
            return Slice::step(self.phase_kind() == PhaseKind::Lbfgs);
        }
        self.phase = Phase::GaussNewton(state);
        Slice::step(true)
    }

    fn gn_finish(&mut self, reason: FinishReason) -> bool {
        self.event(TrainEventKind::Finished(reason));
        self.phase = Phase::Done;
        false
    }
}
