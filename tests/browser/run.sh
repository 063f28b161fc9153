#!/usr/bin/env bash
# The explorer in a real browser: builds it with `trunk build --release`,
# serves dist/ on 127.0.0.1 (bounded lifetime, always stopped), and runs the
# Playwright test in headless Debian Chromium. Installs what is missing:
# chromium (apt), playwright-core (npm), the wasm tools (scripts/web-tools.sh).
#   SCREENSHOT=assets/screenshot.png bash tests/browser/run.sh   # also saves a screenshot
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT="$(pwd)"
export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$HOME/.cargo/bin:$PATH"

# shellcheck source=scripts/web-tools.sh
source scripts/web-tools.sh
install_web_tools
install_browser

build_start=$(date +%s)
trunk build --release
echo "trunk build --release took $(( $(date +%s) - build_start )) s"
wasm_file=$(ls dist/*.wasm | head -1)
wasm_bytes=$(stat -c %s "$wasm_file")
gzip_bytes=$(gzip -9 -c "$wasm_file" | wc -c)
echo "wasm size: $wasm_bytes bytes ($(( wasm_bytes / 1024 )) KiB; gzip -9: $(( gzip_bytes / 1024 )) KiB)"

port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1]); s.close()')
# The server lives at most 15 minutes whatever happens to this script.
timeout 900 python3 -m http.server "$port" --bind 127.0.0.1 --directory dist >/tmp/nidapbc-http.log 2>&1 &
server_pid=$!
stop_server() { kill "$server_pid" 2>/dev/null || true; wait "$server_pid" 2>/dev/null || true; }
trap stop_server EXIT
for _ in $(seq 1 50); do
    if python3 -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:$port/')" 2>/dev/null; then
        break
    fi
    sleep 0.2
done

# A solved double pendulum (J1 = diag(1.0), c = 0.15), trained natively:
# the browser test imports it and changes its design (a warm re-solve).
cargo build --quiet -p nidapbc --bin nidapbc
NIDAPBC="${CARGO_TARGET_DIR:-$ROOT/target}/debug/nidapbc"
double_file="$(mktemp -t nidapbc-d1.XXXXXX.json)"
"$NIDAPBC" train --system double-pendulum --j1 1.0 --c 0.15 --out "$double_file" 2>/dev/null

screenshot="${SCREENSHOT:-}"
if [ -n "$screenshot" ]; then
    screenshot="$ROOT/$screenshot"
fi
SCREENSHOT_DIR="${SCREENSHOT_DIR:-}" DOUBLE_FILE="$double_file" \
    node tests/browser/explorer.test.mjs "http://127.0.0.1:$port/" $screenshot

# The pendulum preset J1 = 1.0 trained in the browser until the native
# checker passes the solved check on its exported weights (a real outcome,
# timed).
NIDAPBC="$NIDAPBC" CAP_S="${TIME_TO_CHECK_CAP_S:-300}" \
    node tests/browser/time_to_check.mjs "http://127.0.0.1:$port/"
