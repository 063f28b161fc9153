//! Which check job the explorer runs: the core's `UnderCheckJob`, the
//! solved check in pieces (`new`, `advance`, `progress`, `finish`), so that
//! it spreads over frames instead of stalling one (the whole check takes
//! ~0.5 s natively, more in the browser).

/// The check job the explorer runs.
pub type CheckJob = nidapbc_core::under::check::UnderCheckJob;
