"""maps.make_vec against gymnasium.vector.SyncVectorEnv (Gymnasium 1.x, NEXT_STEP autoreset) of
the real minigrid environments: the same observations, rewards, flags and autoreset steps for
fresh seeds and random actions; masked resets; refused calls."""

import threading

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import maps
from test_minigrid import minigrid_env


def reference(task_id, n, obs=None):
    return SyncVectorEnv([lambda: minigrid_env(task_id, obs) for _ in range(n)])


def compare(ours, theirs, rng, steps, where):
    """Steps both with the same random actions; returns how many autoreset steps there were."""
    autoresets = 0
    pending = np.zeros(ours.num_envs, dtype=bool)
    for t in range(steps):
        actions = np.array([rng.randrange(7) for _ in range(ours.num_envs)])
        got, want = ours.step(actions), theirs.step(actions)
        assert got[0].dtype == np.uint8 and got[0].shape == want[0].shape, where
        assert got[0].tobytes() == want[0].tobytes(), f"{where}: step {t}"
        for i, name in ((1, "reward"), (2, "terminated"), (3, "truncated")):
            assert got[i].dtype == want[i].dtype, f"{where}: {name} dtype"
            assert np.array_equal(got[i], want[i]), f"{where}: step {t} {name}"
        # The step after an episode's end is its reset: reward 0, both flags false.
        assert not got[1][pending].any() and not got[2][pending].any() and not got[3][pending].any()
        autoresets += int(pending.sum())
        pending = got[2] | got[3]
    return autoresets


def test_spaces_and_metadata_are_sync_vector_envs():
    ours, theirs = maps.make_vec("MiniGrid-DoorKey-8x8-v0", 3, seed=0), reference("MiniGrid-DoorKey-8x8-v0", 3)
    assert ours.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP == theirs.metadata["autoreset_mode"]
    assert ours.single_observation_space == theirs.single_observation_space
    assert ours.single_action_space == theirs.single_action_space
    assert ours.observation_space == theirs.observation_space
    assert ours.action_space == theirs.action_space
    assert ours.num_envs == 3


@pytest.mark.parametrize("task_id,n,steps", [("MiniGrid-DoorKey-5x5-v0", 8, 700), ("macrogrid", 3, 700)])
def test_steps_and_autoresets_are_sync_vector_envs_of_minigrid(rng, task_id, n, steps):
    seed = rng.randrange(2**62)
    ours, theirs = maps.make_vec(task_id, n), reference(task_id, n)
    a, info = ours.reset(seed=seed)
    b, _ = theirs.reset(seed=seed)
    assert info == {}
    assert a.tobytes() == b.tobytes()
    autoresets = compare(ours, theirs, rng, steps, f"{task_id} seed {seed}")
    # 250 and 640 steps per truncated episode: every environment ended an episode at least once.
    assert autoresets >= n, autoresets


def test_the_seed_of_make_vec_is_the_first_resets(rng):
    seed = rng.randrange(2**62)
    ours, theirs = maps.make_vec("microgrid", 4, seed=seed), reference("microgrid", 4)
    a, _ = ours.reset()
    b, _ = theirs.reset(seed=seed)
    assert a.tobytes() == b.tobytes()
    compare(ours, theirs, rng, 300, f"seed {seed}")


def test_lists_of_seeds_and_masked_resets_are_sync_vector_envs(rng):
    seeds = [rng.randrange(2**62) for _ in range(4)]
    ours, theirs = maps.make_vec("microgrid", 4, seed=0), reference("microgrid", 4)
    ours.reset(seed=seeds)
    theirs.reset(seed=seeds)
    compare(ours, theirs, rng, 20, "list of seeds")
    mask = np.array([True, False, True, False])
    again = [rng.randrange(2**62) for _ in range(4)]
    a, _ = ours.reset(seed=again, options={"reset_mask": mask})
    b, _ = theirs.reset(seed=again, options={"reset_mask": mask.copy()})
    assert a.tobytes() == b.tobytes()
    compare(ours, theirs, rng, 300, "after a masked reset")


def test_aux_comes_with_every_step_when_asked():
    envs = maps.make_vec("macrogrid", 2, seed=1, aux=True)
    _, info = envs.reset()
    assert info["aux"].shape == (2, 223) and info["aux"].dtype == np.uint8
    assert info["_aux"].tolist() == [True, True]
    single = maps.make("macrogrid", seed=1, aux=True)
    _, single_info = single.reset()
    assert np.array_equal(info["aux"][0], single_info["aux"])
    _, _, _, _, info = envs.step(np.array([2, 2]))
    assert np.array_equal(info["aux"][0], single.step(2)[4]["aux"])


def test_refused_calls_raise_gymnasiums_and_pythons_errors():
    envs = maps.make_vec("microgrid", 2, seed=0)
    with pytest.raises(ResetNeeded):
        envs.step(np.array([0, 0]))
    envs.reset()
    with pytest.raises(ValueError, match="action 7 at environment 1 is out of range"):
        envs.step(np.array([0, 7]))
    with pytest.raises(TypeError, match="shape"):
        envs.step(np.array([0, 1, 2]))
    with pytest.raises(TypeError, match="dtype"):
        envs.step(np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="num_envs must be at least 1"):
        maps.make_vec("microgrid", 0)
    with pytest.raises(ValueError, match="did you mean `macrogrid`"):
        maps.make_vec("macrogird", 2)
    with pytest.raises(ValueError, match="3 seeds for 2 environments"):
        envs.reset(seed=[1, 2, 3])
    with pytest.raises(TypeError, match="reset_mask"):
        envs.reset(options={"reset_mask": [True, False]})


def test_gymnasium_make_vec_takes_the_vector_entry_point(rng):
    seed = rng.randrange(2**62)
    envs = gym.make_vec("maps/DoorKey-5x5-v0", num_envs=4, vectorization_mode="vector_entry_point")
    assert isinstance(envs, maps.MapsVectorEnv)
    a, _ = envs.reset(seed=seed)
    b, _ = reference("MiniGrid-DoorKey-5x5-v0", 4).reset(seed=seed)
    assert a.tobytes() == b.tobytes()


def test_threads_step_vector_envs_concurrently_and_safely():
    """The GIL is released while the environments step: threads stepping their own vector envs,
    and two stepping the same one, all finish with every step accounted for."""
    envs = [maps.make_vec("macrogrid", 8, seed=s) for s in range(3)]
    shared = maps.make_vec("microgrid", 8, seed=9)
    for e in envs + [shared]:
        e.reset()
    counts = []

    def work(e, steps):
        for _ in range(steps):
            e.step(np.full(e.num_envs, 2))
        counts.append(steps)

    threads = [threading.Thread(target=work, args=(e, 200)) for e in envs]
    threads += [threading.Thread(target=work, args=(shared, 200)) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert counts == [200] * 5


def test_the_gil_is_released_while_the_environments_step():
    """A Python thread counts while the main thread is inside `step` calls of ~10 ms each: it
    can only count there if the call let go of the GIL (holding it, the count would not move)."""
    envs = maps.make_vec("macrogrid", 1024, seed=0)
    envs.reset()
    count, stop = [0], threading.Event()

    def counter():
        while not stop.is_set():
            count[0] += 1

    t = threading.Thread(target=counter)
    t.start()
    moved = 0
    try:
        actions = np.full(1024, 1)
        for _ in range(20):
            before = count[0]
            envs.step(actions)
            moved += count[0] - before
    finally:
        stop.set()
        t.join()
    assert moved > 0
