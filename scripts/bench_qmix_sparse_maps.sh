#!/usr/bin/env bash
# Issue 14, step one: where does QMIX fail? QMIX (pymarl settings) on the sparse-reward combat
# maps at the paper's 500k budget, one run at a time, nice'd. Writes results/qmix_sparse_maps/
# (runs, logs, and `iie report` over the seeds). Sparse 3m is in results/iie_vs_qmix/.
#
# Usage: [SEEDS="0 1 2"] [IIE=binary] scripts/bench_qmix_sparse_maps.sh [maps...]
#   (default: 3s_vs_5z 2s3z 8m; seeds 0 1 2)
# Cost on the 2-core build machine next to other work: see results/qmix_sparse_maps/NOTE.md.
# These runs span hours and sessions, and bash reads a script as it runs it: the braces make
# it parse the whole file first, so editing this script while it runs cannot change the run.
{
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=results/qmix_sparse_maps
maps=${*:-3s_vs_5z 2s3z 8m}
seeds=${SEEDS:-0 1 2}
# shellcheck source=scripts/iie_binary.sh
source scripts/iie_binary.sh
mkdir -p "$OUT/logs"
for map in $maps; do
  for s in $seeds; do
    name="${map}_sparse_qmix_s$s"
    if [ -n "$(ls -d "$OUT/runs/$name"* 2>/dev/null)" ]; then echo "skip $name"; continue; fi
    start=$(date +%s)
    nice -n 10 "$IIE" train "recipes/combat_${map}_sparse_qmix.toml" --quiet \
      --set run.seed="$s" --set run.t_max=500000 --set "run.name=\"$name\"" \
      --set "run.runs_dir=\"$OUT/runs\"" >"$OUT/logs/$name.log" 2>&1
    echo "$name $(( $(date +%s) - start )) s" >>"$OUT/logs/wallclock.txt"
  done
done
exit
}
