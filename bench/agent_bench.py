#!/usr/bin/env python3
"""Times the same DreamerV2 update in maps (Rust, tch) and in PyTorch, side by side.

For each case (microgrid-cpu, microgrid, release, macrogrid, macrogrid-cpu, macrogrid-cpu-5x5)
and precision (f32, bf16) it runs, each in its own process so that peak RSS is per case:
  * the PyTorch implementation of python/dreamer_reference.py with a Keras-style Adam built
    from torch._foreach ops (bf16: torch.autocast on the CPU);
  * the Rust bench, crates/maps-agent/benches/update.rs (`--json`),
and prints milliseconds per world-model update, imagination + actor-critic update and full
training update, the speed-up, and the peak RSS of each process.

  python3 bench/agent_bench.py [--cases microgrid-cpu,microgrid,release,macrogrid,macrogrid-cpu,macrogrid-cpu-5x5]
                               [--precisions f32,bf16] [--threads 2] [--iters 5] [--warmup 2]

Needs the full torch install (python/install_torch.sh) and builds the Rust bench in the
bench profile the first time (`cargo bench --no-run`).
"""

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

# DreamerV2's convolutions (the macrogrid and atari presets): depth 48, stride 2 each, the
# decoder from a 1x1 image of 32 * 48 channels.
DREAMER_ENCODER = dict(conv_depth=48, conv_kernels=[4, 4, 4, 4], conv_strides=[2, 2, 2, 2])
DREAMER_DECODER = dict(conv_depth=48, conv_kernels=[5, 5, 6, 6], conv_strides=[2, 2, 2, 2], conv_start_size=1,
                       conv_start_channels=0)

# Mirrors cases() in crates/maps-agent/benches/update.rs and the presets they name. `conv`
# cases take their layers from `enc_conv` / `dec_conv` (DreamerV2's when absent).
CASES = {
    "microgrid-cpu": dict(batch=32, length=50, obs_shape=[7, 7, 3], kind="mlp",
                          rssm=dict(hidden=64, deter=64, stoch=8, classes=8), enc=(1, 50), dec=(1, 100),
                          heads=(1, 100), clip=(100, 100, 100), horizon=10),
    "microgrid": dict(batch=50, length=50, obs_shape=[7, 7, 3], kind="mlp",
                      rssm=dict(hidden=600, deter=600, stoch=32, classes=32), enc=(1, 50), dec=(1, 100),
                      heads=(1, 100), clip=(100, 100, 100)),
    "release": dict(batch=25, length=50, obs_shape=[7, 7, 3], kind="mlp",
                    rssm=dict(hidden=200, deter=200, stoch=8, classes=8), enc=(1, 50), dec=(0, 100),
                    heads=(1, 100), clip=(100, 10, 10)),
    "macrogrid": dict(batch=4, length=50, obs_shape=[64, 64, 3], kind="conv",
                      rssm=dict(hidden=600, deter=600, stoch=32, classes=32), enc=(1, 50), dec=(1, 100),
                      heads=(4, 400), clip=(100, 100, 100)),
    # configs/presets/macrogrid-cpu.toml: tile layers (kernel = stride = 8), the decoder from an
    # 8x8 image of 16 channels through a 1x1 transposed conv; RSSM 64/64/8x8, heads 1x100.
    "macrogrid-cpu": dict(batch=16, length=50, obs_shape=[64, 64, 3], kind="conv",
                          rssm=dict(hidden=64, deter=64, stoch=8, classes=8), enc=(1, 50), dec=(1, 100),
                          enc_conv=dict(conv_depth=16, conv_kernels=[8], conv_strides=[8]),
                          dec_conv=dict(conv_depth=16, conv_kernels=[1, 8], conv_strides=[1, 8], conv_start_size=8,
                                        conv_start_channels=16),
                          heads=(1, 100), clip=(100, 100, 100), horizon=15),
}
# The same network at the preset's own task, DoorKey-5x5 in MacroGrid's render: 40x40 frames,
# the decoder from a 5x5 image (the preset derives it: conv_start_size = 0).
CASES["macrogrid-cpu-5x5"] = dict(CASES["macrogrid-cpu"], obs_shape=[40, 40, 3],
                                  dec_conv=dict(CASES["macrogrid-cpu"]["dec_conv"], conv_start_size=5))


def reference_config(case):
    sys.path.insert(0, os.path.join(ROOT, "python"))
    import dreamer_reference as ref
    spec = CASES[case]
    c = ref.base_config()
    c["actions"] = 7
    c["obs_shape"] = spec["obs_shape"]
    c["rssm"] = dict(spec["rssm"], layer_norm_eps=1e-3)
    c["encoder"] = {"kind": spec["kind"], "mlp_layers": spec["enc"][0], "mlp_units": spec["enc"][1],
                    **spec.get("enc_conv", DREAMER_ENCODER)}
    c["decoder"] = {"mlp_layers": spec["dec"][0], "mlp_units": spec["dec"][1],
                    **spec.get("dec_conv", DREAMER_DECODER)}
    c["heads"] = {"layers": spec["heads"][0], "units": spec["heads"][1]}
    c["behavior"] = {"horizon": spec.get("horizon", 15), "lambda": 0.95, "actor_entropy": 3e-3, "actor_alignment": "release"}
    return ref, c, spec


class KerasAdam:
    """maps' optimizer in PyTorch: global-norm clip, decoupled decay, Keras-style epsilon."""

    def __init__(self, params, lr, clip, eps=1e-5, wd=1e-2):
        import torch
        self.torch = torch
        self.params = list(params)
        self.m = [torch.zeros_like(p) for p in self.params]
        self.v = [torch.zeros_like(p) for p in self.params]
        self.lr, self.clip, self.eps, self.wd, self.t = lr, clip, eps, wd, 0

    def zero_grad(self):
        for p in self.params:
            p.grad = None

    def step(self):
        torch = self.torch
        with torch.no_grad():
            params = [p for p in self.params if p.grad is not None]
            idx = [i for i, p in enumerate(self.params) if p.grad is not None]
            grads = [p.grad for p in params]
            m, v = [self.m[i] for i in idx], [self.v[i] for i in idx]
            norm = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads)))
            scale = torch.clamp(self.clip / norm, max=1.0)
            torch._foreach_mul_(grads, scale)
            self.t += 1
            lr_t = self.lr * math.sqrt(1 - 0.999 ** self.t) / (1 - 0.9 ** self.t)
            torch._foreach_mul_(params, 1 - self.wd * self.lr)
            torch._foreach_mul_(m, 0.9)
            torch._foreach_add_(m, grads, alpha=0.1)
            torch._foreach_mul_(v, 0.999)
            torch._foreach_addcmul_(v, grads, grads, value=0.001)
            denom = torch._foreach_sqrt(v)
            torch._foreach_add_(denom, self.eps)
            torch._foreach_addcdiv_(params, m, denom, value=-lr_t)
            return norm.item()


def reference_update(case, precision):
    """The PyTorch update of `case`: (world-model update → imagination starts, behaviour update)."""
    import numpy as np
    import torch
    ref, c, spec = reference_config(case)
    gen = torch.Generator().manual_seed(0)
    wm = ref.WorldModel(c, gen)
    ac = ref.ActorCritic(c, gen)
    clip_m, clip_a, clip_c = spec["clip"]
    model_opt = KerasAdam(wm.parameters(), 2e-4, clip_m)
    actor_opt = KerasAdam(ac.actor.parameters(), 4e-5, clip_a)
    critic_opt = KerasAdam(ac.critic.parameters(), 1e-4, clip_c)
    b, t, s, h = spec["batch"], spec["length"], c["rssm"]["stoch"], c["behavior"]["horizon"]
    rng = np.random.default_rng(0)
    is_first = torch.zeros(b, t)
    is_first[:, 0] = 1
    action = torch.nn.functional.one_hot(torch.from_numpy(rng.integers(0, 7, size=[b, t])), 7).float()
    batch = {"obs": torch.from_numpy(rng.integers(0, 256, size=[b, t, *spec["obs_shape"]], dtype=np.uint8)),
             "action": action * (1 - is_first).unsqueeze(-1),
             "reward": torch.from_numpy((rng.integers(0, 3, size=[b, t]) * 0.5).astype(np.float32)),
             "is_first": is_first,
             "is_terminal": torch.from_numpy((rng.integers(0, 50, size=[b, t]) == 0).astype(np.float32))}
    n = b * (t - 1)
    autocast = (lambda: torch.autocast("cpu", dtype=torch.bfloat16)) if precision == "bf16" else (
        lambda: torch.autocast("cpu", enabled=False))

    def wm_update():
        model_opt.zero_grad()
        with autocast():
            out = wm.loss(batch, torch.rand(t, b, s))
        out["loss"].backward()
        model_opt.step()
        post = out["post"]
        start = (post["stoch"][:-1].transpose(0, 1).reshape(n, -1).detach().float(),
                 post["deter"][:-1].transpose(0, 1).reshape(n, -1).detach().float(),
                 batch["is_terminal"][:, :-1].reshape(n))
        out["loss"].item()
        return start

    def behavior_update(start):
        actor_opt.zero_grad()
        critic_opt.zero_grad()
        with autocast():
            beh = ref.behavior_losses(wm, ac, c, start[0], start[1], start[2], torch.rand(h, n), torch.rand(h, n, s))
        beh["actor_loss"].backward()
        beh["critic_loss"].backward()
        actor_opt.step()
        critic_opt.step()
        beh["actor_loss"].item()

    return wm_update, behavior_update


def torch_worker(case, precision, threads, warmup, iters):
    import torch
    torch.set_num_threads(threads)
    wm_update, behavior_update = reference_update(case, precision)

    def timed(f):
        for _ in range(warmup):
            f()
        samples = []
        for _ in range(iters):
            t0 = time.perf_counter()
            f()
            samples.append((time.perf_counter() - t0) * 1e3)
        return min(samples)

    start = wm_update()
    wm_ms = timed(wm_update)
    behavior_ms = timed(lambda: behavior_update(start))
    train_ms = timed(lambda: behavior_update(wm_update()))
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps({"impl": "torch", "case": case, "precision": precision, "wm_ms": wm_ms,
                      "behavior_ms": behavior_ms, "train_ms": train_ms, "peak_rss_mib": rss}))


def rust_bench_binary():
    out = subprocess.run(["cargo", "bench", "-p", "maps-agent", "--bench", "update", "--no-run",
                          "--message-format=json"], cwd=ROOT, check=True, capture_output=True, text=True).stdout
    for line in out.splitlines():
        msg = json.loads(line)
        if msg.get("reason") == "compiler-artifact" and msg.get("target", {}).get("name") == "update" and msg.get(
                "executable"):
            return msg["executable"]
    raise SystemExit("agent_bench: cannot find the Rust bench executable")


def run_json(cmd):
    out = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def best_of(a, b):
    """Per-field minimum of two measurements (times and peak RSS)."""
    if a is None:
        return b
    return {k: (min(a[k], b[k]) if isinstance(a[k], float) else a[k]) for k in a}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", default="microgrid-cpu,microgrid,release,macrogrid,macrogrid-cpu,macrogrid-cpu-5x5")
    ap.add_argument("--precisions", default="f32,bf16")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--iters", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=2,
                    help="alternate the two implementations this many times and keep each one's best")
    ap.add_argument("--worker", nargs=2, metavar=("CASE", "PRECISION"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        torch_worker(args.worker[0], args.worker[1], args.threads, args.warmup, args.iters)
        return
    exe = rust_bench_binary()
    common = ["--threads", str(args.threads), "--iters", str(args.iters), "--warmup", str(args.warmup)]
    rows = []
    for case in args.cases.split(","):
        for precision in args.precisions.split(","):
            py, rs = None, None
            for _ in range(args.rounds):
                py = best_of(py, run_json([sys.executable, __file__, "--worker", case, precision] + common))
                rs = best_of(rs, run_json([exe, "--case", case, "--precision", precision, "--json"] + common))
            rows.append((case, precision, py, rs))
            print(f"agent_bench: {json.dumps(py)}\nagent_bench: {json.dumps(rs)}", file=sys.stderr, flush=True)
    print(f"threads {args.threads}, best of {args.iters} after {args.warmup} warm-up, best of {args.rounds} rounds; ms per update "
          f"(speed-up = torch f32 / maps), peak RSS MiB\n")
    print("| case | precision | part | PyTorch ms | maps ms | speed-up vs torch f32 | speed-up vs torch same precision |")
    print("|---|---|---|---:|---:|---:|---:|")
    base = {(c, "f32"): py for c, p, py, rs in rows if p == "f32"}
    for case, precision, py, rs in rows:
        ref32 = base.get((case, "f32"), py)
        for part, key in (("world model", "wm_ms"), ("imagination + actor-critic", "behavior_ms"),
                          ("full update", "train_ms")):
            print(f"| {case} | {precision} | {part} | {py[key]:.1f} | {rs[key]:.1f} | "
                  f"{ref32[key] / rs[key]:.2f}× | {py[key] / rs[key]:.2f}× |")
    print("\n| case | precision | PyTorch peak RSS MiB | maps peak RSS MiB |")
    print("|---|---|---:|---:|")
    for case, precision, py, rs in rows:
        print(f"| {case} | {precision} | {py['peak_rss_mib']:.0f} | {rs['peak_rss_mib']:.0f} |")


if __name__ == "__main__":
    main()
