#!/bin/bash
# Session 3: QMIX and IIE (imagination on from 5k steps) for 20k env steps on combat 3m sparse,
# run AT THE SAME TIME (one core each) so both see the same machine load.
cd "$(dirname "$0")/../.."
B=${IIE_BIN:-target/release/iie}; export IIE_TIMERS=1
out=${OUT:-/tmp/iie_wallclock}; mkdir -p "$out"
run() { local label=$1 recipe=$2; shift 2; local s=$(date +%s.%N)
  $B train $recipe --quiet --set run.t_max=20000 --set "run.runs_dir=\"$out\"" "$@" > "$out/$label.log" 2>&1
  local rc=$?; local e=$(date +%s.%N); echo "$label rc=$rc $(echo "$e - $s" | bc) s"; }
uptime
run qmix recipes/combat_3m_sparse_qmix.toml &
run iie_imagine recipes/combat_3m_sparse_iie.toml --set 'iie.alpha={ pretrain_steps = 5000, anneal_steps = 5000, start = 1.0, end = 0.5 }' --set run.name=\"3m_sparse_iie_imagine\" &
wait
uptime
grep -h "IIE timers" "$out"/*.log
