"""Dump MiniGrid DoorKey episodes from the real package for the Rust differential test.

Every value comes from Farama `minigrid` 3.2.0 through `gym.make("MiniGrid-DoorKey-NxN-v0")`
(which wraps the env in Gymnasium's `OrderEnforcing` and `PassiveEnvChecker`; neither changes
observations, rewards or the random stream). The Rust side (crates/maps-env/tests/
differential.rs) replays every episode on the native `DoorKey` and compares every field.

Usage (from the repository root):

    python python/minigrid_dump.py --out FILE.jsonl --episodes 240 --seed-base 7 --sizes 5,6,8,16

The committed fixtures were written by:

    python python/minigrid_dump.py --out crates/maps-env/tests/fixtures/minigrid_doorkey.jsonl \
        --episodes 40 --seed-base 20240501 --sizes 5,6,8,16 --max-len 30 --rgb-every 5 \
        --view-sizes 7,7,7,7,3,5,9

Format: one JSON object per line, one line per environment instance (several episodes share
an instance, so unseeded resets continue its random stream):

    {"env_id", "size", "max_steps", "agent_view_size", "episodes": [
        {"seed": int | null, "policy": str, "ascii": str, "reset": OBS, "steps": [STEP, ...]}]}

    OBS  = {"symbolic": hex of the n x n x 3 agent view ([x][y][c]),
            "full": hex of FullyObsWrapper's WxHx3 grid, or "full_diff": [[byte, value], ...]
                    against the previous observation's full grid (smaller; --full-format),
            "agent": [x, y, dir], "carrying": [type, colour, state] | null,
            optionally "rgb" / "rgb_partial": RGBImgObsWrapper / RGBImgPartialObsWrapper
                    (tile 8) frames as digests ("poly:<16 hex>", see `digest`) or full hex}
    STEP = OBS + {"action", "reward": hex of the little-endian f64, "terminated", "truncated"}
"""

from __future__ import annotations

import argparse
import json
import random
import struct
import sys
from collections import deque

import gymnasium as gym
import minigrid
import numpy as np
from minigrid.wrappers import FullyObsWrapper, RGBImgObsWrapper, RGBImgPartialObsWrapper

assert minigrid.__version__ == "3.2.0", minigrid.__version__
assert np.__version__ == "2.2.6", np.__version__

LEFT, RIGHT, FORWARD, PICKUP, DROP, TOGGLE, DONE = range(7)
DIR_VEC = [(1, 0), (0, 1), (-1, 0), (0, -1)]

# Frame digests: sum of byte_i * P^i mod 2^64 with an odd P, so any single-byte change shows.
# numpy computes it in one vectorised pass (uint64 arithmetic wraps), unlike a byte-serial hash.
DIGEST_P = np.uint64(0x100000001B3)
_powers = np.zeros(0, dtype=np.uint64)


def digest(data: np.ndarray) -> str:
    global _powers
    flat = data.reshape(-1).astype(np.uint64)
    if len(_powers) < len(flat):
        factors = np.full(len(flat), DIGEST_P, dtype=np.uint64)
        factors[0] = 1
        with np.errstate(over="ignore"):
            _powers = np.cumprod(factors, dtype=np.uint64)  # P^i mod 2^64
    with np.errstate(over="ignore"):
        h = int(np.sum(flat * _powers[: len(flat)], dtype=np.uint64))
    return f"poly:{h:016x}"


# --- policies ---------------------------------------------------------------------------


def front(env):
    x, y = int(env.agent_pos[0]), int(env.agent_pos[1])
    dx, dy = DIR_VEC[env.agent_dir]
    return (x + dx, y + dy)


def first_action_to_face(env, target):
    """BFS over (x, y, dir): the first action of a shortest path to face `target`, or None
    when already facing it, or "unreachable"."""
    start = (int(env.agent_pos[0]), int(env.agent_pos[1]), int(env.agent_dir))
    parent = {start: None}
    queue = deque([start])
    while queue:
        s = queue.popleft()
        x, y, d = s
        dx, dy = DIR_VEC[d]
        if (x + dx, y + dy) == tuple(target):
            first = None
            while parent[s] is not None:
                s, first = parent[s]
            return first
        moves = [((x, y, (d - 1) % 4), LEFT), ((x, y, (d + 1) % 4), RIGHT)]
        cell = env.grid.get(x + dx, y + dy)
        # Never walk through the goal on the way somewhere else.
        if cell is None or (cell.can_overlap() and cell.type != "goal"):
            moves.append(((x + dx, y + dy, d), FORWARD))
        for n, a in moves:
            if n not in parent:
                parent[n] = (s, a)
                queue.append(n)
    return "unreachable"


def find(env, kind):
    for y in range(env.height):
        for x in range(env.width):
            c = env.grid.get(x, y)
            if c is not None and c.type == kind:
                return (x, y), c
    return None, None


class Scripted:
    """Goal-reaching: fetch the key, open the door, reach the goal, with optional detours
    (toggle the locked door without the key first, close and reopen the door, drop the key
    and pick it up again, bump into walls) and optional random noise."""

    def __init__(self, rng: random.Random):
        self.rng = rng
        self.noise = rng.choice([0.0, 0.0, 0.1, 0.25])
        self.try_locked = rng.random() < 0.3
        self.reclose = rng.random() < 0.4
        self.drop_key = rng.random() < 0.4
        self.regrab = rng.random() < 0.5
        self.dropped = False
        self.drop_turns = 0

    def __call__(self, env) -> int:
        rng = self.rng
        if rng.random() < self.noise:
            return rng.randrange(7)
        door_pos, door = find(env, "door")
        key_pos, _ = find(env, "key")
        goal_pos, _ = find(env, "goal")
        carrying_key = env.carrying is not None and env.carrying.type == "key"
        if self.try_locked and door is not None and door.is_locked and not carrying_key:
            a = first_action_to_face(env, door_pos)
            if a is None:
                self.try_locked = False
                return TOGGLE
            if a != "unreachable":
                return a
        if door is not None and door.is_locked:
            if not carrying_key and key_pos is not None:
                a = first_action_to_face(env, key_pos)
                return PICKUP if a is None else (a if a != "unreachable" else rng.randrange(7))
            a = first_action_to_face(env, door_pos)
            return TOGGLE if a is None else (a if a != "unreachable" else rng.randrange(7))
        if door is not None and self.reclose and door.is_open:
            a = first_action_to_face(env, door_pos)
            if a is None:
                self.reclose = False
                return TOGGLE  # close it; the next visit reopens it
        if door is not None and not door.is_open:
            a = first_action_to_face(env, door_pos)
            if a is None:
                return FORWARD if rng.random() < 0.2 else TOGGLE  # bump into the closed door once in a while
            return a if a != "unreachable" else rng.randrange(7)
        if self.drop_key and carrying_key:
            fx, fy = front(env)
            if env.grid.get(fx, fy) is None:
                self.drop_key = False
                self.dropped = True
                return DROP
            self.drop_turns += 1
            if self.drop_turns > 4:
                self.drop_key = False
            return LEFT
        if self.dropped and self.regrab and key_pos is not None:
            a = first_action_to_face(env, key_pos)
            if a is None:
                self.regrab = False
                return PICKUP
            if a != "unreachable":
                return a
        a = first_action_to_face(env, goal_pos)
        if a is None:
            return FORWARD
        return a if a != "unreachable" else rng.randrange(7)


class Explorer:
    """Random, but biased toward doing things: pick up what is in front, toggle doors often,
    drop now and then, so doors get opened and closed and keys carried and dropped."""

    def __init__(self, rng: random.Random):
        self.rng = rng

    def __call__(self, env) -> int:
        rng = self.rng
        fx, fy = front(env)
        cell = env.grid.get(fx, fy)
        r = rng.random()
        if cell is not None and cell.type == "key" and r < 0.7:
            return PICKUP
        if cell is not None and cell.type == "door" and r < 0.5:
            return TOGGLE
        if env.carrying is not None and cell is None and r < 0.05:
            return DROP
        return rng.choice([LEFT, RIGHT, FORWARD, FORWARD, FORWARD, PICKUP, DROP, TOGGLE, DONE])


class Uniform:
    def __init__(self, rng: random.Random):
        self.rng = rng

    def __call__(self, env) -> int:
        return self.rng.randrange(7)


POLICIES = {"scripted": Scripted, "explorer": Explorer, "random": Uniform}


# --- recording --------------------------------------------------------------------------


class Recorder:
    def __init__(self, env, args):
        self.env = env
        self.full = FullyObsWrapper(env)
        self.rgb = RGBImgObsWrapper(env, tile_size=8)
        self.rgb_partial = RGBImgPartialObsWrapper(env, tile_size=8)
        self.args = args
        self.prev_full: bytes | None = None
        self.counter = 0

    def frame(self, img) -> str:
        data = np.ascontiguousarray(img, dtype=np.uint8)
        return digest(data) if self.args.rgb_format == "digest" else data.tobytes().hex()

    def obs(self, obs, first: bool) -> dict:
        u = self.env.unwrapped
        sym = obs["image"]
        n = u.agent_view_size
        assert sym.dtype == np.uint8 and sym.shape == (n, n, 3)
        full = self.full.observation(obs)["image"]
        assert full.shape == (u.width, u.height, 3)
        full_bytes = np.ascontiguousarray(full, dtype=np.uint8).tobytes()
        rec = {"symbolic": sym.tobytes().hex()}
        if first or self.args.full_format == "hex":
            rec["full"] = full_bytes.hex()
        else:
            prev = np.frombuffer(self.prev_full, dtype=np.uint8)
            cur = np.frombuffer(full_bytes, dtype=np.uint8)
            rec["full_diff"] = [[int(i), int(cur[i])] for i in np.flatnonzero(prev != cur)]
        self.prev_full = full_bytes
        rec["agent"] = [int(u.agent_pos[0]), int(u.agent_pos[1]), int(u.agent_dir)]
        rec["carrying"] = None if u.carrying is None else [int(v) for v in u.carrying.encode()]
        if self.args.rgb_every > 0 and self.counter % self.args.rgb_every == 0:
            rec["rgb"] = self.frame(self.rgb.observation(obs)["image"])
            rec["rgb_partial"] = self.frame(self.rgb_partial.observation(obs)["image"])
        self.counter += 1
        return rec


def run_instance(size: int, n_episodes: int, rng: random.Random, args, seeds) -> dict:
    env_id = f"MiniGrid-DoorKey-{size}x{size}-v0"
    kwargs = {}
    if rng.random() < args.short_limit_prob:
        kwargs["max_steps"] = rng.randrange(5, 40)
    view = rng.choice(args.view_sizes)
    if view != 7:
        kwargs["agent_view_size"] = view
    env = gym.make(env_id, **kwargs)
    u = env.unwrapped
    rec = Recorder(env, args)
    episodes = []
    for k in range(n_episodes):
        seed = next(seeds) if k == 0 or rng.random() < 0.3 else None
        obs, _ = env.reset(seed=seed)
        ep = {"seed": seed, "ascii": u.pprint_grid(), "reset": rec.obs(obs, True)}
        name = rng.choice(["scripted", "scripted", "explorer", "random"])
        policy = POLICIES[name](rng)
        ep["policy"] = name
        # Some episodes stop early and the next one resets mid-episode.
        cut = rng.randrange(1, args.max_len + 1) if args.max_len and rng.random() < 0.5 else None
        steps = []
        while True:
            action = policy(u)
            obs, reward, terminated, truncated, _ = env.step(action)
            s = {"action": action, "reward": struct.pack("<d", float(reward)).hex(),
                 "terminated": bool(terminated), "truncated": bool(truncated)}
            s.update(rec.obs(obs, False))
            steps.append(s)
            if terminated or truncated or (cut is not None and len(steps) >= cut):
                break
            if args.max_len and len(steps) >= args.max_len and name != "scripted":
                break
        ep["steps"] = steps
        episodes.append(ep)
    return {"env_id": env_id, "size": size, "max_steps": int(u.max_steps),
            "agent_view_size": int(u.agent_view_size), "episodes": episodes}


def both_flags_instance(size: int, seed: int, args) -> dict | None:
    """An episode whose goal step is also the last allowed step: terminated and truncated
    both true. Found by solving once without a limit, then replaying with max_steps = length."""
    env = gym.make(f"MiniGrid-DoorKey-{size}x{size}-v0")
    env.reset(seed=seed)
    policy = Scripted(random.Random(seed))
    policy.noise, policy.try_locked, policy.reclose, policy.drop_key = 0.0, False, False, False
    actions = []
    for _ in range(10 * size * size):
        a = policy(env.unwrapped)
        actions.append(a)
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            break
    if not terminated:
        return None
    env = gym.make(f"MiniGrid-DoorKey-{size}x{size}-v0", max_steps=len(actions))
    u = env.unwrapped
    rec = Recorder(env, args)
    obs, _ = env.reset(seed=seed)
    ep = {"seed": seed, "policy": "scripted-replay", "ascii": u.pprint_grid(), "reset": rec.obs(obs, True)}
    steps = []
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a)
        s = {"action": a, "reward": struct.pack("<d", float(reward)).hex(),
             "terminated": bool(terminated), "truncated": bool(truncated)}
        s.update(rec.obs(obs, False))
        steps.append(s)
    assert steps[-1]["terminated"] and steps[-1]["truncated"]
    ep["steps"] = steps
    return {"env_id": f"MiniGrid-DoorKey-{size}x{size}-v0", "size": size, "max_steps": int(u.max_steps),
            "agent_view_size": int(u.agent_view_size), "episodes": [ep]}


def seed_stream(rng: random.Random, base: int):
    """Seeds of every shape: small ones, around 2^32 (one or two entropy words), up to 2^64-1."""
    i = 0
    while True:
        r = rng.random()
        if r < 0.5:
            yield base + i
        elif r < 0.7:
            yield rng.getrandbits(32)
        elif r < 0.8:
            yield (1 << 32) + rng.randrange(-3, 4) if i % 2 else 0
        else:
            yield rng.getrandbits(64)
        i += 1


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="JSON-lines file to write")
    p.add_argument("--episodes", type=int, default=240, help="episodes in total, spread evenly over the sizes")
    p.add_argument("--seed-base", type=int, default=0, help="seeds the policies and the reset seeds")
    p.add_argument("--sizes", default="5,6,8,16", help="comma-separated DoorKey sizes")
    p.add_argument("--max-len", type=int, default=0,
                   help="cap non-scripted episodes at this many steps and cut some episodes short (0: no cap)")
    p.add_argument("--rgb-every", type=int, default=10, help="record RGB frames every N observations (0: never)")
    p.add_argument("--rgb-format", choices=["digest", "hex"], default="digest")
    p.add_argument("--full-format", choices=["diff", "hex"], default="diff")
    p.add_argument("--short-limit-prob", type=float, default=0.3,
                   help="probability that an instance gets a short max_steps (5..39) to exercise truncation")
    p.add_argument("--view-sizes", default="7",
                   help="comma-separated agent view sizes, one drawn per instance (MiniGrid default 7)")
    p.add_argument("--no-edge-cases", action="store_true",
                   help="skip the per-size episode that ends terminated and truncated on one step")
    args = p.parse_args(argv)

    sizes = [int(s) for s in args.sizes.split(",") if s]
    args.view_sizes = [int(v) for v in args.view_sizes.split(",") if v]
    rng = random.Random(args.seed_base)
    seeds = seed_stream(random.Random(args.seed_base ^ 0x5EED), args.seed_base)
    lines, total, steps = [], 0, 0
    per_size = [args.episodes // len(sizes) + (i < args.episodes % len(sizes)) for i in range(len(sizes))]
    for size, n in zip(sizes, per_size):
        left = n
        while left > 0:
            k = min(left, rng.randrange(1, 6))
            inst = run_instance(size, k, rng, args, seeds)
            lines.append(inst)
            left -= k
            total += k
            steps += sum(len(e["steps"]) for e in inst["episodes"])
    if not args.no_edge_cases:
        for size in sizes:
            inst = both_flags_instance(size, args.seed_base + 1000 * size, args)
            if inst is not None:
                lines.append(inst)
                total += 1
                steps += len(inst["episodes"][0]["steps"])
    with open(args.out, "w") as f:
        for line in lines:
            f.write(json.dumps(line, separators=(",", ":")) + "\n")
    print(f"{args.out}: {len(lines)} instances, {total} episodes, {steps} steps", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
