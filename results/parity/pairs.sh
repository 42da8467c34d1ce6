#!/usr/bin/env bash
# P(improvement) and the final-success intervals of each comparison of the parity study, from
# `runner report` itself: for each pair (task, baseline, variant) a two-variant sweep folder
# holding a copy of those runs, whose sweep.yaml is this study's with only the two variants
# and `report.baseline` set, is reported with `runner report`; pairs.md collects the rows of
# its summary.md (nothing here computes a statistic).
#   results/parity/pairs.sh [STUDY_FOLDER] [PAIRS_FILE]
# STUDY_FOLDER defaults to results/parity (a published study, or the sweep's output folder);
# PAIRS_FILE lists "task baseline variant" per line (default: the pairs in this script).
# RUNNER names the binary (default: this checkout's target/release/runner).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
study=${1:-$root/results/parity}
runner=${RUNNER:-$root/target/release/runner}
out="$study/pairs.md"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
pairs() {
  if [[ -n "${2:-}" ]]; then cat "$2"; return; fi
  cat <<'PAIRS'
reach_target td3_sb3 td3_ours
reach_target td3_sb3 td3_ours_keep_done
reach_target td3_sb3 td3_ours_matched
reach_target td3_ours td3_ours_keep_done
reach_target td3_ours_keep_done td3_ours_matched
reach_target td3_ours td3_ours_matched
reach_target sac_ours sac_ours_keep_done
reach_target sac_ours_keep_done sac_ours_matched
reach_target sac_ours sac_ours_matched
reach_target sac_sb3 sac_ours
reach_target sac_sb3 sac_ours_keep_done
reach_target sac_sb3 sac_ours_matched
reach_target td3_sb3_fetch td3_ours_fetch
reach_target sac_sb3_fetch sac_ours_fetch
reach_target td3_sb3 td3_sb3_fetch
reach_target sac_sb3 sac_sb3_fetch
reach_target td3_ours_matched td3_ours_fetch
reach_target sac_ours_matched sac_ours_fetch
reach_target sac_sb3 sac_ours_matched_squash
reach_target sac_ours_matched sac_ours_matched_squash
PAIRS
}
{
  echo "# $(grep -m1 '^name:' "$study/sweep.yaml" | cut -d' ' -f2-): pairwise comparisons"
  echo
  echo "Made by \`results/parity/pairs.sh\` from \`runner report\` on two-variant copies of the study"
  echo "(finished runs only). Per pair: the report's table row of each variant (final success:"
  echo "mean of each seed's last 5 evaluations, 95% t interval over seeds; mean episodes to 0.8,"
  echo "unreached seeds counted at their last evaluation) and its P(variant > baseline) with the"
  echo "95% stratified bootstrap interval (10000 resamples, seed 0)."
} > "$out.tmp"
pairs "$@" | while read -r task base variant; do
  [[ -z "$task" ]] && continue
  d="$tmp/${base}__vs__${variant}"
  mkdir -p "$d/$task"
  have=1
  for v in "$base" "$variant"; do
    if [[ -d "$study/$task/$v" ]]; then cp -r "$study/$task/$v" "$d/$task/$v"; else have=0; fi
  done
  {
    echo
    echo "## $task: $variant against $base"
    echo
  } >> "$out.tmp"
  if ((!have)); then
    echo "not run (no runs of one of the two)" >> "$out.tmp"
    continue
  fi
  awk -v a="$base" -v b="$variant" -v t="$task" '
    /^tasks:/ { print "tasks: [" t "]"; next }
    /^variants:/ { inv = 1; print; next }
    inv && /^  [A-Za-z0-9_.-]+:/ { n = $1; sub(":", "", n); if (n == a || n == b) print; next }
    /^report:/ { inv = 0; print "report: {threshold: 0.8, baseline: " a ", window: 5}"; next }
    inv && /^[^ #]/ { inv = 0 }
    !inv { print }
  ' "$study/sweep.yaml" > "$d/sweep.yaml"
  "$runner" report "$d" < /dev/null > /dev/null 2> "$d/report.err" || { cat "$d/report.err" >&2; exit 1; }
  s="$d/report/summary.md"
  {
    grep -m1 '^| variant | seeds | final success' "$s"
    grep -m1 '^|---|---|---|' "$s"
    grep -E "^\| ($base|$variant) \| [0-9]+( \([^)]*\))? \| [0-9.]+ \[" "$s" | head -2 || true
    echo
    grep -m1 '^| variant | tasks | runs | IQM' "$s"
    grep -m1 '^|---|---|---|---|---|---|---|---|$' "$s"
    grep -E "^\| ($base|$variant) \| [0-9]+/[0-9]+ \|" "$s" || true
  } >> "$out.tmp"
done
mv "$out.tmp" "$out"
echo "pairs: $out"
