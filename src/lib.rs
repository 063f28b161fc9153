//! Neural IDA-PBC Explorer: learn the added energy `H_a` and damping `R_a`
//! of an IDA-PBC controller with physics-informed neural networks.
//!
//! This crate's core (everything but `app`) has no UI and no I/O: callers
//! hand it data. See ARCHITECTURE.md for the data flow.

pub mod bench;
pub mod check;
pub mod design;
pub mod eig;
pub mod loss;
pub mod mlp;
pub mod model;
pub mod optim;
pub mod plant;
pub mod sim;
pub mod trainer;
pub mod weights;

#[cfg(feature = "cli")]
pub mod figures;

#[cfg(feature = "gui")]
pub mod app;
