#!/usr/bin/env bash
# The just-in-time table of docs/performance.md: for each mode, calendar form and size, the
# `after_tasks` solve of BEFORE, then the `after_tasks` and `just_in_time` solves of NOW, one
# after the other (criterion's medians; single rows vary, so compare back to back).
#   scripts/bench-pairs.sh BEFORE NOW
# BEFORE and NOW are copies of the solve bench binary (`cargo bench --locked --no-run` names it
# target/release/deps/solve-*), so that a later build does not replace them mid-run.
set -euo pipefail
before=$(realpath "$1")
now=$(realpath "$2")
work=$(mktemp -d)
cd "$work"
median() { # BIN FILTER: criterion's median, with its unit
    nice -n -5 "$1" --bench "$2" 2>/dev/null | grep -E 'time:' | head -1 |
        sed -E 's/.*\[[^ ]+ [^ ]+ ([^ ]+ [^ ]+) .*/\1/'
}
echo "| mode | calendar | N | before | after_tasks | just_in_time | load |"
echo "|---|---|---|---|---|---|---|"
for mode in per_group paper; do
    for cal in whole_horizon idle_only; do
        for n in 5 10 50 200; do
            a=$(median "$before" "solve-$mode-$cal/$n\$")
            b=$(median "$now" "solve-$mode-$cal/$n\$")
            c=$(median "$now" "solve-$mode-$cal-jit/$n\$")
            echo "| $mode | $cal | $n | $a | $b | $c | $(cut -d' ' -f1 /proc/loadavg) |"
        done
    done
done
rm -rf "$work"
