#!/bin/sh
# Cargo runs every rustc call through this (see .cargo/config.toml). It only checks that
# scripts/setup.sh has run, so a fresh clone fails in a second with the command to run instead of
# half a minute later inside torch-sys with "torch/torch.h: No such file".
root="$(cd "$(dirname "$0")/.." && pwd)"
if [ ! -e "$root/.libtorch/lib/libtorch_cpu.so" ] || [ ! -e "$root/.libtorch/include/torch" ] || [ ! -e "$root/.mujoco/libmujoco.so" ]; then
  echo "" >&2
  echo "error: the native pieces (.libtorch, .mujoco) are not set up in $root" >&2
  echo "       Run \`make setup\` (or ./scripts/setup.sh) in the repository root first." >&2
  echo "       \`make run\` and \`make test\` run it for you." >&2
  exit 1
fi
exec "$@"
