//! Would it work on the real rig? The controller, designed on the model,
//! runs on a real plant that differs from it (parameters scaled, extra
//! damping, an actuator limit) through a digital loop (sampled and held,
//! encoder-quantised angles, velocities by differences, an optional
//! one-sample delay); a seeded Monte-Carlo study reports success, cost and
//! peak input against the size of the mismatch, and the robustness margin
//! (docs/METHOD.md §12).
//!
//! `config.rs` holds the shared settings and errors (it imports none of
//! its siblings); `real_plant.rs` the perturbed plant; `digital.rs` the
//! sampled loop; `monte_carlo.rs` the draws, the summaries, the margin; `sweep.rs` the sweep
//! over `δ` in pieces (the explorer's robustness plot).

pub mod config;
pub mod digital;
pub mod monte_carlo;
pub mod real_plant;
pub mod sweep;
