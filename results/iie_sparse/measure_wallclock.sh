#!/bin/bash
cd /work/main
B=target-iie/release/iie; export IIE_TIMERS=1
run() { local label=$1 recipe=$2; shift 2; local s=$(date +%s.%N)
  $B train $recipe --quiet --set run.t_max=20000 --set run.runs_dir=\"/work/iie_tmp/measure2\" "$@" > /work/iie_tmp/measure2_$label.log 2>&1
  local rc=$?; local e=$(date +%s.%N); echo "$label rc=$rc $(echo "$e - $s" | bc) s"; }
uptime
run qmix recipes/combat_3m_sparse_qmix.toml
run iie_pretrain recipes/combat_3m_sparse_iie.toml
run iie_imagine recipes/combat_3m_sparse_iie.toml --set 'iie.alpha={ pretrain_steps = 5000, anneal_steps = 5000, start = 1.0, end = 0.5 }' --set run.name=\"3m_sparse_iie_imagine\"
uptime
