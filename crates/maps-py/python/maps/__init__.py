"""maps: the native MiniGrid DoorKey worlds of the `maps` toolkit as Gymnasium environments,
stepped in Rust, and the MAPS augmentations on numpy sequences (docs/python.md).

- `maps.make(task_id, seed=None, obs=None)`: a Gymnasium `Env` for any task id the CLI takes
  (`microgrid`, `MiniGrid-DoorKey-8x8-v0`, `microgrid+hflip`, `macrogrid+sprite-set`);
  the MiniGrid ids are also registered with Gymnasium as `maps/DoorKey-5x5-v0` … and
  `maps/MicroGrid-v0`, `maps/MacroGrid-v0`.
- `maps.make_vec(task_id, num_envs, seed=None)`: a Gymnasium `VectorEnv` stepped in Rust with
  the GIL released, NEXT_STEP autoreset.
- `maps.augment(obs, action, reward, "P+D", task="microgrid", seed=0)`: MAPS augmentations by
  the batch builder's own step.

Unknown ids and augmentations raise `ValueError` with the CLI's "did you mean"; arrays of the
wrong shape or dtype raise `TypeError`; errors carry `.message` and `.hint`.
"""

import importlib.metadata

from maps import _native
from maps._registration import GYMNASIUM_IDS, register
from maps.augment import Batch, augment
from maps.env import MapsEnv, make
from maps.vector import MapsVectorEnv, make_vec

try:
    __version__ = importlib.metadata.version("maps-rl")
except importlib.metadata.PackageNotFoundError:  # run from a source tree
    __version__ = "0+unknown"

#: Every native id, as `maps envs list` shows them.
NATIVE_IDS = tuple(_native.native_ids())
#: The observation modes `obs=` takes (the CLI's `--obs`).
OBS_MODES = tuple(_native.obs_modes)


def augmentations():
    """The augmentation catalog: a dict per augmentation (`id`, `kind` P/D/S, `family`,
    `summary`), in catalog order, as `maps augment list` shows them."""
    return _native.catalog()


def augmented_ids(base):
    """`base+aug` for every augmentation that fits native id `base`, then all of them chained."""
    return _native.augmented_ids(base)


register()

__all__ = [
    "Batch",
    "GYMNASIUM_IDS",
    "MapsEnv",
    "MapsVectorEnv",
    "NATIVE_IDS",
    "OBS_MODES",
    "augment",
    "augmentations",
    "augmented_ids",
    "make",
    "make_vec",
]
