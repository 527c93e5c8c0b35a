#!/usr/bin/env bash
# Issue 5, items 1 and 2, against the real release binary on loopback:
#   1. schemathesis (PyPI) fuzzes the served /openapi.json with every check;
#   2. a client that openapi-python-client (PyPI) generates from the committed
#      openapi/openapi.json POSTs examples/paper-5.json, polls it to succeeded and
#      checks decisions.target_soc = 0.59 ± 0.001.
# The Python tools live in a venv under target/; the generated client, the SQLite
# file and the reports go to a temporary directory that is removed at exit.
# Exits non-zero when either part fails. Schemathesis's JUnit and NDJSON reports
# are judged by scripts/reliability/st_report.py: every finding fails the run except
# ST202 on the 422 "Idempotency-Key reused" (docs/reliability.md), printed and counted.
# Env: RELIABILITY_MAX_EXAMPLES (default 30), RELIABILITY_SEED (default fixed, so
# that CI runs are repeatable), CARGO_TARGET_DIR (where the binary is built).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD

SCHEMATHESIS_VERSION=4.32.5
OPENAPI_PYTHON_CLIENT_VERSION=0.29.1
MAX_EXAMPLES=${RELIABILITY_MAX_EXAMPLES:-30}
SEED=${RELIABILITY_SEED:-20261214}
VENV=$ROOT/target/reliability-venv
BIN=${CARGO_TARGET_DIR:-$ROOT/target}/release/amr-planner
start=$(date +%s)

log() { printf '== reliability: %s\n' "$*"; }

# Python tools, pinned; pip only talks to PyPI. CPython before 3.11.8 / 3.12.2 has
# gh-106905 ("AST constructor recursion depth mismatch"), which Hypothesis trips now and
# then; the venv uses the first interpreter without it (RELIABILITY_PYTHON to choose).
FIXED='import sys; v = sys.version_info[:3]; sys.exit(not (v >= (3, 12, 2) or (3, 11, 8) <= v < (3, 12)))'
# shellcheck source=scripts/venv.sh
source "$ROOT/scripts/venv.sh"
ensure_venv "$VENV" "$FIXED" "${RELIABILITY_PYTHON:-}" "python3.13 python3.12 python3" \
    "no Python >= 3.11.8 / 3.12.2 found; python3 may hit CPython gh-106905"
installed=$("$VENV/bin/pip" freeze 2>/dev/null || true)
if ! grep -qx "schemathesis==$SCHEMATHESIS_VERSION" <<<"$installed" ||
    ! grep -qx "openapi-python-client==$OPENAPI_PYTHON_CLIENT_VERSION" <<<"$installed"; then
    log "installing schemathesis $SCHEMATHESIS_VERSION, openapi-python-client $OPENAPI_PYTHON_CLIENT_VERSION"
    "$VENV/bin/pip" install -q "schemathesis==$SCHEMATHESIS_VERSION" \
        "openapi-python-client==$OPENAPI_PYTHON_CLIENT_VERSION"
fi

# The release binary of this tree, built as `make test` builds it (a no-op after it): a
# plain `cargo build` resolves the build tools' features without the dev-dependencies
# and rebuilt HiGHS and most dependencies (Makefile, `build`), which cost CI minutes.
cargo test --release --locked --no-run

TMP=$(mktemp -d)
SERVER_PID=
cleanup() {
    if [[ -n $SERVER_PID ]] && kill -0 "$SERVER_PID" 2>/dev/null; then
        kill -TERM "$SERVER_PID" 2>/dev/null || true
        for _ in $(seq 50); do kill -0 "$SERVER_PID" 2>/dev/null || break; sleep 0.1; done
        kill -KILL "$SERVER_PID" 2>/dev/null || true
        wait "$SERVER_PID" 2>/dev/null || true
    fi
    rm -rf "$TMP"
}
trap cleanup EXIT

# Loopback only, a free port (port 0), a fresh SQLite file, two workers.
# One webhook target is allowed (nothing listens there: deliveries are retried in the
# background), so that positive cases with `notify` can be valid (st_hooks.py points
# them at it).
printf 'whsec_%s\n' "$(head -c 32 /dev/urandom | base64)" >"$TMP/webhook-secrets"
# Starts a server on the SQLite file $1, logging to $2: sets SERVER_PID, LOG and BASE.
start_server() {
    LOG=$2
    "$BIN" serve --bind 127.0.0.1:0 --database-url "sqlite://$1" --workers 2 \
        --webhook-allow-hosts http://127.0.0.1:9 --webhook-secret-file "$TMP/webhook-secrets" \
        --log-format text >"$LOG" 2>&1 &
    SERVER_PID=$!
    PORT=
    for _ in $(seq 100); do
        PORT=$(grep -ao 'listening addr=127\.0\.0\.1:[0-9]*' "$LOG" | head -1 | cut -d: -f2 || true)
        [[ -n $PORT ]] && break
        kill -0 "$SERVER_PID" 2>/dev/null || break
        sleep 0.1
    done
    if [[ -z $PORT ]]; then
        log "the server did not start"; cat "$LOG"; exit 1
    fi
    BASE=http://127.0.0.1:$PORT
    for _ in $(seq 100); do
        curl -sf "$BASE/readyz" >/dev/null && break
        sleep 0.1
    done
    curl -sf "$BASE/readyz" >/dev/null || { log "$BASE/readyz never answered 200"; exit 1; }
}
# The server must be alive and its log free of panics.
check_server() {
    if ! kill -0 "$SERVER_PID" 2>/dev/null; then
        log "the server died during the run"; cat "$LOG"; status=1
    elif grep -aq 'panicked' "$LOG"; then
        log "the server log has a panic:"; grep -a -A3 'panicked' "$LOG" | head -20; status=1
    fi
}
stop_server() {
    kill -TERM "$SERVER_PID" 2>/dev/null || true
    for _ in $(seq 50); do kill -0 "$SERVER_PID" 2>/dev/null || break; sleep 0.1; done
    kill -KILL "$SERVER_PID" 2>/dev/null || true
    wait "$SERVER_PID" 2>/dev/null || true
}
start_server "$TMP/plans.db" "$TMP/server.log"
log "server pid $SERVER_PID on $BASE"

status=0

# 1. Schema fuzzing: every check, no exclusions. The hooks only make *positive*
#    cases satisfy what JSON Schema cannot say (scripts/reliability/st_hooks.py).
#    Its exit code alone is not the verdict: st_report.py reads the reports.
log "schemathesis: --checks all, --max-examples $MAX_EXAMPLES, seed $SEED"
st_start=$(date +%s)
st_rc=0
(cd "$TMP" && PYTHONPATH="$ROOT/scripts/reliability" SCHEMATHESIS_HOOKS=st_hooks \
    timeout 300 "$VENV/bin/st" run "$BASE/openapi.json" \
    --checks all --workers 2 --max-examples "$MAX_EXAMPLES" --seed "$SEED" \
    --request-timeout 30 --generation-database none --report junit,ndjson \
    --report-junit-path "$TMP/st-report/junit.xml" \
    --report-ndjson-path "$TMP/st-report/events.ndjson" --output-truncate true) || st_rc=$?
log "schemathesis exited $st_rc after $(($(date +%s) - st_start)) s"
if "$VENV/bin/python" "$ROOT/scripts/reliability/st_report.py" "$st_rc" \
    "$TMP/st-report/junit.xml" "$TMP/st-report/events.ndjson"; then
    log "schemathesis passed"
else
    log "schemathesis FAILED"
    status=1
fi

# 2. Generated client, from the committed document (not the served one), on a server
#    of its own: the fuzzed fleet plans (up to 600 s each under a fitted cell) may still
#    hold the first server's workers, and the client checks the client, not that queue.
check_server
stop_server
start_server "$TMP/client.db" "$TMP/server-client.log"
log "server pid $SERVER_PID on $BASE for the generated client"
log "openapi-python-client: generating from openapi/openapi.json"
(cd "$TMP" && "$VENV/bin/openapi-python-client" generate --path "$ROOT/openapi/openapi.json" \
    --output-path "$TMP/client" >"$TMP/generate.log" 2>&1) || {
    cat "$TMP/generate.log"; log "client generation FAILED"; exit 1
}
# Only the SVG charts (not JSON) may be left out of the generated client.
if grep -E '^WARNING' "$TMP/generate.log" |
    grep -v -e 'GET /plans/{id}/soc.svg' -e 'GET /fleet-plans/{id}/gantt.svg' \
        -e 'GET /shifts/{id}/gantt.svg' | grep -q .; then
    cat "$TMP/generate.log"; log "client generation left operations out"; status=1
fi
if PYTHONPATH="$TMP/client" "$VENV/bin/python" "$ROOT/scripts/reliability/client_paper5.py" \
    "$BASE" "$ROOT/examples/paper-5.json"; then
    log "generated client passed"
else
    log "generated client FAILED"
    status=1
fi

check_server
log "done in $(($(date +%s) - start)) s, status $status"
exit $status
