#!/usr/bin/env bash
# Sets up the machine (scripts/setup.sh) and runs the whole test suite in release mode.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh "$@"
cargo test --release --all-targets
