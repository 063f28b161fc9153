//! The robustness sweep as a [`Job`] (the explorer's robustness plot,
//! computed in its worker between other work): at every `δ` of the
//! configuration's sweep, both controllers on every draw, one draw's runs
//! (every initial state of the check) per piece. The runs are those of
//! [`Study`]'s sweep, so the summaries are the same; the margin is read off
//! the sweep's grid (the largest `δ` up to which every draw succeeds at
//! every point, and the next point, where one fails): a bracket, where
//! `nidapbc robust` bisects.

use serde::{Deserialize, Serialize};

use crate::closed_loop::{ClosedLoop, Controller};
use crate::family::AnyModel;
use crate::job::Job;
use crate::robust::config::{RobustConfig, RobustError};
use crate::robust::digital::RunOutcome;
use crate::robust::monte_carlo::{ControllerSummary, Evaluation, Margin, Study};
use crate::robust::real_plant::NominalPlant;

/// What the sweep found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepReport {
    /// One per `δ` of the sweep, in its order.
    pub evaluations: Vec<Evaluation>,
    /// The margins on the sweep's grid (`None`: the sweep is empty).
    pub neural_margin: Option<Margin>,
    pub baseline_margin: Option<Margin>,
    /// Controller samples simulated in all.
    pub samples_simulated: usize,
}

/// One piece: the runs of one draw at one `δ` under one controller.
#[derive(Clone, Copy, Debug)]
struct Piece {
    delta_index: usize,
    controller: Controller,
    draw: usize,
}

/// [`SweepReport`] in pieces.
pub struct SweepJob {
    model: AnyModel,
    config: RobustConfig,
    pieces: Vec<Piece>,
    done: usize,
    /// Per `δ`, per controller (neural, baseline), per draw.
    outcomes: Vec<[Vec<Vec<RunOutcome>>; 2]>,
    error: Option<RobustError>,
}

impl SweepJob {
    /// The sweep of `config.sweep` for `model`, `config.samples` draws (at
    /// `δ = 0` one: every draw is the nominal plant). A configuration the
    /// study refuses is refused here, before any run.
    pub fn new(model: AnyModel, config: RobustConfig) -> Result<Self, RobustError> {
        with_study(&model, &config, |_| Ok(()))?;
        let mut pieces = Vec::new();
        for (delta_index, delta) in config.sweep.iter().enumerate() {
            let draws = if *delta == 0.0 { 1 } else { config.samples };
            for controller in [Controller::Neural, Controller::Baseline] {
                pieces.extend((0..draws).map(|draw| Piece {
                    delta_index,
                    controller,
                    draw,
                }));
            }
        }
        Ok(Self {
            outcomes: vec![[Vec::new(), Vec::new()]; config.sweep.len()],
            model,
            config,
            pieces,
            done: 0,
            error: None,
        })
    }

    /// Why the sweep stopped, if a piece failed (the plant refused a draw).
    pub fn error(&self) -> Option<&RobustError> {
        self.error.as_ref()
    }
}

/// Runs `f` on the study of `model` (either family) with `config`.
fn with_study<R>(
    model: &AnyModel,
    config: &RobustConfig,
    f: impl FnOnce(&dyn SweepStudy) -> Result<R, RobustError>,
) -> Result<R, RobustError> {
    match model {
        AnyModel::Full(m) => f(&Study::new(
            m.as_ref(),
            NominalPlant::Full(&m.system),
            config.clone(),
        )?),
        AnyModel::Under(m) => f(&Study::new(
            m.as_ref(),
            NominalPlant::Under(&m.plant),
            config.clone(),
        )?),
    }
}

/// What a piece asks of a study, whatever its model's type.
trait SweepStudy {
    fn draw_outcomes(
        &self,
        controller: Controller,
        delta: f64,
        draw: usize,
    ) -> Result<Vec<RunOutcome>, RobustError>;
}

impl<M: ClosedLoop> SweepStudy for Study<'_, M> {
    fn draw_outcomes(
        &self,
        controller: Controller,
        delta: f64,
        draw: usize,
    ) -> Result<Vec<RunOutcome>, RobustError> {
        let mut per_draw = self.outcomes(controller, delta, &[draw])?;
        Ok(per_draw.pop().unwrap_or_default())
    }
}

impl Job for SweepJob {
    type Output = SweepReport;

    /// One piece: one draw's runs (`max_steps` is not used: a piece is a
    /// batch of whole runs, stopped early once their outcome is settled).
    fn advance(&mut self, _max_steps: usize) -> bool {
        if self.error.is_some() {
            return true;
        }
        let Some(piece) = self.pieces.get(self.done).copied() else {
            return true;
        };
        let delta = self.config.sweep[piece.delta_index];
        match with_study(&self.model, &self.config, |study| {
            study.draw_outcomes(piece.controller, delta, piece.draw)
        }) {
            Ok(runs) => {
                let slot = usize::from(piece.controller == Controller::Baseline);
                self.outcomes[piece.delta_index][slot].push(runs);
                self.done += 1;
            }
            Err(e) => self.error = Some(e),
        }
        self.done == self.pieces.len() || self.error.is_some()
    }

    fn progress(&self) -> f64 {
        self.done as f64 / self.pieces.len().max(1) as f64
    }

    /// The report; a `δ` not reached counts no runs.
    fn finish(self) -> SweepReport {
        let samples = self.config.samples;
        let mut evaluations = Vec::with_capacity(self.outcomes.len());
        let mut samples_simulated = 0;
        for (delta, [neural, baseline]) in self.config.sweep.iter().zip(self.outcomes) {
            samples_simulated += neural
                .iter()
                .chain(&baseline)
                .flatten()
                .map(|r| r.samples)
                .sum::<usize>();
            // At δ = 0 the one draw stands for all (as in the study).
            let widen = |runs: Vec<Vec<RunOutcome>>| match runs.first() {
                Some(first) if *delta == 0.0 => vec![first.clone(); samples],
                _ => runs,
            };
            evaluations.push(Evaluation {
                delta: *delta,
                neural: ControllerSummary::from_outcomes(Controller::Neural, &widen(neural)),
                baseline: ControllerSummary::from_outcomes(Controller::Baseline, &widen(baseline)),
            });
        }
        let margin =
            |summary: fn(&Evaluation) -> &ControllerSummary| grid_margin(&evaluations, summary);
        SweepReport {
            neural_margin: margin(|e| &e.neural),
            baseline_margin: margin(|e| &e.baseline),
            evaluations,
            samples_simulated,
        }
    }
}

/// The largest `δ` of the grid (in increasing order from the first) up to
/// which every draw succeeds at every point, and the first point where
/// one does not.
fn grid_margin(
    evaluations: &[Evaluation],
    summary: fn(&Evaluation) -> &ControllerSummary,
) -> Option<Margin> {
    let first = evaluations.first()?;
    let mut margin = Margin {
        delta: 0.0,
        failed_at: None,
    };
    for evaluation in evaluations {
        let s = summary(evaluation);
        if s.draws == 0 || s.draws_succeeded < s.draws {
            margin.failed_at = Some(evaluation.delta);
            break;
        }
        margin.delta = evaluation.delta;
    }
    if margin.failed_at == Some(first.delta) {
        margin.delta = 0.0;
    }
    Some(margin)
}
