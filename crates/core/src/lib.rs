//! The core of Neural IDA-PBC Explorer: learn the added energy `H_a` and
//! damping `R_a` of an IDA-PBC controller with physics-informed neural
//! networks, then simulate and check the closed loop.
//!
//! No UI, no terminal, no file I/O: callers (the explorer, the `nidapbc`
//! CLI, the tests) hand it data and get data back. `pub` here means "for
//! the faces". See ARCHITECTURE.md for the data flow.

pub mod basin;
pub mod bench;
pub mod check;
pub mod closed_loop;
pub mod design;
pub mod export;
pub mod expr;
pub mod family;
pub mod job;
pub mod limits;
pub mod lqr;
pub mod mechanical;
pub mod model;
pub mod nn;
pub mod plant;
pub mod plant_file;
pub mod region;
pub mod robust;
pub mod sim;
pub mod solve;
pub mod train;
pub mod under;
pub mod weights;
