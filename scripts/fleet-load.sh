#!/usr/bin/env bash
# Side-by-side load of one SQLite process, one PostgreSQL replica and three
# PostgreSQL replicas, back to back in one run (README, "Running a fleet",
# Measurements). Talks only to 127.0.0.1; every phase is bounded by
# --duration. Needs the release binary (cargo build --release) and a
# PostgreSQL server: PG_URL (default postgres://postgres@127.0.0.1:5432) is
# the server, on which it creates and drops databases sg_fleet_load_1/_3.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN="${BIN:-target/release/suitgraph}"
PG_URL="${PG_URL:-postgres://postgres@127.0.0.1:5432}"
DURATION="${DURATION:-10s}"
CLIENTS="${CLIENTS:-64}"
WORK="$(mktemp -d)"
PIDS=()
cleanup() {
    for p in "${PIDS[@]:-}"; do [ -n "$p" ] && kill "$p" 2>/dev/null || true; done
    wait 2>/dev/null || true
    for db in sg_fleet_load_1 sg_fleet_load_3; do
        psql "$PG_URL/postgres" -qc "DROP DATABASE IF EXISTS $db" >/dev/null 2>&1 || true
    done
    rm -rf "$WORK"
}
trap cleanup EXIT

serve() { # database port
    RUST_LOG=warn "$BIN" serve --database "$1" --listen "127.0.0.1:$2" >"$WORK/serve-$2.log" 2>&1 &
    PIDS+=("$!")
    for _ in $(seq 1 100); do
        curl -fs "http://127.0.0.1:$2/readyz" >/dev/null 2>&1 && return 0
        sleep 0.1
    done
    echo "serve on port $2 did not become ready; its log:" >&2
    cat "$WORK/serve-$2.log" >&2
    return 1
}
stop_all() {
    for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; done
    wait 2>/dev/null || true
    PIDS=()
}
load() { # label urls
    echo "== $1 (load average: $(cut -d' ' -f1-3 /proc/loadavg))"
    "$BIN" load --url "$2" --clients "$CLIENTS" --duration "$DURATION" --probe 0s --verify --quiet \
        --database "$WORK/probe.db"
}

serve "$WORK/sqlite.db" 18301
load "SQLite, 1 process" "http://127.0.0.1:18301"
stop_all

for n in 1 3; do
    db="sg_fleet_load_$n"
    psql "$PG_URL/postgres" -qc "DROP DATABASE IF EXISTS $db" -c "CREATE DATABASE $db" >/dev/null
    urls=""
    for i in $(seq 1 "$n"); do
        port=$((18310 + 10 * n + i))
        serve "$PG_URL/$db" "$port"
        urls="${urls:+$urls,}http://127.0.0.1:$port"
    done
    load "PostgreSQL, $n replica(s)" "$urls"
    stop_all
done
