#!/usr/bin/env bash
# Does the GPU pay off? A short QMIX and a short IIE training (combat 3m sparse, the paired
# recipes) with `run.device = "cuda"` and the same on the CPU, one JSON line per method with
# both wall-clocks side by side. Not part of `make test`: it needs an NVIDIA GPU and the CUDA
# build of libtorch (README, "CUDA": IIE_TORCH=cuda ./scripts/setup.sh after removing .venv).
#
# Usage: scripts/gpu-check.sh [t_max]   (default 20000 env steps per run; 4 runs in all)
# Output: {"method":"qmix","recipe":...,"t_max":20000,"cpu_s":41.2,"cuda_s":30.5,"speedup":1.35}
# Each run's log and run dir stay under $OUT (default: a temp dir, printed on stderr).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
T_MAX=${1:-20000}
case "$T_MAX" in
  '' | *[!0-9]*) echo "gpu-check: t_max must be a whole number of env steps, not '$T_MAX'" >&2; exit 2 ;;
esac

if ! command -v nvidia-smi >/dev/null 2>&1; then
  echo "no GPU: skipped (nvidia-smi not found)"
  exit 0
fi
if ! nvidia-smi -L >/dev/null 2>&1; then
  echo "no GPU: skipped (nvidia-smi is installed but lists no GPU)"
  exit 0
fi
# The default setup installs the CPU-only wheel, with which every cuda run would fail the same way.
if [ ! -e .libtorch/lib/libtorch_cuda.so ]; then
  echo "gpu-check: .libtorch has no libtorch_cuda.so (the CPU build); remove .venv and run" \
    "IIE_TORCH=cuda ./scripts/setup.sh, then run this again" >&2
  exit 1
fi
nvidia-smi -L >&2

OUT=${OUT:-$(mktemp -d -t iie-gpu-check.XXXXXX)}
mkdir -p "$OUT"
echo "gpu-check: logs and runs under $OUT" >&2
cargo build --release --bin iie >&2
IIE="${CARGO_TARGET_DIR:-target}/release/iie"

# Pretraining cut to 5k steps so that IIE imagines (the GPT's work) for most of a short run.
QMIX=(recipes/combat_3m_sparse_qmix.toml)
IIE_RUN=(recipes/combat_3m_sparse_iie.toml --set iie.alpha.pretrain_steps=5000
  --set iie.alpha.anneal_steps=5000)

failed=0
# Runs one training; prints its wall-clock in seconds, or `null` when it failed (log kept).
timed() {
  local method=$1 device=$2 recipe=$3
  shift 3
  local log="$OUT/$method-$device.log" start end
  start=$(date +%s.%N)
  if "$IIE" train "$recipe" "$@" --quiet --set run.device="$device" --set run.seed=0 \
    --set run.t_max="$T_MAX" --set run.test_interval=$((T_MAX / 4 > 0 ? T_MAX / 4 : 1)) \
    --set run.runs_dir="\"$OUT/runs-$device\"" >"$log" 2>&1; then
    end=$(date +%s.%N)
    awk -v a="$start" -v b="$end" 'BEGIN { printf "%.1f", b - a }'
  else
    echo "gpu-check: $method on $device failed: $(tail -n 1 "$log") (log: $log)" >&2
    echo null
    return 1
  fi
}

for method in qmix iie; do
  if [ "$method" = qmix ]; then args=("${QMIX[@]}"); else args=("${IIE_RUN[@]}"); fi
  cpu=$(timed "$method" cpu "${args[@]}") || failed=1
  cuda=$(timed "$method" cuda "${args[@]}") || failed=1
  speedup=$(awk -v c="$cpu" -v g="$cuda" \
    'BEGIN { if (c == "null" || g == "null" || g == 0) print "null"; else printf "%.2f", c / g }')
  printf '{"method":"%s","recipe":"%s","t_max":%s,"cpu_s":%s,"cuda_s":%s,"speedup":%s}\n' \
    "$method" "${args[0]}" "$T_MAX" "$cpu" "$cuda" "$speedup"
done
exit "$failed"
