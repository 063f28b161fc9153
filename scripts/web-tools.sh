#!/usr/bin/env bash
# Installs, only where missing, what building and testing the explorer for
# the browser needs: the wasm32 target, Trunk 0.22.1 and wasm-bindgen-cli
# at exactly the wasm-bindgen version in Cargo.lock (both from source: no
# prebuilt binaries are reachable here), and for the browser test Debian's
# Chromium and playwright-core. Sourced by scripts/serve.sh,
# scripts/test-all.sh and tests/browser/run.sh.
#
# The two tools build with a cheap release profile (no LTO, many codegen
# units, no debug info; Trunk unoptimised, it only drives cargo and
# copies files; wasm-bindgen at opt-level 1, it rewrites the wasm), in a
# target directory of their own: a third of the time of their own
# profiles (docs/MEASUREMENTS.md).

wasm_bindgen_version() {
    awk '/^name = "wasm-bindgen"$/ { getline; gsub(/version = |"/, ""); print; exit }' Cargo.lock
}

# `cargo install` with the cheap profile at opt-level $1 (the rest: its
# arguments), never in the project's target directory.
cheap_install() {
    local opt="$1"
    shift
    env -u CARGO_TARGET_DIR \
        CARGO_PROFILE_RELEASE_OPT_LEVEL="$opt" \
        CARGO_PROFILE_RELEASE_LTO=off \
        CARGO_PROFILE_RELEASE_CODEGEN_UNITS=256 \
        CARGO_PROFILE_RELEASE_DEBUG=0 \
        CARGO_PROFILE_RELEASE_INCREMENTAL=false \
        cargo install "$@"
}

# Whether Trunk and the wasm-bindgen-cli of Cargo.lock are installed.
web_tools_present() {
    command -v trunk >/dev/null 2>&1 && command -v wasm-bindgen >/dev/null 2>&1 &&
        [ "$(wasm-bindgen --version | awk '{print $2}')" = "$(wasm_bindgen_version)" ]
}

# The two wasm builds Trunk runs for index.html (the explorer, the training
# worker), as Trunk runs them, so that its own build then finds them done.
prebuild_wasm() {
    cargo build --release --target wasm32-unknown-unknown --bin explorer
    cargo build --release --target wasm32-unknown-unknown \
        --manifest-path crates/session/Cargo.toml --bin trainer_worker
}

# The rustup target wasm32-unknown-unknown, where missing.
ensure_wasm_target() {
    if ! rustup target list --installed 2>/dev/null | grep -qx wasm32-unknown-unknown; then
        echo "installing the rustup target wasm32-unknown-unknown"
        rustup target add wasm32-unknown-unknown
    fi
}

install_web_tools() {
    ensure_wasm_target
    if ! command -v trunk >/dev/null 2>&1; then
        echo "installing trunk 0.22.1 from source"
        local start
        start=$(date +%s)
        # --force: as for wasm-bindgen-cli below, cargo's record may list
        # a Trunk whose binary is gone.
        cheap_install 0 --force --locked --ignore-rust-version trunk --version 0.22.1
        echo "trunk installed in $(( $(date +%s) - start )) s"
    fi
    local wanted
    wanted="$(wasm_bindgen_version)"
    if [ -z "$wanted" ]; then
        echo "error: no wasm-bindgen in Cargo.lock" >&2
        return 1
    fi
    local have=""
    if command -v wasm-bindgen >/dev/null 2>&1; then
        have="$(wasm-bindgen --version | awk '{print $2}')"
    fi
    if [ "$have" != "$wanted" ]; then
        echo "installing wasm-bindgen-cli $wanted (found '${have:-none}')"
        local start
        start=$(date +%s)
        # Without --locked: its lock file pins a crate this registry lacks.
        # --force: cargo's record may list the version whose binary is gone
        # (it then skips the install and leaves no wasm-bindgen).
        cheap_install 1 --force wasm-bindgen-cli --version "$wanted"
        echo "wasm-bindgen-cli installed in $(( $(date +%s) - start )) s"
    fi
}

# Chromium (Debian's) and playwright-core (no browser download), for the
# browser test.
install_browser() {
    if [ ! -x /usr/bin/chromium ]; then
        echo "installing Debian chromium"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
    fi
    if [ ! -d tests/browser/node_modules/playwright-core ]; then
        echo "installing playwright-core (no browser download)"
        (cd tests/browser && PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm install --no-audit --no-fund --silent)
    fi
}
