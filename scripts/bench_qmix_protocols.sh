#!/usr/bin/env bash
# Issue 17: the paper's QMIX protocol vs pymarl2's (run.parallel_envs = 8) on dense 3m, 3 seeds,
# as the sweep results/qmix_protocols/sweep.toml; then `iie report` over both groups.
# Started again, it resumes unfinished runs and skips finished ones.
# Usage: scripts/bench_qmix_protocols.sh [--jobs N]   (default 1: the other core stays free)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --bin iie
OUT=results/qmix_protocols
start=$(date +%s)
nice -n 10 target/release/iie sweep "$OUT/sweep.toml" --jobs "${2:-1}"
echo "sweep wall-clock $(( $(date +%s) - start )) s" >>"$OUT/wallclock.txt"
target/release/iie report "$OUT"/runs/*/seed*/run/* --out "$OUT/report"
