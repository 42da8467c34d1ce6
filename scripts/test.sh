#!/usr/bin/env bash
# Sets up the machine (scripts/setup.sh --slurm --sb3: build dependencies, a one-node Slurm and
# stable-baselines3 in .venv-sb3 for tests/sb3.rs), starts that Slurm for the Slurm backend's
# tests unless it runs already (and stops it afterwards), and runs the whole test suite in
# release mode, then the panda_rl Python package's tests (pytest, in the .venv that setup.sh
# builds the package into).
# --no-setup skips the setup (for a caller that has just run it, as .ci/run does).
set -euo pipefail
cd "$(dirname "$0")/.."
if [[ "${1:-}" == "--no-setup" ]]; then
  shift
elif [[ $# -gt 0 ]]; then
  echo "usage: scripts/test.sh [--no-setup]" >&2
  exit 2
else
  scripts/setup.sh --slurm --sb3
fi
export PATH="$HOME/.cargo/bin:$PATH"  # where setup puts rustup's toolchain
if ! scripts/slurm-local.sh status >/dev/null 2>&1; then
  trap 'scripts/slurm-local.sh down' EXIT
  scripts/slurm-local.sh up
fi
cargo test --release --all-targets
.venv/bin/python -m pytest -q python/tests
