#!/usr/bin/env python3
"""The matrix-product ceiling of this CPU: f32 against bf16 GEMM throughput at the shapes a
DreamerV2 update multiplies (libtorch from the PyPI torch wheel, the library both sides of
`agent_bench.py` use). The bf16 speed-up of a whole update cannot exceed the bf16/f32 ratio
printed here by much, since the products are most of an update.

    python3 bench/gemm_peak.py [--threads 2] [--reps 5]
"""
import argparse
import time

import torch

SHAPES = [
    ("GRU input layer, imagination (2450 starts)", 2450, 1200, 1800),
    ("prior layers, imagination", 2450, 600, 1024),
    ("actor/critic first layer, 14 x 2450 states", 34300, 1624, 100),
    ("GRU input layer, world model (batch 50)", 50, 1200, 1800),
]


def gflops(dtype, m, k, n, reps):
    a = torch.randn(m, k).to(dtype)
    b = torch.randn(n, k).to(dtype)
    for _ in range(2):
        torch.nn.functional.linear(a, b)
    best = float("inf")
    for _ in range(reps):
        start = time.perf_counter()
        torch.nn.functional.linear(a, b)
        best = min(best, time.perf_counter() - start)
    return 2 * m * k * n / best / 1e9


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    flags = open("/proc/cpuinfo").read().split("flags", 2)[1].split("\n", 1)[0].split()
    isa = [f for f in flags if f.startswith(("amx", "avx512_bf16"))] or ["no bf16 instructions"]
    print(f"threads {args.threads}, best of {args.reps}; CPU bf16 support: {' '.join(isa)}\n")
    print("| product | m × k × n | f32 GFLOP/s | bf16 GFLOP/s | bf16 / f32 |")
    print("|---|---|---:|---:|---:|")
    for name, m, k, n in SHAPES:
        f = gflops(torch.float32, m, k, n, args.reps)
        b = gflops(torch.bfloat16, m, k, n, args.reps)
        print(f"| {name} | {m} × {k} × {n} | {f:.0f} | {b:.0f} | {b / f:.2f}× |")


if __name__ == "__main__":
    main()
