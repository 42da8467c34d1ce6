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
scripts/setup.sh  # our toolchain and the panda_rl wheel in target/wheels
export PATH="$HOME/.cargo/bin:$PATH"

# SB3 2.4.1 accepts torch >= 1.13 and gymnasium 1.0. PyPI's torch wheels pull in CUDA (GBs),
# so PyTorch, numpy, pandas and matplotlib come from Debian; the venv sees them.
debs=(python3-torch python3-numpy python3-pandas python3-matplotlib python3-yaml python3-typing-extensions)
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
"$venv/bin/python" -m pip install -q --disable-pip-version-check --no-deps --force-reinstall \
  target/wheels/panda_rl-*.whl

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
