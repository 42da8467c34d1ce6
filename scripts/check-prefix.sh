#!/usr/bin/env bash
# A study's free check: for each published run of the named variants that BASE (another study's
# folder) also has, train.csv's and eval.csv's rows without their last column (wall_seconds)
# must be equal over the first N lines, N the line count of the side named by LINES_FROM (base:
# the base's whole run, study: the study's whole run); the other side must be at least as long.
# Prints one line per file and a count; exits 1 if any differs or is short.
#   scripts/check-prefix.sh STUDY BASE base|study VARIANT...
set -euo pipefail
if [[ $# -lt 4 || ( "$3" != base && "$3" != study ) ]]; then
  echo "usage: scripts/check-prefix.sh STUDY BASE base|study VARIANT..." >&2
  exit 2
fi
study="$(cd "$1" && pwd)"
base="$(cd "$2" && pwd)"
lines_from=$3
shift 3
name=$(basename "$base")
status=0
checked=0
strip() { head -n "$1" "$2" | rev | cut -d, -f2- | rev; }
# Runs in the order variant, seed, task.
for variant in "$@"; do
  seeds=$(for r in "$study"/*/"$variant"/seed*; do [[ -d "$r" ]] && basename "$r"; done | sort -uV)
  for run in $(for s in $seeds; do for r in "$study"/*/"$variant/$s"; do echo "$r"; done; done); do
    rel=${run#"$study"/}
    [[ -f "$run/train.csv" && -f "$base/$rel/train.csv" ]] || continue
    for f in train.csv eval.csv; do
      if [[ $lines_from == base ]]; then
        ruler="$base/$rel/$f" other="$run/$f" short="this study's"
      else
        ruler="$run/$f" other="$base/$rel/$f" short="$name's"
      fi
      n=$(wc -l < "$ruler")
      if [[ $(wc -l < "$other") -lt $n ]]; then
        echo "$rel/$f: $short is shorter than the $n lines compared" >&2
        status=1
      elif cmp -s <(strip "$n" "$base/$rel/$f") <(strip "$n" "$run/$f"); then
        echo "$rel/$f: first $n lines equal $name's"
      else
        echo "$rel/$f: DIFFERS from $name's first $n lines" >&2
        status=1
      fi
    done
    checked=$((checked + 1))
  done
done
echo "check_prefix: $checked runs checked"
exit $status
