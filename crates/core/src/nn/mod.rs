//! The networks: the hand-derived batched kernel (value, input-gradient and
//! input-Hessian channels through tanh layers, and its exact adjoint) and
//! the two networks of the method built on it.

// The one module allowed unsafe code (GEMM calls, the AVX2 tanh); every
// block carries its SAFETY comment.
#[allow(unsafe_code)]
pub mod kernel;
pub mod networks;
