"""maps.augment against the Rust batch builder: for fresh seeds, the rows a Rust example records
(`examples/builder_dump.rs`, which uses maps-augment alone) are recorded again through
`maps.make` in Python — the same bytes — and augmenting them with `maps.augment` gives exactly
what the builder's `augment_with` gives, for groups, mixes and every augmentation alone, one
sequence or a batch, contiguous or strided. Then the wrapper form, typed errors, and the copy
bound."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

import maps


def record(task, env_seed, actions, is_first_want, length):
    """A row recorded through maps.make in the builder's conventions, replaying the Rust side's
    actions: (obs, action, reward, is_first, is_last, is_terminal, aux)."""
    env = maps.make(task, seed=env_seed, aux=True)
    obs, info = env.reset()
    rows = {k: [] for k in ("obs", "action", "reward", "is_first", "is_last", "is_terminal", "aux")}
    ended = False
    for t in range(length):
        action, reward, first, last, term = 0, 0.0, t == 0, False, False
        if t > 0:
            if ended:
                obs, info = env.reset()
                first, ended = True, False
            else:
                action = actions[t]
                obs, reward, term, trunc, info = env.step(action)
                last = ended = term or trunc
        for k, v in zip(rows, (obs, action, reward, first, last, term, info["aux"])):
            rows[k].append(v)
    assert rows["is_first"] == is_first_want
    return (np.stack(rows["obs"]), np.array(rows["action"]), np.array(rows["reward"], dtype=np.float32),
            np.array(rows["is_first"]), np.array(rows["is_last"]), np.array(rows["is_terminal"]),
            np.stack(rows["aux"]))


def unhex(text, shape):
    return np.frombuffer(bytes.fromhex(text), dtype=np.uint8).reshape(shape)


def check_against_builder(builder_dump, task, augmentation, seed, batch, rows, length, env_seed,
                          identity_weight=None, strided=False):
    dump = builder_dump(task=task, augment=augmentation, seed=seed, batch=batch, rows=rows,
                        length=length, env_seed=env_seed, identity_weight=identity_weight)
    shape, aux_len = tuple(dump["obs_shape"]), dump["aux_len"]
    recorded = []
    for b, row in enumerate(dump["input"]):
        r = record(task, env_seed + b, row["action"], row["is_first"], length)
        # maps.make recorded exactly the bytes the Rust environment gave.
        assert r[0].tobytes() == unhex(row["obs"], (length, *shape)).tobytes(), f"row {b} obs"
        assert r[6].tobytes() == unhex(row["aux"], (length, aux_len)).tobytes(), f"row {b} aux"
        assert r[1].tolist() == row["action"], f"row {b} actions"
        assert np.array_equal(r[2], np.array(row["reward"], dtype=np.float32)), f"row {b}"
        for got, key in zip(r[3:6], ("is_first", "is_last", "is_terminal")):
            assert got.tolist() == row[key], f"row {b} {key}"
        recorded.append(r)
    obs, action, reward, first, last, term, aux = (np.stack(x) for x in zip(*recorded))
    if strided:
        # Every other step of arrays twice as long: views, not contiguous.
        padded = np.zeros((rows, 2 * length, *shape), dtype=np.uint8)
        padded[:, ::2] = obs
        obs = padded[:, ::2]
        assert not obs.flags.c_contiguous
    out = maps.augment(obs, action, reward, augmentation, task=task, seed=seed, batch=batch, aux=aux,
                       is_first=first, is_last=last, is_terminal=term, identity_weight=identity_weight)
    assert out.augmentation == dump["labels"]
    for b, row in enumerate(dump["output"]):
        where = f"{task} {augmentation} seed {seed} batch {batch} row {b} ({dump['labels'][b]})"
        assert out.obs[b].tobytes() == unhex(row["obs"], (length, *shape)).tobytes(), where
        assert out.action[b].tolist() == row["action"], where
        assert np.array_equal(out.reward[b], np.array(row["reward"], dtype=np.float32)), where
        for key in ("is_first", "is_last", "is_terminal"):
            assert getattr(out, key)[b].tolist() == row[key], f"{where} {key}"
        assert out.aux[b].tobytes() == unhex(row["aux"], (length, aux_len)).tobytes(), where
    assert out.obs.dtype == np.uint8 and out.action.dtype == np.int64 and out.reward.dtype == np.float32
    return out, (obs, action, reward, first, last, term, aux)


@pytest.mark.parametrize("task,augmentation", [
    ("microgrid", "P+D+S"),
    ("macrogrid", "P+D+S"),
    ("macrogrid", "hflip:2,random-noop:1,sprite-set"),
    ("MiniGrid-DoorKey-8x8-v0", "P+D"),
])
def test_groups_and_mixes_equal_the_builders(builder_dump, rng, task, augmentation):
    out, _ = check_against_builder(builder_dump, task, augmentation, seed=rng.randrange(2**63),
                                   batch=rng.randrange(1000), rows=6, length=24,
                                   env_seed=rng.randrange(2**62))
    assert out.obs.shape[:2] == (6, 24)


def every_augmentation():
    """(task, id) for every augmentation, on MicroGrid where it fits, else MacroGrid."""
    micro, macro = set(maps.augmented_ids("microgrid")), set(maps.augmented_ids("macrogrid"))
    for aug in maps.augmentations():
        yield ("microgrid" if f"microgrid+{aug['id']}" in micro else "macrogrid"), aug["id"]
        if f"microgrid+{aug['id']}" in micro and f"macrogrid+{aug['id']}" in macro:
            yield "macrogrid", aug["id"]


@pytest.mark.parametrize("task,augmentation", sorted(set(every_augmentation())))
def test_every_augmentation_alone_equals_the_builders(builder_dump, rng, task, augmentation):
    out, _ = check_against_builder(builder_dump, task, augmentation, seed=rng.randrange(2**63),
                                   batch=rng.randrange(1000), rows=2, length=16,
                                   env_seed=rng.randrange(2**62), identity_weight=0)
    assert out.augmentation == [augmentation] * 2


def test_strided_input_and_one_sequence_give_the_same(builder_dump, rng):
    seed, batch, env_seed = rng.randrange(2**63), rng.randrange(1000), rng.randrange(2**62)
    out, arrays = check_against_builder(builder_dump, "macrogrid", "P+D+S", seed, batch, 3, 20,
                                        env_seed, strided=True)
    obs, action, reward, first, last, term, aux = arrays
    # One [T, ...] sequence is row 0 of a batch.
    one = maps.augment(np.ascontiguousarray(obs[0]), action[0], reward[0], "P+D+S", task="macrogrid",
                       seed=seed, batch=batch, aux=aux[0], is_first=first[0], is_last=last[0],
                       is_terminal=term[0])
    assert one.obs.shape == (20, 64, 64, 3) and one.augmentation == out.augmentation[:1]
    assert one.obs.tobytes() == out.obs[0].tobytes()
    assert np.array_equal(one.action, out.action[0])


def test_the_wrapper_form_equals_the_sequence_form_for_a_flip(rng):
    seed = rng.randrange(2**62)
    for base in ("microgrid", "macrogrid"):
        clean, flipped = maps.make(base, seed=seed), maps.make(f"{base}+hflip", seed=seed)
        frames = [(clean.reset()[0], flipped.reset()[0])]
        for a in [rng.randrange(7) for _ in range(30)]:
            frames.append((clean.step(a)[0], flipped.step(a)[0]))
        obs = np.stack([c for c, _ in frames])
        n = len(frames)
        out = maps.augment(obs, np.zeros(n, dtype=np.int64), np.zeros(n), "hflip", task=base,
                           identity_weight=0)
        assert out.obs.tobytes() == np.stack([f for _, f in frames]).tobytes(), base


def test_bad_calls_raise_typed_errors():
    obs = np.zeros((2, 5, 7, 7, 3), dtype=np.uint8)
    act, rew = np.zeros((2, 5), dtype=np.int64), np.zeros((2, 5), dtype=np.float32)
    with pytest.raises(ValueError, match="did you mean `hflip`") as e:
        maps.augment(obs, act, rew, "hflp", task="microgrid")
    assert e.value.hint.startswith("known augmentations:")
    with pytest.raises(ValueError, match="did you mean `microgrid`"):
        maps.augment(obs, act, rew, "P", task="microgird")
    with pytest.raises(ValueError, match="needs the grid record|no aux was given"):
        maps.augment(obs, act, rew, "P", task="microgrid")
    with pytest.raises(ValueError, match="cannot be applied"):
        maps.augment(obs, act, rew, "invert", task="microgrid")
    with pytest.raises(TypeError, match="obs has dtype float32, expected uint8"):
        maps.augment(obs.astype(np.float32), act, rew, "hflip", task="microgrid")
    with pytest.raises(TypeError, match="not a numpy array"):
        maps.augment(obs.tolist(), act, rew, "hflip", task="microgrid")
    with pytest.raises(TypeError, match="obs has shape"):
        maps.augment(obs[..., :2], act, rew, "hflip", task="microgrid")
    with pytest.raises(TypeError, match="action has shape"):
        maps.augment(obs, act[:, :4], rew, "hflip", task="microgrid")
    with pytest.raises(TypeError, match="action has dtype float64"):
        maps.augment(obs, act.astype(float), rew, "hflip", task="microgrid")
    with pytest.raises(TypeError, match="aux has shape"):
        maps.augment(obs, act, rew, "P", task="microgrid", aux=np.zeros((2, 5, 9), dtype=np.uint8))
    with pytest.raises(ValueError, match="action 9 at row 1, step 2 is out of range"):
        bad = act.copy()
        bad[1, 2] = 9
        maps.augment(obs, bad, rew, "hflip", task="microgrid")
    with pytest.raises(ValueError, match="identity_weight"):
        maps.augment(obs, act, rew, "hflip", task="microgrid", identity_weight=-1)
    with pytest.raises(ValueError, match="out of range"):
        maps.augment(obs, act, rew, "hflip", task="microgrid", seed=-1)
    # A grid record that does not decode is refused, not augmented from.
    with pytest.raises(ValueError):
        maps.augment(obs, act, rew, "P", task="microgrid", aux=np.full((2, 5, 102), 255, dtype=np.uint8),
                     identity_weight=0)


def test_nothing_larger_than_the_batch_is_copied():
    """In a fresh interpreter, augmenting a 48 MiB batch raises the peak resident memory by the
    output batch and little more (a copy of the input would add another 48 MiB)."""
    script = textwrap.dedent("""
        import resource, numpy as np, maps
        obs = np.ones((128, 32, 64, 64, 3), dtype=np.uint8)   # 48 MiB, pages touched
        act, rew = np.zeros((128, 32), dtype=np.int64), np.zeros((128, 32), dtype=np.float32)
        small = maps.augment(obs[:1, :2], act[:1, :2], rew[:1, :2], "hflip", task="macrogrid")
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        out = maps.augment(obs, act, rew, "hflip", task="macrogrid", identity_weight=0)
        after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        print((after - before) / 1024)
    """)
    grown = float(subprocess.run([sys.executable, "-c", script], check=True, capture_output=True,
                                 text=True).stdout)
    assert 40 < grown < 62, f"peak memory grew by {grown:.0f} MiB for a 48 MiB batch"
