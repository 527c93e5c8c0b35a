#!/usr/bin/env bash
# Issue 24, "Done when" item 1 (docs/model.md §3.4): our three fitted cell models against
# NREL's blast-lite package itself, on seeded real plans (both decision modes):
#   1. `cargo run --release --example cells_profiles` solves the plans and writes each
#      plan's and baseline's SOC block with our figures for a new battery;
#   2. scripts/cells/blast_compare.py runs blast-lite on the same blocks and fails when
#      the capacity at min(10 years, end of life) differs by more than 0.1 % of capacity
#      or the years to end of life (capped at 30) by more than 2 %.
# blast-lite (pinned) lives in a venv under target/; the cases go to a temporary file.
# Env: CARGO_TARGET_DIR (where the example is built).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD

BLAST_VERSION=1.1.1
VENV=$ROOT/target/cells-venv
start=$(date +%s)

log() { printf '== cells: %s\n' "$*"; }

# pip only talks to PyPI; blast-lite brings numpy, scipy and pandas.
if ! "$VENV/bin/python" -c 'import blast' 2>/dev/null ||
    ! "$VENV/bin/pip" freeze 2>/dev/null | grep -qix "blast-lite==$BLAST_VERSION"; then
    log "installing blast-lite $BLAST_VERSION into $VENV"
    rm -rf "$VENV"
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install -q "blast-lite==$BLAST_VERSION"
fi

TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT

cargo run --release --locked --example cells_profiles -- "$TMP/cases.json"
"$VENV/bin/python" -W ignore scripts/cells/blast_compare.py "$TMP/cases.json"
log "done in $(($(date +%s) - start)) s"
