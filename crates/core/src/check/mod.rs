//! What "solved" means, for every plant family, measured on a grid that is
//! not the training set and in closed loop on the real plant: the
//! thresholds and the verdict ([`verdict`]), the paper's fully actuated
//! check ([`full`], docs/METHOD.md §7) and the underactuated one
//! ([`under`], §9). Both are [`crate::job::Job`]s; [`AnyReport`] is either
//! report.

pub mod full;
pub mod under;
pub mod verdict;

use serde::Serialize;

use self::verdict::Verdict;

/// A check's report, of either family.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum AnyReport {
    Full(Box<full::CheckReport>),
    Under(Box<under::UnderCheckReport>),
}

impl AnyReport {
    pub fn passed(&self) -> bool {
        match self {
            AnyReport::Full(report) => report.passed,
            AnyReport::Under(report) => report.passed,
        }
    }

    pub fn verdict(&self) -> Verdict {
        match self {
            AnyReport::Full(report) => report.verdict(),
            AnyReport::Under(report) => report.verdict(),
        }
    }

    /// One line per criterion, as the CLI prints them.
    pub fn lines(&self) -> Vec<String> {
        match self {
            AnyReport::Full(report) => report.lines(),
            AnyReport::Under(report) => report.lines(),
        }
    }
}
