"""Dump MiniGrid RGB renders as fixtures for the Rust renderer (crates/maps-env/src/render.rs).

Every image comes from the real package (minigrid 3.2.0, numpy 2.2.6): `Grid.render` is wrapped
so that each call records exactly what it was asked to draw (the grid's encoding, the agent's
pose, the highlight mask, the tile size) next to what it returned.

Usage (from the repository root):

    python python/minigrid_render_dump.py crates/maps-env/tests/fixtures

Writes three JSON-lines files:

* `render_doorkey.jsonl` — full and agent-POV renders from DoorKey 5, 6, 8 and 16 episodes
  driven by a noisy scripted policy (so keys get carried and doors unlocked, opened, closed).
* `render_objects.jsonl` — grids holding every object, colour and door state that the Rust grid
  model can express, with the agent on top of different objects, highlight on and off.
* `render_sweep.jsonl` — single-tile renders of every object × agent direction × highlight at
  tile sizes 1–24, 28, 32, 40 (and 100 for two objects), stored as FNV-1a 64
  digests to keep the file small.

Images are stored as a per-file dictionary of tiles (lines with `"kind": "tiles"`) plus, per
case, the tile index of every cell in row-major order. The script cuts the tiles out of the
returned image and checks that pasting them back gives the image, so the fixture holds the
exact bytes Python produced.
"""

from __future__ import annotations

import json
import sys
from collections import deque
from pathlib import Path

import gymnasium as gym
import minigrid
import numpy as np
from minigrid.core.grid import Grid
from minigrid.core.world_object import Ball, Box, Door, Floor, Goal, Key, Lava, Wall

assert minigrid.__version__ == "3.2.0", minigrid.__version__
assert np.__version__ == "2.2.6", np.__version__

COLORS = ["red", "green", "blue", "purple", "yellow", "grey"]  # MiniGrid index order

# --- capturing Grid.render --------------------------------------------------------------

_original_render = Grid.render
_captured: list[dict] = []


def _recording_render(self, tile_size, agent_pos, agent_dir=None, highlight_mask=None):
    img = _original_render(self, tile_size, agent_pos, agent_dir, highlight_mask)
    agent = None
    if agent_pos is not None and agent_dir is not None:
        ax, ay = int(agent_pos[0]), int(agent_pos[1])
        if 0 <= ax < self.width and 0 <= ay < self.height:
            agent = [ax, ay, int(agent_dir)]
    hl = None
    if highlight_mask is not None:
        mask = np.asarray(highlight_mask, dtype=bool)  # indexed [x, y]
        hl = "".join("1" if mask[x, y] else "0" for y in range(self.height) for x in range(self.width))
    _captured.append(
        {
            "width": self.width,
            "height": self.height,
            "grid": self.encode().astype(np.uint8).tobytes().hex(),  # [x][y][c]
            "agent": agent,
            "highlight": hl,
            "tile_size": int(tile_size),
            "image": img.copy(),
        }
    )
    return img


Grid.render = _recording_render


def take_capture() -> dict:
    assert len(_captured) == 1, len(_captured)
    return _captured.pop()


# --- tile dictionary --------------------------------------------------------------------


class TileBook:
    """Unique tiles per tile size, so a case stores indices instead of whole images."""

    def __init__(self):
        self.index: dict[tuple[int, bytes], int] = {}
        self.tiles: dict[int, list[bytes]] = {}

    def add_case(self, name: str, cap: dict) -> dict:
        t, w, h = cap["tile_size"], cap["width"], cap["height"]
        img = cap.pop("image")
        assert img.dtype == np.uint8 and img.shape == (h * t, w * t, 3), img.shape
        ids = []
        for y in range(h):
            for x in range(w):
                tile = np.ascontiguousarray(img[y * t : (y + 1) * t, x * t : (x + 1) * t]).tobytes()
                key = (t, tile)
                if key not in self.index:
                    lst = self.tiles.setdefault(t, [])
                    self.index[key] = len(lst)
                    lst.append(tile)
                ids.append(self.index[key])
        # Pasting the tiles back must give the image exactly.
        back = np.zeros_like(img)
        for k, i in enumerate(ids):
            y, x = divmod(k, w)
            back[y * t : (y + 1) * t, x * t : (x + 1) * t] = np.frombuffer(
                self.tiles[t][i], dtype=np.uint8
            ).reshape(t, t, 3)
        assert np.array_equal(back, img)
        return {"kind": "case", "name": name, **cap, "tiles": ids}

    def lines(self) -> list[dict]:
        return [
            {"kind": "tiles", "tile_size": t, "tiles": [b.hex() for b in lst]}
            for t, lst in sorted(self.tiles.items())
        ]


def write_jsonl(path: Path, rows: list[dict]) -> None:
    with path.open("w") as f:
        for r in rows:
            f.write(json.dumps(r, separators=(",", ":")) + "\n")
    print(f"{path}: {len(rows)} lines, {path.stat().st_size} bytes")


# --- DoorKey episodes -------------------------------------------------------------------

LEFT, RIGHT, FORWARD, PICKUP, DROP, TOGGLE = 0, 1, 2, 3, 4, 5
DIR_VEC = [(1, 0), (0, 1), (-1, 0), (0, -1)]


def first_action_to_face(env, target) -> int | None:
    """BFS over (x, y, dir): the first action of a shortest path to face cell `target`."""
    start = (int(env.agent_pos[0]), int(env.agent_pos[1]), int(env.agent_dir))
    seen = {start: None}
    queue = deque([start])
    while queue:
        s = queue.popleft()
        x, y, d = s
        dx, dy = DIR_VEC[d]
        if (x + dx, y + dy) == tuple(target):
            while seen[s] is not None and seen[s][0] != start:
                s = seen[s][0]
            return None if seen[s] is None else seen[s][1]
        nexts = [((x, y, (d - 1) % 4), LEFT), ((x, y, (d + 1) % 4), RIGHT)]
        fx, fy = x + dx, y + dy
        cell = env.grid.get(fx, fy)
        if cell is None or cell.can_overlap():
            nexts.append(((fx, fy, d), FORWARD))
        for n, a in nexts:
            if n not in seen:
                seen[n] = (s, a)
                queue.append(n)
    return None


def find(env, kind):
    for x in range(env.width):
        for y in range(env.height):
            c = env.grid.get(x, y)
            if c is not None and c.type == kind:
                return (x, y), c
    return None, None


def scripted_action(env, rng) -> int:
    """A noisy solver: fetch the key, open the door, sometimes close it again, go to the goal."""
    if rng.random() < 0.35:
        return int(rng.choice([LEFT, RIGHT, FORWARD, FORWARD, PICKUP, DROP, TOGGLE]))
    door_pos, door = find(env, "door")
    key_pos, _ = find(env, "key")
    if env.carrying is None and key_pos is not None:
        a = first_action_to_face(env, key_pos)
        return PICKUP if a is None else a
    if door is not None and not door.is_open:
        a = first_action_to_face(env, door_pos)
        return TOGGLE if a is None else a
    if door is not None and rng.random() < 0.1:
        a = first_action_to_face(env, door_pos)
        if a is None:
            return TOGGLE
    goal_pos, _ = find(env, "goal")
    a = first_action_to_face(env, goal_pos)
    return FORWARD if a is None else a


def doorkey_cases(book: TileBook) -> list[dict]:
    cases = []
    plans = [  # (size, seed, steps, record every, extra tile sizes)
        (5, 0, 40, 3, [5, 12, 32]),
        (5, 1, 30, 4, [12]),
        (6, 2, 50, 4, [5]),
        (8, 3, 80, 8, [12]),
        (8, 4, 80, 10, []),
        (16, 5, 160, 32, []),
    ]
    for size, seed, steps, every, extra in plans:
        env = gym.make(f"MiniGrid-DoorKey-{size}x{size}-v0")
        env.reset(seed=seed)
        u = env.unwrapped
        rng = np.random.default_rng(1000 + seed)
        k = 0
        for step in range(steps):
            if step % every == 0:
                tiles = [8] + ([extra[(k // 3) % len(extra)]] if extra and k % 3 == 0 else [])
                for t in tiles:
                    if t == 32 and k > 9:
                        continue  # big tiles cost fixture space; a few cases suffice
                    base = f"doorkey{size}_seed{seed}_step{step}_tile{t}"
                    u.get_full_render(True, t)
                    cases.append(book.add_case(base + "_full_hl", take_capture()))
                    if k % 3 == 0:
                        u.get_full_render(False, t)
                        cases.append(book.add_case(base + "_full", take_capture()))
                    u.get_pov_render(t)
                    cases.append(book.add_case(base + "_pov", take_capture()))
                k += 1
            _, _, term, trunc, _ = env.step(scripted_action(u, rng))
            if term or trunc:
                env.reset()
        env.close()
    return cases


# --- every object ------------------------------------------------------------------------


def all_objects() -> list:
    """Every object the Rust grid model can express, plus None (an empty cell)."""
    objs = [None]
    objs += [Wall(c) for c in COLORS]
    objs += [Floor(c) for c in COLORS]
    for c in COLORS:
        objs += [Door(c, is_open=True), Door(c), Door(c, is_locked=True)]
    objs += [Key(c) for c in COLORS]
    objs += [Ball(c) for c in COLORS]
    objs += [Box(c) for c in COLORS]
    objs += [Goal(), Lava()]
    return objs


def object_cases(book: TileBook) -> list[dict]:
    objs = all_objects()
    w, h = 9, 6  # 54 cells hold the 51 objects and 3 empty cells
    grid = Grid(w, h)
    for i, o in enumerate(objs):
        grid.set(i % w, i // w, o)
    rng = np.random.default_rng(7)
    cases = []
    for t, trials in [(8, 4), (5, 2), (3, 1)]:
        for trial in range(trials):
            mask = rng.random((w, h)) < 0.5  # [x, y]
            # The agent on an empty cell, an open door, a floor, a goal, a lava cell...
            i = int(rng.integers(0, len(objs) + 3))
            ax, ay = i % w, i // w
            d = int(rng.integers(0, 4))
            grid.render(t, (ax, ay), d, mask)
            cases.append(book.add_case(f"objects_tile{t}_trial{trial}_hl", take_capture()))
            if trial % 2 == 0:
                grid.render(t, (ax, ay), d, None)
                cases.append(book.add_case(f"objects_tile{t}_trial{trial}", take_capture()))
    # No agent at all.
    grid.render(8, None, None, None)
    cases.append(book.add_case("objects_tile8_noagent", take_capture()))
    # Big tiles: a small grid of the objects whose shapes have the finest detail.
    small = Grid(3, 3)
    for i, o in enumerate([Key("yellow"), Door("yellow", is_locked=True), Door("blue"), Lava(), Box("purple"), Floor("green")]):
        small.set(i % 3, i // 3, o)
    small.render(32, (1, 2), 1, np.array([[True, False, True], [False, True, False], [True, True, False]]))
    cases.append(book.add_case("objects_small_tile32_hl", take_capture()))
    # Agent of every direction on every kind of empty-ish background, at tile 8 and 32.
    for t in [8]:
        g = Grid(4, 3)
        g.set(1, 1, Goal())
        g.set(2, 1, Door("red", is_open=True))
        g.set(3, 1, Lava())
        for d in range(4):
            g.render(t, (d, 1), d, np.array([[d % 2 == 0, True, False]] * 4))
            cases.append(book.add_case(f"agent_dir{d}_tile{t}", take_capture()))
    return cases


# --- tile-size sweep ---------------------------------------------------------------------


def fnv1a64(data: bytes) -> int:
    h = 0xCBF29CE484222325
    for b in data:
        h ^= b
        h = (h * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def sweep_rows(sizes, only=None) -> list[dict]:
    rows = []
    objs = all_objects() if only is None else only
    # MiniGrid grids are at least 3×3: fill one with the object and keep the centre tile.
    one = Grid(3, 3)
    for t in sizes:
        cells = []
        for o in objs:
            for i in range(9):
                one.set(i % 3, i // 3, o)
            enc = None if o is None else [int(v) for v in o.encode()]
            blob = b""
            # Fixed order: agent none, 0, 1, 2, 3; each with highlight off then on.
            for d in [None, 0, 1, 2, 3]:
                for hl in [False, True]:
                    mask = np.full((3, 3), hl)
                    img = _original_render(one, t, (1, 1) if d is not None else None, d, mask)
                    assert img.dtype == np.uint8 and img.shape == (3 * t, 3 * t, 3)
                    blob += np.ascontiguousarray(img[t : 2 * t, t : 2 * t]).tobytes()
            cells.append({"enc": enc, "fnv1a64": f"{fnv1a64(blob):016x}"})
        rows.append({"kind": "sweep", "tile_size": t, "cells": cells})
        print(f"sweep tile {t} done", file=sys.stderr)
    return rows


def main() -> None:
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "crates/maps-env/tests/fixtures")
    out.mkdir(parents=True, exist_ok=True)

    book = TileBook()
    cases = doorkey_cases(book)
    write_jsonl(out / "render_doorkey.jsonl", book.lines() + cases)

    book = TileBook()
    cases = object_cases(book)
    write_jsonl(out / "render_objects.jsonl", book.lines() + cases)

    rows = sweep_rows(list(range(1, 25)) + [28, 32, 40])
    # The float32 vertex maths of the agent triangle first changes pixels at tile 100 (versus
    # doing it all in float64), so pin that size too. (The lava waves' float32 maths changes
    # no visible pixel up to tile 256.)
    rows += sweep_rows([100], only=[None, Lava()])
    write_jsonl(out / "render_sweep.jsonl", rows)


if __name__ == "__main__":
    main()
