#!/usr/bin/env bash
# Issue 17: CW-QMIX under pymarl2's protocol on dense 3m, 3 seeds, 150k steps
# (results/cw_qmix_3m/sweep.toml), then `iie report` next to QPLEX and pymarl2-protocol QMIX.
# Started again, it resumes unfinished runs and skips finished ones.
# Usage: scripts/bench_cw_qmix_3m.sh [--jobs N]   (default 1)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --bin iie
OUT=results/cw_qmix_3m
start=$(date +%s)
nice -n 10 target/release/iie sweep "$OUT/sweep.toml" --jobs "${2:-1}"
echo "sweep wall-clock $(( $(date +%s) - start )) s" >>"$OUT/wallclock.txt"
target/release/iie report "$OUT"/runs/*/seed*/run/* results/qplex_3m/runs/*/seed*/run/* \
  results/qmix_protocols/runs/combat_3m_qmix_pymarl2*/seed*/run/* --out "$OUT/report"
