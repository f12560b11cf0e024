"""One-thread sgemm throughput of the pinned torch on the QMIX update's shapes (issue 22).

Tells whether the update's matmuls are near this CPU's peak, i.e. whether its non-matmul half
(elementwise ops, per-op cost) or the matmuls themselves are what an update spends.

    .venv-torch/bin/python scripts/bench_sgemm.py
"""

import time

import torch

torch.set_num_threads(1)
SHAPES = [
    (1024, 1024, 1024),  # a large square product, for the machine's attainable peak
    (1920, 64, 192),  # 3m: all slots of a batch through W_ih, [B*T, H] x [H, 3H]
    (96, 64, 192),  # 3m: one GRU step, [B*N, H] x [H, 3H]
    (1920, 64, 64),
    (1920, 32, 64),
]
for m, k, n in SHAPES:
    a, b = torch.randn(m, k), torch.randn(k, n)
    for _ in range(3):
        a @ b
    reps = max(3, int(2e9 / (2 * m * k * n)))
    t0 = time.perf_counter()
    for _ in range(reps):
        a @ b
    dt = (time.perf_counter() - t0) / reps
    print(f"{m}x{k}x{n}: {2 * m * k * n / dt / 1e9:.1f} GFLOP/s ({dt * 1e6:.1f} us)")
