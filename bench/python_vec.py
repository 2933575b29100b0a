"""Steps per second of `maps.make_vec` (the Rust-stepped vector env of the Python package)
against `gymnasium.vector.SyncVectorEnv` of the real minigrid 3.2.0 environments, at 1, 16 and
64 environments, in one sitting, and a comparison table (docs/python.md#speed).

Both sides step the same task with the same pre-drawn uniform random actions and NEXT_STEP
autoreset, and return the same batched observations: MicroGrid is `MiniGrid-DoorKey-5x5-v0`
through `ImgObsWrapper` (the symbolic 7x7x3 view), MacroGrid `MiniGrid-DoorKey-8x8-v0` through
`RGBImgObsWrapper` + `ImgObsWrapper` (64x64x3 RGB). Each (task, side, num_envs) is timed for
`--seconds` after a warm-up, the sides alternated `--rounds` times; the best round is reported.
Steps per second count environment steps (one `step` call of n envs is n steps).

    python3 bench/python_vec.py                          # microgrid and macrogrid, 1/16/64 envs
    python3 bench/python_vec.py --seconds 0.5 --rounds 1 --tasks microgrid   # a quick check
"""

import argparse
import time

import gymnasium as gym
import minigrid  # noqa: F401  (registers the MiniGrid ids)
import numpy as np
from gymnasium.vector import SyncVectorEnv
from minigrid.wrappers import ImgObsWrapper, RGBImgObsWrapper

import maps

MINIGRID = {
    "microgrid": lambda: ImgObsWrapper(gym.make("MiniGrid-DoorKey-5x5-v0")),
    "macrogrid": lambda: ImgObsWrapper(RGBImgObsWrapper(gym.make("MiniGrid-DoorKey-8x8-v0"))),
}


def make(side, task, n):
    if side == "maps":
        return maps.make_vec(task, n, seed=0)
    return SyncVectorEnv([MINIGRID[task] for _ in range(n)])


def steps_per_second(envs, seconds, rng):
    """Environment steps per second of `envs` stepped with random actions for `seconds`."""
    n = envs.num_envs
    actions = rng.integers(0, 7, size=(1024, n))
    envs.reset(seed=0)
    for t in range(8):  # warm-up
        envs.step(actions[t])
    calls, start = 0, time.perf_counter()
    while True:
        for _ in range(16):
            envs.step(actions[calls % 1024])
            calls += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return calls * n / elapsed


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", default="microgrid,macrogrid")
    p.add_argument("--envs", default="1,16,64")
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--rounds", type=int, default=3)
    args = p.parse_args()
    rng = np.random.default_rng(0)
    rows = []
    for task in args.tasks.split(","):
        for n in map(int, args.envs.split(",")):
            best = {"maps": 0.0, "minigrid": 0.0}
            envs = {side: make(side, task, n) for side in best}
            for _ in range(args.rounds):
                for side, e in envs.items():
                    best[side] = max(best[side], steps_per_second(e, args.seconds, rng))
            rows.append((task, n, best["maps"], best["minigrid"]))
    print("| task | envs | maps.make_vec steps/s | SyncVectorEnv(minigrid) steps/s | ratio |")
    print("|---|---|---|---|---|")
    for task, n, ours, theirs in rows:
        print(f"| {task} | {n} | {ours:,.0f} | {theirs:,.0f} | {ours / theirs:,.0f}x |")


if __name__ == "__main__":
    main()
