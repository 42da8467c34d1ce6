#!/usr/bin/env bash
# PLAN.md's free check: for each run of rbf_dqn_her, td3_her and sac_her present in both
# results/long_her/ and results/cpu_study/ (seeds 0-2), the first 500 episodes' train.csv and
# eval.csv rows (without the last column, wall_seconds) must be equal. Prints one line per run;
# exits 1 if any differs.
here="$(cd "$(dirname "$0")" && pwd)"
exec "$here/../../scripts/check-prefix.sh" "$here" "$here/../cpu_study" base rbf_dqn_her td3_her sac_her
