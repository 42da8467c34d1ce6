#!/usr/bin/env bash
# The restructuring check: runs two runner binaries (before and after a change that must not
# change behaviour) on the same inputs and compares every output byte.
#   scripts/byte-check.sh OLD_RUNNER NEW_RUNNER [WORKDIR]
# Compared: a sweep of scripts/byte-check.yaml (every learner on every task: train.csv and
# eval.csv without their wall_seconds column, run.yaml, episodes.bin); `report`,
# `collapse-check`, `replay` (every run, one rendered GIF) and `sweep status` run by both
# binaries on the old binary's sweep folder; `tasks`; every command's --help; and the errors
# for a set of bad inputs. Prints each difference and exits 1 if there is any.
set -euo pipefail
if [[ $# -lt 2 ]]; then
  echo "usage: scripts/byte-check.sh OLD_RUNNER NEW_RUNNER [WORKDIR]" >&2
  exit 2
fi
cd "$(dirname "$0")/.."
work="${3:-$(mktemp -d /tmp/byte-check.XXXXXX)}"
mkdir -p "$work/bin-old" "$work/bin-new"
# Both under one name: clap's usage lines print the binary's name.
cp "$1" "$work/bin-old/runner"
cp "$2" "$work/bin-new/runner"
old="$work/bin-old/runner"
new="$work/bin-new/runner"
differences=0

# A CSV without its wall_seconds column (a measured time, never the same twice).
strip_wall() {
  awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i == "wall_seconds") skip = i }
    { out = ""; sep = ""; for (i = 1; i <= NF; i++) if (i != skip) { out = out sep $i; sep = "," }; print out }' "$1"
}

# What a command prints (stdout, stderr, exit code), with the sweep folder's path neutral.
capture() {
  local dest=$1
  shift
  set +e
  "$@" >"$dest.out" 2>"$dest.err"
  echo $? >"$dest.code"
  set -e
  sed -i "s#$work/[a-z]*#WORK#g" "$dest.out" "$dest.err"
}

compare() {
  if ! cmp -s "$1" "$2"; then
    echo "DIFFERENT: ${1#"$work"/} and ${2#"$work"/}"
    differences=$((differences + 1))
  fi
}

echo "byte check in $work: $old against $new"
for side in old new; do
  bin=${!side}
  rm -rf "$work/$side"
  mkdir -p "$work/$side"
  "$bin" sweep scripts/byte-check.yaml --out "$work/$side/sweep" --jobs 2 >/dev/null 2>"$work/$side/sweep.err"
done

runs=$(cd "$work/old/sweep" && find . -name run.yaml -printf '%h\n' | sort)
for run in $runs; do
  for file in train.csv eval.csv; do
    strip_wall "$work/old/sweep/$run/$file" >"$work/old.cmp"
    strip_wall "$work/new/sweep/$run/$file" >"$work/new.cmp"
    if ! cmp -s "$work/old.cmp" "$work/new.cmp"; then
      echo "DIFFERENT: $run/$file"
      differences=$((differences + 1))
    fi
  done
  # checkpoint.bin is not compared: it holds the run's wall seconds.
  for file in run.yaml episodes.bin; do
    compare "$work/old/sweep/$run/$file" "$work/new/sweep/$run/$file"
  done
done

# Both binaries read the same folder: the old binary's sweep.
for side in old new; do
  bin=${!side}
  out="$work/$side/read"
  mkdir -p "$out"
  cp -r "$work/old/sweep" "$out/sweep"
  rm -rf "$out/sweep/report"
  capture "$out/report" "$bin" report "$out/sweep"
  capture "$out/collapse" "$bin" collapse-check "$out/sweep"
  capture "$out/status" "$bin" sweep status "$out/sweep"
  sed -i 's/heartbeat [0-9]* s ago/heartbeat N s ago/' "$out/status.out"
  i=0
  for run in $runs; do
    capture "$out/replay$i" "$bin" replay "$out/sweep/$run"
    i=$((i + 1))
  done
  first=$(echo "$runs" | head -1)
  capture "$out/list" "$bin" replay --list "$out/sweep/$first"
  capture "$out/render" "$bin" replay "$out/sweep/$first" --episode 1 --render "$out/episode.gif"
  capture "$out/tasks" "$bin" tasks
  capture "$out/help" "$bin" --help
  for command in versions tasks train sweep replay report collapse-check bench; do
    capture "$out/help-$command" "$bin" "$command" --help
  done
  capture "$out/help-sweep-status" "$bin" sweep status --help
  capture "$out/help-bench-agent" "$bin" bench agent --help
  # Bad inputs: each error must read the same.
  printf 'name: x\ntasks: [reach_target]\nepisodes: 2\nvariants:\n  a: {algorithm: td3, hyperparameters: {no_such_key: 1}}\n' >"$out/bad_key.yaml"
  printf 'name: x\ntasks: [no_such_task]\nepisodes: 2\nvariants:\n  a: {algorithm: td3}\n' >"$out/bad_task.yaml"
  printf 'name: x\ntasks: [reach_target\n' >"$out/bad_yaml.yaml"
  for bad in bad_key bad_task bad_yaml; do
    capture "$out/err-$bad" "$bin" sweep "$out/$bad.yaml" --out "$out/never"
  done
  capture "$out/err-missing" "$bin" sweep "$out/no_such_file.yaml"
  capture "$out/err-flag" "$bin" sweep scripts/byte-check.yaml --no-such-flag
  capture "$out/err-jobs" "$bin" sweep scripts/byte-check.yaml --jobs none
  capture "$out/err-train" "$bin" train "$out/no_such_run"
  capture "$out/err-replay" "$bin" replay "$out/sweep/$first" --episode 999
done
(cd "$work/old/read" && find . -type f ! -path './sweep/*/tb/*' ! -name '*.lock' | sort) >"$work/files"
while read -r file; do
  compare "$work/old/read/$file" "$work/new/read/$file"
done <"$work/files"
(cd "$work/new/read" && find . -type f ! -path './sweep/*/tb/*' ! -name '*.lock' | sort) | cmp -s - "$work/files" ||
  { echo "DIFFERENT: the files each binary wrote"; differences=$((differences + 1)); }

checked=$(($(wc -l <"$work/files") + $(echo "$runs" | wc -l) * 4))
if [[ $differences -eq 0 ]]; then
  echo "byte check passed: $checked files and outputs identical ($(echo "$runs" | wc -l) runs)"
else
  echo "byte check FAILED: $differences differences (outputs in $work)"
  exit 1
fi
