"""Gymnasium's own environment checker over every native id, every observation mode, one task
id per augmentation family, the `maps/` Gymnasium ids and the render modes — with every
warning an error, so that a check that only warns fails here too."""

import warnings

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env

import maps


def checked(env):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=env.render_mode is None)


@pytest.mark.parametrize("task_id", maps.NATIVE_IDS)
def test_every_native_id_passes_check_env(task_id):
    checked(maps.make(task_id))


@pytest.mark.parametrize("obs", maps.OBS_MODES)
def test_every_observation_mode_passes_check_env(obs):
    checked(maps.make("MiniGrid-DoorKey-6x6-v0", obs=obs))


def one_task_per_family():
    """For each augmentation family, one task id `base+member` that fits (MicroGrid first, else
    MacroGrid: the image-only and sprite augmentations fit MacroGrid's frames)."""
    fits = {base: set(maps.augmented_ids(base)) for base in ("microgrid", "macrogrid")}
    tasks = {}
    for aug in maps.augmentations():
        if aug["family"] in tasks:
            continue
        for base in ("microgrid", "macrogrid"):
            if f"{base}+{aug['id']}" in fits[base]:
                tasks[aug["family"]] = f"{base}+{aug['id']}"
                break
    return tasks


def test_every_family_has_a_task_that_fits():
    families = {a["family"] for a in maps.augmentations()}
    assert set(one_task_per_family()) == families
    assert len(families) == 15


@pytest.mark.parametrize("task_id", sorted(one_task_per_family().values()))
def test_one_id_per_augmentation_family_passes_check_env(task_id):
    checked(maps.make(task_id))


def test_a_chain_of_augmentations_passes_check_env():
    checked(maps.make("macrogrid+hflip+random-noop+sprite-set"))


@pytest.mark.parametrize("gym_id", sorted(maps.GYMNASIUM_IDS))
def test_the_gymnasium_ids_pass_check_env(gym_id):
    checked(gym.make(gym_id).unwrapped)


@pytest.mark.parametrize("mode", ["rgb_array", "ansi"])
def test_render_modes_pass_check_env(mode):
    # Through gymnasium.make, so that the checker can make the other render modes from the spec.
    checked(gym.make("maps/MacroGrid-v0", render_mode=mode).unwrapped)
