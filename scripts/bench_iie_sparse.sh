#!/usr/bin/env bash
# IIE against QMIX on the sparse combat maps (seed 0 of each pair; the result bar asks for 3 seeds
# per map, pass SEEDS="0 1 2"). Writes each run's metrics.csv + recipe.toml under
# results/iie_vs_qmix/runs/<recipe name>/seed<s>/ and plots next to them.
#
# Usage: scripts/bench_iie_sparse.sh [t_max]   (default: each recipe's own t_max)
# Cost on the 2-core build machine: QMIX ~15-25 min per run; IIE several times that once
# imagination starts (results/iie_sparse/WALLCLOCK.md). Runs two trainings at a time.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=results/iie_vs_qmix
SEEDS=${SEEDS:-0}
sets=()
[ -n "${1:-}" ] && sets=(--set "run.t_max=$1")
cargo build --release --bin iie
IIE=target/release/iie
scratch=$(mktemp -d)
run() {
  local recipe=$1 seed=$2 name
  name=$(basename "$recipe" .toml | sed 's/^combat_//')
  "$IIE" train "$recipe" --quiet --set "run.runs_dir=\"$scratch/$name/s$seed\"" \
    --set "run.seed=$seed" "${sets[@]}" >>"$OUT/train.log" 2>&1
  local dir
  dir=$(ls -d "$scratch/$name/s$seed"/*/*/ | head -1)
  mkdir -p "$OUT/runs/$name/seed$seed"
  cp "$dir/metrics.csv" "$dir/recipe.toml" "$OUT/runs/$name/seed$seed/"
}
mkdir -p "$OUT"
for seed in $SEEDS; do
  for map in 3m 2m_vs_1z; do
    run "recipes/combat_${map}_sparse_qmix.toml" "$seed" &
    run "recipes/combat_${map}_sparse_iie.toml" "$seed" &
    wait
  done
done
for map in 3m 2m_vs_1z; do
  "$IIE" plot "$OUT/runs/${map}_sparse_qmix" "$OUT/runs/${map}_sparse_iie" \
    -o "$OUT/${map}_sparse_test_win_rate.png"
done
