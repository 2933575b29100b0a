"""`maps.augment`: MAPS augmentations on numpy sequences, by the Rust batch builder's own step."""

from typing import NamedTuple, Optional

import numpy as np

from maps import _args, _native


class Batch(NamedTuple):
    """Augmented sequences: `[B, T, ...]` arrays (`[T, ...]` when one sequence was given).

    The step conventions are the batch builder's (DreamerV2's): `action[t]` led to `obs[t]`,
    `reward[t]` was received on arriving there, `is_first[t]` starts an episode (its action and
    reward are meaningless), `is_terminal[t]` only for termination. `random-noop` inserts steps
    (a repeated frame with a random action and reward 0) and drops those pushed past the end, so
    every array, flags and aux included, may differ from the input.
    """

    obs: np.ndarray
    """uint8, the task's observation shape last."""
    action: np.ndarray
    """int64."""
    reward: np.ndarray
    """float32 (the builder's type)."""
    is_first: np.ndarray
    is_last: np.ndarray
    is_terminal: np.ndarray
    aux: Optional[np.ndarray]
    """uint8 `[..., aux_len]`, moved with the frames; None when no aux was given."""
    augmentation: list
    """The augmentation each sequence got (`"identity"` for none), one per sequence."""


def augment(obs, action, reward, augmentation, *, task, seed=0, batch=0, obs_mode=None,
            aux=None, is_first=None, is_last=None, is_terminal=None, identity_weight=None):
    """Applies MAPS augmentation `augmentation` to sequences recorded on `task`.

    `augmentation` is what `maps pretrain --augment` takes: one id (`"hflip"`), a group (`"P"`,
    `"P+D"`, `"P+D+S"`; members that do not fit the task are left out) or a weighted mix
    (`"hflip:2,random-noop:1"`). Each sequence draws one member — or the identity, with the
    builder's default weight (the mean entry weight: probability 1/(n+1) for n equal members)
    unless `identity_weight` says otherwise (0: never) — and the member's random parameters,
    once per sequence, from the builder's generator of (`seed`, `batch`, row): the same
    (seed, batch) gives the same result, so give each batch its own `batch` number.

    Arrays: `obs` uint8 `[T, *obs_shape]` or `[B, T, *obs_shape]` with the task's observation
    shape (`maps.make(task, obs=obs_mode).observation_space.shape`), `action` integers and
    `reward` numbers `[T]` or `[B, T]`, optional bool flags `is_first`, `is_last`,
    `is_terminal` of that shape (all false when not given) and `aux` uint8
    `[..., aux_len]`: each step's grid record, as `info["aux"]` of envs made with `aux=True`.
    Augmentations that redraw RGB frames or find the exterior walls (`color-static`,
    `exterior-color-swap`, `sprite-set` …) need `aux`; without it naming them is an error.

    Nothing larger than the batch is copied: `obs` and `aux` must already be uint8 (they are
    read in place, strided or not), only the small arrays are converted, and the result is new
    arrays. The GIL is released while the rows are augmented.
    """
    action = _args.typed_array("action", action, "iu", np.int64, "an integer dtype")
    reward = _args.typed_array("reward", reward, "fiu", np.float32, "a numeric dtype")
    flags = [None if f is None else _args.typed_array(name, f, "b", np.bool_, "bool")
             for name, f in (("is_first", is_first), ("is_last", is_last),
                             ("is_terminal", is_terminal))]
    if identity_weight is not None:
        identity_weight = float(identity_weight)
    out = _native.augment(obs, action, reward, augmentation, task,
                          _args.seed(seed, "seed"), _args.seed(batch, "batch"), obs_mode, aux,
                          *flags, identity_weight)
    return Batch(**out)
