#!/usr/bin/env bash
# Installs what maps needs beside the Rust toolchain, all pinned: the Python reference
# packages the differential tests compare against (minigrid), PyTorch 2.13.0 (whose libtorch
# the agent links, and the reference of the parity tests), gymnasium + ale-py (Atari),
# rliable (the reference of maps-eval's statistics), tensorboard (whose event reader the
# live test of the TensorBoard events reads them with), and the Python package `maps-rl`
# (import `maps`, crates/maps-py, docs/python.md) with maturin and pytest.
# Idempotent: re-running it installs nothing that is already there, and rebuilds the maps-rl
# wheel only when its sources changed.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${MAPS_PYTHON:-python3}
if ! command -v "$PYTHON" >/dev/null; then
  echo "error: $PYTHON not found (hint: install Python 3.10+ or set MAPS_PYTHON)" >&2
  exit 2
fi

need_install() { ! "$PYTHON" - "$@" <<'PY' 2>/dev/null
import sys, importlib.metadata as md
for line in open(sys.argv[1]):
    line = line.split('#')[0].strip()
    if not line:
        continue
    name, version = line.split('==')
    if md.version(name) != version:
        sys.exit(1)
PY
}

for req in python/requirements-minigrid.txt python/requirements-atari.txt python/requirements-report.txt \
  python/requirements-tensorboard.txt python/requirements-py.txt; do
  if need_install "$req"; then
    echo "setup: pip install -r $req" >&2
    "$PYTHON" -m pip install --quiet --disable-pip-version-check -r "$req"
  fi
done

# torch 2.13.0 with its CUDA libraries (the same binary then trains on a GPU when present).
PYTHON="$PYTHON" bash python/install_torch.sh

# The Python package maps-rl, built by maturin in release (maps-py and the crates it depends on
# only: maps-env, maps-augment, maps-replay, maps-error; about 1.5 minutes from scratch on 2
# busy cores). The module records the hash of the sources it was built from
# (maps._native.source_hash), so the wheel is rebuilt only when they changed.
maps_py_sources=$( { find crates/maps-py crates/maps-env crates/maps-augment crates/maps-replay crates/maps-error \
    \( -name tests -o -name benches -o -name examples -o -name __pycache__ \) -prune -o -type f -print \
    | LC_ALL=C sort | xargs sha256sum; sha256sum Cargo.toml Cargo.lock rust-toolchain.toml; } \
  | sha256sum | cut -c1-16)
installed=$("$PYTHON" -c 'import maps._native as n; print(n.source_hash)' 2>/dev/null || true)
if [ "$installed" != "$maps_py_sources" ]; then
  echo "setup: building and installing the maps-rl wheel (crates/maps-py, sources $maps_py_sources)" >&2
  rm -f target/wheels/maps_rl-*.whl
  MAPS_PY_SOURCE_HASH=$maps_py_sources "$PYTHON" -m maturin build --quiet --release \
    -m crates/maps-py/Cargo.toml -i "$PYTHON" -o target/wheels
  "$PYTHON" -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps target/wheels/maps_rl-*.whl
fi
