"""Steps per second of Python MiniGrid DoorKey on one core, for comparison with the native
environment (`cargo bench -p maps-env --bench steps` runs this and prints both).

The loop matches the Rust bench: uniform random actions, reset when an episode ends, the
observation computed every step (the symbolic view, or a tile-8 RGB render of the full grid
through `RGBImgObsWrapper`). Environments come from `gym.make`, as a user would build them.

    python python/bench_minigrid.py              # table
    python python/bench_minigrid.py --json       # one JSON object per line (for the Rust bench)
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time

import gymnasium as gym
import minigrid  # noqa: F401  (registers the MiniGrid ids)
from minigrid.wrappers import RGBImgObsWrapper

CASES = [  # (size, observation)
    (5, "symbolic"),
    (8, "symbolic"),
    (8, "rgb"),
]


def bench(size: int, obs: str, seconds: float) -> float:
    env = gym.make(f"MiniGrid-DoorKey-{size}x{size}-v0")
    if obs == "rgb":
        env = RGBImgObsWrapper(env, tile_size=8)
    rng = random.Random(0)
    env.reset(seed=0)
    steps, start = 0, time.perf_counter()
    deadline = start + seconds
    while True:
        for _ in range(100):
            _, _, terminated, truncated, _ = env.step(rng.randrange(7))
            if terminated or truncated:
                env.reset()
        steps += 100
        now = time.perf_counter()
        if now >= deadline:
            return steps / (now - start)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=2.0, help="time per case")
    p.add_argument("--json", action="store_true", help="print JSON lines instead of a table")
    args = p.parse_args(argv)
    for size, obs in CASES:
        rate = bench(size, obs, args.seconds)
        env_id = f"MiniGrid-DoorKey-{size}x{size}-v0"
        if args.json:
            print(json.dumps({"env": env_id, "obs": obs, "steps_per_s": rate}), flush=True)
        else:
            print(f"{env_id:28} {obs:9} {rate:12.0f} steps/s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
