"""The ale-py side of the Atari throughput benchmark (crates/maps-gym/examples/bench_gym.rs
runs it in the same run and prints the table; docs/atari.md has the figures).

Measures agent steps per second (one step = `frameskip` emulator frames) with DreamerV2's
settings (sticky actions 0.25, up to 30 no-op starts, max-pool of the last two frames):

* `raw`: one ALE interface stepped in-process, doing exactly the emulator work of one bridge
  step (`frameskip` `act` calls, two screen grabs, the max-pool) and nothing else: no resize,
  no pipes. The bridge's single-core overhead is measured against this.
* `vector-N`: ale-py's own C++ vector env (`AtariVectorEnv`, N envs on N threads) with the
  same settings, resizing to the same size inside C++.

Prints one JSON object per measurement on stdout: wall-clock agent steps per second and CPU
microseconds per agent step (all threads; on a machine shared with other work the CPU time is
the steadier figure).

Usage: python3 python/bench_atari.py --game space_invaders --steps 4000 --envs 1,2,4
"""

import argparse
import json
import time

import ale_py
import gymnasium as gym
import numpy as np
from ale_py.vector_env import AtariVectorEnv

gym.register_envs(ale_py)


def cpu_seconds():
    """CPU time of this process so far: every thread, user and system."""
    return time.process_time()


def bench_raw(game_id, steps, frameskip, grayscale, seed):
    env = gym.make(
        game_id,
        frameskip=1,
        repeat_action_probability=0.25,
        full_action_space=True,
        obs_type="grayscale" if grayscale else "rgb",
    )
    env.reset(seed=seed)
    ale = env.unwrapped.ale
    action_set = env.unwrapped._action_set
    grab = ale.getScreenGrayscale if grayscale else ale.getScreenRGB
    height, width = ale.getScreenDims()
    shape = (height, width) if grayscale else (height, width, 3)
    last, second = np.zeros(shape, np.uint8), np.zeros(shape, np.uint8)
    actions = np.random.default_rng(seed).integers(0, len(action_set), steps)
    start, cpu = time.perf_counter(), cpu_seconds()
    for k in range(steps):
        act = action_set[actions[k]]
        for t in range(frameskip):
            ale.act(act, 1.0)
            if ale.game_over(with_truncation=False):
                break
            if t == frameskip - 2:
                grab(second)
            elif t == frameskip - 1:
                grab(last)
        np.maximum(last, second, out=last)
        if ale.game_over(with_truncation=False):
            ale.reset_game()
    return steps / (time.perf_counter() - start), (cpu_seconds() - cpu) / steps


def bench_vector(game, n, steps, frameskip, grayscale, size, seed):
    env = AtariVectorEnv(
        game,
        n,
        num_threads=n,
        frameskip=frameskip,
        repeat_action_probability=0.25,
        full_action_space=True,
        noop_max=30,
        img_height=size,
        img_width=size,
        grayscale=grayscale,
        stack_num=1,
        reward_clipping=False,
        use_fire_reset=False,
        episodic_life=False,
        max_num_frames_per_episode=108_000,
    )
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    rounds = max(1, steps // n)
    actions = rng.integers(0, 18, (rounds, n))
    start, cpu = time.perf_counter(), cpu_seconds()
    for k in range(rounds):
        env.step(actions[k])
    rate = rounds * n / (time.perf_counter() - start)
    cpu_per_step = (cpu_seconds() - cpu) / (rounds * n)
    env.close()
    return rate, cpu_per_step


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--game", default="space_invaders")
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--envs", default="1,2,4")
    parser.add_argument("--frameskip", type=int, default=4)
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--grayscale", action="store_true")
    parser.add_argument("--only", choices=["raw", "vector"], default=None)
    args = parser.parse_args()
    game_id = "ALE/" + args.game.title().replace("_", "") + "-v5"
    if args.only in (None, "raw"):
        rate, cpu = bench_raw(game_id, args.steps, args.frameskip, args.grayscale, 0)
        row = {"name": "raw", "envs": 1, "steps_per_s": rate, "cpu_us_per_step": cpu * 1e6}
        print(json.dumps(row), flush=True)
    if args.only in (None, "vector"):
        for n in [int(x) for x in args.envs.split(",")]:
            rate, cpu = bench_vector(
                args.game, n, args.steps, args.frameskip, args.grayscale, args.size, 0
            )
            row = {"name": "vector", "envs": n, "steps_per_s": rate, "cpu_us_per_step": cpu * 1e6}
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
