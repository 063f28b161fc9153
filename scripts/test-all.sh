#!/usr/bin/env bash
# Every test of the project, on a fresh machine too: installs what is
# missing (rustfmt/clippy, the wasm32 target, numpy, Trunk,
# wasm-bindgen-cli, Chromium, playwright-core), then runs formatting, lints (natively and
# for wasm32), the core's and the session's wasm32 builds and the check that
# they depend on no UI crate, `cargo test` over the workspace (gradient checks, training in
# closed loop, weights file, CLI, egui_kittest UI tests) and the real
# browser test of the explorer.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$HOME/.cargo/bin:$PATH"

step() { echo; echo "=== $* ($(date +%T))"; }

rustup component list --installed 2>/dev/null | grep -q '^rustfmt' || rustup component add rustfmt
rustup component list --installed 2>/dev/null | grep -q '^clippy' || rustup component add clippy
rustup target list --installed | grep -q '^wasm32-unknown-unknown$' || rustup target add wasm32-unknown-unknown
# numpy for the test that reads a weights file with examples/load_weights.py.
python3 -c 'import numpy' 2>/dev/null || python3 -m pip install --quiet numpy

step "cargo fmt --check"
cargo fmt --all --check
step "cargo clippy --all-targets -- -D warnings (every crate of the workspace)"
cargo clippy --all-targets -- -D warnings
step "clippy of the explorer and the trainer worker for wasm32 (the web-only code)"
cargo clippy -p nidapbc-explorer -p nidapbc-session --lib --bins --target wasm32-unknown-unknown -- -D warnings
step "the core and the session build for wasm32 and depend on no egui, plotters or clap"
cargo build -p nidapbc-core -p nidapbc-session --target wasm32-unknown-unknown
for crate in nidapbc-core nidapbc-session; do
    if cargo tree -p "$crate" -e normal --target all --prefix none | grep -E '^(egui|eframe|egui_plot|plotters|clap) '; then
        echo "error: $crate must not depend on a face's crates" >&2
        exit 1
    fi
done
step "cargo test (core, CLI and explorer)"
cargo test
step "browser test (trunk build --release, headless Chromium)"
bash tests/browser/run.sh
step "all tests passed"
