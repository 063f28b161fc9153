//! Training's heavy work, split into parts that anyone holding the same
//! loss can compute: a loss evaluation by blocks of points, the
//! Gauss–Newton `JᵀJ` by blocks (and `x*`). The trainer asks for a
//! [`Work`], takes the [`PartResult`]s in any order from anywhere (its own
//! loss, other threads, Web Workers) and adds them up in part order, so
//! the result does not depend on who computed what.

use serde::{Deserialize, Serialize};

use crate::design::Design;
use crate::nn::networks::Networks;
use crate::plant::System;
use crate::train::gauss_newton::{self as gn, GramPart, GramSum};
use crate::train::loss::{Loss, LossPart, LossTerms, TermWeights};

/// What the trainer waits for.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Work {
    /// The loss at `theta` (and its gradient), by blocks.
    Loss { theta: Vec<f64>, gradient: bool },
    /// The Gauss–Newton `JᵀJ` at `theta_h`, by blocks and `x*`.
    Gram { theta_h: Vec<f64> },
}

/// One part of a [`Work`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum PartResult {
    Loss(LossPart),
    Gram(GramPart),
}

impl Work {
    /// How many parts this work has on `loss`.
    pub(crate) fn part_count(&self, loss: &Loss) -> usize {
        match self {
            Work::Loss { .. } => loss.block_count(),
            Work::Gram { .. } => gn::gram_part_count(loss),
        }
    }

    /// Computes parts `parts` (a range) with `loss` (natively in parallel
    /// over a loss's blocks).
    pub fn compute(&self, loss: &mut Loss, parts: std::ops::Range<usize>) -> Vec<PartResult> {
        match self {
            Work::Loss { theta, gradient } => loss
                .evaluate_parts(theta, *gradient, parts)
                .into_iter()
                .map(PartResult::Loss)
                .collect(),
            Work::Gram { theta_h } => parts
                .map(|part| PartResult::Gram(gn::gram_part(loss, theta_h, part)))
                .collect(),
        }
    }
}

/// What another worker needs to build the trainer's loss exactly.
#[derive(Clone, Debug, PartialEq)]
pub struct LossSetup {
    pub system: System,
    /// Robust training's perturbed copies (empty: none).
    pub variants: Vec<System>,
    pub design: Design,
    pub nets: Networks,
    pub term_weights: TermWeights,
    /// The collocation points, `points × 2n`.
    pub points: Vec<f64>,
}

impl LossSetup {
    pub fn of(loss: &Loss) -> Self {
        Self {
            system: loss.system().clone(),
            variants: loss.variants().to_vec(),
            design: loss.design().clone(),
            nets: loss.nets().clone(),
            term_weights: loss.term_weights,
            points: loss.points(),
        }
    }

    /// The same loss.
    pub fn build(&self) -> Loss {
        let mut loss = Loss::with_variants(
            self.system.clone(),
            self.design.clone(),
            self.nets.clone(),
            self.points.clone(),
            self.variants.clone(),
        );
        loss.term_weights = self.term_weights;
        loss
    }
}

/// A work the trainer waits for, and the parts that have come in.
pub(crate) struct Pending {
    pub work: Work,
    pub parts: Vec<Option<PartResult>>,
}

impl Pending {
    pub fn new(work: Work, loss: &Loss) -> Self {
        let count = work.part_count(loss);
        Self {
            work,
            parts: vec![None; count],
        }
    }

    pub fn missing(&self) -> Vec<usize> {
        (0..self.parts.len())
            .filter(|&i| self.parts[i].is_none())
            .collect()
    }

    pub(crate) fn is_complete(&self) -> bool {
        self.parts.iter().all(Option::is_some)
    }

    /// The loss (and the gradient into `grad`) from complete loss parts.
    pub fn loss(self, loss: &Loss, grad: Option<&mut [f64]>) -> LossTerms {
        let parts: Vec<LossPart> = self
            .parts
            .into_iter()
            .filter_map(|part| match part {
                Some(PartResult::Loss(part)) => Some(part),
                _ => None,
            })
            .collect();
        loss.combine(&parts, grad)
    }

    /// `JᵀJ` from complete Gram parts, added in part order.
    pub fn gram(self, params: usize) -> gn::Gram {
        let mut sum = GramSum::new(params);
        for part in self.parts.into_iter().flatten() {
            if let PartResult::Gram(part) = part {
                sum.add(&part);
            }
        }
        sum.finish()
    }
}
