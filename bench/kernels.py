#!/usr/bin/env python3
"""Where the time of one part of maps' update goes, by kernel: samples the Rust bench
(crates/maps-agent/benches/update.rs --part P) with `perf record` and groups the symbols into
kernel families (GEMM, the ELU's expm1, exp/log, tanh, softmax, elementwise, copies, the
allocator, the rest).

    python3 bench/kernels.py [--cases microgrid-cpu,release,microgrid] [--precisions f32,bf16]
                             [--parts wm,behavior] [--threads 1] [--seconds 8]

Needs `perf` (linux-tools) with permission to sample user space
(`/proc/sys/kernel/perf_event_paranoid` ≤ 2).
"""

import argparse
import collections
import os
import re
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import agent_bench  # noqa: E402

# First match wins: (family, pattern on the symbol name).
FAMILIES = [
    ("GEMM", r"gemm|brgemm|jit_|dnnl|mkl_blas|sbgemm|avx512_core_bf16"),
    ("ELU (expm1)", r"expm1|elu"),
    ("exp, log, softmax, sigmoid", r"Sleef_.*(exp|log)|softmax|sigmoid"),
    ("tanh", r"tanh|Tanh"),
    ("layer norm", r"layer_norm|LayerNorm"),
    ("reductions", r"reduce|sum_kernel|norm_kernel|mean_kernel|cumsum|cumprod"),
    ("copies, cat, index", r"copy|cat_|index|gather|scatter|embedding|memmove|memcpy"),
    ("other elementwise", r"add_kernel|mul_kernel|div_|sub_|lerp|where|clamp|fill|VectorizedLoop|cpu_kernel|binary"),
    ("allocator", r"malloc|free|_int_|unlink_chunk|consolidate"),
    ("dispatch, autograd, refcounts", r"c10::|at::|torch::|std::|dispatch|intrusive|autograd|tls_get"),
    ("kernel (page faults)", r"^\[k\]"),
]


def iterations(exe, case, precision, part, threads, seconds):
    """Enough repetitions of the part for `seconds` of samples (start-up is then a small share)."""
    key = {"wm": "wm_ms", "behavior": "behavior_ms", "train": "train_ms"}[part]
    ms = agent_bench.run_json([exe, "--case", case, "--precision", precision, "--part", part, "--threads",
                               str(threads), "--iters", "1", "--warmup", "1", "--json"])[key]
    return max(3, int(seconds * 1e3 / ms))


def profile(exe, case, precision, part, threads, iters):
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "perf.data")
        subprocess.run(["perf", "record", "-q", "-F", "1999", "-o", data, exe, "--case", case, "--precision",
                        precision, "--part", part, "--threads", str(threads), "--iters", str(iters),
                        "--warmup", "2"], check=True, capture_output=True)
        report = subprocess.run(["perf", "report", "-i", data, "--no-children", "--sort", "symbol", "--stdio",
                                 "-q"], check=True, capture_output=True, text=True).stdout
    shares = collections.Counter()
    top = []
    for line in report.splitlines():
        m = re.match(r"\s*([\d.]+)%\s+(\[[.k]\]\s+.*)", line)
        if not m:
            continue
        pct, sym = float(m.group(1)), m.group(2).strip()
        family = next((f for f, pat in FAMILIES if re.search(pat, sym)), "other")
        shares[family] += pct
        if len(top) < 3:
            top.append((pct, sym[4:].strip()[:48]))
    return shares, top


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="microgrid-cpu,release,microgrid")
    ap.add_argument("--precisions", default="f32,bf16")
    ap.add_argument("--parts", default="wm,behavior")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seconds", type=float, default=8.0, help="time each part this long under perf")
    args = ap.parse_args()
    exe = agent_bench.rust_bench_binary()
    names = {"wm": "world model", "behavior": "imagination + actor-critic", "train": "full update"}
    print(f"threads {args.threads}; share of the part's perf samples by kernel family (the rest: other)\n")
    families = [f for f, _ in FAMILIES]
    print("| case | precision | part | " + " | ".join(families) + " | other | top symbols |")
    print("|---|---|---|" + "---:|" * (len(families) + 1) + "---|")
    for case in args.cases.split(","):
        for precision in args.precisions.split(","):
            for part in args.parts.split(","):
                iters = iterations(exe, case, precision, part, args.threads, args.seconds)
                shares, top = profile(exe, case, precision, part, args.threads, iters)
                cells = " | ".join(f"{shares[f]:.0f} %" for f in families + ["other"])
                tops = "; ".join(f"{s} {p:.0f} %" for p, s in top)
                print(f"| {case} | {precision} | {names[part]} | {cells} | {tops} |", flush=True)


if __name__ == "__main__":
    main()
