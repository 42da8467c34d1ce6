#!/usr/bin/env bash
# Gradient steps/s of stable-baselines3's TD3 and SAC against ours (issue 15, goal 6: ours
# >= 1.5x SB3's) at the same batch, networks and sizes, one thread each, measured back to back.
# Installs Debian's python3-torch (the LibTorch our runner links) and SB3 2.4.1 into .venv-sb3
# as scripts/compare_sb3.sh does. ROUNDS rounds of (SB3, ours) per learner, back to back, so
# that load from other processes hits both alike; prints each round's ratio and their median,
# and keeps every output in runs/bench_sb3/.
#   scripts/bench_sb3.sh [SECONDS [ROUNDS]]     (minimum seconds per figure, default 3; rounds 3)
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-3}
rounds=${2:-3}
out=runs/bench_sb3
export PATH="$HOME/.cargo/bin:$PATH"
# BLAS threads as our runner forces them (src/system.rs pin_blas_threads).
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1

debs=(python3-torch python3-numpy python3-typing-extensions)
missing=()
for p in "${debs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  sudo=""
  [[ $(id -u) -ne 0 ]] && sudo="sudo"
  $sudo apt-get update -q
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q --no-install-recommends "${missing[@]}"
fi
venv=.venv-sb3
[[ -x "$venv/bin/python" ]] || /usr/bin/python3 -m venv --system-site-packages "$venv"
# --no-deps: Debian's torch calls itself 1.13.0a0, which pip does not count as >= 1.13.
"$venv/bin/python" -m pip install -q --disable-pip-version-check --no-deps \
  stable-baselines3==2.4.1 gymnasium==1.0.0 farama-notifications==0.0.4 cloudpickle==3.1.3

cargo build --release --quiet
mkdir -p "$out"
summary=()
for learner in td3 sac; do
  ratios=()
  for round in $(seq "$rounds"); do
    json="$out/sb3_${learner}_$round.json"
    "$venv/bin/python" scripts/bench_sb3.py "$learner" --seconds "$seconds" --json "$json"
    sb3=$("$venv/bin/python" -c 'import json,sys; print(json.load(open(sys.argv[1]))["results"][0]["steps_per_second"])' "$json")
    target/release/runner bench agent "$learner" --seconds "$seconds" --sb3-steps-per-second "$sb3" |
      tee "$out/${learner}_$round.txt"
    ratios+=("$(sed -n 's/^goal: .*(given) = \([0-9.]*\)x.*/\1/p' "$out/${learner}_$round.txt")")
  done
  median=$(printf '%s\n' "${ratios[@]}" | sort -g | awk '{a[NR]=$1} END {print (NR%2) ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2}')
  summary+=("$learner: ours / SB3 gradient steps/s per round ${ratios[*]}; median ${median}x (goal >= 1.5x)")
done
printf 'bench_sb3: %s\n' "${summary[@]}" | tee "$out/summary.txt"
