# pymarl2's QMIX protocol as `iie train --set` flags (8 envs in lockstep, batch 128,
# TD(lambda) 0.6, Adam 1e-3, epsilon 1 -> 0.05 over 100k), for the value-based baselines.
# Sourced by scripts/bench_baselines_3m.sh and scripts/bench_baselines_maps.sh.
# shellcheck disable=SC2034 # used by the scripts that source this
PYMARL2=(--set run.parallel_envs=8 --set replay.batch_size=128 --set 'algorithm.optimizer="adam"'
  --set algorithm.lr=0.001 --set 'algorithm.targets="td_lambda"' --set algorithm.td_lambda=0.6
  --set 'algorithm.epsilon={ start = 1.0, finish = 0.05, anneal_steps = 100000 }')
