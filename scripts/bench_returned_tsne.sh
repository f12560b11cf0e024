#!/usr/bin/env bash
# Issue 16, Fig. 4h: where each returning method starts episodes at the end of pretraining, on
# the reference predator-prey env (recipes/predator_prey_iie.toml, pretrain_steps = 5000), and a
# t-SNE of those states (`iie returned`) into results/returning_methods/tsne/seed<seed>/.
# Usage: scripts/bench_returned_tsne.sh [seed] [episodes per method]   (defaults: 0, 200)
set -euo pipefail
cd "$(dirname "$0")/.."
SEED=${1:-0}
EPISODES=${2:-200}
OUT=results/returning_methods/tsne
RUNS=$OUT/runs
iie="${IIE:-target/release/iie}"
if [ -z "${IIE:-}" ]; then cargo build --release --bin iie; fi
PRETRAIN=$(sed -n 's/.*pretrain_steps = \([0-9]*\).*/\1/p' recipes/predator_prey_iie.toml)
start=$(date +%s)
dirs=()
for method in imagination restore bc cvae_gan cg_diffusion gc_policy; do
  home=$RUNS/$method/seed$SEED
  if ! ls -d "$home"/run/*/checkpoints >/dev/null 2>&1; then
    nice -n 5 "$iie" train recipes/predator_prey_iie.toml --quiet \
      --set "iie.returning=\"$method\"" --set "run.runs_dir=\"$home\"" --set 'run.name="run"' \
      --set run.seed="$SEED" --set run.t_max="$PRETRAIN" --set run.test_interval=1000 >/dev/null
  fi
  # the newest run with a checkpoint (an older, stopped attempt may sit beside it)
  dirs+=("$(dirname "$(ls -d "$home"/run/*/checkpoints | tail -1)")")
done
"$iie" returned "${dirs[@]}" --out "$OUT/seed$SEED" --episodes "$EPISODES" --seed "$SEED"
echo "wall-clock $(($(date +%s) - start)) s, seed $SEED, $EPISODES episodes per method ($(date -u +%F))" >>"$OUT/wallclock.txt"
