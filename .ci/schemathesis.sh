#!/usr/bin/env bash
# Schemathesis against the real binary: every phase, every check (but
# use_after_free: see .ci/schemathesis.toml), a fixed
# seed and a bounded number of examples per operation, once with tokens
# (requests carry the admin token) and once without. Each run gets its own
# server on a free loopback port and a temporary database; the server is
# killed on exit and each run is bounded by `timeout`.
#
#   bash .ci/schemathesis.sh            # after `cargo build` (or cargo test)
#
# Environment: SUITGRAPH_BIN (default target/debug/suitgraph), VENV (default
# target/ci-venv; schemathesis is installed into it when missing),
# ST_MAX_EXAMPLES (default 50), ST_SEED (default 20261214), ST_TIMEOUT
# (seconds per run, default 600). Reports go to target/schemathesis/.
set -euo pipefail
cd "$(dirname "$0")/.."

SCHEMATHESIS_VERSION=4.32.5
BIN="${SUITGRAPH_BIN:-$PWD/target/debug/suitgraph}"
VENV="${VENV:-$PWD/target/ci-venv}"
MAX_EXAMPLES="${ST_MAX_EXAMPLES:-50}"
SEED="${ST_SEED:-20261214}"
RUN_TIMEOUT="${ST_TIMEOUT:-600}"
REPORTS="$PWD/target/schemathesis"

[ -x "$BIN" ] || { echo "no binary at $BIN: run cargo build first" >&2; exit 2; }
[ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
if ! "$VENV/bin/schemathesis" --version 2>/dev/null | grep -q "$SCHEMATHESIS_VERSION"; then
    "$VENV/bin/pip" install --quiet --disable-pip-version-check "schemathesis==$SCHEMATHESIS_VERSION"
fi
mkdir -p "$REPORTS"

WORK="$(mktemp -d)"
SERVER_PID=""
stop_server() {
    if [ -n "$SERVER_PID" ]; then
        kill "$SERVER_PID" 2>/dev/null || true
        wait "$SERVER_PID" 2>/dev/null || true
        SERVER_PID=""
    fi
}
cleanup() {
    stop_server
    rm -rf "$WORK"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

free_port() {
    "$VENV/bin/python" -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

# run NAME TOKENS HEADER...: one server, one schemathesis run against it.
run() {
    local name="$1" tokens="$2"
    shift 2
    local port db
    port="$(free_port)"
    db="$WORK/$name.db"
    echo "== schemathesis ($name) on 127.0.0.1:$port"
    # The server lives a little longer than the run it serves, never longer.
    SUITGRAPH_TOKENS="$tokens" timeout --signal=KILL "$((RUN_TIMEOUT + 30))" \
        "$BIN" serve --listen "127.0.0.1:$port" --database "$db" \
        >"$REPORTS/$name-server.log" 2>&1 &
    SERVER_PID=$!
    local base="http://127.0.0.1:$port"
    for _ in $(seq 1 100); do
        if "$VENV/bin/python" -c "import urllib.request,sys; urllib.request.urlopen('$base/healthz', timeout=1)" 2>/dev/null; then
            break
        fi
        kill -0 "$SERVER_PID" 2>/dev/null || { echo "server exited:"; cat "$REPORTS/$name-server.log"; return 1; }
        sleep 0.1
    done
    local status=0
    timeout --signal=INT --kill-after=20 "$RUN_TIMEOUT" \
        "$VENV/bin/schemathesis" --config-file "$PWD/.ci/schemathesis.toml" \
        run "$base/openapi.json" \
        --url "$base" \
        --phases examples,coverage,fuzzing,stateful \
        --checks all \
        --exclude-checks use_after_free \
        --max-examples "$MAX_EXAMPLES" \
        --seed "$SEED" \
        --generation-database none \
        --request-timeout 10 \
        --workers 1 \
        --no-color \
        --report junit --report-junit-path "$REPORTS/$name.xml" \
        "$@" || status=$?
    stop_server
    if [ "$status" -ne 0 ]; then
        echo "schemathesis ($name) failed with status $status; server log: $REPORTS/$name-server.log"
    fi
    return "$status"
}

failed=0
run tokens "read:st-read,robot:st-robot,admin:st-admin" -H "Authorization: Bearer st-admin" || failed=1
run open "" || failed=1
exit "$failed"
