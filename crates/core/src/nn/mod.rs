//! The networks: the hand-derived batched kernel (value, input-gradient and
//! input-Hessian channels through tanh layers, and its exact adjoint), the
//! two networks of the method built on it, the seeded random stream, and
//! the SIMD code under the kernel (GEMM, `tanh`).

pub mod kernel;
pub mod networks;
pub mod rng;
// The one module allowed unsafe code (the GEMM calls, the AVX2 tanh);
// every block carries its SAFETY comment.
#[expect(unsafe_code, reason = "GEMM through raw pointers, and the AVX2 tanh")]
pub(crate) mod simd;
