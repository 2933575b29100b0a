#!/usr/bin/env python3
"""The roofline of one DreamerV2 update: for each part (world model, imagination +
actor-critic, full update) and size, the FLOPs counted from the shapes of every matrix
product (convolutions as the products they are), the GFLOP/s maps and PyTorch achieve, and the
share of the GEMM ceiling measured at those same shapes in the same sitting, f32 and bf16.

    python3 bench/roofline.py [--cases microgrid-cpu,release,microgrid,macrogrid-cpu,macrogrid-cpu-5x5]
                              [--precisions f32,bf16] [--threads 1] [--iters 5] [--warmup 2]

--cases takes any case of bench/agent_bench.py (macrogrid's DreamerV2 convolutions too, slowly).

How the figures are made:
  * FLOPs: the PyTorch update of bench/agent_bench.py (python/dreamer_reference.py, the dense
    maths as the thesis port writes it) runs once under a dispatch mode that records every
    `mm`/`addmm`/`bmm` of the forward and backward passes with its shape (2·m·k·n each).
    A convolution (`convolution`, `convolution_backward`) counts as the matrix products it is
    im2col-style (`conv_products`): with P output positions, K = C_in·k·k and C = C_out, the
    forward P×K×C, the input's gradient P×C×K and the weight's K×P×C; a transposed one is the
    same with P its input positions, K = C_out·k·k and C = C_in, forward P×C×K. Where the
    kernel equals the stride (the macrogrid-cpu tile layers) these are exactly the products
    over tiles maps runs; for overlapping kernels the im2col / col2im copies are not counted.
    Elementwise work is not counted. maps computes the same products except those it skips
    (the one-hot columns read by an embedding bag in imagination), so its GFLOP/s is "useful
    GFLOP/s" of the same maths.
  * GEMM ceiling: every distinct (m, k, n) recorded, the convolutions' included, is timed alone
    as `torch.mm` at the part's precision and thread count (libtorch of the same wheel, same
    process); the ceiling time of a part is the sum over its products of count × that time. "share" is ceiling time / the
    part's measured time: 100 % would be an update that does nothing but its products, each as
    fast as alone.
  * Times: the Rust bench (crates/maps-agent/benches/update.rs --json), the PyTorch worker of
    agent_bench.py (python/dreamer_reference.py) and, in f32 when --port-dir holds it, the
    thesis' own port (bench/port_bench.py, for the cases it has), each case in fresh processes,
    best of --iters.
  * --rounds R (R > 1): the ceiling and maps' times again, R times in all, alternated (the
    ceiling's worker, then maps' bench, in adjacent processes), and a table of maps' share
    round by round. On a shared host whose speed drifts by a third within minutes, a share of
    one ceiling and one time measured minutes apart measures the drift as much as the code;
    the median of adjacent pairs does not.
"""

import statistics

import argparse
import collections
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import agent_bench  # noqa: E402
import port_bench  # noqa: E402

PARTS = (("world model", "wm_ms"), ("imagination + actor-critic", "behavior_ms"), ("full update", "train_ms"))


def conv_products(x_shape, w_shape, out_shape, transposed, which):
    """The matrix products (m, k, n) of a convolution, im2col-style: `which` is "forward" or,
    for `convolution_backward`, the gradients it makes ("input", "weight")."""
    n_img = x_shape[0]
    if transposed:
        # x [N, C_in, H, W], w [C_in, C_out, kh, kw]: input cells [P, C_in] times w [C_in, K].
        p, k, c = n_img * x_shape[2] * x_shape[3], w_shape[1] * w_shape[2] * w_shape[3], w_shape[0]
        return {"forward": (p, c, k), "input": (p, k, c), "weight": (c, p, k)}[which]
    # x [N, C_in, H, W], w [C_out, C_in, kh, kw]: patches [P, K] times wᵀ [K, C_out].
    p, k, c = n_img * out_shape[2] * out_shape[3], w_shape[1] * w_shape[2] * w_shape[3], w_shape[0]
    return {"forward": (p, k, c), "input": (p, c, k), "weight": (k, p, c)}[which]


def record_products(case, precision):
    """{part key: Counter of (m, k, n) → count} for one world-model and one behaviour update."""
    import torch
    from torch.utils._python_dispatch import TorchDispatchMode

    aten = torch.ops.aten

    class Products(TorchDispatchMode):
        def __init__(self):
            super().__init__()
            self.shapes = collections.Counter()

        def __torch_dispatch__(self, func, types, args=(), kwargs=None):
            kwargs = kwargs or {}
            packet = getattr(func, "overloadpacket", None)
            if packet in (aten.mm, aten.addmm):
                a, b = (args[0], args[1]) if packet is aten.mm else (args[1], args[2])
                self.shapes[(a.shape[0], a.shape[1], b.shape[1])] += 1
            elif packet is aten.bmm:
                a, b = args[0], args[1]
                for _ in range(a.shape[0]):
                    self.shapes[(a.shape[1], a.shape[2], b.shape[2])] += 1
            elif packet is aten.convolution:
                # (input, weight, bias, stride, padding, dilation, transposed, output_padding, groups)
                out = func(*args, **kwargs)
                assert args[8] == 1, "grouped convolutions are not counted"
                self.shapes[conv_products(args[0].shape, args[1].shape, out.shape, args[6], "forward")] += 1
                return out
            elif packet is aten.convolution_backward:
                # (grad_output, input, weight, bias_sizes, stride, padding, dilation, transposed,
                #  output_padding, groups, output_mask)
                g, x, w, transposed, mask = args[0], args[1], args[2], args[7], args[10]
                assert args[9] == 1, "grouped convolutions are not counted"
                for which, wanted in (("input", mask[0]), ("weight", mask[1])):
                    if wanted:
                        self.shapes[conv_products(x.shape, w.shape, g.shape, transposed, which)] += 1
            return func(*args, **kwargs)

    wm_update, behavior_update = agent_bench.reference_update(case, precision)
    start = wm_update()
    out = {}
    with Products() as p:
        start = wm_update()
    out["wm_ms"] = p.shapes
    with Products() as p:
        behavior_update(start)
    out["behavior_ms"] = p.shapes
    out["train_ms"] = out["wm_ms"] + out["behavior_ms"]
    return out


def gemm_seconds(shape, precision, reps):
    """Best time of one `torch.mm` of shape (m, k, n) at the precision."""
    import torch
    m, k, n = shape
    dtype = torch.bfloat16 if precision == "bf16" else torch.float32
    a = torch.randn(m, k).to(dtype)
    b = torch.randn(k, n).to(dtype)
    # Small products are timed in loops long enough for the clock.
    inner = max(1, int(2e7 / max(1, 2 * m * k * n)))
    inner = min(inner, 2000)
    torch.mm(a, b)
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(inner):
            torch.mm(a, b)
        best = min(best, (time.perf_counter() - t0) / inner)
    return best


def flops(shapes):
    return sum(2 * m * k * n * c for (m, k, n), c in shapes.items())


def worker(case, precision, threads, reps):
    """Prints one JSON line: per part, GFLOP, the GEMM-ceiling ms and the heaviest shapes."""
    import torch
    torch.set_num_threads(threads)
    parts = record_products(case, precision)
    cache = {}
    result = {"case": case, "precision": precision}
    for key, shapes in parts.items():
        for s in shapes:
            if s not in cache:
                cache[s] = gemm_seconds(s, precision, reps)
        ceiling = sum(cache[s] * c for s, c in shapes.items())
        heavy = sorted(shapes.items(), key=lambda sc: -cache[sc[0]] * sc[1])[:4]
        result[key] = {
            "gflop": flops(shapes) / 1e9,
            "products": sum(shapes.values()),
            "ceiling_ms": ceiling * 1e3,
            "heaviest": [{"shape": list(s), "count": c, "ms": cache[s] * c * 1e3,
                          "gflops": 2 * s[0] * s[1] * s[2] / cache[s] / 1e9} for s, c in heavy],
        }
    print(json.dumps(result))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="microgrid-cpu,release,microgrid,macrogrid-cpu,macrogrid-cpu-5x5")
    ap.add_argument("--precisions", default="f32,bf16")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--iters", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=1,
                    help="time the ceiling and maps this many times, alternated, and print the share of each round")
    ap.add_argument("--port-dir", default="/tmp/dreamerv2-port",
                    help="the thesis' PyTorch port (bench/port_bench.py); its f32 times join the table when it is there")
    ap.add_argument("--worker", nargs=2, metavar=("CASE", "PRECISION"), help=argparse.SUPPRESS)
    ap.add_argument("--from-log", metavar="FILE",
                    help="print the tables from the `roofline:` lines an earlier run wrote to stderr")
    args = ap.parse_args()
    if args.worker:
        worker(args.worker[0], args.worker[1], args.threads, args.iters)
        return
    if args.from_log:
        lines = [json.loads(l.split("roofline: ", 1)[1]) for l in open(args.from_log) if l.startswith("roofline: ")]
        rows = [tuple(lines[i:i + 4]) for i in range(0, len(lines) - 3, 4)]
        print_tables([(r[0]["case"], r[0]["precision"], *r) for r in rows], args.threads, args.iters, args.warmup)
        return
    for case in args.cases.split(","):
        if case not in agent_bench.CASES:
            raise SystemExit(f"roofline: unknown case {case!r}; cases: " + ", ".join(agent_bench.CASES))
    exe = agent_bench.rust_bench_binary()
    common = ["--threads", str(args.threads), "--iters", str(args.iters), "--warmup", str(args.warmup)]
    rows, rounds = [], []
    for case in args.cases.split(","):
        for precision in args.precisions.split(","):
            roof_cmd = [sys.executable, __file__, "--worker", case, precision,
                        "--threads", str(args.threads), "--iters", str(args.iters)]
            rs_cmd = [exe, "--case", case, "--precision", precision, "--json"] + common
            roof = agent_bench.run_json(roof_cmd)
            py = agent_bench.run_json([sys.executable, agent_bench.__file__, "--worker", case, precision] + common)
            rs = agent_bench.run_json(rs_cmd)
            port = None
            if precision == "f32" and os.path.isdir(args.port_dir) and case in port_bench.CASES:
                port = agent_bench.run_json([sys.executable, os.path.join(HERE, "port_bench.py"), "--port-dir",
                                             args.port_dir, "--case", case, "--json"] + common)
            rows.append((case, precision, roof, py, rs, port))
            for r in (roof, py, rs, port):
                print(f"roofline: {json.dumps(r)}", file=sys.stderr, flush=True)
            pairs = [(roof, rs)]
            for _ in range(args.rounds - 1):
                pairs.append((agent_bench.run_json(roof_cmd), agent_bench.run_json(rs_cmd)))
                print(f"roofline-round: {json.dumps(pairs[-1])}", file=sys.stderr, flush=True)
            rounds.append((case, precision, pairs))
    print_tables(rows, args.threads, args.iters, args.warmup)
    if args.rounds > 1:
        print_rounds(rounds)


def print_rounds(rounds):
    """maps' share of the ceiling, round by round: each round a ceiling and a time measured
    in adjacent processes."""
    print("\nmaps' share of the GEMM ceiling, round by round (the ceiling's worker and maps' bench "
          "alternated; best against best: the lowest ceiling over the lowest time):\n")
    print("| case | precision | part | rounds | ceiling ms, min–max | maps ms, min–max | "
          "share, median | share, min–max | best against best |")
    print("|---|---|---|---:|---|---|---:|---|---:|")
    for case, precision, pairs in rounds:
        for part, key in PARTS:
            ceil = [roof[key]["ceiling_ms"] for roof, _ in pairs]
            maps = [rs[key] for _, rs in pairs]
            share = [c / m for c, m in zip(ceil, maps)]
            print(f"| {case} | {precision} | {part} | {len(pairs)} | {min(ceil):.1f}–{max(ceil):.1f} | "
                  f"{min(maps):.1f}–{max(maps):.1f} | {statistics.median(share):.0%} | "
                  f"{min(share):.0%}–{max(share):.0%} | {min(ceil) / min(maps):.0%} |")


def print_tables(rows, threads, iters, warmup):
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
    print(f"{cpu}, threads {threads}, best of {iters} after {warmup} warm-up; "
          f"GEMM ceiling = Σ products timed alone at their shapes\n")
    print("| case | precision | part | GFLOP / update | GEMM ceiling ms | PyTorch ms | PyTorch GFLOP/s | "
          "PyTorch share | maps ms | maps GFLOP/s | maps share | maps vs PyTorch | thesis port ms | maps vs port |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for case, precision, roof, py, rs, port in rows:
        for part, key in PARTS:
            r = roof[key]
            g, ceil = r["gflop"], r["ceiling_ms"]
            vs_port = f"{port[key]:.1f} | {port[key] / rs[key]:.2f}×" if port else "— | —"
            print(f"| {case} | {precision} | {part} | {g:.3f} | {ceil:.1f} | {py[key]:.1f} | {g / py[key] * 1e3:.1f} | "
                  f"{ceil / py[key]:.0%} | {rs[key]:.1f} | {g / rs[key] * 1e3:.1f} | {ceil / rs[key]:.0%} | "
                  f"{py[key] / rs[key]:.2f}× | {vs_port} |")
    print("\nThe products that take most of each part's GEMM ceiling (m × k × n, count per update, "
          "ceiling ms, GFLOP/s alone):\n")
    print("| case | precision | part | heaviest products |")
    print("|---|---|---|---|")
    for case, precision, roof, *_ in rows:
        for part, key in PARTS[:2]:
            heavy = "; ".join(f"{h['shape'][0]}×{h['shape'][1]}×{h['shape'][2]} ×{h['count']}: "
                              f"{h['ms']:.1f} ms at {h['gflops']:.0f}" for h in roof[key]["heaviest"])
            print(f"| {case} | {precision} | {part} | {heavy} |")


if __name__ == "__main__":
    main()
