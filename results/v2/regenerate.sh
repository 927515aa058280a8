#!/bin/bash
# Compute the suite-v2 results, the expert's gain sweep and the leaderboard (35 min with
# WORKERS=1 on 2 cores shared with other jobs, load average 6-8). Every classical baseline
# is scored; laws that cannot run under limited information (the centralised law C, law D
# under pinned access) and agents trained for
# another N record those entries as refused, with the reason. The v1 pretrained agents are
# scored as they are (their v2 rows show what v1 training misses).
set -euo pipefail
cd "$(dirname "$0")/../.."
refs=uav_attitude_env/evaluation/references/v2
mkdir -p "$refs" results/v2/agents
run() { uav-attitude evaluate "$1" --suite v2 --out "$2" --workers "${WORKERS:-2}" --batch 20 --no-progress; }
# the references: the zero policy and each entry's expert
for p in zero fntsmc-do fntsmc-do-quadrotor; do
  [ -f "results/v2/$p.json" ] || run "$p" "results/v2/$p.json"
  cp "results/v2/$p.json" "$refs/$p.json"
done
classical() {
  for p in random pd pd-ndo rfc-a-do rfc-b-do fntsmc; do
    run "$p" "results/v2/$p.json"
  done
  # the expert's gain sweep, time scale ×1/4 to ×4 in steps of about √2 (the Pareto front;
  # ×1 is the expert itself, so the front passes through its point)
  python -c "from uav_attitude_env.evaluation.gain_sweep import expert_gain_sweep as s; s('v2', 'results/v2/gain-sweep', multipliers=(0.25, 0.35, 0.5, 0.71, 1.0, 1.41, 2.0, 2.83, 4.0), workers=${WORKERS:-2}, batch=20, progress=False)"
}
learned() {
  for a in results/pretrained/*/; do
    run "$a" "results/v2/agents/$(basename "$a").json"
  done
}
classical & learned & wait
# the 0 of the datasets' normalised score (uav_attitude_env.data.tiers), at this suite hash
python -c "from uav_attitude_env.data.tiers import write_random_reference as w; w('results/v2/random.json')"
# a policy that refused every entry (ppo-gains wraps the centralised law C) has no row
files=$(python -c "import json,sys; print(' '.join(f for f in sys.argv[1:] if json.load(open(f))['entries']))" results/v2/*.json results/v2/agents/*.json)
uav-attitude leaderboard $files \
  --fronts results/v2/gain-sweep/*.json --out results/v2
python -c "from uav_attitude_env.evaluation.leaderboard import write_overview as w; w([('suite v1', 'results/v1'), ('suite v2', 'results/v2')], 'results')"
