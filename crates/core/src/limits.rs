//! The sizes every entry point accepts, in one place, and the checks that
//! refuse anything larger *before* it is allocated (issue 16: a hostile
//! size gets a clear error, never an allocation abort).
//!
//! The bounds are chosen so the largest allowed training run fits
//! comfortably in a browser tab. wasm32 linear memory tops out at 4 GiB and
//! tabs are killed well before that, so a run may use at most
//! [`MAX_TRAINING_BYTES`] = 1 GiB, leaving room for the UI, plots and the
//! allocator's slack.
//!
//! ## Where the memory of a training run goes
//!
//! The loss keeps one block per [`CHUNK_POINTS`] collocation points. Each
//! block has its own kernel workspaces, and those dominate: for every hidden
//! unit and point, the `H_a` pass keeps pre-activations and activations for
//! every derivative channel (value, gradient, Hessian: `1 + d + d(d+1)/2`
//! channels for `d = 2n` inputs, 6 for the pendulum, 15 for the double
//! pendulum). There are two such `H_a` sets, at the points and at `(q, 0)`,
//! so it comes to `2 · 2 · channels · 8` bytes per point and hidden unit
//! (480 B for the double pendulum). Each block also holds its own gradient
//! (`8 · params` bytes), and the trainer keeps about `6 + 2·m` parameter
//! vectors (θ, the gradient, Adam's moments, L-BFGS's `m` pairs).
//! `training_bytes` adds these up. Measured (`/usr/bin/time`, `nidapbc
//! train --max-steps 1`, double pendulum): 1,024 points × 3·32 units:
//! estimate 47 MB, peak RSS 54 MB; 8,192 × 3·32: 378 MB estimate, 379 MB
//! peak; 8,192 × 8·256: 8.1 GB estimate, 6.9 GB peak. The estimate is a
//! little high, which is the safe side.
//!
//! Examples for the double pendulum (estimates): the defaults (1,024
//! points × 3·32 units) take about 47 MB and could go to 23,000 points;
//! the explorer's largest slider settings (4,096 points × 5·64) about
//! 620 MB; 3·256 units with 1,024 points about 470 MB; 65,536 points with
//! one 4-wide layer about 130 MB. The widest, deepest network allowed
//! (8 × 1,024, 15 M parameters) does not fit a training run at all (1 GB
//! with 8 points and one L-BFGS pair): that width is for importing weights
//! files, where no workspaces are built. Each cap alone is generous;
//! [`check_training`] refuses any *combination* over the budget.

use thiserror::Error;

use crate::nn::kernel::{channel_count, Order};

/// Collocation points per block of the loss (and of Gauss-Newton's
/// rows): defined here, where the memory budget counts blocks, so that the
/// limits import nothing of the training.
pub const CHUNK_POINTS: usize = 128;

/// Collocation points at most. 65,536 points of the double pendulum are
/// 2 MB of coordinates and, with the smallest networks, a few hundred MB of
/// workspaces; more points than this do not improve a 4-dimensional fit
/// and cannot fit with any useful network (see the module notes).
pub const MAX_POINTS: usize = 65_536;

/// Hidden width at most. One 1,024 × 1,024 layer is 8 MB of weights; a
/// full-depth network of this width is about 60 MB, which a weights file
/// import (no workspaces) can still afford. The paper uses 20.
pub const MAX_HIDDEN_WIDTH: usize = 1_024;

/// Hidden layers at most. The paper uses 3; deeper tanh networks do not
/// train with this schedule, and the kernel's cost grows with depth.
pub const MAX_HIDDEN_DEPTH: usize = 8;

/// L-BFGS memory (pairs kept) at most: each pair is two vectors of the
/// `H_a` parameters; the defaults are 10 and 20.
pub(crate) const MAX_LBFGS_MEMORY: usize = 64;

/// The memory a training run may need at most (`training_bytes`), 1 GiB.
pub const MAX_TRAINING_BYTES: u64 = 1 << 30;

/// Grid points per axis of the check and the landscape maps at most.
pub(crate) const MAX_GRID_PER_AXIS: usize = 1_001;

/// Grid points in all at most (`per_axis^(2n)`): 2²⁰ states, about 100 MB
/// of evaluated energies, gradients and residuals.
pub(crate) const MAX_GRID_POINTS: usize = 1 << 20;

/// Simulation steps (`t_end / dt`) at most. Every step is recorded
/// (time, state, torque, energy: about 150 B with the allocations for the
/// double pendulum), so 10⁶ steps are about 150 MB per trajectory, and the
/// CSV of one run about 100 MB. The check uses 2,000 to 3,000.
pub(crate) const MAX_SIM_STEPS: u64 = 1_000_000;

/// Step counts (Adam steps, L-BFGS iterations, their sum) at most: 2⁵³, so
/// every count is exact as a JSON number in any tool (JavaScript's doubles)
/// and their sum cannot overflow a `u64`.
pub const MAX_STEP_COUNT: u64 = 1 << 53;

/// A states file of `nidapbc eval` at most this many bytes, checked before
/// it is read: a million states of the double pendulum is about 64 MB of
/// text.
pub const MAX_STATES_FILE_BYTES: u64 = 64 << 20;

/// Coordinates of a plant file at most: the Hessian channels of `H_a`
/// grow as `(2n)²` and the check samples `Ω` beyond n = 2; a 4-link chain
/// is the largest plant a browser tab trains in reasonable time.
pub const MAX_COORDINATES: usize = 4;

/// A plant file's formula at most this many characters (a double
/// pendulum's longest is about 40).
pub const MAX_FORMULA_CHARS: usize = 2_000;

/// A formula nests at most this deep (parentheses, operators and calls):
/// the parser recurses per level.
pub const MAX_FORMULA_DEPTH: usize = 64;

/// A plant file at most this many bytes (checked before it is parsed).
pub const MAX_PLANT_FILE_BYTES: usize = 256 << 10;

/// Parameters of a plant file at most (each is a slider in the explorer).
pub const MAX_PLANT_PARAMETERS: usize = 64;

/// A plant file's `[check]`: at most this many initial states and this
/// horizon (s): the check simulates every state, both controllers.
pub const MAX_CHECK_STATES: usize = 64;
pub const MAX_CHECK_HORIZON_S: f64 = 600.0;

/// A size or number outside what the tool accepts, naming the field.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum LimitError {
    #[error("{field} = {value} is above the limit of {limit}: {why}")]
    TooLarge {
        field: String,
        value: String,
        limit: String,
        why: &'static str,
    },
    #[error("{field} = {value}: {message}")]
    Invalid {
        field: String,
        value: String,
        message: &'static str,
    },
}

impl LimitError {
    /// The field the error is about.
    pub fn field(&self) -> &str {
        match self {
            LimitError::TooLarge { field, .. } | LimitError::Invalid { field, .. } => field,
        }
    }
}

fn too_large(
    field: &str,
    value: impl ToString,
    limit: impl ToString,
    why: &'static str,
) -> LimitError {
    LimitError::TooLarge {
        field: field.to_string(),
        value: value.to_string(),
        limit: limit.to_string(),
        why,
    }
}

fn invalid(field: &str, value: impl ToString, message: &'static str) -> LimitError {
    LimitError::Invalid {
        field: field.to_string(),
        value: value.to_string(),
        message,
    }
}

/// A count that must be 1 to `max`: "must be positive", or too large
/// with `why`.
fn positive_at_most(
    field: &str,
    value: usize,
    max: usize,
    positive: &'static str,
    why: &'static str,
) -> Result<(), LimitError> {
    if value == 0 {
        return Err(invalid(field, value, positive));
    }
    if value > max {
        return Err(too_large(field, value, max, why));
    }
    Ok(())
}

/// Collocation points: positive and at most [`MAX_POINTS`].
pub fn check_points(points: usize) -> Result<(), LimitError> {
    positive_at_most(
        "points",
        points,
        MAX_POINTS,
        "must be positive",
        "more collocation points do not fit in memory with any useful network",
    )
}

/// Hidden widths: one to [`MAX_HIDDEN_DEPTH`] layers, each 1 to
/// [`MAX_HIDDEN_WIDTH`] wide.
pub fn check_hidden(hidden: &[usize]) -> Result<(), LimitError> {
    let shown = || format!("{hidden:?}");
    if hidden.is_empty() {
        return Err(invalid("hidden", shown(), "needs at least one layer"));
    }
    if hidden.len() > MAX_HIDDEN_DEPTH {
        return Err(too_large(
            "hidden (depth)",
            hidden.len(),
            MAX_HIDDEN_DEPTH,
            "deeper networks do not train with this schedule",
        ));
    }
    check_widths("hidden", hidden.iter().copied())
}

/// Layer widths (hidden or not): each 1 to [`MAX_HIDDEN_WIDTH`].
pub(crate) fn check_widths(
    field: &str,
    widths: impl IntoIterator<Item = usize>,
) -> Result<(), LimitError> {
    for width in widths {
        positive_at_most(
            field,
            width,
            MAX_HIDDEN_WIDTH,
            "a layer needs a positive width",
            "a wider layer does not fit in a browser tab's memory",
        )?;
    }
    Ok(())
}

/// L-BFGS memory: 1 to `MAX_LBFGS_MEMORY` pairs.
pub fn check_lbfgs_memory(memory: usize) -> Result<(), LimitError> {
    positive_at_most(
        "lbfgs memory",
        memory,
        MAX_LBFGS_MEMORY,
        "must be positive",
        "each pair keeps two copies of the H_a weights",
    )
}

/// Parameters of a `d → hidden → outputs` tanh network, saturating.
fn parameter_count(d: usize, hidden: &[usize], outputs: usize) -> u64 {
    let mut previous = d as u64;
    let mut total: u64 = 0;
    for &width in hidden.iter().chain(std::iter::once(&outputs)) {
        let width = width as u64;
        total = total.saturating_add(previous.saturating_mul(width).saturating_add(width));
        previous = width;
    }
    total
}

/// Estimated bytes of a training run of a `dof`-joint plant (see the module
/// notes for the terms and the measurements). Saturates instead of
/// overflowing, so it can be called on unchecked sizes.
pub(crate) fn training_bytes(
    dof: usize,
    hidden: &[usize],
    points: usize,
    lbfgs_memory: usize,
) -> u64 {
    let d = 2 * dof;
    let channels = channel_count(Order::Hessian, d) as u64;
    let units = hidden.iter().fold(0u64, |s, &w| s.saturating_add(w as u64));
    let points = points as u64;
    let workspaces = points
        .saturating_mul(units)
        .saturating_mul(2 * 2 * 8)
        .saturating_mul(channels);
    let params = parameter_count(d, hidden, 1).saturating_add(parameter_count(
        d,
        hidden,
        dof * (dof + 1) / 2,
    ));
    let blocks = points.div_ceil(CHUNK_POINTS as u64);
    let vectors = blocks
        .saturating_add(6)
        .saturating_add(2u64.saturating_mul(lbfgs_memory as u64));
    // Per-point plant data (state, energy, its gradient and Hessian).
    let point_data = points.saturating_mul(8 * (2 * d + 1 + d * d) as u64);
    workspaces
        .saturating_add(params.saturating_mul(8).saturating_mul(vectors))
        .saturating_add(point_data)
}

/// A whole training run: points, hidden widths and L-BFGS memory each
/// within their caps, and together within [`MAX_TRAINING_BYTES`].
pub fn check_training(
    dof: usize,
    hidden: &[usize],
    points: usize,
    lbfgs_memory: usize,
) -> Result<(), LimitError> {
    check_points(points)?;
    check_hidden(hidden)?;
    check_lbfgs_memory(lbfgs_memory)?;
    let bytes = training_bytes(dof, hidden, points, lbfgs_memory);
    if bytes > MAX_TRAINING_BYTES {
        return Err(too_large(
            "points × hidden units",
            format!(
                "{points} × {} (about {} MB)",
                hidden.iter().sum::<usize>(),
                bytes >> 20
            ),
            format!("{} MB", MAX_TRAINING_BYTES >> 20),
            "the run would not fit in a browser tab's memory; use fewer points or a smaller network",
        ));
    }
    Ok(())
}

/// The most collocation points that fit the budget with this network (at
/// least 1, at most [`MAX_POINTS`]): what the explorer clamps to.
pub fn max_points_for(dof: usize, hidden: &[usize], lbfgs_memory: usize) -> usize {
    let fits = |p: usize| training_bytes(dof, hidden, p, lbfgs_memory) <= MAX_TRAINING_BYTES;
    if fits(MAX_POINTS) {
        return MAX_POINTS;
    }
    let (mut lo, mut hi) = (1, MAX_POINTS);
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if fits(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// A step count (Adam steps, L-BFGS iterations, a total): at most
/// [`MAX_STEP_COUNT`].
pub(crate) fn check_step_count(field: &str, steps: u64) -> Result<(), LimitError> {
    if steps > MAX_STEP_COUNT {
        return Err(too_large(
            field,
            steps,
            MAX_STEP_COUNT,
            "step counts must stay exact as JSON numbers (2^53)",
        ));
    }
    Ok(())
}

/// A simulation: `dt > 0` and `t_end ≥ 0`, both finite, and at most
/// `MAX_SIM_STEPS` steps. Returns the step count.
pub fn check_sim(dt_s: f64, t_end_s: f64) -> Result<u64, LimitError> {
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(invalid("dt", dt_s, "must be a positive finite number"));
    }
    if !(t_end_s.is_finite() && t_end_s >= 0.0) {
        return Err(invalid(
            "t_end",
            t_end_s,
            "must be a non-negative finite number",
        ));
    }
    let steps = (t_end_s / dt_s).round();
    if steps > MAX_SIM_STEPS as f64 {
        return Err(too_large(
            "t_end / dt",
            format!("{t_end_s} / {dt_s} = {steps:e} steps"),
            MAX_SIM_STEPS,
            "every step is recorded; a longer run does not fit in memory",
        ));
    }
    Ok(steps as u64)
}

/// A grid of `per_axis` points on each of `dims` axes: `per_axis` from 1
/// to `MAX_GRID_PER_AXIS`, and at most
/// `MAX_GRID_POINTS` in all. Returns the total.
pub fn check_grid(per_axis: usize, dims: usize) -> Result<usize, LimitError> {
    positive_at_most(
        "grid per axis",
        per_axis,
        MAX_GRID_PER_AXIS,
        "must be positive",
        "a finer grid does not fit in memory",
    )?;
    let total = u32::try_from(dims)
        .ok()
        .and_then(|dims| per_axis.checked_pow(dims))
        .filter(|&t| t <= MAX_GRID_POINTS);
    total.ok_or_else(|| {
        too_large(
            "grid points",
            format!("{per_axis}^{dims}"),
            MAX_GRID_POINTS,
            "a larger grid does not fit in memory",
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_fit_and_hostile_sizes_do_not() {
        assert!(check_training(2, &[32, 32, 32], 1024, 20).is_ok());
        assert!(check_training(2, &[64; 5], 4096, 20).is_ok());
        assert!(check_training(1, &[20, 20, 20], 512, 10).is_ok());
        let e = check_points(1_000_000_000).expect_err("too many");
        assert_eq!(e.field(), "points");
        assert!(e.to_string().contains("65536"), "{e}");
        assert!(check_hidden(&[100_000; 3]).is_err());
        assert_eq!(
            check_hidden(&[20; 10]).expect_err("too deep").field(),
            "hidden (depth)"
        );
        assert!(check_training(2, &[1024; 8], MAX_POINTS, 64).is_err());
        assert!(check_training(2, &[1024; 8], 8, 64).is_err());
        assert!(check_training(2, &[256; 3], 1024, 20).is_ok());
        assert_eq!(
            training_bytes(2, &[usize::MAX; 8], usize::MAX, usize::MAX),
            u64::MAX
        );
    }

    #[test]
    fn estimate_is_near_the_measurements() {
        // Peak RSS measured with `nidapbc train --max-steps 1`.
        let mb = |b: u64| b as f64 / 1e6;
        let small = mb(training_bytes(2, &[32; 3], 1024, 20));
        let large = mb(training_bytes(2, &[32; 3], 8192, 20));
        assert!((30.0..80.0).contains(&small), "{small}");
        assert!((300.0..450.0).contains(&large), "{large}");
    }

    #[test]
    fn max_points_for_is_the_largest_that_fits() {
        let hidden = [64; 5];
        let p = max_points_for(2, &hidden, 20);
        assert!(check_training(2, &hidden, p, 20).is_ok());
        assert!(p == MAX_POINTS || check_training(2, &hidden, p + 1, 20).is_err());
        assert_eq!(max_points_for(1, &[4], 1), MAX_POINTS);
    }

    #[test]
    fn sim_and_grid() {
        assert_eq!(check_sim(0.01, 20.0), Ok(2000));
        assert!(check_sim(0.0, 1.0).is_err());
        assert!(check_sim(f64::NAN, 1.0).is_err());
        assert!(check_sim(0.01, 1e300).is_err());
        assert!(check_sim(0.01, f64::INFINITY).is_err());
        assert!(check_sim(1e-300, 1.0).is_err());
        assert_eq!(check_grid(13, 4), Ok(28_561));
        assert!(check_grid(1001, 4).is_err());
        assert!(check_grid(usize::MAX, 4).is_err());
        assert!(check_step_count("steps", u64::MAX).is_err());
    }
}
