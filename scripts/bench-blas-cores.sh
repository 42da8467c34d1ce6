#!/usr/bin/env bash
# Which OpenBLAS core makes the studies cheapest on this CPU: for each core it can run (Haswell,
# and SkylakeX where it has AVX-512), in interleaved rounds so that the host's drift hits every
# core alike, `runner bench blas` (the core's matmul rate and its products checked against an
# f64 reference), the training episode of every learner at the CPU studies' sizes
# (`runner bench agent all --study-sizes`) and, where .venv-sb3 exists, stable-baselines3's
# TD3 and SAC gradient steps/s (scripts/bench_sb3.py). Prints each round and the median ratio
# of each figure to Haswell's; keeps every output in runs/bench_blas_cores/.
#   scripts/bench-blas-cores.sh [ROUNDS]     (default 3)
# The cores round differently, so a study's bytes depend on its core: a study pins one
# (scripts/study-resume.sh, versions.json records it).
set -euo pipefail
# A failing bench inside $(figures ...) must stop the script, not leave a figure out.
shopt -s inherit_errexit
cd "$(dirname "$0")/.."
rounds=${1:-3}
[[ "$rounds" =~ ^[1-9][0-9]*$ ]] || { echo "bench-blas-cores: ROUNDS must be a positive count" >&2; exit 2; }
out=runs/bench_blas_cores
runner=${RUNNER:-target/release/runner}
[[ -x "$runner" ]] || cargo build --release --quiet --bin runner
mkdir -p "$out"
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
cores=(Haswell)
# The runner refuses a core this CPU cannot run (exit 2): its check decides.
OPENBLAS_CORETYPE=SkylakeX "$runner" versions >/dev/null 2>&1 && cores+=(SkylakeX)
sb3=.venv-sb3/bin/python
[[ -x "$sb3" ]] || sb3=""
echo "bench-blas-cores: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), cores ${cores[*]}, $rounds rounds; load average $(cut -d' ' -f1-3 /proc/loadavg)"

# One line of figures per (round, core): "name value" pairs, smaller is better except rates.
figures() {
  local core=$1 round=$2 tag="$out/${core}_$round"
  OPENBLAS_CORETYPE=$core "$runner" bench blas --seconds 2 >"$tag.blas.txt"
  OPENBLAS_CORETYPE=$core "$runner" bench agent all --study-sizes --seconds 1 >"$tag.agent.txt"
  grep -q ': PASS$' "$tag.blas.txt" || { echo "bench-blas-cores: $core's products failed the accuracy check: $tag.blas.txt" >&2; exit 1; }
  local rate
  rate=$(sed -n 's/^matmul .*, \([0-9.]*\) GFLOP\/s$/\1/p' "$tag.blas.txt")
  [[ -n "$rate" ]] || { echo "bench-blas-cores: no matmul rate in $tag.blas.txt" >&2; exit 1; }
  local episodes
  episodes=$(awk '/^[a-z_0-9]+ \(.*\): gradient step/ {l=$1} /training episode/ {for (i=1;i<=NF;i++) if ($i ~ /^s$/ && $(i-1) ~ /^[0-9.]+$/ && $(i-2) ~ /:$/) {printf " %s_episode_s %s", l, $(i-1); n++; break}} END {if (n != 5) exit 1}' "$tag.agent.txt") ||
    { echo "bench-blas-cores: not 5 learners' training episodes in $tag.agent.txt" >&2; exit 1; }
  printf 'matmul_GFLOP/s %s%s' "$rate" "$episodes"
  if [[ -n "$sb3" ]]; then
    local l v
    for l in td3 sac; do
      rm -f "$tag.sb3_$l.json"
      OPENBLAS_CORETYPE=$core "$sb3" scripts/bench_sb3.py "$l" --seconds 2 --json "$tag.sb3_$l.json" >/dev/null
      v=$("$sb3" -c 'import json,sys; print(round(json.load(open(sys.argv[1]))["results"][0]["steps_per_second"], 1))' "$tag.sb3_$l.json")
      [[ -n "$v" ]] || { echo "bench-blas-cores: no SB3 $l figure in $tag.sb3_$l.json" >&2; exit 1; }
      printf ' sb3_%s_steps/s %s' "$l" "$v"
    done
  fi
  echo
}

: >"$out/figures.txt"
for round in $(seq "$rounds"); do
  for core in "${cores[@]}"; do
    line=$(figures "$core" "$round")
    echo "round $round $core: $line" | tee -a "$out/figures.txt"
  done
done
if [[ ${#cores[@]} -gt 1 ]]; then
  python3 - "$out/figures.txt" <<'EOF' | tee "$out/summary.txt"
import statistics, sys
rows = {}
for line in open(sys.argv[1]):
    head, figs = line.split(": ", 1)
    _, rnd, core = head.split()
    toks = figs.split()
    rows[(int(rnd), core)] = dict(zip(toks[::2], map(float, toks[1::2])))
cores = sorted({c for _, c in rows}, key=lambda c: c != "Haswell")
names = list(rows[(1, "Haswell")])
for core in cores[1:]:
    print(f"{core} against Haswell, speed ratio per round (above 1: {core} faster) and median:")
    for n in names:
        r = []
        for rnd in sorted({k for k, _ in rows}):
            a, b = rows[(rnd, "Haswell")].get(n), rows[(rnd, core)].get(n)
            if a and b:
                faster = b / a if ("GFLOP" in n or "steps/s" in n) else a / b
                r.append(faster)
        print(f"  {n}: {', '.join(f'{x:.2f}' for x in r)}; median {statistics.median(r):.2f}x")
EOF
fi
echo "bench-blas-cores: load average at the end $(cut -d' ' -f1-3 /proc/loadavg)"
