#!/usr/bin/env python3
"""Times one DreamerV2 training update of the thesis' PyTorch port, for comparison with bench/agent_bench.py.

The port is github.com/esteveste/dreamerV2-pytorch, commit f76e6efb902cdc6597ab24dcd9aa9d3077f9e7ab
(2022-07-25, "note"; the newest commit when this bench was written). It is not vendored; get it with

  git clone https://github.com/esteveste/dreamerV2-pytorch /tmp/dreamerv2-port
  git -C /tmp/dreamerv2-port checkout f76e6efb902cdc6597ab24dcd9aa9d3077f9e7ab

and run

  python3 bench/port_bench.py [--port-dir /tmp/dreamerv2-port] [--case release|microgrid|microgrid-cpu|atari]
                              [--threads 1] [--iters 5] [--warmup 2] [--json]
                              [--device cpu|cuda] [--precision f32|fp16|bf16]

It builds the port's own `Agent` (dreamerv2/agent.py: WorldModel, ActorCritic; common/nets.py: RSSM
with the LayerNorm GRUCell under torch.jit.script, ConvEncoder/ConvDecoder in their 'flatten' MLP
mode, MLP heads with DistLayer; common/utils.py: Optimizer with AdamW_tf and clip_grad_norm_) from
dreamerv2/configs.yaml, sections `defaults` then `minigrid`, for a symbolic 7×7×3 observation
flattened to 147 inputs and 7 discrete actions, overriding only these sizes:

  case           RSSM hidden/deter/stoch×classes  encoder  decoder (port layers)     heads   batch×len  horizon
  release        200/200/8×8                       1×50     single Linear (layers 1)  1×100   25×50      15
  microgrid      600/600/32×32                     1×50     1×100 + Linear (layers 2) 1×100   50×50      15
  microgrid-cpu  64/64/8×8                         1×50     1×100 + Linear (layers 2) 1×100   32×50      10

(`release` is exactly the port's `minigrid` config; the port's flatten decoder counts its output
Linear as one of its `layers`.) `atari` is the port's `atari` config unchanged (sections `defaults`
then `atari`: conv encoder/decoder depth 48 on 64×64×3 RGB, RSSM 600/600/32×32, heads 4×400,
batch 50×50, horizon 15) with ALE's full action set of 18, the maps `atari` preset's twin. Everything else keeps the port's values: ELU, GRU update bias -1,
LayerNorm eps 1e-3, Glorot-uniform init, KL balance 0.8, free 0, loss scales kl 1 / discount 5,
clip_rewards tanh, discount 0.99, λ 0.95, one-hot actor with actor_grad reinforce, actor_ent 3e-3,
slow critic (copied every 100 updates), AdamW_tf (eps 1e-5, wd 1e-2) with lr 2e-4 / 4e-5 / 1e-4 and
global-norm clips 100 / 10 / 10 for model / actor / critic.

What is timed (milliseconds, best of --iters after --warmup, f32 on the CPU with torch.set_num_threads;
with --device cuda each timing ends with torch.cuda.synchronize()):
  * wm_ms: the port's next_batch cast (uint8 batch -> float32 tensors) + WorldModel.train (zero_grad,
    loss with preprocess obs/255-0.5, backward, clip, AdamW_tf step, the port's metric .item() calls);
  * behavior_ms: the start states as Agent.train makes them (posterior minus its last step, detached)
    + ActorCritic.train (imagination, λ-returns over the slow critic, actor and critic losses,
    both backwards, both optimizer steps, slow-target bookkeeping), from one fixed posterior;
  * train_ms: next_batch cast + Agent.train, i.e. both, as the port's train_step does per update.
peak_rss_mib is the process's ru_maxrss after all three timings.

Where this deviates from the port's own training loop (dreamerv2/train.py):
  * no environment, replay or DataLoader: one random batch (obs uint8 0..255 in a 147-wide flat
    vector, one-hot actions zeroed at t=0, rewards in {0, 0.5, 1}, terminals ~2% with
    discount = 1 - terminal, done = terminal), cast to float32 as next_batch does;
  * the environment modules are not installed, so the bench puts stubs into sys.modules (never
    editing the port): `gym` (base classes needed only to define common/envs.py's wrappers) and
    `elements` (Until/Counter are unused by the timed code; elements.logger only for GIF summaries);
    dreamerv2/configs.yaml is read with PyYAML (+ the YAML 1.2 float rule ruamel applies) and a small
    elements.Config stand-in (dotted/nested keys merge, lists become tuples);
  * CPU and f32 by default: the port's default is `precision: 16` (CUDA autocast + GradScaler) on
    `device: cuda`, and train.py asserts a GPU; here common.ENABLE_FP16 stays False, so autocast and
    the GradScaler are disabled (the port's own fp32 path). `--device cuda` moves the agent there as
    train.py does (`agnt.to(device)` before `init_optimizers`, torch.backends.cudnn.benchmark = True);
    `--precision fp16` is the port's `precision: 16` (ENABLE_FP16 set after the Agent is built, as
    train.py does: float16 autocast, GradScaler, the batch cast to float16); `--precision bf16` is
    not the port's: the same path with autocast's dtype made bfloat16 (the batch stays float32), to
    set beside maps' `agent.precision = "bf16"`;
  * no logger, no report/video, no policy acting between updates.
"""

import argparse
import contextlib
import json
import os
import re
import resource
import sys
import time
import types
import warnings

CASES = {
    "release": dict(rssm=dict(hidden=200, deter=200, stoch=8, discrete=8), dec_layers=1, batch=25, length=50,
                    horizon=15),
    "microgrid": dict(rssm=dict(hidden=600, deter=600, stoch=32, discrete=32), dec_layers=2, batch=50, length=50,
                      horizon=15),
    "microgrid-cpu": dict(rssm=dict(hidden=64, deter=64, stoch=8, discrete=8), dec_layers=2, batch=32, length=50,
                          horizon=10),
    # The port's own `atari` section, untouched: batch and sizes come from its configs.yaml.
    "atari": dict(section="atari"),
}
OBS_SHAPE = (3, 7, 7)  # the port's FlattenImageObs: C,H,W flattened to 147
ACTIONS = 7
ATARI_OBS_SHAPE = (3, 64, 64)  # the port's conv encoder reads B,T,C,H,W
ATARI_ACTIONS = 18  # ALE's full action set, as the maps atari preset (full_action_space = true)


def install_stubs():
    """Stand-ins for gym and elements, so that the port's `common` and `agent` import without them."""
    if "gym" not in sys.modules:
        gym = types.ModuleType("gym")

        class _Wrapper:
            def __init__(self, env=None):
                self.env = env

        gym.Wrapper = _Wrapper
        gym.ObservationWrapper = type("ObservationWrapper", (_Wrapper,), {})
        gym.core = types.ModuleType("gym.core")
        gym.core.ObservationWrapper = gym.ObservationWrapper
        gym.core.Wrapper = _Wrapper
        gym.spaces = types.ModuleType("gym.spaces")
        sys.modules.update({"gym": gym, "gym.core": gym.core, "gym.spaces": gym.spaces})
    if "elements" not in sys.modules:
        elements = types.ModuleType("elements")

        class Until:
            def __init__(self, until):
                self._until = until

            def __call__(self, step):
                return bool(self._until) and step < self._until

        elements.Until = Until
        elements.logger = types.ModuleType("elements.logger")
        sys.modules.update({"elements": elements, "elements.logger": elements.logger})


class Config(dict):
    """The parts of elements.Config the port uses: attribute access, nested update by dotted keys."""

    def __getattr__(self, name):
        try:
            return self[name]
        except KeyError as e:
            raise AttributeError(name) from e

    def update(self, other):
        for key, value in _flatten(other):
            *parents, leaf = key.split(".")
            node = self
            for p in parents:
                node = node[p]
            node[leaf] = _freeze(value)
        return self


def _flatten(d, prefix=""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _flatten(v, prefix + k + ".")
        else:
            yield prefix + k, v


def _freeze(v):
    if isinstance(v, dict):
        return Config({k: _freeze(x) for k, x in v.items()})
    if isinstance(v, list):
        return tuple(_freeze(x) for x in v)
    return v


def load_config(port_dir, case):
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    # ruamel (the port's loader) reads YAML 1.2, where 2e-4 is a float; PyYAML's 1.1 needs a dot.
    Loader.add_implicit_resolver("tag:yaml.org,2002:float", re.compile(
        r"^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?|[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)"
        r"|\.[0-9_]+(?:[eE][-+][0-9]+)?|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"), list("-+0123456789."))
    with open(os.path.join(port_dir, "dreamerv2", "configs.yaml")) as f:
        configs = yaml.load(f, Loader=Loader)
    config = _freeze(configs["defaults"])
    spec = CASES[case]
    if spec.get("section") == "atari":
        config.update(configs["atari"])
        config.update({"device": "cpu"})
        return config
    config.update(configs["minigrid"])
    config.update({
        "rssm": spec["rssm"],
        "encoder": {"layers": 1, "units": 50, "keys": ["flatten"]},
        "decoder": {"layers": spec["dec_layers"], "units": 100, "keys": ["flatten"]},
        "reward_head": {"layers": 1, "units": 100},
        "discount_head": {"layers": 1, "units": 100},
        "actor": {"layers": 1, "units": 100},
        "critic": {"layers": 1, "units": 100},
        "dataset": {"batch": spec["batch"], "length": spec["length"]},
        "imag_horizon": spec["horizon"],
        "image_size": [7, 7],
        "grayscale": False,
        "device": "cpu",
    })
    return config


def shapes(case):
    """(observation shape of one step, number of actions) of a case."""
    import numpy as np
    if CASES[case].get("section") == "atari":
        return ATARI_OBS_SHAPE, ATARI_ACTIONS
    return (int(np.prod(OBS_SHAPE)),), ACTIONS


def build(port_dir, case, device="cpu", precision="f32"):
    """The port's Agent and a function that makes its float batch from a fixed uint8 batch."""
    import numpy as np
    import torch
    install_stubs()
    for p in (os.path.join(port_dir, "dreamerv2"), port_dir):  # as train.py's sys.path.append
        if p not in sys.path:
            sys.path.insert(0, p)
    warnings.filterwarnings("ignore", category=FutureWarning)  # torch.cuda.amp.* deprecation notices
    warnings.filterwarnings("ignore", category=UserWarning)
    with contextlib.redirect_stdout(sys.stderr):  # the port prints "Init optimizer - ..."
        import common
        import agent
        common.ENABLE_FP16 = False
        config = load_config(port_dir, case)
        obs_shape, actions = shapes(case)
        torch.manual_seed(0)
        np.random.seed(0)
        agnt = agent.Agent(config, None, types.SimpleNamespace(n=actions), 0)  # lazy layers built here
        if device == "cuda":
            torch.backends.cudnn.benchmark = True  # as train.py
            if precision in ("fp16", "bf16"):
                common.ENABLE_FP16 = True  # as train.py for `precision: 16`, after the Agent is built
            if precision == "bf16":
                # Not the port's: its autocast calls (torch.cuda.amp.autocast(enabled=...)) made bfloat16.
                torch.cuda.amp.autocast = lambda enabled=True, **kw: torch.autocast(
                    "cuda", dtype=torch.bfloat16, enabled=enabled)
            agnt = agnt.to(device)
        agnt.init_optimizers()

    b, t = config.dataset["batch"], config.dataset["length"]
    # train.py's next_batch casts to float16 with `precision: 16`; bf16 autocast takes float32.
    dtype = torch.float16 if precision == "fp16" else torch.float32
    rng = np.random.default_rng(0)
    is_first = np.zeros([b, t], np.float32)
    is_first[:, 0] = 1
    action = np.eye(actions, dtype=np.float32)[rng.integers(0, actions, size=[b, t])] * (1 - is_first)[..., None]
    terminal = (rng.integers(0, 50, size=[b, t]) == 0).astype(np.float32)
    raw = {"image": torch.from_numpy(rng.integers(0, 256, size=[b, t, *obs_shape], dtype=np.uint8)),
           "action": torch.from_numpy(action),
           "reward": torch.from_numpy((rng.integers(0, 3, size=[b, t]) * 0.5).astype(np.float32)),
           "discount": torch.from_numpy(1 - terminal),
           "done": torch.from_numpy(terminal)}

    def next_batch():  # train.py's next_batch: every key to the device and the compute dtype
        return {k: v.to(device=device, dtype=dtype) for k, v in raw.items()}

    return agnt, config, next_batch


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--port-dir", default="/tmp/dreamerv2-port")
    ap.add_argument("--case", default="release", choices=sorted(CASES))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--iters", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--json", action="store_true", help="print only the JSON line")
    ap.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    ap.add_argument("--precision", default="f32", choices=["f32", "fp16", "bf16"],
                    help="fp16: the port's `precision: 16`; bf16: its autocast made bfloat16 (CUDA only)")
    args = ap.parse_args()
    if args.precision != "f32" and args.device != "cuda":
        raise SystemExit("port_bench: the port's mixed precision is CUDA autocast; use --device cuda")
    if not os.path.isfile(os.path.join(args.port_dir, "dreamerv2", "agent.py")):
        raise SystemExit(f"port_bench: no port at {args.port_dir}; "
                         "git clone https://github.com/esteveste/dreamerV2-pytorch " + args.port_dir)
    import torch
    torch.set_num_threads(args.threads)
    agnt, config, next_batch = build(args.port_dir, args.case, args.device, args.precision)
    sync = torch.cuda.synchronize if args.device == "cuda" else (lambda: None)
    wm, behavior = agnt.wm, agnt._task_behavior
    reward_fn = lambda f, s, a: wm.heads["reward"](f).mode  # as in Agent.train

    def wm_update():
        _, outputs, _ = wm.train(next_batch())
        return outputs

    def behavior_update(outputs):
        start = {k: v[:, :-1].detach() for k, v in outputs["post"].items()}  # Agent.train, pred_discount
        behavior.train(wm, start, reward_fn)

    def train_update():
        agnt.train(next_batch())

    def timed(f):
        for _ in range(args.warmup):
            f()
        sync()
        samples = []
        for _ in range(args.iters):
            t0 = time.perf_counter()
            f()
            sync()
            samples.append((time.perf_counter() - t0) * 1e3)
        return min(samples)

    with contextlib.redirect_stdout(sys.stderr):
        outputs = wm_update()
        wm_ms = timed(wm_update)
        behavior_ms = timed(lambda: behavior_update(outputs))
        train_ms = timed(train_update)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    row = {"impl": "port", "case": args.case, "precision": args.precision, "wm_ms": wm_ms, "behavior_ms": behavior_ms,
           "train_ms": train_ms, "peak_rss_mib": rss}
    if not args.json:
        params = sum(p.numel() for p in agnt.parameters())
        print(f"port_bench: {args.case}, {args.device} {args.precision}, threads {args.threads}, best of {args.iters} after {args.warmup} warm-up, "
              f"batch {config.dataset['batch']}x{config.dataset['length']}, horizon {config.imag_horizon}, "
              f"{params} parameters (incl. slow critic)\n"
              f"  world model {wm_ms:.1f} ms, imagination + actor-critic {behavior_ms:.1f} ms, "
              f"full update {train_ms:.1f} ms, peak RSS {rss:.0f} MiB", file=sys.stderr)
    print(json.dumps(row))


if __name__ == "__main__":
    main()
