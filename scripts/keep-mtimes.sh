#!/usr/bin/env bash
# Gives a fresh clone's files back the modification times they had in the
# last CI run on the same target directory, where their contents are the
# same, so that cargo (whose freshness check compares a source file's
# mtime with its build's) rebuilds only the crates whose files changed. A
# fresh clone stamps every file with the clone's time, and every crate of
# the workspace was rebuilt on each CI run, natively, for the tests and for
# wasm32: about 4 of a warm run's 13 minutes (docs/MEASUREMENTS.md).
#
#   bash scripts/keep-mtimes.sh restore "$CARGO_TARGET_DIR"   # before the build
#   bash scripts/keep-mtimes.sh seal "$CARGO_TARGET_DIR"      # after it
#
# Safe by content: a file gets an old time back only when its git blob
# hash is the one recorded with that time, so an artifact is reused only
# for the contents it was built from (an older time is never newer than a
# build made after it); a changed file keeps the clone's time and is newer
# than every build. Cargo's artifacts do not depend on the checkout's path,
# so a build from another checkout into the same target directory could
# leave artifacts of other contents: when anything in the target directory
# is newer than the last run's seal, nothing is restored. Nothing is
# restored either when the work tree differs from its index.
set -euo pipefail
cd "$(dirname "$0")/.."
action="$1"
target_dir="$2"
record="$target_dir/source-mtimes.txt"
seal="$target_dir/source-mtimes.sealed"

if [ "$action" = seal ]; then
    touch "$seal"
    exit 0
fi
if [ "$action" != restore ]; then
    echo "usage: keep-mtimes.sh restore|seal TARGET_DIR" >&2
    exit 2
fi

if ! git diff --quiet 2>/dev/null; then
    echo "keep-mtimes: the work tree has local changes: file times left as they are"
    exit 0
fi

restored=0
if [ ! -f "$record" ] || [ ! -f "$seal" ]; then
    echo "keep-mtimes: no sealed record of a last run: file times left as they are"
elif [ -n "$(find "$target_dir" -newer "$seal" -print -quit)" ]; then
    echo "keep-mtimes: something was built in $target_dir after the last run: file times left as they are"
else
    # "blob mtime path" per line, from the last run.
    declare -A recorded_time
    while read -r blob seconds path; do
        recorded_time["$blob $path"]="$seconds"
    done <"$record"
    while read -r _mode blob _stage path; do
        seconds="${recorded_time["$blob $path"]:-}"
        if [ -n "$seconds" ] && [ -f "$path" ]; then
            touch -m -d "@$seconds" -- "$path"
            restored=$((restored + 1))
        fi
    done < <(git ls-files -s)
fi

# This clone's times (restored or new), for the next run; unsealed until
# the run ends.
rm -f "$seal"
tmp="$(mktemp "$record.XXXXXX")"
while read -r _mode blob _stage path; do
    if [ -f "$path" ]; then
        echo "$blob $(stat -c %Y -- "$path") $path"
    fi
done < <(git ls-files -s) >"$tmp"
mv "$tmp" "$record"
echo "keep-mtimes: $restored of $(wc -l <"$record") files given back the time of their last build's contents"
