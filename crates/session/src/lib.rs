//! The explorer's training session without its UI: one engine contract
//! ([`stepped::Stepped`]), its two engines (the paper's
//! [`engine::Engine`], the trainer and the background analyses of its
//! model; the underactuated [`under::UnderEngine`]), the messages they
//! speak ([`protocol`]), and what runs either off the UI thread: a native
//! thread ([`thread`]) or a Web Worker (`worker`, the `trainer_worker`
//! binary). The explorer drives all of them the same way.

pub mod analysis;
pub mod engine;
pub mod helper;
pub mod protocol;
pub mod robustness;
pub mod slice;
pub mod stepped;
#[cfg(not(target_arch = "wasm32"))]
pub mod thread;
pub mod under;
#[cfg(target_arch = "wasm32")]
pub mod worker;
