#!/usr/bin/env bash
# select + report cycles measured by wrk (a C client, far cheaper on the
# shared CPU than the in-binary clients of `suitgraph load`) against the
# release binary, once with batching off (--write-batch-max 1) and once with
# the defaults, each on a fresh SQLite database in data/ (the disk a real
# server uses), each beside the disk's one-thread durable commit rate
# measured in the same folder just before (README, "Load"). Talks only to
# 127.0.0.1; every phase is bounded by DURATION. Needs wrk (apt-get install
# wrk) and `cargo build --release`.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN="${BIN:-target/release/suitgraph}"
DURATION="${DURATION:-10s}"
CLIENTS="${CLIENTS:-64}"
PORT="${PORT:-18090}"
command -v wrk >/dev/null || { echo "wrk is missing: apt-get install wrk" >&2; exit 1; }
mkdir -p data
WORK="$(mktemp -d data/wrk-load.XXXXXX)"
PID=""
cleanup() {
    [ -n "$PID" ] && kill "$PID" 2>/dev/null || true
    wait 2>/dev/null || true
    rm -rf "$WORK"
}
trap cleanup EXIT

run() { # label, extra serve arguments...
    local label="$1"; shift
    rm -f "$WORK"/db.sqlite*
    RUST_LOG=warn "$BIN" serve --database "$WORK/db.sqlite" --listen "127.0.0.1:$PORT" "$@" \
        >"$WORK/serve.log" 2>&1 &
    PID="$!"
    for _ in $(seq 1 100); do
        curl -fs "http://127.0.0.1:$PORT/readyz" >/dev/null 2>&1 && break
        sleep 0.1
    done
    # Registers the models the cycles use (as `load` does) and measures the
    # disk's commit rate in the same folder; one client, one second.
    local commits
    commits="$("$BIN" load --url "http://127.0.0.1:$PORT" --database "$WORK/probe.db" \
        --clients 1 --duration 1s --warmup 0s --probe 2s --quiet \
        | awk '$1 == "url" && NF >= 8 && $2 ~ /^[0-9.]+$/ { print $4; exit }')"
    echo "== $label (serve $*): disk one-thread commits/s $commits; wrk -t1 -c$CLIENTS -d$DURATION" >&2
    local out
    out="$(wrk -t1 -c"$CLIENTS" -d"$DURATION" -s scripts/wrk-cycle.lua --latency \
        "http://127.0.0.1:$PORT")"
    echo "$out" | tail -2
    local cycles
    cycles="$(echo "$out" | awk '$1 == "cycles/s" { print $2 }')"
    awk -v c="$cycles" -v d="$commits" 'BEGIN { if (d > 0) printf "ratio cycles/s / commits/s %.2f\n", c / d }'
    kill "$PID"; wait "$PID" 2>/dev/null || true; PID=""
}

run "batching off" --write-batch-max 1
run "defaults"
