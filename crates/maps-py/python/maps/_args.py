"""Argument checks shared by the package's entry points (seeds, actions, entropy), raising
errors shaped like the native ones: the text is the message then `hint: …`, and both are
attributes (`err.message`, `err.hint`)."""

import operator

import numpy as np

SEED_LIMIT = 2**64


def error(cls, message, hint):
    """An exception of class `cls` with `message` and `hint`, as the native module raises them."""
    e = cls(f"{message}\nhint: {hint}")
    e.message, e.hint = message, hint
    return e


def seed(value, what="seed"):
    """`value` as a seed the native environments take: an integer in [0, 2**64).

    Gymnasium's seeds are non-negative integers; the native port of numpy's SeedSequence takes
    them below 2**64.
    """
    try:
        s = operator.index(value)
    except TypeError:
        raise error(TypeError, f"{what} must be an integer, not {type(value).__name__}",
                    "seeds are integers in [0, 2**64), or None") from None
    if not 0 <= s < SEED_LIMIT:
        raise error(ValueError, f"{what} {s} is out of range", "seeds are integers in [0, 2**64)")
    return s


def entropy_seed():
    """A fresh seed from the operating system's entropy, as Gymnasium seeds an environment that
    is reset without one before it was ever seeded."""
    return int(np.random.SeedSequence().generate_state(1, np.uint64)[0])


def action(value):
    """A single discrete action as an integer (numpy integers and 0-d integer arrays too)."""
    hint = "an action is an integer in the action space, e.g. env.action_space.sample()"
    if isinstance(value, (bool, np.bool_)):
        raise error(TypeError, "an action is an integer, not a bool", hint)
    try:
        return operator.index(value)
    except TypeError:
        raise error(TypeError, f"an action is an integer, not {type(value).__name__}", hint) from None


def typed_array(name, value, kinds, dtype, what):
    """`value` as an array of `dtype`: its dtype's kind must be one of `kinds` (converted without
    a copy when it already has `dtype`)."""
    a = np.asarray(value)
    if a.dtype.kind not in kinds:
        raise error(TypeError, f"{name} has dtype {a.dtype}, expected {what}",
                    f"give {name} as a numpy array of {what}")
    return a.astype(dtype, copy=False)
