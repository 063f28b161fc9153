//! The trainer Web Worker: Trunk builds it for the browser (index.html,
//! `data-type="worker"`); the explorer's page starts it. Natively it only
//! says what it is (`nidapbc gui` runs the same engine on a thread).

#[cfg(target_arch = "wasm32")]
fn main() {
    if let Err(e) = nidapbc_session::worker::start() {
        web_sys::console::error_1(&e);
    }
}

#[cfg(not(target_arch = "wasm32"))]
fn main() {
    eprintln!(
        "trainer_worker runs in the browser as the explorer's Web Worker; natively, `nidapbc gui` runs the same engine on a thread"
    );
    std::process::exit(2);
}
