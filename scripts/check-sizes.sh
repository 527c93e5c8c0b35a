#!/usr/bin/env bash
# Rooms of a size a person can hold (issue 21): no file in src/ over 600 lines, no
# function over 120. Prints each one over and exits 1 if any is. A function runs from
# its `fn` line to the first later line that closes at the `fn` line's indentation
# (rustfmt's layout); one-line and body-less functions are skipped.
set -euo pipefail
cd "$(dirname "$0")/.."
max_file=${MAX_FILE_LINES:-600}
max_fn=${MAX_FN_LINES:-120}
status=0
while IFS= read -r f; do
  n=$(wc -l < "$f")
  if [ "$n" -gt "$max_file" ]; then
    echo "$f: $n lines (over $max_file)"
    status=1
  fi
  if ! awk -v max="$max_fn" -v file="$f" '
    function indent(s) { match(s, /^ */); return RLENGTH }
    {
      if (open == 0 && $0 ~ /^ *((pub(\([^)]*\))?|const|async|unsafe|extern "C") +)*fn [A-Za-z_]/ && $0 !~ /;[ ]*$/ && $0 !~ /}[ ]*$/) {
        open = 1; start = NR; depth = indent($0); name = $0
        sub(/^.*fn /, "", name); sub(/[(<].*$/, "", name)
        next
      }
      if (open == 1 && indent($0) == depth && $0 ~ /^ *}/) {
        len = NR - start + 1
        if (len > max) { printf "%s:%d: fn %s: %d lines (over %d)\n", file, start, name, len, max; bad = 1 }
        open = 0
      }
    }
    END { exit bad }' "$f"; then
    status=1
  fi
done < <(find src -name '*.rs' | sort)
exit $status
