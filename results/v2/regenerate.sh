#!/bin/bash
# Compute the suite-v2 results, the expert's gain sweep and the leaderboard (about an hour on
# 2 cores). Every classical baseline is scored; laws that cannot run under limited
# information (the centralised law C, law D under pinned access) and agents trained for
# another N record those entries as refused, with the reason. The v1 pretrained agents are
# scored as they are (their v2 rows show what v1 training misses).
set -euo pipefail
cd "$(dirname "$0")/../.."
refs=uav_attitude_env/evaluation/references/v2
mkdir -p "$refs" results/v2/agents
run() { uav-attitude evaluate "$1" --suite v2 --out "$2" --workers "${WORKERS:-2}" --batch 10 --no-progress; }
# the references: the zero policy and each entry's expert
for p in zero fntsmc-do fntsmc-do-quadrotor; do
  run "$p" "results/v2/$p.json"
  cp "results/v2/$p.json" "$refs/$p.json"
done
for p in random pd pd-ndo rfc-a-do rfc-b-do rfc-c-do fntsmc rfc-b; do
  run "$p" "results/v2/$p.json"
done
for a in results/pretrained/*/; do
  run "$a" "results/v2/agents/$(basename "$a").json"
done
python -c "from uav_attitude_env.evaluation.gain_sweep import expert_gain_sweep as s; s('v2', 'results/v2/gain-sweep', workers=${WORKERS:-2}, progress=False)"
uav-attitude leaderboard results/v2/*.json results/v2/agents/*.json \
  --fronts results/v2/gain-sweep/*.json --out results/v2
python -c "from uav_attitude_env.evaluation.leaderboard import write_overview as w; w([('suite v1', 'results/v1'), ('suite v2', 'results/v2')], 'results')"
