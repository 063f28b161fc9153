//! What the landscape panel draws: computed by the engine with each model
//! it sends (off the page's main thread), see `nidapbc_session::under`.

pub use nidapbc_session::under::{UnderMaps, MAP_PER_AXIS};
