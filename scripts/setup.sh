#!/usr/bin/env bash
# Installs what maps needs beside the Rust toolchain, all pinned: the Python reference
# packages the differential tests compare against (minigrid), PyTorch 2.13.0 (whose libtorch
# the agent links, and the reference of the parity tests), gymnasium + ale-py (Atari),
# rliable (the reference of maps-eval's statistics), and tensorboard (whose event reader the
# live test of the TensorBoard events reads them with).
# Idempotent: re-running it installs nothing that is already there.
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
  python/requirements-tensorboard.txt; do
  if need_install "$req"; then
    echo "setup: pip install -r $req" >&2
    "$PYTHON" -m pip install --quiet --disable-pip-version-check -r "$req"
  fi
done

# torch 2.13.0 with its CUDA libraries (the same binary then trains on a GPU when present).
PYTHON="$PYTHON" bash python/install_torch.sh
