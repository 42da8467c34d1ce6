#!/usr/bin/env bash
# Copies what people read of a sweep folder into results/<study>/, which is itself a sweep
# folder: sweep.yaml, the finished runs' run.yaml, status.json, train.csv, eval.csv and
# versions.json (no checkpoints, no saved episodes, no unfinished runs), and report/ as
# `runner report OUT` writes it (every run's curves, finished runs' statistics).
#   scripts/publish-study.sh OUT results/<study>
# `runner report results/<study>` rebuilds the report from the committed files alone, and a
# study cut off with its machine resumes from them on another one:
#   mkdir -p OUT && cp -r results/<study>/. OUT/ && runner sweep FILE --out OUT
# The destination's Markdown files (a PLAN.md written before the first run, a README.md) are
# kept. OUT and the destination are taken relative to the current folder. RUNNER names the binary
# (default: this checkout's target/release/runner).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
if [[ $# -ne 2 ]]; then
  echo "usage: scripts/publish-study.sh OUT results/<study>" >&2
  exit 2
fi
out=${1%/}
dest=${2%/}
runner=${RUNNER:-$root/target/release/runner}
if [[ ! -f "$out/sweep.yaml" ]]; then
  echo "publish-study: $out is not a sweep folder (no sweep.yaml)" >&2
  exit 1
fi
# A study's folder may hold its PLAN.md (and README.md) before its first publication.
if [[ -e "$dest" && ! -f "$dest/sweep.yaml" ]] &&
  find "$dest" -mindepth 1 -maxdepth 1 ! -name '*.md' | grep -q .; then
  echo "publish-study: $dest exists and is not a published study (no sweep.yaml, and more than Markdown files); not touching it" >&2
  exit 1
fi
study_name() { grep -m1 '^name:' "$1" || true; }
if [[ -f "$dest/sweep.yaml" && "$(study_name "$out/sweep.yaml")" != "$(study_name "$dest/sweep.yaml")" ]]; then
  echo "publish-study: $dest holds another study ($(study_name "$dest/sweep.yaml"))" >&2
  exit 1
fi
"$runner" report "$out"

mkdir -p "$dest"
copy() { # src dst: through a temporary name, then rename
  cp "$1" "$2.tmp"
  mv "$2.tmp" "$2"
}
copy "$out/sweep.yaml" "$dest/sweep.yaml"
finished=0
total=0
while IFS= read -r status; do
  run=$(dirname "$status")
  total=$((total + 1))
  grep -q '"state": "done"' "$status" || continue
  finished=$((finished + 1))
  rel=${run#"$out"/}
  mkdir -p "$dest/$rel"
  for f in run.yaml train.csv eval.csv versions.json status.json; do
    copy "$run/$f" "$dest/$rel/$f"
  done
done < <(find "$out" -mindepth 4 -maxdepth 4 -name status.json -path '*/seed*/status.json' | sort)

rm -rf "$dest/report.tmp"
cp -r "$out/report" "$dest/report.tmp"
rm -rf "$dest/report"
mv "$dest/report.tmp" "$dest/report"
echo "publish-study: $finished of $total started runs finished; copied them and report/ to $dest"
