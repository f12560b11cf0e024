#!/usr/bin/env bash
# Issue 16: every returning method (imagination, restore, bc, cvae_gan, cg_diffusion,
# gc_policy) against QMIX on the reference predator-prey env, 3 seeds
# (results/returning_methods/*.toml), then `iie report` and `iie plot` over the groups. Started
# again, it resumes unfinished runs.
# Usage: scripts/bench_returning_methods.sh [--jobs N]   (default 1)
set -euo pipefail
cd "$(dirname "$0")/.."
iie="${IIE:-target/release/iie}"
if [ -z "${IIE:-}" ]; then cargo build --release --bin iie; fi
OUT=results/returning_methods
jobs=1
if [ "${1:-}" = "--jobs" ]; then jobs="${2:?--jobs needs a number}"; fi
start=$(date +%s)
nice -n 10 "$iie" sweep "$OUT/sweep.toml" --jobs "$jobs"
nice -n 10 "$iie" sweep "$OUT/qmix_sweep.toml" --jobs "$jobs"
echo "sweeps wall-clock $(( $(date +%s) - start )) s" >>"$OUT/wallclock.txt"
"$iie" report "$OUT"/runs/*/seed*/run/* --out "$OUT/report"
for metric in test_return_mean iie_init_prey_left iie_init_prey_distance; do
  "$iie" plot "$OUT"/runs/*/seed*/run/* -o "$OUT/report/$metric.png" --metric "$metric" >/dev/null || true
done
