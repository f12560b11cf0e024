#!/usr/bin/env bash
# Issue 17's second table: baselines on dense 8m and 2s3z, 3 seeds, written to
# results/baselines_maps/. The 3m recipes with `env.map` changed; the value-based ones under
# pymarl2's protocol as in scripts/bench_baselines_3m.sh (8 envs in lockstep, batch 128,
# TD(lambda) 0.6, Adam 1e-3; QPLEX's recipe already holds it).
#
# Usage: [MAPS="2s3z 8m"] scripts/bench_baselines_maps.sh [t_max] [algorithms...]
#   default: 300000 mappo. `... 300000 mappo qplex cw_qmix` runs all three; a value-based run
#   costs ~1 h per seed on 8m on the 2-core build machine (its update is ~5x 3m's), MAPPO
#   ~10 min. Started again, it resumes unfinished runs and skips finished ones (also from
#   committed metrics alone); a run stopped without a checkpoint moves to seed<s>/abandoned/.
# These runs span hours and sessions, and bash reads a script as it runs it: the braces make
# it parse the whole file first, so editing this script while it runs cannot change the run.
{
set -euo pipefail
cd "$(dirname "$0")/.."
T=${1:-300000}
shift || true
ALGOS=("${@:-mappo}")
JOBS=${JOBS:-2}
OUT=results/baselines_maps
RUNS=$OUT/runs
mkdir -p "$RUNS"
# shellcheck source=scripts/iie_binary.sh
source scripts/iie_binary.sh
# shellcheck source=scripts/pymarl2_protocol.sh
source scripts/pymarl2_protocol.sh

# Whether a run under $1/run/ logged t_env >= $T in the first column of its last metrics row.
finished() {
  local m
  for m in "$1"/run/*/metrics.csv; do
    [ -f "$m" ] || continue
    [ "$(tail -1 "$m" | cut -d, -f1)" -ge "$T" ] 2>/dev/null && return 0
  done
  return 1
}

for algo in "${ALGOS[@]}"; do
  case $algo in
    mappo | ippo | qplex) extra=() ;;
    cw_qmix | ow_qmix | qmix) extra=("${PYMARL2[@]}") ;;
    *) echo "unknown algorithm $algo (mappo, ippo, qplex, cw_qmix, ow_qmix, qmix)" >&2; exit 2 ;;
  esac
  recipe=recipes/combat_3m_$algo.toml
  [ "$algo" = qmix ] && recipe=recipes/combat_3m_qmix_pymarl2.toml && extra=()
  for map in ${MAPS:-8m 2s3z}; do
    for seed in 0 1 2; do
      dir=$RUNS/${map}_$algo/seed$seed
      if finished "$dir"; then
        continue # its metrics reached t_max (a finished run's checkpoint cannot be resumed to it)
      elif ls -d "$dir"/run/*/checkpoints >/dev/null 2>&1; then
        printf '%q ' "$IIE" resume "$(ls -d "$dir"/run/* | tail -1)" --t-max "$T" --quiet
      else
        # a run stopped without a checkpoint cannot resume: keep it out of the report's glob
        for stale in "$dir"/run/*; do
          [ -d "$stale" ] || continue
          mkdir -p "$dir/abandoned" && mv "$stale" "$dir/abandoned/"
        done
        printf '%q ' "$IIE" train "$recipe" --quiet --set "env.map=\"$map\"" \
          --set "run.runs_dir=\"$dir\"" --set 'run.name="run"' --set run.seed=$seed \
          --set run.t_max="$T" "${extra[@]}"
      fi
      echo
    done
  done
done >"$OUT/jobs.txt"

start=$(date +%s)
xargs -P "$JOBS" -I{} -d '\n' nice -n 10 bash -c '{} >>'"$OUT"'/train.log 2>&1' <"$OUT/jobs.txt"
echo "wall-clock $(($(date +%s) - start)) s, $JOBS at a time, ${ALGOS[*]} ($(date -u +%F))" >>"$OUT/wallclock.txt"
"$IIE" report "$RUNS"/*/seed*/run/* --out "$OUT/report"
exit
}
