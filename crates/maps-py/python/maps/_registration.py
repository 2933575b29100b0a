"""The MiniGrid ids registered with Gymnasium under the `maps/` namespace (spec §11):
`gymnasium.make("maps/DoorKey-5x5-v0")` after `import maps`."""

import gymnasium as gym

#: Gymnasium id → the maps task id it makes.
GYMNASIUM_IDS = {
    "maps/DoorKey-5x5-v0": "MiniGrid-DoorKey-5x5-v0",
    "maps/DoorKey-6x6-v0": "MiniGrid-DoorKey-6x6-v0",
    "maps/DoorKey-8x8-v0": "MiniGrid-DoorKey-8x8-v0",
    "maps/DoorKey-16x16-v0": "MiniGrid-DoorKey-16x16-v0",
    "maps/MicroGrid-v0": "microgrid",
    "maps/MacroGrid-v0": "macrogrid",
    "maps/MacroGrid-6x6-v0": "macrogrid-6x6",
    "maps/MacroGrid-5x5-v0": "macrogrid-5x5",
}


def register():
    """Registers every id of `GYMNASIUM_IDS` (once; importing maps again changes nothing).

    The environments truncate their own episodes at MiniGrid's `max_steps`, so no `TimeLimit`
    is added; `gymnasium.make_vec(id, n, vectorization_mode="vector_entry_point")` gives
    `maps.make_vec`'s Rust-stepped vector env.
    """
    for gym_id, task_id in GYMNASIUM_IDS.items():
        if gym_id in gym.registry:
            continue
        gym.register(
            id=gym_id,
            entry_point="maps.env:MapsEnv",
            vector_entry_point="maps.vector:MapsVectorEnv",
            kwargs={"task_id": task_id},
        )
