#!/usr/bin/env bash
# Starts or resumes one of issue 34's long studies on this machine with the binary its plan
# fixes, in the background (niced, with the study's OpenBLAS core, --detach), so that a new session
# or a new machine picks a study up with one command:
#   scripts/study-resume.sh [--dry-run] [--jobs N] long_her|upper_row|update_ratio
# - The binary: <root>/study-bin/runner-<commit> with <root>/study-bin/mjcf-<commit> if both
#   are there (the layout the first sessions used), else <root>/wt-<commit>/target/release/runner,
#   a worktree of that commit built here if missing (for a study with SB3 variants the worktree
#   also gets its own .venv-sb3 from scripts/setup.sh --sb3: the binary looks for it in its own
#   source folder). Its --version must name the commit.
# - The runs: <root>/runs/<study>; if missing, seeded from results/<study> (the published runs),
#   so that finished runs are skipped and unfinished ones start over, as the resume rule says.
# - Nothing starts when a sweep on that folder is already running.
# <root> is $STUDY_ROOT, default /work; $STUDY_CPUINFO (default /proc/cpuinfo) is read for the
# CPU's flags. --dry-run prints what it would do and does nothing.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
cd "$repo"
root=${STUDY_ROOT:-/work}
dry=0
jobs=2
usage="usage: scripts/study-resume.sh [--dry-run] [--jobs N] long_her|upper_row|update_ratio"
while [[ $# -gt 0 ]]; do
  case "$1" in
    --dry-run) dry=1; shift ;;
    --jobs)
      [[ $# -ge 2 && "$2" =~ ^[1-9][0-9]*$ ]] || { echo "study-resume: --jobs needs a positive count" >&2; exit 2; }
      jobs=$2; shift 2 ;;
    -*) echo "study-resume: unknown option $1; $usage" >&2; exit 2 ;;
    *) break ;;
  esac
done
[[ $# -eq 1 ]] || { echo "$usage" >&2; exit 2; }
study=$1
# Each study's binary, as its results/<study>/PLAN.md or README.md states it.
case "$study" in
  long_her) commit=663a941 ;;
  update_ratio) commit=663a941 ;;
  upper_row) commit=3eaa3c1 ;;
  *) echo "study-resume: unknown study '$study' (known: long_her, upper_row, update_ratio)" >&2; exit 2 ;;
esac
if ! grep -qs "$commit" "$repo/results/$study/PLAN.md" "$repo/results/$study/README.md"; then
  echo "study-resume: results/$study/ does not name commit $commit: this script and the plan disagree" >&2
  exit 1
fi
# Each study's OpenBLAS core, as its PLAN.md states it. long_her and update_ratio: Haswell on
# every machine (their free checks compare bytes with Haswell runs). upper_row, from its dated
# change of 2026-12-25: SkylakeX where the CPU has AVX-512 (1.5-1.8x the products of Haswell's
# kernels on the Zen 5), Haswell on the AVX2-only machines; each session's core is in the run's
# versions.json.
avx512() {
  local f
  for f in avx512f avx512cd avx512bw avx512dq avx512vl; do
    grep -m1 '^flags' "${STUDY_CPUINFO:-/proc/cpuinfo}" | grep -qw "$f" || return 1
  done
}
core=Haswell
if [[ "$study" == upper_row ]] && avx512; then core=SkylakeX; fi
config="configs/$study.yaml"
out="$root/runs/$study"
say() { echo "study-resume: $*"; }
run() {
  if [[ $dry -eq 1 ]]; then say "would run: $*"; else "$@"; fi
}

if pid=$(pgrep -f -- "sweep $config --out $out( |$)" | head -1) && [[ -n "$pid" ]]; then
  say "$study is already running (process $pid): nothing to do"
  exit 0
fi

mjcf_env=()
if [[ -x "$root/study-bin/runner-$commit" && -d "$root/study-bin/mjcf-$commit" ]]; then
  bin="$root/study-bin/runner-$commit"
  mjcf_env=("PANDA_RL_MJCF_DIR=$root/study-bin/mjcf-$commit")
  say "binary $bin (MJCF $root/study-bin/mjcf-$commit)"
else
  wt="$root/wt-$commit"
  bin="$wt/target/release/runner"
  if [[ ! -x "$bin" ]]; then
    if [[ ! -d "$wt" ]]; then
      run git -C "$repo" worktree prune
      run git -C "$repo" worktree add --detach "$wt" "$commit"
    fi
    if grep -q 'implementation: sb3' "$repo/$config" && [[ ! -x "$wt/.venv-sb3/bin/python" ]]; then
      run bash -c "cd '$wt' && scripts/setup.sh --sb3"
    fi
    run bash -c "cd '$wt' && cargo build --release --bin runner"
  fi
  say "binary $bin"
fi
if [[ $dry -eq 0 ]] && ! "$bin" --version | head -1 | grep -q "git $commit"; then
  echo "study-resume: $bin is not commit $commit's build ($("$bin" --version | head -1))" >&2
  exit 1
fi

if [[ ! -d "$out" ]]; then
  if [[ -f "$repo/results/$study/sweep.yaml" ]]; then
    run mkdir -p "$out"
    run cp -r "$repo/results/$study/." "$out/"
  else
    run mkdir -p "$out"
  fi
fi
say "starting $study: $config into $out, $jobs at a time, OPENBLAS_CORETYPE=$core"
run env OPENBLAS_CORETYPE="$core" "${mjcf_env[@]}" nice -n 19 "$bin" sweep "$config" --out "$out" --jobs "$jobs" --detach
