#!/bin/bash
# Recompute the suite-v1 results, the expert's gain sweep and the leaderboard
# (about 15 min on 2 cores). Suite v1 is frozen (its hash is pinned by tests/test_scoring.py).
#
# results/v1/*.json and uav_attitude_env/evaluation/references/v1/*.json are the first
# release's files: they stay as they are (and are still accepted). What this script writes
# carries the fields recorded since (control-quality metrics, the cost's parts, episode
# lengths): results/v1/rescored/ and references/v1/rescored/ (preferred by the leaderboard).
set -euo pipefail
cd "$(dirname "$0")/../.."
refs=uav_attitude_env/evaluation/references/v1/rescored
mkdir -p "$refs" results/v1/rescored
for p in zero fntsmc fntsmc-quadrotor; do
  uav-attitude evaluate "$p" --suite v1 --out "results/v1/rescored/$p.json" --workers 2 --batch 10 --no-progress
  cp "results/v1/rescored/$p.json" "$refs/$p.json"
done
for p in random pd pd-ndo rfc-a rfc-b fntsmc-faithful; do
  uav-attitude evaluate "$p" --suite v1 --out "results/v1/rescored/$p.json" --workers 2 --batch 10 --no-progress
done
# learned agents: re-score the committed pretrained agents (a centralised agent on the
# entries with its N only)
python -m uav_attitude_env.agents.study rescore-pretrained --results results/v1/rescored/agents --workers 2
# the expert's gain sweep (the Pareto front; cached: delete the folder to recompute)
python -c "from uav_attitude_env.evaluation.gain_sweep import expert_gain_sweep as s; s('v1', 'results/v1/gain-sweep', workers=2, progress=False)"
# the leaderboard adds the packaged references itself
uav-attitude leaderboard results/v1/rescored/*.json results/v1/rescored/agents/*.json \
  --fronts results/v1/gain-sweep/*.json --out results/v1
# v1 and v2 side by side (v2 shows an empty slot until results/v2 has a board)
python -c "from uav_attitude_env.evaluation.leaderboard import write_overview as w; w([('suite v1', 'results/v1'), ('suite v2', 'results/v2')], 'results')"
