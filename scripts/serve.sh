#!/usr/bin/env bash
# Serves the Neural IDA-PBC Explorer on http://127.0.0.1:8080/ (or $PORT),
# installing what a fresh machine lacks: the wasm32 target, Trunk and
# wasm-bindgen-cli at the version in Cargo.lock. The build is the release
# one (the one the browser test measures: training runs in wasm, and the
# dev profile leaves egui unoptimised). Extra arguments go to `trunk serve`.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$HOME/.cargo/bin:$PATH"
# shellcheck source=scripts/web-tools.sh
source scripts/web-tools.sh
# On a fresh machine Trunk and wasm-bindgen-cli build from source; the
# explorer's wasm builds need neither, so they run beside the install and
# Trunk's own build then finds them done.
prebuild_pid=""
prebuild_log="$(mktemp -t nidapbc-prebuild.XXXXXX)"
if ! web_tools_present; then
    ensure_wasm_target
    echo "building the explorer for wasm32 while the web tools install (log: $prebuild_log)"
    prebuild_wasm >"$prebuild_log" 2>&1 &
    prebuild_pid=$!
fi
install_web_tools
if [ -n "$prebuild_pid" ] && ! wait "$prebuild_pid"; then
    echo "the early wasm build failed (Trunk builds again and shows why): $prebuild_log"
fi

PORT="${PORT:-8080}"
echo
echo "Neural IDA-PBC Explorer: open http://127.0.0.1:${PORT}/ once Trunk says it is serving."
echo
exec trunk serve --release --port "$PORT" --address 127.0.0.1 "$@"
