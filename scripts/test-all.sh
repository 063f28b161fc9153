#!/usr/bin/env bash
# Every test of the project, on a fresh machine too: installs what is
# missing (rustfmt/clippy, the wasm32 target, numpy, Trunk,
# wasm-bindgen-cli, Chromium, playwright-core), then runs formatting, lints
# (natively and for wasm32, rustdoc's too), the check that the core and the
# session depend on no UI crate, the workspace's tests (gradient
# checks, training in closed loop, weights file, CLI, egui_kittest UI tests)
# and the real browser test of the explorer. Prints each step's minutes and
# the total at the end (docs/MEASUREMENTS.md keeps a row per release).
#
# The web tools (Trunk, wasm-bindgen-cli, Chromium, playwright-core) install
# in the background while the native steps run: they are needed only by the
# browser test at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$HOME/.cargo/bin:$PATH"

all_start=$(date +%s)
step_names=()
step_seconds=()
current=""
current_start=0
step() {
    local now
    now=$(date +%s)
    if [ -n "$current" ]; then
        step_names+=("$current")
        step_seconds+=($((now - current_start)))
    fi
    current="$*"
    current_start=$now
    if [ -n "$current" ]; then
        echo
        echo "=== $current ($(date +%T))"
    fi
}
minutes() { awk -v s="$1" 'BEGIN { printf "%5.1f", s / 60 }'; }
summary() {
    step ""
    echo
    echo "=== minutes per step"
    local i
    for i in "${!step_names[@]}"; do
        echo "$(minutes "${step_seconds[$i]}")  ${step_names[$i]}"
    done
    echo "$(minutes $(( $(date +%s) - all_start )))  total ($1)"
}
trap 'summary "stopped: a step failed"' ERR

step "set-up: rustup components, the wasm32 target, numpy"
rustup component list --installed 2>/dev/null | grep -q '^rustfmt' || rustup component add rustfmt
rustup component list --installed 2>/dev/null | grep -q '^clippy' || rustup component add clippy
rustup target list --installed | grep -q '^wasm32-unknown-unknown$' || rustup target add wasm32-unknown-unknown
# numpy for the test that reads a weights file with examples/load_weights.py.
# pip first; a Debian python3 refuses pip installs (PEP 668) or has no pip:
# then Debian's python3-numpy.
if ! python3 -c 'import numpy' 2>/dev/null; then
    python3 -m pip install --quiet numpy 2>/dev/null || {
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-numpy >/dev/null
    }
fi

# The web tools, in the background (their own log; waited for before the
# browser test).
web_log="$(mktemp -t nidapbc-web-tools.XXXXXX)"
(
    set -euo pipefail
    # shellcheck source=scripts/web-tools.sh
    source scripts/web-tools.sh
    install_web_tools
    install_browser
) >"$web_log" 2>&1 &
web_pid=$!
echo "web tools installing in the background (log: $web_log)"

step "cargo fmt --check"
cargo fmt --all --check
step "cargo clippy --all-targets -- -D warnings (every crate, native)"
cargo clippy --all-targets -- -D warnings
step "clippy of the explorer and the session for wasm32 (the web-only code)"
cargo clippy -p nidapbc-explorer -p nidapbc-session --lib --bins --target wasm32-unknown-unknown -- -D warnings
step "cargo doc -D warnings (rustdoc's lints)"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --quiet
step "the core and the session depend on no egui, plotters or clap"
for crate in nidapbc-core nidapbc-session; do
    if cargo tree -p "$crate" -e normal --target all --prefix none | grep -E '^(egui|eframe|egui_plot|plotters|clap) '; then
        echo "error: $crate must not depend on a face's crates" >&2
        exit 1
    fi
done
# The same tests as `cargo test`, by cargo-nextest where the machine has
# it: every test in its own process, both cores kept busy across the test
# binaries (`cargo test` runs the binaries one after the other: 318 s of
# runs against nextest's 261 s, docs/MEASUREMENTS.md). Doc tests, which
# nextest does not run, after it.
if cargo nextest --version >/dev/null 2>&1; then
    step "cargo nextest run --workspace, then cargo test --doc (core, session, CLI and explorer)"
    cargo nextest run --workspace --no-fail-fast
    cargo test --workspace --doc
else
    step "cargo test (core, session, CLI and explorer)"
    cargo test
fi
step "web tools (waiting for the background install)"
if ! wait "$web_pid"; then
    cat "$web_log" >&2
    echo "error: the web tools did not install" >&2
    exit 1
fi
cat "$web_log"
step "browser test (trunk build --release, headless Chromium)"
bash tests/browser/run.sh
summary "all tests passed"
