#!/usr/bin/env bash
# Installs, only where missing, what building the explorer for the browser
# needs: the wasm32 target, Trunk 0.22.1, and wasm-bindgen-cli at exactly the
# wasm-bindgen version in Cargo.lock. Sourced by scripts/serve.sh and
# tests/browser/run.sh.

wasm_bindgen_version() {
    awk '/^name = "wasm-bindgen"$/ { getline; gsub(/version = |"/, ""); print; exit }' Cargo.lock
}

install_web_tools() {
    if ! rustup target list --installed 2>/dev/null | grep -qx wasm32-unknown-unknown; then
        echo "installing the rustup target wasm32-unknown-unknown"
        rustup target add wasm32-unknown-unknown
    fi
    if ! command -v trunk >/dev/null 2>&1; then
        echo "installing trunk 0.22.1 (this takes about 12 minutes)"
        cargo install --locked --ignore-rust-version trunk --version 0.22.1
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
        # Without --locked: its lock file pins a crate this registry lacks.
        cargo install wasm-bindgen-cli --version "$wanted"
    fi
}
