//! The Monte-Carlo study: a fixed, seeded set of draws of the real plant,
//! every initial state of the check on each, the neural controller and the
//! baseline side by side; the robustness margin (the largest `δ` at which
//! every draw succeeds) by bisection; a sweep over `δ`.
//!
//! Every draw keeps its directions `ξ` at every `δ` (its parameters are
//! `p (1 + δ ξ)`), so the draws at a larger `δ` are the same plants pushed
//! further. The margin's search assumes what bisection always assumes,
//! per draw: a draw that succeeds at `δ` succeeds at every smaller `δ`
//! (and one that fails, at every larger). With that, the margin is the
//! smallest of the draws' own margins: the draw that failed at the
//! smallest `δ` is bisected alone (a few runs per step), then every other
//! draw is run once at the `δ` found, the likeliest to fail first; one
//! that fails there becomes the draw to bisect, below it. Each draw's runs
//! form one batch (its outcome does not depend on which other draws run
//! with it); natively the draws, and the two controllers' searches, run in
//! parallel and are collected in a fixed order, so the report is the same
//! for any number of threads.

use serde::{Deserialize, Serialize};

use crate::closed_loop::{ClosedLoop, Controller};
use crate::robust::config::{RobustConfig, RobustError, DELTA_MAX};
use crate::robust::digital::{run_digital, LoopSetup, RunOutcome};
use crate::robust::real_plant::{draw_directions, NominalPlant, RealPlant};

/// The bisection stops when its bracket is narrower than this fraction of
/// its upper end…
pub const MARGIN_RELATIVE_TOLERANCE: f64 = 0.01;
/// …or than this, absolutely (0.001 % of mismatch).
pub const MARGIN_ABSOLUTE_TOLERANCE: f64 = 1.0e-5;

/// One controller's runs at one `δ`, summarised.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControllerSummary {
    pub controller: Controller,
    pub runs: usize,
    pub succeeded: usize,
    /// Draws all of whose runs succeeded.
    pub draws_succeeded: usize,
    pub draws: usize,
    /// The cost over the runs (a run that blew up counts as infinite).
    pub cost_median: f64,
    pub cost_p90: f64,
    /// The largest input any run applied, N·m.
    pub peak_input: f64,
    /// The median distance from `x*` at the end.
    pub final_error_median: f64,
    pub blew_up: usize,
}

impl ControllerSummary {
    pub fn success_fraction(&self) -> f64 {
        self.succeeded as f64 / self.runs.max(1) as f64
    }

    pub(crate) fn from_outcomes(controller: Controller, per_draw: &[Vec<RunOutcome>]) -> Self {
        let runs: Vec<&RunOutcome> = per_draw.iter().flatten().collect();
        let mut costs: Vec<f64> = runs.iter().map(|r| r.cost).collect();
        let mut errors: Vec<f64> = runs.iter().map(|r| r.final_error).collect();
        Self {
            controller,
            runs: runs.len(),
            succeeded: runs.iter().filter(|r| r.succeeded).count(),
            draws_succeeded: per_draw
                .iter()
                .filter(|draw| draw.iter().all(|r| r.succeeded))
                .count(),
            draws: per_draw.len(),
            cost_median: quantile(&mut costs, 0.5),
            cost_p90: quantile(&mut costs, 0.9),
            peak_input: runs.iter().map(|r| r.peak_input).fold(0.0, f64::max),
            final_error_median: quantile(&mut errors, 0.5),
            blew_up: runs.iter().filter(|r| r.blew_up).count(),
        }
    }
}

/// The `q`-quantile of `values` (nearest rank, `q ∈ [0, 1]`; NaN if empty).
pub fn quantile(values: &mut [f64], q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    let rank = (q * values.len() as f64).ceil().max(1.0) as usize;
    values[rank.min(values.len()) - 1]
}

/// Both controllers at one `δ`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    pub delta: f64,
    pub neural: ControllerSummary,
    pub baseline: ControllerSummary,
}

/// The robustness margin of one controller.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Margin {
    /// The largest `δ` found at which every draw succeeds (0 if even the
    /// nominal plant fails: then `failed_at` is 0).
    pub delta: f64,
    /// The smallest `δ` found at which some draw fails; `None` if every
    /// draw succeeds up to [`DELTA_MAX`].
    pub failed_at: Option<f64>,
}

/// What a study found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustReport {
    pub config: RobustConfig,
    /// The parameters a draw scales, nominal values.
    pub params: Vec<(String, f64)>,
    pub initial_states: Vec<Vec<f64>>,
    /// Samples per run and RK4 steps per sample.
    pub samples_per_run: usize,
    pub substeps: usize,
    /// At the configured `δ`.
    pub at: Evaluation,
    pub neural_margin: Option<Margin>,
    pub baseline_margin: Option<Margin>,
    pub sweep: Vec<Evaluation>,
    /// Runs simulated in all (the bisection skips what it already knows).
    pub runs_simulated: usize,
    /// Controller samples simulated in all (each one law evaluation and
    /// its RK4 steps).
    pub samples_simulated: usize,
}

/// What is known of one draw under one controller.
#[derive(Clone, Debug, Default)]
struct DrawMemo {
    /// Every `δ` it was seen to succeed at.
    successes: Vec<f64>,
    /// The smallest `δ` it was seen to fail at (∞: none).
    failed_at: f64,
}

impl DrawMemo {
    /// The largest `δ` below its first failure at which it was seen to
    /// succeed (−1: none). A success above a failure (a draw that is not
    /// monotone in `δ`) does not count: failures decide.
    fn ok_up_to(&self) -> f64 {
        self.successes
            .iter()
            .copied()
            .filter(|s| *s < self.failed_at)
            .fold(-1.0, f64::max)
    }
}

/// What one controller's runs have shown so far, per draw.
#[derive(Clone, Debug)]
struct Knowledge {
    controller: Controller,
    memo: Vec<DrawMemo>,
    runs: usize,
    samples: usize,
}

impl Knowledge {
    fn new(controller: Controller, draws: usize) -> Self {
        Self {
            controller,
            memo: vec![
                DrawMemo {
                    successes: Vec::new(),
                    failed_at: f64::INFINITY,
                };
                draws
            ],
            runs: 0,
            samples: 0,
        }
    }

    fn record(&mut self, delta: f64, draws: &[usize], outcomes: &[Vec<RunOutcome>]) {
        for (&draw, runs) in draws.iter().zip(outcomes) {
            let entry = &mut self.memo[draw];
            if runs.iter().all(|r| r.succeeded) {
                entry.successes.push(delta);
            } else {
                entry.failed_at = entry.failed_at.min(delta);
            }
        }
    }

    /// The draw that failed at the smallest `δ` (the lowest index of a
    /// tie), if any failed.
    fn critical(&self) -> Option<usize> {
        (0..self.memo.len())
            .filter(|&i| self.memo[i].failed_at.is_finite())
            .min_by(|&a, &b| {
                self.memo[a]
                    .failed_at
                    .total_cmp(&self.memo[b].failed_at)
                    .then(a.cmp(&b))
            })
    }
}

/// Whether a bracket `[lo, hi]` is narrow enough.
fn narrow(lo: f64, hi: f64) -> bool {
    hi - lo <= (MARGIN_RELATIVE_TOLERANCE * hi).max(MARGIN_ABSOLUTE_TOLERANCE)
}

/// A study: the model, its real plants, the loop; immutable once made.
pub struct Study<'a, M: ClosedLoop> {
    model: &'a M,
    nominal: NominalPlant<'a>,
    config: RobustConfig,
    setup: LoopSetup,
    fixed: Vec<f64>,
    directions: Vec<Vec<f64>>,
    x0s: Vec<Vec<f64>>,
}

impl<'a, M: ClosedLoop> Study<'a, M> {
    /// A study of `model` (whose plant is `nominal`), validated.
    pub fn new(
        model: &'a M,
        nominal: NominalPlant<'a>,
        config: RobustConfig,
    ) -> Result<Self, RobustError> {
        config.validate()?;
        let fixed = nominal.fixed_factors(&config.mismatch)?;
        // The nominal draw must be a plant (D_extra's size and sign).
        nominal.perturbed(&fixed, config.mismatch.extra_damping.as_ref())?;
        let n = nominal.plant().dof();
        let setup = LoopSetup::of(nominal, &config, &model.x_star()[..n]);
        let directions = draw_directions(config.seed, config.samples, fixed.len());
        Ok(Self {
            x0s: model.initial_states(),
            model,
            nominal,
            setup,
            fixed,
            directions,
            config,
        })
    }

    /// The loop's settings (what every run uses).
    pub fn setup(&self) -> &LoopSetup {
        &self.setup
    }

    /// Draw `draw`'s real plant at `delta`.
    pub fn real_plant(&self, draw: usize, delta: f64) -> Result<RealPlant, RobustError> {
        let factors: Vec<f64> = self
            .fixed
            .iter()
            .zip(&self.directions[draw])
            .map(|(fixed, xi)| fixed * (1.0 + delta * xi))
            .collect();
        self.nominal
            .perturbed(&factors, self.config.mismatch.extra_damping.as_ref())
    }

    /// The runs of `draws` at `delta` under `controller`, per draw in the
    /// order given (natively in parallel). At `δ = 0` every draw is the
    /// same plant: its runs are made once.
    pub fn outcomes(
        &self,
        controller: Controller,
        delta: f64,
        draws: &[usize],
    ) -> Result<Vec<Vec<RunOutcome>>, RobustError> {
        let unique: Vec<usize> = if delta == 0.0 {
            draws.first().map(|_| 0).into_iter().collect()
        } else {
            draws.to_vec()
        };
        let one = |draw: &usize| -> Result<Vec<RunOutcome>, RobustError> {
            let plant = self.real_plant(*draw, delta)?;
            Ok(run_digital(
                self.model,
                controller,
                plant.plant(),
                &self.x0s,
                &self.setup,
            ))
        };
        #[cfg(not(target_arch = "wasm32"))]
        let computed: Vec<Result<Vec<RunOutcome>, RobustError>> = {
            use rayon::prelude::*;
            unique.par_iter().map(one).collect()
        };
        #[cfg(target_arch = "wasm32")]
        let computed: Vec<Result<Vec<RunOutcome>, RobustError>> = unique.iter().map(one).collect();
        let computed = computed.into_iter().collect::<Result<Vec<_>, _>>()?;
        Ok(if delta == 0.0 {
            draws.iter().map(|_| computed[0].clone()).collect()
        } else {
            computed
        })
    }

    /// [`Self::outcomes`], remembered.
    fn learn(
        &self,
        knowledge: &mut Knowledge,
        delta: f64,
        draws: &[usize],
    ) -> Result<Vec<Vec<RunOutcome>>, RobustError> {
        let outcomes = self.outcomes(knowledge.controller, delta, draws)?;
        // At δ = 0 one draw's runs stand for all.
        let simulated = match outcomes.first() {
            Some(_) if delta == 0.0 => &outcomes[..1],
            _ => &outcomes[..],
        };
        knowledge.runs += simulated.iter().map(Vec::len).sum::<usize>();
        knowledge.samples += simulated.iter().flatten().map(|r| r.samples).sum::<usize>();
        knowledge.record(delta, draws, &outcomes);
        Ok(outcomes)
    }

    /// Both controllers on every draw at `delta`.
    fn evaluate(
        &self,
        delta: f64,
        knowledge: &mut [Knowledge; 2],
    ) -> Result<Evaluation, RobustError> {
        let all: Vec<usize> = (0..self.config.samples).collect();
        let [neural_known, baseline_known] = knowledge;
        let neural = self.learn(neural_known, delta, &all)?;
        let baseline = self.learn(baseline_known, delta, &all)?;
        Ok(Evaluation {
            delta,
            neural: ControllerSummary::from_outcomes(Controller::Neural, &neural),
            baseline: ControllerSummary::from_outcomes(Controller::Baseline, &baseline),
        })
    }

    /// Whether every draw succeeds at `delta`: the draws not known to
    /// succeed there run, the likeliest to fail first (those that failed
    /// at the smallest `δ`), in waves of 2, 4, 8, … draws until one fails.
    fn all_succeed(&self, knowledge: &mut Knowledge, delta: f64) -> Result<bool, RobustError> {
        let memo = &knowledge.memo;
        if memo.iter().any(|m| m.failed_at <= delta) {
            return Ok(false);
        }
        let mut candidates: Vec<usize> = (0..memo.len())
            .filter(|&i| memo[i].ok_up_to() < delta)
            .collect();
        candidates.sort_by(|&a, &b| {
            memo[a]
                .failed_at
                .total_cmp(&memo[b].failed_at)
                .then(a.cmp(&b))
        });
        let mut start = 0;
        let mut wave = 2;
        while start < candidates.len() {
            let end = (start + wave).min(candidates.len());
            let outcomes = self.learn(knowledge, delta, &candidates[start..end])?;
            if outcomes.iter().flatten().any(|r| !r.succeeded) {
                return Ok(false);
            }
            start = end;
            wave *= 2;
        }
        Ok(true)
    }

    /// One draw's own margin, bisected between what is known of it.
    fn bisect_draw(&self, knowledge: &mut Knowledge, draw: usize) -> Result<(), RobustError> {
        loop {
            let memo = &knowledge.memo[draw];
            let (lo, failed_at) = (memo.ok_up_to().max(0.0), memo.failed_at);
            if narrow(lo, failed_at) {
                return Ok(());
            }
            // Geometric steps once the bracket spans a factor of 4 above
            // zero: small margins are found in few steps.
            let mid = if lo > 0.0 && failed_at > 4.0 * lo {
                (lo * failed_at).sqrt()
            } else {
                0.5 * (lo + failed_at)
            };
            self.learn(knowledge, mid, &[draw])?;
        }
    }

    /// The largest `δ` at which every draw succeeds (see the module), from
    /// what `knowledge` holds, up to [`DELTA_MAX`].
    fn margin(&self, knowledge: &mut Knowledge) -> Result<Margin, RobustError> {
        if !self.all_succeed(knowledge, 0.0)? {
            return Ok(Margin {
                delta: 0.0,
                failed_at: Some(0.0),
            });
        }
        loop {
            let Some(critical) = knowledge.critical() else {
                if self.all_succeed(knowledge, DELTA_MAX)? {
                    return Ok(Margin {
                        delta: DELTA_MAX,
                        failed_at: None,
                    });
                }
                continue;
            };
            self.bisect_draw(knowledge, critical)?;
            let memo = &knowledge.memo[critical];
            let (candidate, failed_at) = (memo.ok_up_to().max(0.0), memo.failed_at);
            if self.all_succeed(knowledge, candidate)? {
                return Ok(Margin {
                    delta: candidate,
                    failed_at: Some(failed_at),
                });
            }
        }
    }

    /// Both controllers' margins, natively side by side.
    fn both_margins(
        &self,
        knowledge: &mut [Knowledge; 2],
    ) -> Result<(Margin, Margin), RobustError> {
        let [neural, baseline] = knowledge;
        #[cfg(not(target_arch = "wasm32"))]
        let (n, b) = rayon::join(|| self.margin(neural), || self.margin(baseline));
        #[cfg(target_arch = "wasm32")]
        let (n, b) = (self.margin(neural), self.margin(baseline));
        Ok((n?, b?))
    }

    /// The margins alone, neural and baseline, with nothing known before
    /// (what `nidapbc check` prints); the runs they took.
    pub fn margins(self) -> Result<(Margin, Margin, usize), RobustError> {
        let draws = self.config.samples;
        let mut knowledge = [
            Knowledge::new(Controller::Neural, draws),
            Knowledge::new(Controller::Baseline, draws),
        ];
        let (neural, baseline) = self.both_margins(&mut knowledge)?;
        Ok((neural, baseline, knowledge.iter().map(|k| k.runs).sum()))
    }

    /// The whole study: the configured `δ`, the sweep, then both margins.
    pub fn run(self) -> Result<RobustReport, RobustError> {
        let draws = self.config.samples;
        let mut knowledge = [
            Knowledge::new(Controller::Neural, draws),
            Knowledge::new(Controller::Baseline, draws),
        ];
        let at = self.evaluate(self.config.mismatch.delta, &mut knowledge)?;
        let sweep = self
            .config
            .sweep
            .iter()
            .map(|delta| self.evaluate(*delta, &mut knowledge))
            .collect::<Result<Vec<_>, _>>()?;
        let (neural_margin, baseline_margin) = if self.config.margin {
            let (neural, baseline) = self.both_margins(&mut knowledge)?;
            (Some(neural), Some(baseline))
        } else {
            (None, None)
        };
        Ok(RobustReport {
            params: self.nominal.params(),
            initial_states: self.x0s.clone(),
            samples_per_run: self.setup.samples(),
            substeps: self.setup.substeps(),
            at,
            neural_margin,
            baseline_margin,
            sweep,
            runs_simulated: knowledge.iter().map(|k| k.runs).sum(),
            samples_simulated: knowledge.iter().map(|k| k.samples).sum(),
            config: self.config,
        })
    }
}
