"""Typed errors across the boundary: unknown ids and augmentations are ValueErrors with the CLI's
"did you mean" and hint, wrong types are TypeErrors, a step before reset is Gymnasium's
ResetNeeded, and a Rust panic arrives as a RuntimeError instead of crossing into Python."""

import subprocess
import sys

import numpy as np
import pytest
from gymnasium.error import ResetNeeded

import maps
from maps import _native


def test_unknown_ids_say_did_you_mean_as_the_cli_does():
    with pytest.raises(ValueError) as e:
        maps.make("microgird")
    assert e.value.message == "unknown environment id `microgird`"
    assert e.value.hint.startswith("did you mean `microgrid`? Known ids: microgrid, macrogrid")
    assert str(e.value) == f"{e.value.message}\nhint: {e.value.hint}"
    with pytest.raises(ValueError, match="in task `macrogrid\\+sprite-sett`: unknown augmentation "
                                         "`sprite-sett`; did you mean `sprite-set`\\?"):
        maps.make("macrogrid+sprite-sett")
    with pytest.raises(ValueError, match="cannot be applied"):
        maps.make("microgrid+channel-shuffle")
    with pytest.raises(ValueError, match="did you mean `symbolic`") as e:
        maps.make("microgrid", obs="symbolc")
    assert "rgb-partial" in e.value.hint


def test_gymnasium_ids_point_to_gymnasium():
    with pytest.raises(ValueError, match="is a Gymnasium task") as e:
        maps.make("gym:ALE/Pong-v5")
    assert 'gymnasium.make("ALE/Pong-v5")' in e.value.hint


def test_bad_seeds_and_actions():
    with pytest.raises(ValueError, match="seed -1 is out of range"):
        maps.make("microgrid", seed=-1)
    with pytest.raises(ValueError, match="out of range"):
        maps.make("microgrid").reset(seed=2**64)
    with pytest.raises(TypeError, match="seed must be an integer"):
        maps.make("microgrid", seed=1.5)
    env = maps.make("microgrid", seed=0)
    with pytest.raises(ResetNeeded, match="step called before reset") as e:
        env.step(0)
    assert e.value.hint == "call reset() once before stepping"
    env.reset()
    with pytest.raises(ValueError, match="action 7 at this step is out of range"):
        env.step(7)
    with pytest.raises(ValueError, match="out of range"):
        env.step(-1)
    with pytest.raises(TypeError, match="not a bool"):
        env.step(True)
    with pytest.raises(TypeError, match="not str"):
        env.step("2")
    # Refused calls changed nothing: the episode goes on.
    assert env.step(np.int64(2))[0].shape == (7, 7, 3)


def test_a_panic_arrives_as_a_runtime_error_and_python_goes_on():
    with pytest.raises(RuntimeError, match="internal error in maps: deliberate") as e:
        _native._panic("deliberate")
    assert "bug in maps" in e.value.hint
    # pyo3's own PanicException derives from BaseException, not Exception: ours is a plain
    # RuntimeError, which `except Exception` catches.
    try:
        _native._panic("again")
    except Exception as caught:  # noqa: BLE001
        assert type(caught) is RuntimeError
    assert maps.make("microgrid", seed=1).reset()[0].shape == (7, 7, 3)


def test_a_panic_does_not_abort_the_interpreter():
    code = "from maps import _native\ntry:\n  _native._panic('x')\nexcept RuntimeError:\n  print('caught')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "caught", out.stderr
