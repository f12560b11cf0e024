#!/usr/bin/env bash
# What `make run` runs, after scripts/setup.sh: a short training run on the built-in combat
# simulator (3m), then a plot of its curves and an HTML replay of a greedy episode.
# RECIPE and T_MAX override the defaults.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
recipe="${RECIPE:-recipes/combat_3m_sparse_qmix.toml}"
t_max="${T_MAX:-20000}"
cargo build --bin iie
iie="${CARGO_TARGET_DIR:-target}/debug/iie"
run_dir=$("$iie" train "$recipe" --set run.t_max="$t_max" --set run.test_interval=5000 \
  --set run.checkpoint_interval="$t_max")
"$iie" plot "$run_dir" -o "$run_dir/test_win_rate.png" --metric test_win_rate >/dev/null
"$iie" plot "$run_dir" -o "$run_dir/test_return.png" --metric test_return_mean >/dev/null
"$iie" eval "$run_dir" --episodes 8 --replay "$run_dir/replay.html"
echo
echo "results in $run_dir:"
echo "  metrics.csv / metrics.jsonl   every logged metric (TensorBoard: tensorboard --logdir $run_dir/tb)"
echo "  test_win_rate.png, test_return.png   curves"
echo "  replay.html                   a greedy episode; open it in a browser"
