#!/usr/bin/env bash
# PLAN.md's free check: each published run of rbf_dqn_her (cpu_study's RBF-DQN+HER at its shared
# budget, 1000 episodes here) must equal results/long_her/'s run of the same task and seed
# (1500 episodes) over its whole length: train.csv's and eval.csv's rows without the last
# column (wall_seconds). Prints one line per file; exits 1 if any differs or if a run of this
# study is longer than long_her's.
here="$(cd "$(dirname "$0")" && pwd)"
exec "$here/../../scripts/check-prefix.sh" "$here" "${BASE:-$here/../long_her}" study rbf_dqn_her
