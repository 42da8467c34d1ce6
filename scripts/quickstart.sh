#!/usr/bin/env bash
# Sets up the machine (scripts/setup.sh), builds runner in release mode and runs the main job on
# its default backend (local processes): the sweep configs/quickstart.yaml, then its report.
#   scripts/quickstart.sh [sweep file] [runner sweep options...]
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
export PATH="$HOME/.cargo/bin:$PATH"  # where setup puts rustup's toolchain
cargo build --release
sweep="${1:-configs/quickstart.yaml}"
shift || true
target/release/runner sweep "$sweep" "$@"
