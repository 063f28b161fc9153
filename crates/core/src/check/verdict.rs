//! The thresholds of "solved" (docs/METHOD.md §7 and §9) and the verdict
//! every family's check gives: its criteria, each passed or not, one line
//! each, in one format.

use serde::{Deserialize, Serialize};

/// Matching: the relative RMS of the matching residual on the held-out
/// grid must be below this.
pub const MATCHING_TOLERANCE: f64 = 1e-2;
/// Equilibrium: `|∇H_d(x*)|` (or `|∇V_d(q*)|`) must be below this.
pub const GRADIENT_TOLERANCE: f64 = 1e-3;
/// A closed-loop run reaches `x*` if it ends (and stays) this close to it.
pub const FINAL_STATE_TOLERANCE: f64 = 1e-2;

/// One criterion of a check.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Criterion {
    /// A short name: `matching`, `equilibrium`, `lyapunov`, `closed loop`, …
    pub name: String,
    pub passed: bool,
    /// What was measured, in one line (without the mark).
    pub detail: String,
}

/// What a check concluded: every criterion, and whether all passed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    pub criteria: Vec<Criterion>,
    pub passed: bool,
}

impl Verdict {
    /// A verdict from its criteria (passed if every one passed).
    pub(crate) fn from_criteria(criteria: Vec<Criterion>) -> Self {
        let passed = !criteria.is_empty() && criteria.iter().all(|c| c.passed);
        Self { criteria, passed }
    }

    /// The criteria that failed, by name.
    pub fn failed(&self) -> Vec<&str> {
        self.criteria
            .iter()
            .filter(|c| !c.passed)
            .map(|c| c.name.as_str())
            .collect()
    }
}

/// The mark a report line starts with.
pub fn mark(passed: bool) -> &'static str {
    if passed {
        "PASS"
    } else {
        "FAIL"
    }
}

/// A settling time for a report line (`never` if the run did not settle).
pub(crate) fn time_text(t: Option<f64>) -> String {
    t.map_or("never".to_string(), |t| format!("{t:.2} s"))
}
