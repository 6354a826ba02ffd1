#!/usr/bin/env bash
# Runs one command with the background training campaign (/tmp/qsac-campaign) paused, and
# always continues it afterwards (trap on EXIT), within a time limit (default 280 s, so that a
# paused window stays under 5 minutes).
# Usage: bash python/bench/paused.sh [-t SECONDS] COMMAND...
set -uo pipefail
limit=280
if [[ "${1:-}" == "-t" ]]; then
    limit=$2
    shift 2
fi
pids=$(pgrep -f /tmp/qsac-campaign || true)
resume() {
    if [[ -n "$pids" ]]; then
        kill -CONT $pids 2>/dev/null || true
        echo "paused.sh: campaign continued ($pids)" >&2
    fi
}
trap resume EXIT
trap 'exit 130' INT TERM HUP
if [[ -n "$pids" ]]; then
    kill -STOP $pids
    echo "paused.sh: campaign paused ($pids) at $(date +%H:%M:%S)" >&2
fi
timeout "$limit" "$@"
