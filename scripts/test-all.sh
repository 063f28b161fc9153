#!/usr/bin/env bash
# Every test of the project, on a fresh machine too: installs what is
# missing (rustfmt/clippy, the wasm32 target, numpy, Trunk,
# wasm-bindgen-cli, Chromium, playwright-core), then runs formatting, lints (natively and
# for wasm32), the core's wasm32 build and the check that it depends on no
# UI crate, `cargo test` over the workspace (gradient checks, training in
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
step "clippy of the explorer for wasm32 (the web-only code)"
cargo clippy -p nidapbc-explorer --lib --bins --target wasm32-unknown-unknown -- -D warnings
step "the core builds for wasm32 and depends on no egui, plotters or clap"
cargo build -p nidapbc-core --target wasm32-unknown-unknown
if cargo tree -p nidapbc-core -e normal --target all --prefix none | grep -E '^(egui|eframe|egui_plot|plotters|clap) '; then
    echo "error: the core crate must not depend on a face's crates" >&2
    exit 1
fi
step "cargo test (core, CLI and explorer)"
cargo test
step "browser test (trunk build --release, headless Chromium)"
bash tests/browser/run.sh
step "all tests passed"
