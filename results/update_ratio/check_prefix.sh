#!/usr/bin/env bash
# PLAN.md's free check: each published run of rbf_dqn_her (cpu_study's RBF-DQN+HER at its shared
# budget, 1000 episodes here) must equal results/long_her/'s run of the same task and seed
# (1500 episodes) over its whole length: train.csv's and eval.csv's rows without the last
# column (wall_seconds). Prints one line per file; exits 1 if any differs or if a run of this
# study is longer than long_her's.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
base="${BASE:-$here/../long_her}"
status=0
checked=0
strip() { head -n "$1" "$2" | rev | cut -d, -f2- | rev; }
for run in "$here"/*/rbf_dqn_her/seed*; do
  rel=${run#"$here"/}
  [[ -f "$run/train.csv" && -f "$base/$rel/train.csv" ]] || continue
  for f in train.csv eval.csv; do
    n=$(wc -l < "$run/$f")
    if [[ $(wc -l < "$base/$rel/$f") -lt $n ]]; then
      echo "$rel/$f: longer than long_her's ($n lines)" >&2
      status=1
    elif cmp -s <(strip "$n" "$base/$rel/$f") <(strip "$n" "$run/$f"); then
      echo "$rel/$f: all $n lines equal long_her's first $n"
    else
      echo "$rel/$f: DIFFERS from long_her's first $n lines" >&2
      status=1
    fi
  done
  checked=$((checked + 1))
done
echo "check_prefix: $checked runs checked"
exit $status
