#!/usr/bin/env bash
# The MAPPO / IPPO learning result: combat 3m dense on 3 seeds each (QMIX's 300k budget), with
# 8 lockstep envs as the recipes say. Writes runs under results/ppo_learning/runs and the plots
# and a summary next to them.
#
# Usage: scripts/bench_ppo_learning.sh [t_max]   (default 300000)
# Cost on the 2-core build machine: ~8 min per 200k-step MAPPO run in a debug build (~450-1100
# env steps/s, updates included; IPPO ~2x faster), two at a time.
set -euo pipefail
cd "$(dirname "$0")/.."
T=${1:-300000}
OUT=results/ppo_learning
RUNS=$OUT/runs
mkdir -p "$RUNS"
cargo build --release --bin iie
IIE=target/release/iie
run() { "$IIE" train "$1" --quiet --set "run.runs_dir=\"$RUNS\"" "${@:2}" >>"$OUT/train.log" 2>&1; }
for seed in 0 1 2; do
  run recipes/combat_3m_mappo.toml --set run.seed=$seed --set run.t_max=$T &
  run recipes/combat_3m_ippo.toml --set run.seed=$seed --set run.t_max=$T &
  wait
done
"$IIE" plot "$RUNS/3m_mappo" "$RUNS/3m_ippo" -o "$OUT/3m_dense.png"
{
  echo "# MAPPO / IPPO learning result ($(date -u +%F), t_max $T)"
  for d in "$RUNS"/*/*/; do
    # test_win_rate is column 13 of metrics.csv: the first t_env reaching 0.95 and the last value.
    awk -F, -v run="$d" 'NR>1 { if ($13 >= 0.95 && first == "") first = $1; last = $13; t = $1 }
      END { printf "%s: final test_win_rate %.3f at t_env %d; first >= 0.95 at %s\n", run, last, t, (first == "" ? "never" : first) }' "$d/metrics.csv"
  done
} | tee "$OUT/summary.md"
