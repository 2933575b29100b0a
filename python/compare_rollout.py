#!/usr/bin/env python3
"""Checks `maps envs rollout` against Python minigrid, line by line.

Runs random (seed, actions, observation mode) cases, or one case given on the command line,
through both the `maps` binary and gymnasium + minigrid, and compares the reset observation
and every step's reward, flags and observation bytes exactly.

    python3 python/compare_rollout.py --maps target/debug/maps --cases 40 --seed-base 7
    python3 python/compare_rollout.py --maps target/debug/maps --id microgrid --seed 3 \
        --actions 2,2,1,5 --obs rgb
"""
import argparse
import json
import random
import subprocess
import sys

import gymnasium as gym
import minigrid  # noqa: F401  (registers the MiniGrid ids)
from minigrid.wrappers import FullyObsWrapper, RGBImgObsWrapper, RGBImgPartialObsWrapper

ALIASES = {"microgrid": ("MiniGrid-DoorKey-5x5-v0", "symbolic"), "macrogrid": ("MiniGrid-DoorKey-8x8-v0", "rgb")}
IDS = ["microgrid", "macrogrid", "MiniGrid-DoorKey-5x5-v0", "MiniGrid-DoorKey-6x6-v0",
       "MiniGrid-DoorKey-8x8-v0", "MiniGrid-DoorKey-16x16-v0"]


def python_rollout(env_id, seed, actions, obs, tile):
    base, default_obs = ALIASES.get(env_id, (env_id, "symbolic"))
    obs = obs or default_obs
    env = gym.make(base)
    if obs == "full":
        env = FullyObsWrapper(env)
    elif obs == "rgb":
        env = RGBImgObsWrapper(env, tile_size=tile)
    elif obs == "rgb-partial":
        env = RGBImgPartialObsWrapper(env, tile_size=tile)
    o, _ = env.reset(seed=seed)
    lines = [{"obs": o["image"].tobytes().hex()}]
    for a in actions:
        o, r, term, trunc, _ = env.step(a)
        lines.append({"action": a, "reward": float(r), "terminated": bool(term),
                      "truncated": bool(trunc), "obs": o["image"].tobytes().hex()})
    return lines


def maps_rollout(maps, env_id, seed, actions, obs, tile):
    cmd = [maps, "envs", "rollout", env_id, "--seed", str(seed), "--actions",
           ",".join(map(str, actions)), "--tile-size", str(tile)]
    if obs:
        cmd += ["--obs", obs]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return [json.loads(line) for line in out.splitlines()]


def compare(maps, env_id, seed, actions, obs, tile):
    want = python_rollout(env_id, seed, actions, obs, tile)
    got = maps_rollout(maps, env_id, seed, actions, obs, tile)
    if len(got) != len(want):
        return f"{len(got)} lines from maps, {len(want)} from Python"
    for i, (g, w) in enumerate(zip(got, want)):
        for key, value in w.items():
            if g.get(key) != value:
                return f"line {i} field {key}: maps {str(g.get(key))[:60]} != python {str(value)[:60]}"
    return None


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--maps", required=True, help="path to the maps binary")
    p.add_argument("--cases", type=int, default=30)
    p.add_argument("--seed-base", type=int, default=0)
    p.add_argument("--id")
    p.add_argument("--seed", type=int)
    p.add_argument("--actions")
    p.add_argument("--obs", choices=["symbolic", "full", "rgb", "rgb-partial"])
    p.add_argument("--tile-size", type=int, default=8)
    args = p.parse_args()
    if args.id is not None:
        actions = [int(a) for a in args.actions.split(",") if a] if args.actions else []
        cases = [(args.id, args.seed or 0, actions, args.obs, args.tile_size)]
    else:
        rng = random.Random(args.seed_base)
        cases = []
        for _ in range(args.cases):
            n = rng.choice([0, 5, 40, 300, 700])
            cases.append((rng.choice(IDS), rng.randrange(2**63), [rng.randrange(7) for _ in range(n)],
                          rng.choice([None, "symbolic", "full", "rgb", "rgb-partial"]), rng.choice([8, 8, 5, 12])))
    failures = 0
    for case in cases:
        problem = compare(args.maps, *case)
        if problem:
            failures += 1
            env_id, seed, actions, obs, tile = case
            print(f"MISMATCH {env_id} seed {seed} obs {obs} tile {tile} ({len(actions)} actions): {problem}")
    print(f"{len(cases) - failures} passed, {failures} failed")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
