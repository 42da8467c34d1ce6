#!/usr/bin/env bash
# Installs what panda-rl needs on Debian 12, only what is missing. Idempotent.
#   scripts/setup.sh            build and run dependencies
#   scripts/setup.sh --slurm    also a one-node Slurm (for the Slurm backend's tests)
set -euo pipefail

packages=(
  build-essential pkg-config git
  libclang-dev                 # bindgen (MuJoCo FFI)
  libmujoco-dev                # MuJoCo 2.2.2
  libtorch-dev                 # LibTorch 1.13.1 for tch 0.10.3
  libopenblas0-openmp          # fast BLAS for LibTorch (the reference BLAS is ~30x slower)
  libegl1 libegl-mesa0 libgl1-mesa-dri libgl1  # headless offscreen rendering (runner replay --render)
  fonts-dejavu-core            # text in report figures
)
if [[ "${1:-}" == "--slurm" ]]; then
  packages+=(slurmctld slurmd slurm-client munge)
fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}"
  sudo=""
  if [[ $(id -u) -ne 0 ]]; then sudo="sudo"; fi
  $sudo apt-get update -q
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q --no-install-recommends "${missing[@]}"
else
  echo "setup: system packages present"
fi

if ! command -v cargo >/dev/null 2>&1; then
  echo "setup: cargo not found: install a current Rust toolchain with rustup (https://rustup.rs), then rerun" >&2
  exit 1
fi
