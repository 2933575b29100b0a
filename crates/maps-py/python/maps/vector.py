"""`maps.make_vec`: several environments of one task as a Gymnasium `VectorEnv`, stepped in Rust
with the GIL released."""

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from maps import _args, _native
from maps.env import _spaces


class MapsVectorEnv(gym.vector.VectorEnv):
    """`num_envs` environments of task `task_id` (any id `maps.make` takes), stepped together in
    Rust with Gymnasium's NEXT_STEP autoreset (Gymnasium 1.x's default, as `SyncVectorEnv`): the
    step after an environment's episode ends resets it, ignores its action, and returns the
    reset observation with reward 0 and both flags false.

    Environment `i` is seeded with `seed + i` (from entropy when `seed` is None), so its first
    `reset()` equals `reset(seed=seed)` of `SyncVectorEnv`. `reset(seed=s)` seeds environment
    `i` with `s + i`, a list gives one seed (or None) per environment, and
    `options={"reset_mask": mask}` resets only where `mask` is true. `aux=True` adds each
    step's grid records as `info["aux"]` (`[num_envs, aux_len]` uint8).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, task_id="microgrid", num_envs=1, seed=None, obs=None, aux=False):
        num_envs = _args.action(num_envs) if not isinstance(num_envs, int) else num_envs
        if num_envs < 1:
            raise _args.error(ValueError, f"num_envs must be at least 1, not {num_envs}",
                              "ask for one environment or more, e.g. num_envs=16")
        base = _args.entropy_seed() >> 1 if seed is None else _args.seed(seed)
        seeds = [_args.seed(base + i, "seed + i") for i in range(num_envs)]
        self._native = _native.VecEnv(task_id, seeds, obs, bool(aux))
        spec = self._native.spec()
        self.task_id = spec["id"]
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = _spaces(spec)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.render_mode = None
        self._all = np.ones(num_envs, dtype=np.bool_)

    def reset(self, *, seed=None, options=None):
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, (list, tuple)):
            if len(seed) != n:
                raise _args.error(ValueError, f"{len(seed)} seeds for {n} environments",
                                  "give one seed (or None) per environment, or one int")
            seeds = [None if s is None else _args.seed(s) for s in seed]
        else:
            first = _args.seed(seed)
            seeds = [_args.seed(first + i, "seed + i") for i in range(n)]
        mask = None
        if options and "reset_mask" in options:
            mask = options["reset_mask"]
            if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_:
                raise _args.error(TypeError, "options['reset_mask'] must be a numpy bool array",
                                  f"e.g. np.ones({n}, dtype=bool)")
            if mask.shape != (n,):
                raise _args.error(TypeError, f"options['reset_mask'] has shape {mask.shape}",
                                  f"it has one entry per environment: shape ({n},)")
            if not mask.any():
                raise _args.error(ValueError, "options['reset_mask'] resets no environment",
                                  "set at least one entry")
            mask = mask.tolist()
        super().reset(seed=seed if isinstance(seed, int) else None)
        obs, aux = self._native.reset(seeds, mask)
        return obs, self._infos(aux)

    def step(self, actions):
        a = _args.typed_array("actions", actions, "iu", np.int64, "an integer dtype")
        if a.shape != (self.num_envs,):
            raise _args.error(TypeError, f"actions has shape {a.shape}",
                              f"one action per environment: shape ({self.num_envs},)")
        obs, reward, terminated, truncated, aux = self._native.step(a.tolist())
        return obs, reward, terminated, truncated, self._infos(aux)

    def _infos(self, aux):
        return {} if aux is None else {"aux": aux, "_aux": self._all.copy()}

    def __repr__(self):
        return f"<MapsVectorEnv {self.task_id}, num_envs={self.num_envs}>"


def make_vec(task_id, num_envs, seed=None, *, obs=None, aux=False):
    """`num_envs` environments of `task_id` as one Gymnasium `VectorEnv` (see `MapsVectorEnv`).

    >>> envs = maps.make_vec("microgrid", 64, seed=0)
    >>> obs, info = envs.reset()
    >>> obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
    """
    return MapsVectorEnv(task_id, num_envs, seed=seed, obs=obs, aux=aux)
