#!/usr/bin/env bash
# Every test of the project, on a fresh machine too: installs what is
# missing (rustfmt/clippy, the wasm32 target, Trunk, wasm-bindgen-cli,
# Chromium, playwright-core), then runs formatting, lints, the core's
# wasm32 build without egui, `cargo test` (gradient checks, training in
# closed loop, weights file, CLI, egui_kittest UI tests) and the real
# browser test of the explorer.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$HOME/.cargo/bin:$PATH"

step() { echo; echo "=== $* ($(date +%T))"; }

rustup component list --installed 2>/dev/null | grep -q '^rustfmt' || rustup component add rustfmt
rustup component list --installed 2>/dev/null | grep -q '^clippy' || rustup component add clippy
rustup target list --installed | grep -q '^wasm32-unknown-unknown$' || rustup target add wasm32-unknown-unknown

step "cargo fmt --check"
cargo fmt --check
step "cargo clippy --all-targets -- -D warnings"
cargo clippy --all-targets -- -D warnings
step "core on wasm32 without egui"
cargo build --lib --no-default-features --target wasm32-unknown-unknown
step "cargo test"
cargo test
step "browser test (trunk build --release, headless Chromium)"
bash tests/browser/run.sh
step "all tests passed"
