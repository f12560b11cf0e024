#!/usr/bin/env bash
# The QMIX learning result: combat 3m dense on 3 seeds (bar: >= 95% test win rate by 300k env
# steps), plus single curves for 8m and 2s3z dense and 3m sparse. Writes runs under
# results/qmix_learning/runs and the plots and a summary next to them.
#
# Usage: scripts/bench_qmix_learning.sh [t_max_3m] [t_max_other]   (defaults 300000 200000)
# Cost on the 2-core build machine: ~20 min per 3m run of 300k steps, two at a time.
# Runs two trainings at a time (one libtorch thread each).
set -euo pipefail
cd "$(dirname "$0")/.."
T3=${1:-300000}
TO=${2:-200000}
OUT=results/qmix_learning
RUNS=$OUT/runs
mkdir -p "$RUNS"
cargo build --release --bin iie
IIE=target/release/iie
jobs=()
run() { "$IIE" train "$1" --quiet --set "run.runs_dir=\"$RUNS\"" "${@:2}" >>"$OUT/train.log" 2>&1; }
run recipes/combat_3m_qmix.toml --set run.seed=0 --set run.t_max=$T3 &
run recipes/combat_3m_qmix.toml --set run.seed=1 --set run.t_max=$T3 &
wait
run recipes/combat_3m_qmix.toml --set run.seed=2 --set run.t_max=$T3 &
run recipes/combat_3m_sparse_qmix.toml --set run.seed=0 --set run.t_max=$T3 &
wait
run recipes/combat_8m_qmix.toml --set run.seed=0 --set run.t_max=$TO &
run recipes/combat_2s3z_qmix.toml --set run.seed=0 --set run.t_max=$TO &
wait
"$IIE" plot "$RUNS/3m_qmix" -o "$OUT/3m_dense.png"
"$IIE" plot "$RUNS/3m_qmix" "$RUNS/3m_sparse_qmix" "$RUNS/8m_qmix" "$RUNS/2s3z_qmix" -o "$OUT/all_maps.png"
{
  echo "# QMIX learning result ($(date -u +%F), t_max 3m=$T3, others=$TO)"
  for d in "$RUNS"/*/*/; do
    # test_win_rate is column 13 of metrics.csv; report the first t_env reaching 0.95 and the last value.
    awk -F, -v run="$d" 'NR>1 { if ($13 >= 0.95 && first == "") first = $1; last = $13; t = $1 }
      END { printf "%s: final test_win_rate %.3f at t_env %d; first >= 0.95 at %s\n", run, last, t, (first == "" ? "never" : first) }' "$d/metrics.csv"
  done
} | tee "$OUT/summary.md"
