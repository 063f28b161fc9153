//! Beyond the paper: IDA-PBC for underactuated plants (SPEC §9): plant
//! files of two coordinates and one input, the inertia-wheel pendulum and
//! the ball and beam among them. The network learns the
//! desired potential `V_d(q)` (and, optionally, the desired inertia
//! `M_d(q)` and the gyroscopic `J2`) from the matching PDEs; the analytic
//! solutions of SPEC §9 are the baselines.

pub mod closed_form;
pub mod design;
pub mod model;
pub mod plant;
pub mod shaping;
pub mod start;
pub mod train;
