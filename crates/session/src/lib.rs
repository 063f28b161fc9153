//! The explorer's training session without its UI: the [`engine::Engine`]
//! (the trainer and the background analyses of its model), the messages
//! it speaks ([`protocol`]), and what runs it off the UI thread: a native
//! thread ([`thread`]) or a Web Worker ([`worker`], the `trainer_worker`
//! binary). The explorer drives all three the same way.

pub mod analysis;
pub mod engine;
pub mod helper;
pub mod protocol;
pub mod slice;
#[cfg(not(target_arch = "wasm32"))]
pub mod thread;
pub mod under;
#[cfg(target_arch = "wasm32")]
pub mod worker;
