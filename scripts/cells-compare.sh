#!/usr/bin/env bash
# Compares our Rust re-implementation of three NREL BLAST-Lite cell models
# (`amr-planner cell-life`: lfp_gr_250ah, nmc811_grsi_lgmj1, nmc_lto_10ah) with the real
# blast-lite package on the SOC profiles of seeded plans and their baselines:
# scripts/cells/compare.py (its docstring has the thresholds and why). Exits non-zero when
# any capacity differs by more than 0.001 or any life by more than 2 %; then
# scripts/cells/fleet_compare.py does the same for the robots of a fleet under fitted cells.
# blast-lite lives in a venv under target/; the release binary is the one `make test`
# builds (built here, the same way, only when missing).
# Env: CELLS_PYTHON (the interpreter for the venv), CELLS_WORKERS (default 2),
# CARGO_TARGET_DIR (where the binary is built).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD

BLAST_LITE_VERSION=1.1.1
WORKERS=${CELLS_WORKERS:-2}
VENV=$ROOT/target/cells-venv
BIN=${CARGO_TARGET_DIR:-$ROOT/target}/release/amr-planner
start=$(date +%s)

log() { printf '== cells-compare: %s\n' "$*"; }

# blast-lite 1.1.1 needs Python >= 3.9, <= 3.13 and numpy < 2, which has no wheels for
# 3.13: the venv uses the first interpreter from 3.9 to 3.12 (CELLS_PYTHON to choose).
FITS='import sys; sys.exit(not ((3, 9) <= sys.version_info[:2] <= (3, 12)))'
# shellcheck source=scripts/venv.sh
source "$ROOT/scripts/venv.sh"
ensure_venv "$VENV" "$FITS" "${CELLS_PYTHON:-}" "python3.12 python3.11 python3.10 python3" \
    "no Python 3.9-3.12 found; trying python3"
installed=$("$VENV/bin/pip" freeze 2>/dev/null || true)
if ! grep -qix "blast-lite==$BLAST_LITE_VERSION" <<<"$installed"; then
    log "installing blast-lite $BLAST_LITE_VERSION (with numpy, scipy, pandas)"
    "$VENV/bin/pip" install -q "blast-lite==$BLAST_LITE_VERSION"
fi

# The release binary of this tree, as `make test` builds it: only when it is missing (a
# plain `cargo build` would rebuild HiGHS and most dependencies, see reliability.sh).
if [[ ! -x $BIN ]]; then
    log "no $BIN: building it (cargo test --release --locked --no-run)"
    cargo test --release --locked --no-run
fi

status=0
"$VENV/bin/python" "$ROOT/scripts/cells/compare.py" "$BIN" --workers "$WORKERS" || status=$?
# A fleet of robots under fitted cells (their own models), each robot's life against blast's.
"$VENV/bin/python" "$ROOT/scripts/cells/fleet_compare.py" "$BIN" || status=$?
log "done in $(($(date +%s) - start)) s, status $status"
exit $status
