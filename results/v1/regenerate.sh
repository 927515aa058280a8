#!/bin/bash
# Recompute the committed suite-v1 results and the leaderboard (about 6 min on 2 cores).
# Needed whenever the suite hash changes (suite definition or scenario defaults).
set -euo pipefail
cd "$(dirname "$0")/../.."
# The normalisation's references (zero policy, experts) ship inside the package.
refs=uav_attitude_env/evaluation/references/v1
for p in zero fntsmc fntsmc-quadrotor; do
  uav-attitude evaluate "$p" --suite v1 --out "$refs/$p.json" --workers 2 --batch 10 --no-progress
done
for p in random pd pd-ndo rfc-a rfc-b fntsmc-faithful; do
  uav-attitude evaluate "$p" --suite v1 --out "results/v1/$p.json" --workers 2 --batch 10 --no-progress
done
# learned agents: re-score the committed pretrained agents (their rows in results/v1/agents;
# a centralised agent on the entries with its N only)
python -m uav_attitude_env.agents.study rescore-pretrained --workers 2
# the leaderboard adds the packaged references itself
uav-attitude leaderboard results/v1/*.json results/v1/agents/*.json --out results/v1
