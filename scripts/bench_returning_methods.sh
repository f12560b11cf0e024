#!/usr/bin/env bash
# Issue 16, Fig. 4a-d on the reference predator-prey env, two maps: every returning method
# (imagination, restore, bc, cvae_gan, cg_diffusion, gc_policy) against QMIX, 3 seeds, 40k env
# steps each (results/returning_methods/*.toml): the 7x7 default with 4 predators and 2 prey
# (sweep.toml, qmix_sweep.toml) and the 10x10 variant with 6 predators and 3 prey
# (sweep_6v3.toml, qmix_sweep_6v3.toml). Then `iie report` over all runs and `iie plot` per map.
# Started again, it skips finished runs and resumes the others (see book: many-experiments).
# `mmm2` runs Fig. 4e-g instead (results/returning_methods/sweep_mmm2.toml: every method on the
# combat sim's MMM2, seed 0, 300k steps; hours per method here) and plots the health and
# distance at the initialized states against real episodes at the same step.
# `combat3m` is Fig. 4a-d on the combat sim's dense 3m (QMIX and the four methods without a GPT,
# 3 seeds, 200k steps; sweep_3m.toml), `combat3m_gpt` its imagination and BC runs.
# Usage: scripts/bench_returning_methods.sh [--jobs N] [default|6v3|mmm2|combat3m|combat3m_gpt]...   (default: 1 job, default and 6v3)
# These runs span hours and sessions, and bash reads a script as it runs it: the braces make
# it parse the whole file first, so editing this script while it runs cannot change the run.
{
set -euo pipefail
cd "$(dirname "$0")/.."
iie="${IIE:-target/release/iie}"
if [ -z "${IIE:-}" ]; then cargo build --release --bin iie; fi
OUT=results/returning_methods
jobs=1
if [ "${1:-}" = "--jobs" ]; then
  jobs="${2:?--jobs needs a number}"
  shift 2
fi
maps=("${@:-default 6v3}")
read -r -a maps <<<"${maps[*]}"
start=$(date +%s)
for map in "${maps[@]}"; do
  case $map in
    default) suffix="" ;;
    6v3) suffix="_6v3" ;;
    mmm2)
      nice -n 10 "$iie" sweep "$OUT/sweep_mmm2.toml" --jobs "$jobs"
      runs=("$OUT"/runs/combat_mmm2_iie__*/seed*/run/*)
      for metric in iie_init_ally_health iie_init_enemy_health iie_init_ally_enemy_distance \
        iie_real_ally_health_same_t iie_real_enemy_health_same_t iie_real_ally_enemy_distance_same_t; do
        "$iie" plot "${runs[@]}" -o "$OUT/report/mmm2_$metric.png" --metric "$metric" >/dev/null
      done
      continue
      ;;
    combat3m|combat3m_gpt)
      # Fig. 4a-d on the combat sim, dense 3m: QMIX, then the methods without a GPT, then
      # (combat3m_gpt) imagination and BC; plots whatever has run.
      if [ "$map" = combat3m ]; then
        nice -n 10 "$iie" sweep "$OUT/qmix_sweep_3m.toml" --jobs "$jobs"
        nice -n 10 "$iie" sweep "$OUT/sweep_3m.toml" --jobs "$jobs"
      else
        nice -n 10 "$iie" sweep "$OUT/sweep_3m_gpt.toml" --jobs "$jobs"
      fi
      runs=("$OUT"/runs/combat_3m_{qmix,iie}__*/seed*/run/*)
      for metric in test_win_rate test_return_mean; do
        "$iie" plot "${runs[@]}" -o "$OUT/report/combat3m_$metric.png" --metric "$metric" >/dev/null
      done
      iie_runs=("$OUT"/runs/combat_3m_iie__*/seed*/run/*)
      for metric in iie_init_ally_health iie_init_enemy_health iie_init_ally_enemy_distance; do
        "$iie" plot "${iie_runs[@]}" -o "$OUT/report/combat3m_$metric.png" --metric "$metric" >/dev/null
      done
      continue
      ;;
    *) echo "unknown map $map (default, 6v3, mmm2, combat3m, combat3m_gpt)" >&2; exit 2 ;;
  esac
  nice -n 10 "$iie" sweep "$OUT/qmix_sweep$suffix.toml" --jobs "$jobs"
  nice -n 10 "$iie" sweep "$OUT/sweep$suffix.toml" --jobs "$jobs"
done
echo "sweeps ${maps[*]}: wall-clock $(( $(date +%s) - start )) s, $jobs at a time ($(date -u +%F))" >>"$OUT/wallclock.txt"
"$iie" report "$OUT"/runs/*/seed*/run/* --out "$OUT/report"
for map in default 6v3; do
  prefix=predator_prey
  [ $map = 6v3 ] && prefix=predator_prey_6v3
  runs=("$OUT"/runs/${prefix}_{iie,qmix}*/seed*/run/*)
  iie_runs=("$OUT"/runs/${prefix}_iie*/seed*/run/*)
  [ -e "${runs[0]}" ] || continue
  for metric in test_win_rate test_return_mean; do
    "$iie" plot "${runs[@]}" -o "$OUT/report/${map}_$metric.png" --metric "$metric" >/dev/null
  done
  # The initialized-state diagnostics (Fig. 4e-g's analogue): IIE runs only, QMIX has none.
  for metric in iie_init_prey_left iie_init_prey_distance; do
    "$iie" plot "${iie_runs[@]}" -o "$OUT/report/${map}_$metric.png" --metric "$metric" >/dev/null
  done
done
exit
}; exit  # `exit` on the brace line: bash must not read on into a file edited while it ran
