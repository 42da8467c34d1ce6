#!/usr/bin/env bash
# Sets up the machine (scripts/setup.sh --slurm --sb3: build dependencies, a one-node Slurm and
# stable-baselines3 in .venv-sb3 for tests/experiment/sb3.rs), starts that Slurm for the Slurm
# backend's tests unless it runs already (and stops it afterwards), and runs the whole test
# suite in release mode, then the panda_rl Python package's tests (pytest, in the .venv that
# setup.sh builds the package into).
# --no-setup skips the setup (for a caller that has just run it, as .ci/run does).
# --fast is the edit-test loop: no setup, no Slurm started, and PANDA_RL_TEST_FAST=1, with which
# the tests that need a running Slurm, root or .venv-sb3 print "skipped: <why>" and pass where
# that is missing (everywhere else they run, and fail without it); pytest runs, on a fresh build
# of the package, if setup has made .venv.
set -euo pipefail
cd "$(dirname "$0")/.."
if [[ "${1:-}" == "--fast" && $# -eq 1 ]]; then
  export PATH="$HOME/.cargo/bin:$PATH" PANDA_RL_TEST_FAST=1
  cargo test --release --all-targets
  if [[ -x .venv/bin/maturin ]]; then
    rm -rf target/wheels
    .venv/bin/maturin build --release --quiet --auditwheel skip -m python/Cargo.toml -i .venv/bin/python --out target/wheels
    .venv/bin/python -m pip install -q --disable-pip-version-check --force-reinstall --no-deps target/wheels/panda_rl-*.whl
    .venv/bin/python -m pytest -q python/tests
  else
    echo "skipped: pytest python/tests: no .venv (scripts/setup.sh makes it)"
  fi
  exit 0
fi
if [[ "${1:-}" == "--no-setup" && $# -eq 1 ]]; then
  shift
elif [[ $# -gt 0 ]]; then
  echo "usage: scripts/test.sh [--no-setup | --fast]" >&2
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
