#!/usr/bin/env bash
# The plan's endpoints per task, from `runner report` itself: for each task a copy of the study
# holding only that task's runs, whose sweep.yaml is this study's with `tasks:` set to it, is
# reported; per_task.md collects its summary.md rows (nothing here computes a statistic).
# A task whose variants have not all finished every seed is named and left out.
#   results/precision/per_task.sh [STUDY_FOLDER]
# RUNNER names the binary (default: this checkout's target/release/runner).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
study=${1:-$root/results/precision}
runner=${RUNNER:-$root/target/release/runner}
out="$study/per_task.md"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
{
  echo "# $(grep -m1 '^name:' "$study/sweep.yaml" | cut -d' ' -f2-): per task"
  echo
  echo "Made by \`results/precision/per_task.sh\` from \`runner report\` on one-task copies of the"
  echo "study (finished runs only): each task's final success and restricted mean episodes to 0.8"
  echo "rows, and P(variant > baseline) on that task alone with its 95% stratified bootstrap"
  echo "interval."
} > "$out.tmp"
seeds=$(sed -n 's/^seeds: *\([0-9]*\) *$/\1/p' "$study/sweep.yaml")
for task in $(sed -n 's/^tasks: \[\(.*\)\]$/\1/p' "$study/sweep.yaml" | tr -d ' ' | tr ',' ' '); do
  if [[ ! -d "$study/$task" ]]; then
    printf '\n## %s\n\nNo finished run yet; left out.\n' "$task" >> "$out.tmp"
    continue
  fi
  d="$tmp/$task"
  mkdir -p "$d"
  cp -r "$study/$task" "$d/$task"
  # tasks: only this one, and task_settings only its line.
  awk -v t="$task" '
    /^tasks:/ { print "tasks: [" t "]"; next }
    /^task_settings:/ { ins = 1; print; next }
    ins && /^  [A-Za-z0-9_]+:/ { n = $1; sub(":", "", n); if (n == t) print; next }
    ins && /^[^ #]/ { ins = 0 }
    { print }
  ' "$study/sweep.yaml" > "$d/sweep.yaml"
  "$runner" report "$d" < /dev/null > /dev/null 2> "$d/report.err" || { cat "$d/report.err" >&2; exit 1; }
  s="$d/report/summary.md"
  # A task of a partial study is left out until every variant has all its seeds.
  short=$(awk -v want="$seeds" '
    /^\| variant \| seeds \| final success/ { on = 1; next }
    on && /^$/ { exit }
    on && /^\| [A-Za-z0-9_]+ \| / { split($0, f, "|"); n = f[3]; gsub(/ /, "", n); if (n != want) bad++ }
    END { print bad + 0 }' "$s")
  if [[ "$short" -gt 0 ]]; then
    printf '\n## %s\n\nNot complete: %s variant(s) without all %s seeds finished; left out.\n' \
      "$task" "$short" "$seeds" >> "$out.tmp"
    continue
  fi
  {
    echo
    echo "## $task"
    echo
    grep -m1 '^| variant | seeds | final success' "$s"
    grep -m1 '^|---|---|---|' "$s"
    grep -E '^\| [A-Za-z0-9_]+ \| [0-9]+ \| [0-9.]+ \[' "$s"
    echo
    grep -m1 '^| variant | seeds | reached | median' "$s"
    grep -m1 '^|---|---|---|---|---|---|---|$' "$s"
    grep -E '^\| [A-Za-z0-9_]+ \| [0-9]+ \| [0-9]+/[0-9]+ \|' "$s"
    echo
    grep -m1 '^| variant | tasks | runs | IQM' "$s"
    grep -m1 '^|---|---|---|---|---|---|---|---|$' "$s"
    grep -E '^\| [A-Za-z0-9_]+ \| [0-9]+/[0-9]+ \|' "$s"
  } >> "$out.tmp"
done
mv "$out.tmp" "$out"
echo "per_task: $out"
