#!/usr/bin/env bash
# What `make run` runs, after scripts/setup.sh: QMIX learning the combat simulator's 3m map
# (dense reward) from 0% to >= 90% greedy test wins in a few minutes, with live progress, then
# the learning curves (PNG), an HTML replay of a greedy episode and a summary of where
# everything is. RECIPE and T_MAX override the defaults (a recipe with an [iie] table trains
# IIE on top of QMIX); why the default demo is QMIX is in recipes/demo_3m_qmix.toml.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
recipe="${RECIPE:-recipes/demo_3m_qmix.toml}"
sets=()
if [ -n "${T_MAX:-}" ]; then
  sets=(--set run.t_max="$T_MAX")
fi
echo "== building the release binary (the first build takes several minutes)" >&2
cargo build --release --bin iie
iie="${CARGO_TARGET_DIR:-target}/release/iie"
echo "== training $recipe (progress: env steps, greedy test win rate, return, epsilon)" >&2
started=$(date +%s)
run_dir=$("$iie" train "$recipe" "${sets[@]}")
took=$(( $(date +%s) - started ))
"$iie" plot "$run_dir" -o "$run_dir/test_win_rate.png" --metric test_win_rate >/dev/null
"$iie" plot "$run_dir" -o "$run_dir/test_return.png" --metric test_return_mean >/dev/null
pngs="test_win_rate.png, test_return.png"
if grep -q "^\[iie\]" "$recipe"; then
  "$iie" plot "$run_dir" -o "$run_dir/imagined_share.png" --metric iie_imagined_share >/dev/null
  pngs="$pngs, imagined_share.png"
fi
eval_line=$("$iie" eval "$run_dir" --episodes 32 --replay "$run_dir/replay.html" | head -1)
# The curve as text: t_env and greedy test win rate of every logged row.
curve=$(awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) col[$i] = i; next }
  { printf "%s%d:%.0f%%", (n++ ? "  " : ""), $col["t_env"], 100 * $col["test_win_rate"] }' \
  "$run_dir/metrics.csv")
echo
echo "== done in ${took} s of training"
echo "test win rate by env step:  $curve"
echo "final checkpoint, $eval_line"
echo
echo "results in $run_dir:"
echo "  metrics.csv / metrics.jsonl   every logged metric (TensorBoard: tensorboard --logdir $run_dir/tb)"
echo "  $pngs   curves"
echo "  replay.html                   a greedy episode; open it in a browser"
echo "  checkpoints/                  resume with: $iie resume $run_dir --t-max N"
