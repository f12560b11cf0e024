#!/usr/bin/env bash
# Replays the session of book/src/tutorial-recipes.md in a scratch directory and prints every
# command with its output, which is where the page's outputs come from. Usage:
#   book/scripts/tutorial-recipes.sh [scratch-dir]   (default: a new temp dir)
# Uses target/release/iie (IIE env var to override); build it with `cargo build --release --bin iie`.
set -uo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
iie="${IIE:-$repo/target/release/iie}"
work="${1:-$(mktemp -d)}"
mkdir -p "$work/recipes"
cp "$repo/recipes/predator_prey_qmix.toml" "$repo/recipes/predator_prey_iie.toml" "$work/recipes/"
cd "$work"
show() { echo "\$ $*"; "$@" 2>&1 | tr '\r' '\n'; echo "[exit ${PIPESTATUS[0]}]"; echo; }
iie() { "$iie" "$@"; }
show iie check recipes/predator_prey_qmix.toml
show iie check recipes/predator_prey_qmix.toml --set run.t_maks=20000
show iie check recipes/predator_prey_qmix.toml --set env.grid=2
short=(--set run.t_max=20000 --set run.test_interval=2000 --set run.checkpoint_interval=5000)
# Seed 0 is interrupted (as Ctrl-C would) after 12 s, then resumed.
show timeout -s INT 12 "$iie" train recipes/predator_prey_qmix.toml "${short[@]}"
run0=$(ls -d runs/pp_qmix/* | head -1)
show ls "$run0" "$run0/checkpoints"
show cat "$run0/recipe.toml"
show head -c 600 "$run0/metrics.csv"
show iie resume "$run0"
show iie eval "$run0" --episodes 32 --replay "$run0/replay.html"
for seed in 1 2; do
  show iie train recipes/predator_prey_qmix.toml "${short[@]}" --set run.seed=$seed --quiet
done
show iie train recipes/predator_prey_iie.toml "${short[@]}" --set iie.alpha.pretrain_steps=4000 \
  --set iie.alpha.anneal_steps=4000
show iie plot runs/pp_qmix -o qmix_seeds.png --metric test_return_mean
show iie plot runs/pp_qmix runs/pp_iie -o qmix_vs_iie.png --metric test_return_mean
show iie plot runs/pp_iie -o imagined_share.png --metric iie_imagined_share
show ls "$work"
