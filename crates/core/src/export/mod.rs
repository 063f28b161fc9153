//! The controller taken out of the project: a trained model as
//! self-contained C99 for a microcontroller (`<math.h>` only, no
//! allocation, the weights as `static const` arrays).
//!
//! The generated `nidapbc_control(x, u)` is the same law as the model's
//! `u(x)` ([`crate::family::AnyModel::evaluate`]): the plant's `M(q)`,
//! `U(q)` and their q-derivatives written out from its formulas (a plant
//! file's, or the formulas of the shipped file of a hand-written plant)
//! over forward-mode dual numbers, and each network's input gradient in
//! closed form (its forward pass and the adjoint of that pass; a network
//! whose several outputs need q-derivatives carries their tangents
//! forward). No finite differences anywhere. Text only: the CLI writes the
//! files, the explorer offers them as downloads.

mod c_law;
mod c_plant;
mod c_text;
mod options;

pub use options::{CExport, CExportOptions, ExportError, Precision};

use crate::closed_loop::ClosedLoop;
use crate::family::AnyModel;
use crate::nn::rng::{seeded_rng, uniform01};

/// The generated C for a model.
pub fn c_export(model: &AnyModel, options: &CExportOptions) -> Result<CExport, ExportError> {
    c_law::export(model, options)
}

/// A small C program around a generated controller, for tests and
/// measurements: it reads states (`NIDAPBC_STATES` numbers per line,
/// separated by commas or blanks) from stdin and prints
/// `status,h_d,u1,…,um` per state with 17 significant digits (flushed per
/// line, so a caller can drive a closed loop through it); with the
/// argument `bench R` it times `R` passes of `nidapbc_control` over all
/// the states read and prints the nanoseconds per call.
pub fn c_harness() -> &'static str {
    include_str!("harness.c")
}

/// `count` states drawn uniformly (seeded) from the box the model's check
/// works over (`Ω`, momenta included).
pub fn sample_states(model: &AnyModel, count: usize, seed: u64) -> Vec<Vec<f64>> {
    let (lower, upper) = match model {
        AnyModel::Full(m) => m.state_bounds(),
        AnyModel::Under(m) => m.state_bounds(),
    };
    let mut rng = seeded_rng(seed);
    (0..count)
        .map(|_| {
            lower
                .iter()
                .zip(&upper)
                .map(|(lo, hi)| lo + (hi - lo) * uniform01(&mut rng))
                .collect()
        })
        .collect()
}
