#!/usr/bin/env bash
# What `make run` runs, after scripts/setup.sh: a short IIE run (QMIX + imagine -> reset_to ->
# explore) on the built-in combat simulator's 3m map with sparse reward, then plots of its curves
# and an HTML replay of a greedy episode. RECIPE, T_MAX and PRETRAIN override the defaults; a
# recipe without an [iie] table runs plain QMIX.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
recipe="${RECIPE:-recipes/combat_3m_sparse_iie.toml}"
t_max="${T_MAX:-10000}"
# Imagination takes over after PRETRAIN steps and is annealed in over the next PRETRAIN steps.
pretrain="${PRETRAIN:-3000}"
iie_sets=()
if grep -q "^\[iie\]" "$recipe"; then
  iie_sets=(--set iie.alpha.pretrain_steps="$pretrain" --set iie.alpha.anneal_steps="$pretrain")
fi
cargo build --bin iie
iie="${CARGO_TARGET_DIR:-target}/debug/iie"
run_dir=$("$iie" train "$recipe" --set run.t_max="$t_max" --set run.test_interval=2500 \
  --set run.checkpoint_interval="$t_max" "${iie_sets[@]}")
"$iie" plot "$run_dir" -o "$run_dir/test_win_rate.png" --metric test_win_rate >/dev/null
"$iie" plot "$run_dir" -o "$run_dir/test_return.png" --metric test_return_mean >/dev/null
if [ ${#iie_sets[@]} -gt 0 ]; then
  "$iie" plot "$run_dir" -o "$run_dir/imagined_share.png" --metric iie_imagined_share >/dev/null
fi
"$iie" eval "$run_dir" --episodes 8 --replay "$run_dir/replay.html"
echo
echo "results in $run_dir:"
echo "  metrics.csv / metrics.jsonl   every logged metric (TensorBoard: tensorboard --logdir $run_dir/tb)"
echo "  test_win_rate.png, test_return.png, imagined_share.png   curves"
echo "  replay.html                   a greedy episode; open it in a browser"
