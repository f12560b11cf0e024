#!/usr/bin/env bash
# Issue 14's stall probe: does bootstrapping at the step limit make trained policies stall?
# Runs QMIX and restore with `algorithm.truncation = "terminal"` (results/stall_probe/sweep_*
# truncation_terminal*.toml), or with the timestep in the state (`env.state_timestep = true`,
# sweep_5m_vs_6m_state_timestep.toml), then `iie report` and `iie plot` of them beside the
# committed bootstrapping runs of the same recipes, seeds and budget.
#   3m:                dense 3m, 3 seeds, 200k, terminal (~5 min a run here)
#   3m_timestep:       the same with the timestep in the state
#   5m_vs_6m:          dense 5m_vs_6m, seeds 0 and 1, 500k, terminal (~20-35 min a run here)
#   5m_vs_6m_timestep: the same with the timestep in the state (~35-40 min a run here)
# Usage: scripts/bench_truncation.sh [3m|3m_timestep|5m_vs_6m|5m_vs_6m_timestep]...   (default: 3m 5m_vs_6m). Started again, it skips
# finished runs and resumes checkpointed ones. The braces make bash parse the whole file first.
{
set -euo pipefail
cd "$(dirname "$0")/.."
iie="${IIE:-target/release/iie}"
if [ -z "${IIE:-}" ]; then cargo build --release --bin iie; fi
OUT=results/stall_probe
maps=("${@:-3m 5m_vs_6m}")
read -r -a maps <<<"${maps[*]}"
for map in "${maps[@]}"; do
  case $map in
    3m|3m_timestep)
      probe=truncation_terminal key=truncation=terminal
      [ "$map" = 3m ] || probe=state_timestep key=state_timestep=true
      nice -n 10 "$iie" sweep "$OUT/sweep_3m_${probe}_qmix.toml" --jobs 2
      nice -n 10 "$iie" sweep "$OUT/sweep_3m_$probe.toml" --jobs 2
      runs=("$OUT"/runs/combat_3m_*"$key"*/seed*/run/*
        results/returning_methods/runs/combat_3m_{qmix,iie__iie.returning=restore}__*/seed*/run/*)
      ;;
    5m_vs_6m|5m_vs_6m_timestep)
      if [ "$map" = 5m_vs_6m ]; then
        nice -n 10 "$iie" sweep "$OUT/sweep_5m_vs_6m_truncation_terminal.toml" --jobs 2
        runs=("$OUT"/runs/combat_5m_vs_6m_*truncation=terminal*/seed*/run/*)
      else
        nice -n 10 "$iie" sweep "$OUT/sweep_5m_vs_6m_state_timestep.toml" --jobs 2
        runs=("$OUT"/runs/combat_5m_vs_6m_*state_timestep=true*/seed*/run/*)
      fi
      # The bootstrapping twins: results/iie_algorithm2's 500k runs of seeds 0 and 1.
      for d in results/iie_algorithm2/runs/5m_vs_6m_{qmix,iie_restore}/*; do
        if grep -q '^t_max = 500000' "$d/recipe.toml" && grep -Eq '^seed = [01]$' "$d/recipe.toml"; then
          runs+=("$d")
        fi
      done
      ;;
    *) echo "unknown map $map (3m, 3m_timestep, 5m_vs_6m, 5m_vs_6m_timestep)" >&2; exit 2 ;;
  esac
  "$iie" report "${runs[@]}" --out "$OUT/report_truncation_$map"
  for metric in test_win_rate test_ep_length_mean q_taken_mean; do
    "$iie" plot "${runs[@]}" -o "$OUT/truncation_${map}_$metric.png" --metric "$metric" >/dev/null
  done
done
}; exit  # `exit` on the brace line: bash must not read on into a file edited while it ran
