"""Reference rollouts for testing the maps-gym bridge, written independently of gym_worker.py.

It steps a plain Gymnasium ALE environment one emulator frame at a time through the public
`env.step` API and applies DreamerV2's Atari preprocessing in straightforward numpy:

* reset: `env.reset(seed)`, then 1..=noops no-op frames (count drawn from the env's own
  generator, as Gymnasium's AtariPreprocessing does); the frame is the current screen;
* step: repeat the action `frameskip` times, summing rewards and stopping early at a terminal
  or truncated frame; the frame is the element-wise max of the last two frames of the repeat,
  pooled in place into the last-frame buffer (so an early stop reuses older contents);
* optional terminal on life loss;
* resize by exact area averaging (dense overlap matrices), rounding halves up.

Mode "direct" skips all of that and records `env.step` results as they are, for checking the
bridge with an identity pipeline against ale-py itself.

Usage:
  python3 python/atari_reference.py --id ALE/SpaceInvaders-v5 --seed 3 --actions 0,1,2 \
      --config '{"frameskip": 4, ...}' --mode pipeline --out /tmp/ref.bin

Output: one record per reset and per step, little-endian:
  u8 kind (0 reset, 1 step), f64 reward, u8 terminated, u8 truncated, i32 lives,
  u32 length, then `length` frame bytes (row-major H×W×C).
After a step that ends the episode, the next record is the reset (seed none) that follows it.
"""

import os

# Tiny matrix products: BLAS threads only contend with each other (set before numpy loads).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import functools  # noqa: E402
import json  # noqa: E402
import struct  # noqa: E402

import ale_py  # noqa: E402
import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

gym.register_envs(ale_py)

DEFAULTS = {
    "frameskip": 4,
    "sticky": 0.25,
    "noops": 30,
    "size": [64, 64],
    "grayscale": False,
    "full_action_space": True,
    "life_loss_terminal": False,
    "max_frames": 108000,
}


@functools.lru_cache(maxsize=None)
def overlap_matrix(n_in, n_out):
    """[n_out, n_in] overlaps, in units of 1/n_out source pixel, of output and source cells."""
    out_lo = np.arange(n_out)[:, None] * n_in
    src_lo = np.arange(n_in)[None, :] * n_out
    overlap = np.minimum(out_lo + n_in, src_lo + n_out) - np.maximum(out_lo, src_lo)
    return np.clip(overlap, 0, None).astype(np.float64)


def area_resize(frame, height, width):
    """Exact area average as two dense products (float64 holds these integer sums exactly)."""
    h_in, w_in = frame.shape[:2]
    image = frame.reshape(h_in, w_in * (frame.size // (h_in * w_in))).astype(np.float64)
    rows = (overlap_matrix(h_in, height) @ image).reshape(height, w_in, -1)
    cells = overlap_matrix(w_in, width) @ rows  # broadcast over output rows
    sums = np.rint(cells).astype(np.int64)
    denominator = h_in * w_in
    return ((2 * sums + denominator) // (2 * denominator)).astype(np.uint8)


class Reference:
    def __init__(self, env_id, config):
        self.config = config
        self.gray = config["grayscale"]
        max_frames = config["max_frames"]
        self.env = gym.make(
            env_id,
            obs_type="grayscale" if self.gray else "rgb",
            frameskip=1,
            repeat_action_probability=config["sticky"],
            full_action_space=config["full_action_space"],
            max_num_frames_per_episode=max_frames if max_frames > 0 else None,
        )
        self.lives = 0
        self.last = None
        self.second_last = None

    def lives_now(self):
        return self.env.unwrapped.ale.lives()

    def out(self, frame):
        height, width = self.config["size"]
        if frame.shape[0] == height and frame.shape[1] == width:
            return frame.reshape(height, width, -1)
        return area_resize(frame, height, width)

    def reset(self, seed):
        frame, _ = self.env.reset(seed=seed)
        count = self.config["noops"]
        noops = self.env.unwrapped.np_random.integers(1, count + 1) if count > 0 else 0
        for _ in range(noops):
            frame, _, terminated, truncated, _ = self.env.step(0)
            if terminated or truncated:
                frame, _ = self.env.reset(seed=seed)
        self.lives = self.lives_now()
        self.last = frame.copy()
        self.second_last = np.zeros_like(frame)
        return self.out(np.maximum(self.last, self.second_last))

    def step(self, action):
        skip = self.config["frameskip"]
        reward = 0.0
        terminated = truncated = False
        for t in range(skip):
            frame, r, terminated, truncated, _ = self.env.step(action)
            reward += r
            if self.config["life_loss_terminal"]:
                lives = self.lives_now()
                terminated = terminated or lives < self.lives
                self.lives = lives
            if terminated or truncated:
                break
            if t == skip - 2:
                self.second_last = frame.copy()
            elif t == skip - 1:
                self.last = frame.copy()
        if skip > 1:
            self.last = np.maximum(self.last, self.second_last)
        return self.out(self.last), reward, terminated, truncated


class Direct:
    """Plain `env.step`, one emulator frame per action, no preprocessing."""

    def __init__(self, env_id, config):
        max_frames = config["max_frames"]
        self.env = gym.make(
            env_id,
            obs_type="grayscale" if config["grayscale"] else "rgb",
            frameskip=1,
            repeat_action_probability=config["sticky"],
            full_action_space=config["full_action_space"],
            max_num_frames_per_episode=max_frames if max_frames > 0 else None,
        )

    def lives_now(self):
        return self.env.unwrapped.ale.lives()

    def reset(self, seed):
        frame, _ = self.env.reset(seed=seed)
        return frame

    def step(self, action):
        frame, reward, terminated, truncated, _ = self.env.step(action)
        return frame, reward, terminated, truncated


def record(kind, reward, terminated, truncated, lives, frame):
    data = np.ascontiguousarray(frame, dtype=np.uint8).tobytes()
    head = struct.pack("<BdBBiI", kind, reward, terminated, truncated, lives, len(data))
    return head + data


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--id", required=True)
    parser.add_argument("--seed", type=int, required=True)
    parser.add_argument("--actions", required=True, help="comma-separated action indices")
    parser.add_argument("--config", default="{}", help="JSON object overriding the defaults")
    parser.add_argument("--mode", choices=["pipeline", "direct"], default="pipeline")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()

    config = dict(DEFAULTS)
    config.update(json.loads(args.config))
    env = (Reference if args.mode == "pipeline" else Direct)(args.id, config)
    actions = [int(a) for a in args.actions.split(",") if a]

    frame = env.reset(args.seed)
    records = [record(0, 0.0, 0, 0, env.lives_now(), frame)]
    for action in actions:
        frame, reward, terminated, truncated = env.step(action)
        records.append(record(1, reward, terminated, truncated, env.lives_now(), frame))
        if terminated or truncated:
            frame = env.reset(None)
            records.append(record(0, 0.0, 0, 0, env.lives_now(), frame))
    with open(args.out, "wb") as f:
        f.write(b"".join(records))


if __name__ == "__main__":
    main()
