#!/usr/bin/env bash
# PLAN.md's free check: for each run of rbf_dqn_her, td3_her and sac_her, seeds 0-2, present in
# both results/long_her/ and results/cpu_study/, the first 500 episodes' train.csv and eval.csv
# rows (without the last column, wall_seconds) must be equal. Prints one line per run; exits 1
# if any differs.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
base="$here/../cpu_study"
status=0
checked=0
strip() { head -n "$1" "$2" | rev | cut -d, -f2- | rev; }
for run in "$here"/*/{rbf_dqn_her,td3_her,sac_her}/seed{0,1,2}; do
  rel=${run#"$here"/}
  [[ -f "$run/train.csv" && -f "$base/$rel/train.csv" ]] || continue
  for f in train.csv eval.csv; do
    n=$(wc -l < "$base/$rel/$f")
    if [[ $(wc -l < "$run/$f") -lt $n ]]; then
      echo "$rel/$f: shorter than cpu_study's $n lines" >&2
      status=1
    elif cmp -s <(strip "$n" "$base/$rel/$f") <(strip "$n" "$run/$f"); then
      echo "$rel/$f: first $n lines equal cpu_study's"
    else
      echo "$rel/$f: DIFFERS from cpu_study's first $n lines" >&2
      status=1
    fi
  done
  checked=$((checked + 1))
done
echo "check_prefix: $checked runs checked"
exit $status
