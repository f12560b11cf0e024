#!/usr/bin/env bash
# IIE against QMIX on the sparse combat maps, seeds 0 1 2 (SEEDS="0" for one). Writes each run's
# metrics.csv + recipe.toml under results/iie_vs_qmix/runs/<recipe name>/seed<s>/ and plots next
# to them (mean and 95% confidence band over seeds, up to the shortest run).
#
# Usage: scripts/bench_iie_sparse.sh [t_max]   (default: each recipe's own t_max)
# MAPS="3m" for one map, SEEDS="3 4" for more seeds. Cost on the 2-core build machine
# (results/iie_vs_qmix/NOTE.md, two or three trainings at once): QMIX 3m 500k 20-32 min; IIE 3m
# 500k ~56 min (seed 3, winning from 120k: ~8.5k env steps / min once it wins, since each imagined
# prefix leaves a short real part); 2m_vs_1z 200k: QMIX 3-7 min, IIE 9-11 min. Runs two
# trainings at a time.
# These runs span hours and sessions, and bash reads a script as it runs it: the braces make
# it parse the whole file first, so editing this script while it runs cannot change the run.
{
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=results/iie_vs_qmix
SEEDS=${SEEDS:-0 1 2}
MAPS=${MAPS:-3m 2m_vs_1z}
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
  for map in $MAPS; do
    run "recipes/combat_${map}_sparse_qmix.toml" "$seed" &
    run "recipes/combat_${map}_sparse_iie.toml" "$seed" &
    wait
  done
done
for map in $MAPS; do
  "$IIE" plot "$OUT/runs/${map}_sparse_qmix" "$OUT/runs/${map}_sparse_iie" \
    -o "$OUT/${map}_sparse_test_win_rate.png"
done
exit
}
