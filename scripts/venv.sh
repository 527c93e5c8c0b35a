# Sourced by scripts/reliability.sh and scripts/cells-compare.sh: one way to make a venv.
#
#   ensure_venv VENV CHECK CHOSEN "CANDIDATES..." WARNING
#
# keeps VENV when its python passes CHECK (a Python one-liner that exits 0 for a fitting
# interpreter); otherwise makes it anew with CHOSEN (an interpreter the caller's env names),
# or else the first of CANDIDATES (then pyenv's versions, newest first) that passes CHECK,
# or else python3 after printing WARNING. Needs a `log` function.
ensure_venv() {
    local venv=$1 check=$2 python=$3 candidates=$4 warning=$5 candidate
    if "$venv/bin/python" -c "$check" 2>/dev/null; then
        return 0
    fi
    if [[ -z $python ]]; then
        # shellcheck disable=SC2086 # the candidates are words
        for candidate in $candidates \
            $(ls -d "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.*/bin/python3 2>/dev/null | sort -rV); do
            if "$candidate" -c "$check" 2>/dev/null; then
                python=$candidate
                break
            fi
        done
    fi
    if [[ -z $python ]]; then
        log "$warning"
        python=python3
    fi
    rm -rf "$venv"
    log "venv with $("$python" --version)"
    "$python" -m venv "$venv"
}
