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
install_web_tools

PORT="${PORT:-8080}"
echo
echo "Neural IDA-PBC Explorer: open http://127.0.0.1:${PORT}/ once Trunk says it is serving."
echo
exec trunk serve --release --port "$PORT" --address 127.0.0.1 "$@"
