#!/usr/bin/env bash
# Installs the pinned PyTorch 2.13.0 wheel from PyPI: the libtorch that `tch` 0.26 (crate
# maps-agent) builds and links against, and the reference that the parity tests and the
# benchmarks compare with. Idempotent: does nothing when the pinned versions are present.
#
#   python/install_torch.sh              full install (~2.6 GB download, ~5 GB on disk, ~1 min):
#                                        torch and its whole CUDA stack; needed to `import torch`
#                                        (parity fixtures, benchmarks) and to train on a GPU.
#   python/install_torch.sh --cpu-only   torch + libcudart + libcupti only (~540 MB download,
#                                        ~1.25 GB on disk, ~25 s): enough to build maps-agent and
#                                        run it on the CPU; `import torch` does not work.
#
# PYTHON selects the interpreter (default: python3, the one torch-sys runs when
# LIBTORCH_USE_PYTORCH=1 and no virtualenv is active). Prints where libtorch is at the end.
set -euo pipefail

mode=full
for arg in "$@"; do
  case "$arg" in
    --cpu-only) mode=cpu-only ;;
    -h|--help) sed -n '2,16p' "$0"; exit 0 ;;
    *) echo "install_torch.sh: unknown argument '$arg'" >&2; echo "hint: use --cpu-only or nothing" >&2; exit 2 ;;
  esac
done

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
req="$here/requirements-torch.txt"
py="${PYTHON:-python3}"
# The distributions --cpu-only installs (marked (*) in requirements-torch.txt).
mapfile -t core < <(grep -E '# \(\*\)' "$req" | awk '{print $1}')

# What is installed now: "name==version" for every pinned distribution found.
installed() {
  "$py" - "$@" <<'PY'
import sys
from importlib import metadata
for spec in sys.argv[1:]:
    name, version = spec.split("==")
    try:
        if metadata.version(name) == version:
            print(spec)
    except metadata.PackageNotFoundError:
        pass
PY
}

if [[ "$mode" == full ]]; then
  mapfile -t wanted < <(grep -vE '^\s*(#|$)' "$req" | awk '{print $1}')
else
  wanted=("${core[@]}")
fi
mapfile -t have < <(installed "${wanted[@]}")

if [[ "${#have[@]}" -eq "${#wanted[@]}" ]]; then
  echo "install_torch.sh: the ${#wanted[@]} pinned distributions ($mode) are already installed for $py; nothing to do"
else
  start=$SECONDS
  echo "install_torch.sh: installing ${#wanted[@]} pinned distributions ($mode) for $py (${#have[@]} already present)"
  if [[ "$mode" == full ]]; then
    "$py" -m pip install --disable-pip-version-check --root-user-action=ignore -q -r "$req"
  else
    # --no-deps: the wheel declares the whole CUDA stack, but libtorch_cpu.so itself only needs
    # libcudart and libcupti to load (checked with readelf -d).
    "$py" -m pip install --disable-pip-version-check --root-user-action=ignore -q --no-deps "${core[@]}"
  fi
  echo "install_torch.sh: done in $((SECONDS - start)) s"
fi

torch_dir="$("$py" -c 'import importlib.util, os; print(os.path.dirname(importlib.util.find_spec("torch").origin))')"
echo "install_torch.sh: libtorch is $torch_dir (lib: $torch_dir/lib)"
echo "install_torch.sh: build with LIBTORCH_USE_PYTORCH=1 (set in .cargo/config.toml) and $py first on PATH,"
echo "                  or with LIBTORCH=$torch_dir"
