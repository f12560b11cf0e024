#!/usr/bin/env bash
# Issue 17: QPLEX on dense 3m, 3 seeds, 150k steps (results/qplex_3m/sweep.toml), then
# `iie report` over it next to results/qmix_protocols' pymarl2-protocol QMIX runs.
# Started again, it resumes unfinished runs and skips finished ones.
# Usage: scripts/bench_qplex_3m.sh [--jobs N]   (default 1)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --bin iie
OUT=results/qplex_3m
start=$(date +%s)
nice -n 10 target/release/iie sweep "$OUT/sweep.toml" --jobs "${2:-1}"
echo "sweep wall-clock $(( $(date +%s) - start )) s" >>"$OUT/wallclock.txt"
target/release/iie report "$OUT"/runs/*/seed*/run/* \
  results/qmix_protocols/runs/combat_3m_qmix_pymarl2*/seed*/run/* --out "$OUT/report"
