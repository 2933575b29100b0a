"""One Gymnasium environment behind a binary pipe, for the `maps-gym` Rust bridge.

The Rust side starts this script as `python3 gym_worker.py`, writes requests to its stdin and
reads replies from its stdout. Everything else the process prints goes to stderr, which the
Rust side keeps the tail of for error messages. The wire format (protocol version 1) is
specified in docs/gym-bridge.md; keep the two in step and bump PROTOCOL on any change.

Two pipelines:

* "ale": ids whose entry point is ale-py's AtariEnv (or a subclass). The env is made with
  frameskip=1 and ALE's own sticky actions, and this script applies the DreamerV2 Atari
  preprocessing through the ALE interface: action repeat with a max over the last two frames,
  up to `noops` no-op starts, optional terminal on life loss. It sends the max-pooled full
  screen; the Rust side does the area resize (cheaper there than in numpy).
* "generic": any other env with a Discrete action space and uint8 image observations
  ([H, W], [H, W, 1] or [H, W, 3]); frames are passed through unchanged.

Frames reach the caller either after each reply header on the pipe, or, when the caller asks
for it, in a shared-memory file of two frame slots that both sides map (no copy through the
kernel; the reply then carries only the header).
"""

import difflib
import json
import os
import struct
import sys
import traceback

PROTOCOL = 1

OP_MAKE = b"M"
OP_RESET = b"R"
OP_STEP = b"S"
OP_LIST = b"L"
OP_QUIT = b"Q"

STATUS_OK = 0
STATUS_ERROR = 1

FLAG_TERMINATED = 1
FLAG_TRUNCATED = 2
FLAG_RESET = 4

# Reply header of a step: status u8, reward f64, flags u8, lives i32 (little-endian, packed).
STEP_HEADER = struct.Struct("<BdBi")
# Reply header of a reset: status u8, lives i32.
RESET_HEADER = struct.Struct("<Bi")


class BridgeError(Exception):
    """An error with a machine-readable kind that the Rust side turns into a typed error."""

    def __init__(self, kind, message, **extra):
        super().__init__(message)
        self.kind = kind
        self.message = message
        self.extra = extra


class Channel:
    """Reads requests from one fd and writes replies to another.

    Reads are buffered so that a request (opcode and payload, written at once by the caller)
    costs one system call; writes are not.
    """

    def __init__(self, rfd, wfd):
        self.rfd = rfd
        self.wfd = wfd
        self.pending = b""

    def read(self, n):
        """Exactly n bytes, or b"" when the parent closed the pipe first."""
        data = self.pending
        while len(data) < n:
            chunk = os.read(self.rfd, 65536)
            if not chunk:
                return b""
            data += chunk
        self.pending = data[n:]
        return data[:n]

    def write(self, *parts):
        if len(parts) == 1:
            # The common reply with frames in shared memory: the header alone.
            view = memoryview(parts[0]).cast("B")
            while view:
                view = view[os.write(self.wfd, view) :]
            return
        total = sum(memoryview(p).nbytes for p in parts)
        done = os.writev(self.wfd, parts)
        if done < total:
            # A signal interrupted the write; send the rest in one piece.
            rest = b"".join(bytes(memoryview(p).cast("B")) for p in parts)[done:]
            view = memoryview(rest)
            while view:
                view = view[os.write(self.wfd, view) :]

    def write_json(self, status, value):
        body = json.dumps(value).encode()
        self.write(struct.pack("<BI", status, len(body)), body)


class PipeFrames:
    """Frames travel in the reply, after its header."""

    name = "pipe"

    def reply(self, channel, header, frame):
        channel.write(header, frame)

    def reply_with_reset(self, channel, header, final, reset):
        """`final` was returned by `hold` before the reset."""
        channel.write(header, final, reset)

    def hold(self, frame):
        # The reset reuses the frame's buffer, so keep a copy.
        return bytes(memoryview(frame).cast("B"))


class SharedFrames:
    """Frames stay in a file both sides map (two slots); replies carry only the header.

    The caller created nothing yet: this side creates the file at the path it was given and
    sizes it; the caller maps it after the handshake and unlinks it. Slot 0 holds the frame of
    every reply; after an auto-reset, slot 1 holds the finished episode's last frame.
    """

    name = "shm"

    def __init__(self, path, shape):
        import mmap

        import numpy as np

        self.np = np
        size = int(np.prod(shape))
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            os.ftruncate(fd, 2 * size)
            self.map = mmap.mmap(fd, 2 * size)
        finally:
            os.close(fd)
        self.slots = [
            np.frombuffer(self.map, np.uint8, size, k * size).reshape(shape) for k in (0, 1)
        ]

    def place(self, frame):
        if frame is not self.slots[0]:
            self.np.copyto(self.slots[0], frame.reshape(self.slots[0].shape))

    def reply(self, channel, header, frame):
        self.place(frame)
        channel.write(header)

    def reply_with_reset(self, channel, header, final, reset):
        self.place(reset)
        channel.write(header)

    def hold(self, frame):
        self.np.copyto(self.slots[1], frame.reshape(self.slots[1].shape))
        return None


def import_gymnasium():
    try:
        import gymnasium
    except ImportError as e:
        raise BridgeError("missing_package", str(e), package="gymnasium") from e
    try:
        import ale_py  # noqa: F401  (importing it registers the ALE/ ids)
    except ImportError:
        pass
    return gymnasium


def close_ids(gymnasium, env_id):
    ids = list(gymnasium.registry.keys())
    return difflib.get_close_matches(env_id, ids, n=5, cutoff=0.6)


def find_spec(gymnasium, env_id):
    """The registry entry of `env_id` ("[module:]id"), importing the module first."""
    module, name = (None, env_id) if ":" not in env_id else env_id.split(":", 1)
    if module is not None:
        try:
            __import__(module)
        except ModuleNotFoundError as e:
            raise BridgeError(
                "missing_package", f"cannot import module '{module}': {e}", package=module
            ) from e
    if name.startswith("ALE/"):
        try:
            import ale_py  # noqa: F401
        except ImportError as e:
            raise BridgeError("missing_package", str(e), package="ale-py") from e
    try:
        return gymnasium.spec(name)
    except gymnasium.error.Error as e:
        raise BridgeError(
            "unknown_id", str(e), id=name, suggestions=close_ids(gymnasium, name)
        ) from e


def is_ale_entry(gymnasium, spec):
    try:
        from ale_py.env import AtariEnv
    except ImportError:
        return False
    entry = spec.entry_point
    if isinstance(entry, str):
        try:
            entry = gymnasium.envs.registration.load_env_creator(entry)
        except Exception:
            return False
    return isinstance(entry, type) and issubclass(entry, AtariEnv)


def check_rom(env_id, game):
    """ALE ends the whole process on a ROM it cannot load, so look before loading."""
    from ale_py import roms

    path = None
    try:
        path = roms.get_rom_path(game) if isinstance(game, str) else None
    except OSError as e:
        raise BridgeError("rom_unavailable", str(e), id=env_id, game=str(game)) from e
    if path is None or not os.path.isfile(path):
        raise BridgeError(
            "rom_unavailable",
            f"ale-py has no ROM named '{game}'",
            id=env_id,
            game=str(game),
        )


class AlePipeline:
    """DreamerV2's Atari preprocessing, driven through the ALE interface for speed."""

    name = "ale"

    def __init__(self, gymnasium, env_id, spec, atari):
        import numpy as np

        if "game" in spec.kwargs:
            # (A subclass that names its game itself is on its own here.)
            check_rom(env_id, spec.kwargs["game"])
        self.np = np
        self.grayscale = bool(atari["grayscale"])
        max_frames = int(atari["max_frames"])
        self.env = gymnasium.make(
            env_id,
            obs_type="grayscale" if self.grayscale else "rgb",
            frameskip=1,
            # ALE applies stickiness on every emulator frame, as in DreamerV2.
            repeat_action_probability=float(atari["sticky"]),
            full_action_space=bool(atari["full_action_space"]),
            max_num_frames_per_episode=max_frames if max_frames > 0 else None,
        )
        core = self.env.unwrapped
        self.core = core
        self.ale = core.ale
        self.action_set = list(core._action_set)
        meanings = core.get_action_meanings()
        if meanings[0] != "NOOP":
            raise BridgeError(
                "error", f"action 0 of {env_id} is {meanings[0]}, not NOOP; no-op starts need it"
            )
        self.meanings = meanings
        self.frameskip = int(atari["frameskip"])
        self.noops = int(atari["noops"])
        self.life_loss_terminal = bool(atari["life_loss_terminal"])
        height, width = self.ale.getScreenDims()
        shape = (height, width) if self.grayscale else (height, width, 3)
        self.frame_shape = [height, width, 1 if self.grayscale else 3]
        self.buffers = [np.zeros(shape, np.uint8), np.zeros(shape, np.uint8)]
        self.grab = self.ale.getScreenGrayscale if self.grayscale else self.ale.getScreenRGB
        self.lives = 0
        self.game = spec.kwargs.get("game")

    def reset(self, seed):
        ale = self.ale
        self.env.reset(seed=seed)
        noops = int(self.core.np_random.integers(1, self.noops + 1)) if self.noops > 0 else 0
        noop = self.action_set[0]
        for _ in range(noops):
            ale.act(noop, 1.0)
            if ale.game_over(with_truncation=False) or ale.game_truncated():
                self.env.reset(seed=seed)
        self.lives = ale.lives()
        self.grab(self.buffers[0])
        self.buffers[1].fill(0)
        return self.pooled(), self.lives

    def attach(self, out):
        """Pools into `out` (a shared-memory slot) from now on."""
        out[...] = self.buffers[0].reshape(out.shape)
        self.buffers[0] = out.reshape(self.buffers[0].shape)

    def step(self, action):
        ale = self.ale
        act = self.action_set[action]
        last = self.frameskip - 1
        total = 0.0
        terminated = truncated = False
        for t in range(self.frameskip):
            total += ale.act(act, 1.0)
            # One call per frame in the common case; which flag it was only at the end.
            if ale.game_over():
                terminated = ale.game_over(with_truncation=False)
                truncated = ale.game_truncated()
            if self.life_loss_terminal:
                lives = ale.lives()
                terminated = terminated or lives < self.lives
                self.lives = lives
            if terminated or truncated:
                break
            # Only the last two frames of the repeat are kept; an early end leaves the older
            # contents in place, exactly like Gymnasium's AtariPreprocessing.
            if t == last - 1:
                self.grab(self.buffers[1])
            elif t == last:
                self.grab(self.buffers[0])
        return self.pooled(), total, terminated, truncated, ale.lives()

    def pooled(self):
        if self.frameskip > 1:
            self.np.maximum(self.buffers[0], self.buffers[1], out=self.buffers[0])
        return self.buffers[0]


class GenericPipeline:
    """Any Gymnasium env with discrete actions and uint8 image frames, passed through."""

    name = "generic"

    def __init__(self, gymnasium, env_id, spec):
        import numpy as np

        self.np = np
        self.env = gymnasium.make(env_id)
        obs_space = self.env.observation_space
        act_space = self.env.action_space
        spaces = gymnasium.spaces
        ok_obs = (
            isinstance(obs_space, spaces.Box)
            and obs_space.dtype == np.uint8
            and (
                len(obs_space.shape) == 2
                or (len(obs_space.shape) == 3 and obs_space.shape[2] in (1, 3))
            )
        )
        ok_act = isinstance(act_space, spaces.Discrete) and int(act_space.start) == 0
        if not (ok_obs and ok_act):
            raise BridgeError(
                "unsupported_space",
                f"{env_id} has observation space {obs_space} and action space {act_space}",
                observation=str(obs_space),
                action=str(act_space),
            )
        shape = obs_space.shape
        self.frame_shape = [shape[0], shape[1], 1 if len(shape) == 2 else shape[2]]
        self.n_actions = int(act_space.n)
        meanings = getattr(self.env.unwrapped, "get_action_meanings", None)
        try:
            self.meanings = list(meanings()) if meanings else None
        except Exception:
            self.meanings = None
        self.game = None

    def attach(self, out):
        """Frames are copied into the slot on reply; nothing to do."""

    def frame(self, obs):
        frame = self.np.ascontiguousarray(obs, dtype=self.np.uint8)
        if frame.size != self.frame_shape[0] * self.frame_shape[1] * self.frame_shape[2]:
            raise BridgeError(
                "error", f"observation of shape {frame.shape} does not match {self.frame_shape}"
            )
        return frame

    def reset(self, seed):
        obs, info = self.env.reset(seed=seed)
        return self.frame(obs), int(info.get("lives", -1))

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        lives = int(info.get("lives", -1))
        return self.frame(obs), float(reward), bool(terminated), bool(truncated), lives


def versions():
    out = {"python": sys.version.split()[0]}
    for name in ("gymnasium", "ale_py", "numpy"):
        module = sys.modules.get(name)
        if module is not None:
            out[name] = getattr(module, "__version__", "?")
    return out


def make(request):
    if request.get("protocol") != PROTOCOL:
        raise BridgeError(
            "protocol", f"worker speaks protocol {PROTOCOL}, caller {request.get('protocol')}"
        )
    gymnasium = import_gymnasium()
    import numpy  # noqa: F401  (a gymnasium dependency; reported in versions)

    env_id = request["id"]
    spec = find_spec(gymnasium, env_id)
    if is_ale_entry(gymnasium, spec):
        pipeline = AlePipeline(gymnasium, env_id, spec, request["atari"])
        n_actions = len(pipeline.action_set)
    else:
        pipeline = GenericPipeline(gymnasium, env_id, spec)
        n_actions = pipeline.n_actions
    frames = PipeFrames()
    if request.get("shm"):
        shape = tuple(pipeline.frame_shape)
        try:
            frames = SharedFrames(request["shm"], shape)
            pipeline.attach(frames.slots[0])
        except OSError as e:
            print(f"gym_worker: shared memory unavailable ({e}); frames go through the pipe",
                  file=sys.stderr)
            frames = PipeFrames()
    info = {
        "protocol": PROTOCOL,
        "transport": frames.name,
        "pipeline": pipeline.name,
        "frame_shape": pipeline.frame_shape,
        "dtype": "uint8",
        "n_actions": n_actions,
        "action_meanings": pipeline.meanings,
        "game": pipeline.game,
        "versions": versions(),
    }
    return pipeline, frames, info


def error_reply(channel, exc):
    if isinstance(exc, BridgeError):
        value = {"kind": exc.kind, "message": exc.message, **exc.extra}
    else:
        value = {"kind": "error", "message": f"{type(exc).__name__}: {exc}"}
    value["traceback"] = traceback.format_exc()
    channel.write_json(STATUS_ERROR, value)


def serve(channel):
    pipeline = None
    frames = PipeFrames()
    n_actions = 0
    while True:
        op = channel.read(1)
        if op == b"" or op == OP_QUIT:
            return
        try:
            if op == OP_STEP:
                raw = channel.read(5)
                if not raw:
                    return
                action, autoreset = struct.unpack("<IB", raw)
                if pipeline is None:
                    raise BridgeError("protocol", "step before make")
                if action >= n_actions:
                    raise BridgeError("error", f"action {action} out of range 0..{n_actions}")
                frame, reward, terminated, truncated, lives = pipeline.step(action)
                flags = (FLAG_TERMINATED if terminated else 0) | (
                    FLAG_TRUNCATED if truncated else 0
                )
                if autoreset and (terminated or truncated):
                    final = frames.hold(frame)
                    first, lives = pipeline.reset(None)
                    header = STEP_HEADER.pack(STATUS_OK, reward, flags | FLAG_RESET, lives)
                    frames.reply_with_reset(channel, header, final, first)
                else:
                    frames.reply(channel, STEP_HEADER.pack(STATUS_OK, reward, flags, lives), frame)
            elif op == OP_RESET:
                raw = channel.read(9)
                if not raw:
                    return
                has_seed, seed = struct.unpack("<BQ", raw)
                if pipeline is None:
                    raise BridgeError("protocol", "reset before make")
                frame, lives = pipeline.reset(seed if has_seed else None)
                frames.reply(channel, RESET_HEADER.pack(STATUS_OK, lives), frame)
            elif op == OP_MAKE:
                (length,) = struct.unpack("<I", channel.read(4))
                request = json.loads(channel.read(length))
                pipeline, frames, info = make(request)
                n_actions = info["n_actions"]
                channel.write_json(STATUS_OK, info)
            elif op == OP_LIST:
                gymnasium = import_gymnasium()
                channel.write_json(STATUS_OK, {"ids": sorted(gymnasium.registry.keys())})
            else:
                raise BridgeError("protocol", f"unknown request {op!r}")
        except Exception as exc:  # every failure goes back to the caller as a typed reply
            error_reply(channel, exc)


def main():
    # The protocol gets a private copy of stdout; fd 1 then points at stderr so that prints
    # from Python libraries or the emulator cannot corrupt the byte stream.
    wfd = os.dup(1)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    try:
        import fcntl

        # Larger pipe buffers let a worker finish writing a frame while the parent still reads
        # another worker's reply (Linux only; best effort).
        fcntl.fcntl(wfd, 1031, 1 << 20)  # F_SETPIPE_SZ
    except Exception:
        pass
    serve(Channel(0, wfd))


if __name__ == "__main__":
    main()
