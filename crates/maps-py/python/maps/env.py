"""`maps.make`: one native environment as a Gymnasium `Env`."""

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from maps import _args, _native


def _spaces(spec):
    obs = spaces.Box(0, spec["obs_high"], shape=tuple(spec["obs_shape"]), dtype=np.uint8)
    return obs, spaces.Discrete(spec["n_actions"])


class MapsEnv(gym.Env):
    """A task of the `maps` CLI — a native id (`microgrid`, `MiniGrid-DoorKey-8x8-v0`) followed by
    any augmentations (`microgrid+hflip`, `macrogrid+sprite-set`) — stepped in Rust.

    The observation is the array the CLI's environment yields, not minigrid's dict: the
    symbolic 7x7x3 agent view (`ImgObsWrapper`'s, MiniGrid's `[x][y][c]` order) for symbolic
    ids, the full grid rendered in RGB (`RGBImgObsWrapper`'s, HWC) for `macrogrid` or
    `obs="rgb"`; `obs` takes the CLI's `--obs` modes (`symbolic`, `full`, `rgb`,
    `rgb-partial`). Byte-identical to minigrid 3.2.0 for the same seed and actions.

    Seeding follows Gymnasium's rule: `reset(seed=s)` gives the layout of minigrid's
    `reset(seed=s)`, and `reset()` continues the environment's stream — seeded by `seed` when
    it was made (the first `reset()` then equals `reset(seed=seed)`), else from entropy.
    `aux=True` puts each step's grid record (what the MAPS augmentations redraw RGB frames and
    find the exterior walls from) in `info["aux"]`.
    """

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 10}

    def __init__(self, task_id="microgrid", seed=None, obs=None, render_mode=None, aux=False):
        first = _args.entropy_seed() if seed is None else _args.seed(seed)
        self._native = _native.Env(task_id, first, obs)
        spec = self._native.spec()
        self.task_id = spec["id"]
        self.observation_space, self.action_space = _spaces(spec)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise _args.error(ValueError, f"unknown render_mode {render_mode!r}",
                              f"use one of {self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        self._aux = bool(aux)

    def reset(self, *, seed=None, options=None):
        native_seed = None if seed is None else _args.seed(seed)
        super().reset(seed=seed)
        obs = self._native.reset(native_seed)
        return obs, self._info()

    def step(self, action):
        obs, reward, terminated, truncated = self._native.step(_args.action(action))
        return obs, reward, terminated, truncated, self._info()

    def render(self):
        if self.render_mode == "rgb_array":
            return self._native.render()
        if self.render_mode == "ansi":
            return self._native.render_text()
        return None

    def _info(self):
        return {"aux": self._native.aux()} if self._aux else {}

    def __repr__(self):
        return f"<MapsEnv {self.task_id}>"


def make(task_id, seed=None, obs=None, *, render_mode=None, aux=False):
    """The environment of task `task_id` as a Gymnasium `Env` (see `MapsEnv`).

    >>> env = maps.make("microgrid+hflip", seed=3)
    >>> obs, info = env.reset()
    """
    return MapsEnv(task_id, seed=seed, obs=obs, render_mode=render_mode, aux=aux)
