#!/usr/bin/env bash
# Issue 14's runs at Algorithm 2's schedule (both networks train after every s0 episode, 5
# epochs): the restore control and the imagined IIE run on sparse 3m, and the cost of the
# schedule against QMIX. Writes results/iie_algorithm2/.
#
# Usage: [MAP=3s_vs_5z] [REWARD=dense] [T_MAX=500000] [IIE=binary] scripts/bench_iie_algorithm2.sh restore|imagined|qmix|cost|plot [seeds...]
#   default map 3m, seeds 0 1; MAP picks recipes/combat_<map>_sparse_iie[_restore].toml
#   (REWARD=dense: recipes/combat_<map>_iie[_restore].toml); T_MAX
#   overrides the recipe's run.t_max (the 2s3z recipes ship 200k; issue 14's budget is 500k).
#   `qmix` runs the IIE recipe's QMIX twin (combat_<map>[_sparse]_qmix.toml) the same way, for a
#   paired baseline in the same runs folder. Started again, it skips runs (same recipe and seed)
#   that reached the budget and resumes those with a checkpoint. `plot` draws the map's test win
#   rate, one series per method (mean and 95% band over its seeds), into
#   $OUT/<map>_<reward>_methods_test_win_rate.png.
# Cost on the 2-core build machine (2026-12-18): restore 500k ~40 min per seed (two at once,
# nice'd, while other work ran); imagined ~10.6 env steps/s while pretraining (50k steps ~80 min),
# so a 500k imagined run is ~10 h per seed here; cost: ~4 min.
# These runs span hours and sessions, and bash reads a script as it runs it: the braces make
# it parse the whole file first, so editing this script while it runs cannot change the run.
{
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=results/iie_algorithm2
what=${1:?restore|imagined|qmix|cost}
shift || true
seeds=${*:-0 1}
MAP=${MAP:-3m}
# shellcheck source=scripts/iie_binary.sh
source scripts/iie_binary.sh
REWARD=${REWARD:-sparse}
case "$REWARD" in
  sparse) stem=combat_${MAP}_sparse ;;
  dense) stem=combat_${MAP} ;;
  *) echo "REWARD must be sparse or dense, not $REWARD" >&2; exit 2 ;;
esac
tag=$([ "$MAP" = 3m ] || echo "${MAP}_")$([ "$REWARD" = sparse ] || echo "dense_")
mkdir -p "$OUT/logs"
case "$what" in
  restore | imagined | qmix)
    case "$what" in
      imagined) recipe=recipes/${stem}_iie.toml ;;
      restore) recipe=recipes/${stem}_iie_restore.toml ;;
      qmix) recipe=recipes/${stem}_qmix.toml ;;
    esac
    budget=()
    [ -n "${T_MAX:-}" ] && budget=(--set run.t_max="$T_MAX")
    name=$(sed -n '/^\[run\]/,/^\[/s/^name = "\(.*\)"/\1/p' "$recipe")
    want=${T_MAX:-$(sed -n '/^\[run\]/,/^\[/s/^t_max = \([0-9]*\)/\1/p' "$recipe")}
    for s in $seeds; do
      log="$OUT/logs/${tag}${what}_s$s.log"
      # A run of this recipe and seed already here: skip it if it reached the budget, resume it
      # from its checkpoint if it has one (runs span sessions), else start a new one.
      run=""
      for d in "$OUT/runs/$name"/*/; do
        [ -f "$d/recipe.toml" ] && grep -qx "seed = $s" "$d/recipe.toml" && run=${d%/}
      done
      if [ -n "$run" ] && [ "$(tail -1 "$run/metrics.csv" | cut -d, -f1)" -ge "$want" ] 2>/dev/null; then
        echo "skip $run (reached $want)"
      elif [ -n "$run" ] && [ -e "$run/checkpoints/latest" ]; then
        echo "resume $run"
        "$IIE" resume "$run" --quiet --t-max "$want" >>"$log" 2>&1 &
      else
        "$IIE" train "$recipe" --quiet --set run.seed="$s" "${budget[@]}" \
          --set "run.runs_dir=\"$OUT/runs\"" >"$log" 2>&1 &
      fi
    done
    wait
    ;;
  cost)
    # Quiet machine expected: nothing else running. QMIX 5k steps, IIE 2k (all pretraining).
    mkdir -p "$OUT/cost"
    { time "$IIE" train recipes/combat_3m_sparse_qmix.toml --quiet --set run.t_max=5000 \
        --set run.test_interval=2500 --set run.test_episodes=8 \
        --set "run.runs_dir=\"$OUT/cost/runs\""; } >"$OUT/cost/qmix_5k.log" 2>&1
    { time IIE_TIMERS=1 "$IIE" train recipes/combat_3m_sparse_iie.toml --quiet \
        --set run.t_max=2000 --set run.test_interval=1000 --set run.test_episodes=8 \
        --set "run.runs_dir=\"$OUT/cost/runs\""; } >"$OUT/cost/iie_2k.log" 2>&1
    ;;
  plot)
    groups=()
    for recipe in recipes/${stem}_qmix.toml recipes/${stem}_iie_restore.toml recipes/${stem}_iie.toml; do
      name=$(sed -n '/^\[run\]/,/^\[/s/^name = "\(.*\)"/\1/p' "$recipe")
      for d in "$OUT/runs/$name"/*/; do [ -f "$d/metrics.csv" ] && groups+=("${d%/}"); done
    done
    [ ${#groups[@]} -gt 0 ] || { echo "no runs of $stem under $OUT/runs" >&2; exit 1; }
    "$IIE" plot "${groups[@]}" -o "$OUT/${MAP}_${REWARD}_methods_test_win_rate.png"
    ;;
  *) echo "usage: $0 restore|imagined|qmix|cost|plot [seeds...]" >&2; exit 2 ;;
esac
exit
}; exit  # `exit` on the brace line: bash must not read on into a file edited while it ran
