#!/usr/bin/env bash
# stable-baselines3's TD3+HER and SAC+HER against ours on reach_target at configs/quickstart.yaml's
# settings (issue 19). Not part of CI: it installs PyTorch (Debian's python3-torch, CPU) and SB3
# into its own virtualenv .venv-sb3, trains 2 x 3 runs of ours and 2 x 3 of SB3 one at a time,
# and writes runs/compare_sb3/comparison.md.
#   scripts/compare_sb3.sh [SWEEP_FILE]     (default configs/quickstart.yaml)
set -euo pipefail
cd "$(dirname "$0")/.."
config=${1:-configs/quickstart.yaml}
out=runs/compare_sb3
# Our toolchain, Debian's python3-torch and SB3 2.4.1 in .venv-sb3 with the panda_rl wheel.
scripts/setup.sh --sb3
export PATH="$HOME/.cargo/bin:$PATH"
venv=.venv-sb3
# This script's own summary code reads the sweep file with PyYAML.
if ! dpkg-query -W -f='${Status}' python3-yaml 2>/dev/null | grep -q "install ok installed"; then
  sudo=""
  [[ $(id -u) -ne 0 ]] && sudo="sudo"
  $sudo apt-get update -q
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q --no-install-recommends python3-yaml
fi

# Ours: the config's td3_her and sac_her variants only, one run at a time (as SB3's runs).
mkdir -p "$out"
"$venv/bin/python" - "$config" "$out/sweep.yaml" <<'PY'
import sys, yaml
cfg = yaml.safe_load(open(sys.argv[1]))
cfg["variants"] = {k: cfg["variants"][k] for k in ("td3_her", "sac_her")}
cfg["report"]["baseline"] = "td3_her"
cfg["name"] += "_vs_sb3"
yaml.safe_dump(cfg, open(sys.argv[2], "w"), sort_keys=False)
PY
started=$(date +%s)
cargo build --release --quiet
target/release/runner sweep "$out/sweep.yaml" --out "$out/ours" --jobs 1 --quiet
echo "compare_sb3: ours took $(($(date +%s) - started)) s"
started=$(date +%s)
"$venv/bin/python" scripts/compare_sb3.py --config "$config" --ours "$out/ours" --out "$out"
echo "compare_sb3: SB3 took $(($(date +%s) - started)) s"
