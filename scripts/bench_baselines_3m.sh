#!/usr/bin/env bash
# Issue 17's bar: every baseline on dense 3m, 3 seeds, 300k env steps (>= 95% test wins by 300k
# for the value-based ones; MAPPO's curve and budget). Writes results/baselines_3m/.
#
# QPLEX, CW-QMIX and pymarl2-protocol QMIX extend their committed 150k runs
# (results/{qplex_3m,cw_qmix_3m,qmix_protocols}; their scripts run first where those are absent)
# with `iie resume --t-max 300000` on a copy. That is the same run as a fresh 300k one: no
# schedule reads t_max (epsilon anneals over 100k steps) and resume is exact (tests/reliability.rs).
# OW-QMIX, VDN, MAPPO and IPPO run fresh. All value-based runs use pymarl2's protocol (8 envs in
# lockstep, batch 128, TD(lambda) 0.6, Adam 1e-3); MAPPO / IPPO use their recipes (8 envs).
#
# Usage: scripts/bench_baselines_3m.sh [--jobs N]   (default 2; ~70 min wall on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/.."
JOBS=${2:-2}
T=300000
OUT=results/baselines_3m
RUNS=$OUT/runs
mkdir -p "$RUNS"
cargo build --release --bin iie
IIE=$PWD/target/release/iie
# shellcheck source=scripts/pymarl2_protocol.sh
source scripts/pymarl2_protocol.sh

# The 150k sweeps this extends: source dir, its entry, the script that makes it, and our name.
extend() {
  local src=$1 pattern=$2 script=$3 name=$4 entry
  # shellcheck disable=SC2086 # the pattern is a glob
  if ! ls -d "$src"/runs/$pattern/seed2/run/* >/dev/null 2>&1; then "$script" --jobs "$JOBS" >&2; fi
  entry=$(cd "$src/runs" && ls -d $pattern | head -1)
  if [ ! -d "$RUNS/$name" ]; then cp -r "$src/runs/$entry" "$RUNS/$name"; fi
  for seed in 0 1 2; do
    printf '%q ' "$IIE" resume "$(ls -d "$RUNS/$name/seed$seed"/run/* | tail -1)" --t-max $T --quiet
    echo
  done
}

# A fresh run laid out like a sweep's (<entry>/seed<N>/run/<timestamp>), so `iie report` groups
# it by entry; started again, it resumes instead.
fresh() {
  local name=$1 recipe=$2
  shift 2
  for seed in 0 1 2; do
    local dir=$RUNS/$name/seed$seed
    if ls -d "$dir"/run/*/checkpoints >/dev/null 2>&1; then
      printf '%q ' "$IIE" resume "$(ls -d "$dir"/run/* | tail -1)" --t-max $T --quiet
      echo
    else
      printf '%q ' "$IIE" train "$recipe" --quiet --set "run.runs_dir=\"$dir\"" --set 'run.name="run"' \
        --set run.seed=$seed --set run.t_max=$T "$@"
      echo
    fi
  done
}

{
  fresh ow_qmix recipes/combat_3m_ow_qmix.toml "${PYMARL2[@]}"
  fresh vdn recipes/combat_3m_vdn.toml "${PYMARL2[@]}"
  # The CW-QMIX entry is named after its whole grid (see results/cw_qmix_3m/sweep.toml).
  extend results/cw_qmix_3m 'combat_3m_cw_qmix__*' scripts/bench_cw_qmix_3m.sh cw_qmix
  extend results/qmix_protocols 'combat_3m_qmix_pymarl2__*' scripts/bench_qmix_protocols.sh qmix_pymarl2
  extend results/qplex_3m 'combat_3m_qplex__*' scripts/bench_qplex_3m.sh qplex
  fresh mappo recipes/combat_3m_mappo.toml
  fresh ippo recipes/combat_3m_ippo.toml
} >"$OUT/jobs.txt"

start=$(date +%s)
# One line per run; N at a time, each niced so an interactive shell stays usable.
xargs -P "$JOBS" -I{} -d '\n' nice -n 10 bash -c '{} >>'"$OUT"'/train.log 2>&1' <"$OUT/jobs.txt"
echo "wall-clock $(($(date +%s) - start)) s, $JOBS at a time ($(date -u +%F))" >>"$OUT/wallclock.txt"
"$IIE" report "$RUNS"/*/seed*/run/* --out "$OUT/report"
