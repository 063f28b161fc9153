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

# Runs "$@" with clippy-driver as the compiler of the workspace's own
# crates and their lints denied, as `cargo clippy -- -D warnings` does (it
# sets the same two variables and runs `cargo check`): a build that lints
# the project's code while it compiles it. scripts/test-all.sh lints the
# wasm32 code in the very release build Trunk then finds done, instead of a
# `cargo clippy --target wasm32-unknown-unknown` that checked every
# dependency once more (about 3 minutes of a bare machine's 2 cores,
# docs/MEASUREMENTS.md). The dependencies build with plain rustc, and the
# artifacts are kept apart from a plain build's (cargo hashes the wrapper).
with_clippy() {
    RUSTC_WORKSPACE_WRAPPER="$(rustc --print sysroot)/bin/clippy-driver" \
        CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__" "$@"
}

# Fails unless clippy-driver given CLIPPY_ARGS as above refuses a snippet
# with a lint: proof that `with_clippy` lints on this toolchain, before a
# build relies on it.
clippy_driver_denies_lints() {
    local dir
    dir="$(mktemp -d -t nidapbc-clippy.XXXXXX)"
    printf 'fn main() {\n    let v: Vec<u8> = Vec::new();\n    println!("{}", v.len() == 0);\n}\n' >"$dir/lint.rs"
    if with_clippy "$(rustc --print sysroot)/bin/clippy-driver" --edition 2021 \
        --out-dir "$dir" "$dir/lint.rs" >"$dir/log" 2>&1; then
        echo "error: clippy-driver compiled a snippet with a lint denied (CLIPPY_ARGS ignored?)" >&2
        rm -rf "$dir"
        return 1
    fi
    if ! grep -q 'len_zero\|len-zero' "$dir/log"; then
        cat "$dir/log" >&2
        echo "error: clippy-driver failed on the snippet, but not on its lint" >&2
        rm -rf "$dir"
        return 1
    fi
    rm -rf "$dir"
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
        cheap_install 0 --locked --ignore-rust-version trunk --version 0.22.1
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
