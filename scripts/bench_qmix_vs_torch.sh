#!/usr/bin/env bash
# Issue 22's update target, measured side by side: `iie bench qmix` (our fused QMIX update) and
# scripts/bench_torch_qmix.py (pymarl's QLearner.train in PyTorch, the pinned torch 2.13.0),
# alternating over rounds in one run, so both see the same machine. Prints JSON rows: each
# side's median over rounds, and the median same-round ratio torch / ours (> 1: ours faster),
# for one thread each and for two.
#
# `import torch` needs the full CUDA wheel (~4.7 GB), which the build's .venv does not have
# (see scripts/setup.sh), so the PyTorch side gets its own venv, .venv-torch, made on first use.
#
# Usage: scripts/bench_qmix_vs_torch.sh [rounds]   (default 5; ~1 min per round on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/.."
ROUNDS=${1:-5}
if [ ! -x .venv-torch/bin/python ] || ! .venv-torch/bin/python -c "import torch" 2>/dev/null; then
  echo "bench: creating .venv-torch with torch==2.13.0 (full wheel, ~4.7 GB)" >&2
  python3 -m venv .venv-torch
  .venv-torch/bin/python -m pip install -q --disable-pip-version-check torch==2.13.0 numpy
fi
cargo build --release --bin iie >&2
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for r in $(seq "$ROUNDS"); do
  target/release/iie bench qmix --json >"$tmp/ours_$r.jsonl"
  .venv-torch/bin/python scripts/bench_torch_qmix.py --json >"$tmp/torch_$r.jsonl"
  .venv-torch/bin/python scripts/bench_torch_qmix.py --json --threads 2 >>"$tmp/torch_$r.jsonl"
  echo "round $r of $ROUNDS done" >&2
done
python3 - "$tmp" "$ROUNDS" <<'EOF'
import json, statistics, sys
tmp, rounds = sys.argv[1], int(sys.argv[2])
def load(path):
    return {(r["case"], r["metric"]): r["value"] for r in map(json.loads, open(path))}
ours = [load(f"{tmp}/ours_{r}.jsonl") for r in range(1, rounds + 1)]
torch = [load(f"{tmp}/torch_{r}.jsonl") for r in range(1, rounds + 1)]
def emit(case, metric, value, unit):
    print(json.dumps({"bench": "qmix_vs_torch", "case": case, "metric": metric, "value": value, "unit": unit}))
for case in ["3m", "8m"]:
    for threads, ours_key, torch_key in [(1, "update_ms", "update_ms"),
                                         (2, "update_ms_2_threads", "update_ms_2_threads")]:
        o = [r[(case, ours_key)] for r in ours]
        t = [r[(case, torch_key)] for r in torch]
        emit(case, f"ours_{ours_key}", statistics.median(o), "ms")
        emit(case, f"torch_{torch_key}", statistics.median(t), "ms")
        emit(case, f"speedup_{threads}_thread{'s' if threads > 1 else ''}",
             statistics.median(tt / oo for tt, oo in zip(t, o)), "x")
    # The mixed-lengths batch (episodes of 8 to the limit transitions): pymarl computes every
    # padded slot, ours only the slots episodes have.
    o = [r[(case, "update_ms_mixed_lengths")] for r in ours]
    t = [r[(case, "update_ms_mixed_lengths")] for r in torch]
    emit(case, "ours_update_ms_mixed_lengths", statistics.median(o), "ms")
    emit(case, "torch_update_ms_mixed_lengths", statistics.median(t), "ms")
    emit(case, "speedup_mixed_lengths", statistics.median(tt / oo for tt, oo in zip(t, o)), "x")
    emit(case, "ours_update_gflop_per_s", statistics.median(r[(case, "update_gflop_per_s")] for r in ours), "GFLOP/s")
EOF
