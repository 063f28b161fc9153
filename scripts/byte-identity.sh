#!/usr/bin/env bash
# Trains the stored runs with the nidapbc binary $1 and writes their weights,
# `check --json` outputs and two simulations into the folder $2, so that two
# builds (before and after a restructuring) can be compared with `cmp`
# (results must not change unless a change says so). Usage:
#   bash scripts/byte-identity.sh target/release/nidapbc /tmp/after
# Where a change alters a file format on purpose, scripts/compare-runs.py
# compares the networks, designs and check numbers instead.
set -euo pipefail
B="$1"
OUT="$2"
mkdir -p "$OUT"
cd "$OUT"
run() { local name="$1"; shift; "$B" train "$@" --out "$name.json" 2> "$name.train.log"; }
run p1 --system pendulum --j1 1.0
run pm05 --system pendulum --j1 -0.5
run d1 --system double-pendulum --j1 1.0 --max-gn-iterations 60
run dm05 --system double-pendulum --j1 -0.5 --max-gn-iterations 60
run p1paper --system pendulum --j1 1.0 --literal --schedule paper --max-steps 400
run p1lbfgs --system pendulum --j1 1.0 --optimizer adam-lbfgs --max-steps 800
run wheel --system inertia-wheel
run beam --system ball-beam
run beamlearn --system ball-beam --learn-inertia
for f in p1 pm05 d1 dm05 p1paper p1lbfgs wheel beam beamlearn; do
    "$B" check --weights "$f.json" --json > "$f.check.txt" || true
done
"$B" simulate --weights p1.json --out p1.csv
"$B" simulate --weights dm05.json --x0 '[1.0, 2.0, 0.5, -0.5]' --torque-limit 15 --out dm05.csv
echo "written to $OUT"
