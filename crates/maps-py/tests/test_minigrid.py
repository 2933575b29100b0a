"""maps.make against the real minigrid 3.2.0, through the Python API: the same observations
(byte for byte), rewards and flags for fresh random seeds, actions, ids and observation modes,
and unseeded resets that continue the same stream."""

import gymnasium as gym
import minigrid  # noqa: F401  (registers the MiniGrid ids)
import numpy as np
import pytest
from minigrid.wrappers import FullyObsWrapper, ImgObsWrapper, RGBImgObsWrapper, RGBImgPartialObsWrapper

import maps

# The base MiniGrid id and default observation of each native id (docs/envs.md).
NATIVE = {
    "microgrid": ("MiniGrid-DoorKey-5x5-v0", "symbolic"),
    "macrogrid": ("MiniGrid-DoorKey-8x8-v0", "rgb"),
    "macrogrid-6x6": ("MiniGrid-DoorKey-6x6-v0", "rgb"),
    "macrogrid-5x5": ("MiniGrid-DoorKey-5x5-v0", "rgb"),
    "MiniGrid-DoorKey-5x5-v0": ("MiniGrid-DoorKey-5x5-v0", "symbolic"),
    "MiniGrid-DoorKey-6x6-v0": ("MiniGrid-DoorKey-6x6-v0", "symbolic"),
    "MiniGrid-DoorKey-8x8-v0": ("MiniGrid-DoorKey-8x8-v0", "symbolic"),
    "MiniGrid-DoorKey-16x16-v0": ("MiniGrid-DoorKey-16x16-v0", "symbolic"),
}


def minigrid_env(task_id, obs):
    """The real minigrid environment that `maps.make(task_id, obs=obs)` reproduces."""
    base, default = NATIVE[task_id]
    env = gym.make(base)
    wrapper = {"symbolic": None, "full": FullyObsWrapper, "rgb": RGBImgObsWrapper,
               "rgb-partial": RGBImgPartialObsWrapper}[obs or default]
    if wrapper is not None:
        env = wrapper(env)
    return ImgObsWrapper(env)


def test_the_native_ids_are_the_registrys():
    assert set(maps.NATIVE_IDS) == set(NATIVE)


def test_fresh_seeds_and_random_actions_give_minigrids_observations(rng):
    cases = 0
    for _ in range(36):
        task_id = rng.choice(sorted(NATIVE))
        obs = rng.choice([None, "symbolic", "full", "rgb", "rgb-partial"])
        seed = rng.randrange(2**63)
        n = rng.choice([0, 5, 40, 300, 700])
        ours, theirs = maps.make(task_id, obs=obs), minigrid_env(task_id, obs)
        assert ours.observation_space == theirs.observation_space, task_id
        assert ours.action_space == theirs.action_space, task_id
        where = f"{task_id} obs={obs} seed={seed}"
        a, _ = ours.reset(seed=seed)
        b, _ = theirs.reset(seed=seed)
        assert a.dtype == b.dtype == np.uint8 and a.shape == b.shape, where
        assert a.tobytes() == b.tobytes(), f"{where}: reset"
        for t in range(n):
            action = rng.randrange(7)
            got, want = ours.step(action), theirs.step(action)
            assert got[0].tobytes() == want[0].tobytes(), f"{where}: step {t}"
            assert got[1:4] == tuple(want[1:4]), f"{where}: step {t}"
            assert type(got[1]) is float
            if got[2] or got[3]:
                # Unseeded resets continue the stream on both sides.
                a, _ = ours.reset()
                b, _ = theirs.reset()
                assert a.tobytes() == b.tobytes(), f"{where}: reset after step {t}"
        cases += 1
    assert cases == 36


def test_the_seed_given_to_make_is_the_first_resets(rng):
    seed = rng.randrange(2**63)
    for task_id in ("microgrid", "macrogrid", "MiniGrid-DoorKey-16x16-v0"):
        a, _ = maps.make(task_id, seed=seed).reset()
        b, _ = minigrid_env(task_id, None).reset(seed=seed)
        assert a.tobytes() == b.tobytes(), task_id
    # Without a seed each environment starts from entropy: two of them differ (16x16 layouts
    # collide with a probability far below 1e-6).
    x, _ = maps.make("MiniGrid-DoorKey-16x16-v0", obs="full").reset()
    y, _ = maps.make("MiniGrid-DoorKey-16x16-v0", obs="full").reset()
    assert x.tobytes() != y.tobytes()


def test_the_gymnasium_ids_make_the_same_worlds(rng):
    seed = rng.randrange(2**63)
    for gym_id, task_id in maps.GYMNASIUM_IDS.items():
        ours, theirs = gym.make(gym_id), minigrid_env(task_id, None)
        a, _ = ours.reset(seed=seed)
        b, _ = theirs.reset(seed=seed)
        assert a.tobytes() == b.tobytes(), gym_id
        for action in (2, 1, 2, 5, 3, 0):
            assert ours.step(action)[0].tobytes() == theirs.step(action)[0].tobytes(), gym_id


def test_render_modes_are_minigrids(rng):
    seed = rng.randrange(2**63)
    ours = maps.make("macrogrid", render_mode="rgb_array")
    theirs = gym.make("MiniGrid-DoorKey-8x8-v0", render_mode="rgb_array")
    ours.reset(seed=seed)
    theirs.reset(seed=seed)
    for action in (1, 2, 2, 0, 3):
        ours.step(action)
        theirs.step(action)
    # The full grid at the environment's tile size (8 pixels; minigrid's own render_mode
    # draws 32) with the visible cells highlighted: minigrid's frame at that size.
    frame = theirs.unwrapped.get_frame(highlight=True, tile_size=8)
    assert ours.render().shape == frame.shape == (64, 64, 3)
    assert ours.render().tobytes() == frame.tobytes()
    text = maps.make("microgrid", render_mode="ansi")
    text.reset(seed=seed)
    assert isinstance(text.render(), str) and text.render()
