//! The solved check of an underactuated model, spread over frames.
//!
//! The core's `under::check::check` runs everything at once (~0.5 s
//! natively: too long for one browser frame). [`CheckJob`] has the shape
//! of the core's incremental `UnderCheckJob` (`new`, `advance`,
//! `progress`, `finish`); until that exists, [`WholeCheck`] stands in for
//! it and does all the work at its first `advance`. Switching is the one
//! `type CheckJob = …` line below.

use nidapbc_core::under::check::{check, UnderCheckConfig, UnderCheckReport};
use nidapbc_core::under::model::UnderModel;

/// The check job the explorer runs.
pub type CheckJob = WholeCheck;

/// A check that runs whole at its first [`WholeCheck::advance`].
pub struct WholeCheck {
    model: UnderModel,
    config: UnderCheckConfig,
    report: Option<UnderCheckReport>,
}

impl WholeCheck {
    pub fn new(model: UnderModel, config: UnderCheckConfig) -> Self {
        Self {
            model,
            config,
            report: None,
        }
    }

    /// Does (at most `max_rk4_steps` of) the work; true once finished.
    pub fn advance(&mut self, _max_rk4_steps: usize) -> bool {
        if self.report.is_none() {
            self.report = Some(check(&self.model, &self.config));
        }
        true
    }

    /// Share of the work done, 0 to 1.
    pub fn progress(&self) -> f64 {
        if self.report.is_some() {
            1.0
        } else {
            0.0
        }
    }

    /// The report (running what is left, if anything).
    pub fn finish(self) -> UnderCheckReport {
        match self.report {
            Some(report) => report,
            None => check(&self.model, &self.config),
        }
    }
}
