#!/usr/bin/env bash
# Builds maps for a GPU machine whose PyTorch is 2.11 (the lent device of docs/gpu.md: torch
# 2.11.0+cu130 under /opt/torch/.venv, no Rust, no network), here, on this machine's CPU.
#
#   scripts/build_gpu.sh [--port-dir DIR] [--jobs N] [--no-test]
#
# What it does, all outside the repository except the output folder:
#  1. installs torch==2.11.0 from PyPI into its own virtualenv ($MAPS_GPU_BUILD_DIR/venv; the
#     normal torch 2.13 install is untouched), plus numpy and PyYAML for `bench/gpu_check.sh --cpu`;
#  2. copies the working tree (tracked and untracked-not-ignored files) to
#     $MAPS_GPU_BUILD_DIR/src and pins tch and torch-sys to 0.24.0 there, the release for
#     PyTorch 2.11 (tch 0.26 with LIBTORCH_BYPASS_VERSION_CHECK does not compile against 2.11:
#     its generated wrapper calls 2.12/2.13 operators such as torch::_philox_uniform);
#  3. builds the `maps` binary, the parity test (crates/maps-agent/tests/parity.rs) and the update
#     bench (crates/maps-agent/benches/update.rs) in release mode against that torch, with an
#     rpath that lists the device's torch lib directory ($MAPS_DEVICE_TORCH_LIB) before the
#     build's own;
#  4. writes them, without debug info, to target/gpu/ (ignored by git; the device tool carries it:
#     `carry: ["target/gpu"]`), with the thesis port's sources (target/gpu/port/, from --port-dir)
#     and BUILD.txt (versions, rpath, sizes);
#  5. runs the parity test here, on the CPU, against torch 2.11 (skip with --no-test).
#
# --port-dir DIR (or MAPS_PORT_DIR): esteveste/dreamerV2-pytorch, a checkout or a (bare) git
#   repository; commit f76e6ef is exported when DIR is a repository, a plain folder is copied as
#   it is. Without it target/gpu/port/ is left as it was (gpu_check.sh skips the port if absent).
#   The port's code is copied into the ignored output folder only, never into the repository.
# --jobs N: cargo's parallel jobs (default 1: the development machine's 2 cores run training).
#
# Environment: MAPS_GPU_BUILD_DIR (default: ../gpu-build beside the repository; ~5 GB: the
# virtualenv, the source copy, cargo's target dir), MAPS_DEVICE_TORCH_LIB (default
# /opt/torch/.venv/lib/python3.12/site-packages/torch/lib), PYTHON (the interpreter that makes
# the virtualenv, default python3). Every step is idempotent; a rerun rebuilds what changed.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${MAPS_GPU_BUILD_DIR:-$(dirname "$repo")/gpu-build}"
device_lib="${MAPS_DEVICE_TORCH_LIB:-/opt/torch/.venv/lib/python3.12/site-packages/torch/lib}"
port_dir="${MAPS_PORT_DIR:-}"
port_commit=f76e6efb902cdc6597ab24dcd9aa9d3077f9e7ab
torch_version=2.11.0
tch_version=0.24.0
jobs=1
test=1
while [[ $# -gt 0 ]]; do
  case "$1" in
    --port-dir) port_dir="$2"; shift 2 ;;
    --jobs) jobs="$2"; shift 2 ;;
    --no-test) test=0; shift ;;
    -h|--help) sed -n '2,32p' "$0"; exit 0 ;;
    *) echo "build_gpu.sh: unknown argument '$1'" >&2
       echo "hint: scripts/build_gpu.sh [--port-dir DIR] [--jobs N] [--no-test]" >&2; exit 2 ;;
  esac
done
out="$repo/target/gpu"
say() { echo "build_gpu.sh: $*" >&2; }
mkdir -p "$build" "$out"

# 1. torch 2.11 in its own virtualenv. torch-sys asks `python` (an active virtualenv's) where
#    torch is, so it must import: the full wheel with its CUDA dependencies (~3 GB).
venv="$build/venv"
if [[ ! -x "$venv/bin/python" ]]; then
  say "making $venv"
  "${PYTHON:-python3}" -m venv "$venv"
fi
have="$("$venv/bin/python" -c 'import torch; print(torch.__version__.split("+")[0])' 2>/dev/null || true)"
if [[ "$have" != "$torch_version" ]]; then
  say "installing torch==$torch_version into $venv (~3 GB download)"
  "$venv/bin/python" -m pip install --disable-pip-version-check --root-user-action=ignore -q "torch==$torch_version"
fi
if ! "$venv/bin/python" -c 'import numpy, yaml' 2>/dev/null; then
  "$venv/bin/python" -m pip install --disable-pip-version-check --root-user-action=ignore -q numpy pyyaml
fi
torch_dir="$("$venv/bin/python" -c 'import torch, os; print(os.path.dirname(torch.__file__))' 2>/dev/null)"
torch_full="$("$venv/bin/python" -c 'import torch; print(torch.__version__)' 2>/dev/null)"
say "torch $torch_full at $torch_dir"

# 2. A copy of the working tree with tch pinned to the release for torch 2.11. Re-made on each
#    run (deleted files go too); tar keeps modification times, so cargo rebuilds only what changed.
src="$build/src"
rm -rf "$src.new"
mkdir -p "$src.new"
(cd "$repo" && git ls-files -co --exclude-standard -z \
  | while IFS= read -r -d '' f; do [[ -e "$f" || -L "$f" ]] && printf '%s\0' "$f"; done \
  | tar --null -T - -cf -) | tar -xf - -C "$src.new"
rm -rf "$src"
mv "$src.new" "$src"
sed -i -E "s/^tch = \\{ version = \"[^\"]*\"/tch = { version = \"=$tch_version\"/" "$src/Cargo.toml"
sed -i -E "s/^torch-sys = \"[^\"]*\"/torch-sys = \"=$tch_version\"/" "$src/crates/maps-agent/Cargo.toml"
if ! grep -q "^tch = { version = \"=$tch_version\"" "$src/Cargo.toml" \
  || ! grep -q "^torch-sys = \"=$tch_version\"" "$src/crates/maps-agent/Cargo.toml"; then
  say "error: could not pin tch/torch-sys to $tch_version in the copy (Cargo.toml's tch line changed?)"
  exit 1
fi
# The same manifests' times as the originals, so that a rerun does not rebuild every crate.
touch -r "$repo/Cargo.toml" "$src/Cargo.toml"
touch -r "$repo/crates/maps-agent/Cargo.toml" "$src/crates/maps-agent/Cargo.toml"

# 3. Build. The build scripts embed the build's torch lib directory as an rpath; RUSTFLAGS adds
#    the device's first. No $ORIGIN entry: torch's libraries (~1 GB) never travel with the binary.
export VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH"
export CARGO_TARGET_DIR="$build/target"
export RUSTFLAGS="-C link-arg=-Wl,-rpath,$device_lib"
export CARGO_PROFILE_RELEASE_DEBUG=false
unset LIBTORCH LIBTORCH_BYPASS_VERSION_CHECK
start=$SECONDS
say "building in $src (target $CARGO_TARGET_DIR, -j $jobs)"
artifacts="$build/artifacts.jsonl"
(
  cd "$src"
  cargo build --release -j "$jobs" -p maps-cli --bin maps --message-format=json-render-diagnostics
  cargo build --release -j "$jobs" -p maps-agent --test parity --bench update --message-format=json-render-diagnostics
) >"$artifacts"
say "built in $((SECONDS - start)) s"

# 4. The carried folder: stripped binaries, the port's sources, BUILD.txt.
exe() {
  python3 - "$artifacts" "$1" "$2" <<'PY'
import json, sys
path, kind, name = sys.argv[1:]
found = None
for line in open(path):
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["name"] == name \
            and kind in m["target"]["kind"]:
        found = m["executable"]
print(found or "")
PY
}
for spec in "bin maps maps" "test parity parity" "bench update update"; do
  read -r kind name dest <<<"$spec"
  path="$(exe "$kind" "$name")"
  [[ -n "$path" ]] || { say "error: cargo reported no $kind target '$name'"; exit 1; }
  strip --strip-debug -o "$out/$dest.tmp" "$path"
  mv "$out/$dest.tmp" "$out/$dest"
done

if [[ -n "$port_dir" ]]; then
  rm -rf "$out/port.new"
  mkdir -p "$out/port.new"
  if git -C "$port_dir" rev-parse --git-dir >/dev/null 2>&1; then
    # A mirror may lack the port's large assets; git archive then complains about them even
    # though the two folders asked for are whole, so its messages are shown only on a failure.
    if ! git -C "$port_dir" archive "$port_commit" common dreamerv2 2>"$build/port-archive.err" \
        | tar -xf - -C "$out/port.new" || [[ ! -f "$out/port.new/dreamerv2/agent.py" ]]; then
      cat "$build/port-archive.err" >&2
      say "error: could not export common/ and dreamerv2/ at $port_commit from $port_dir"
      exit 1
    fi
    port_from="$port_dir at $port_commit"
  elif [[ -f "$port_dir/dreamerv2/agent.py" ]]; then
    cp -r "$port_dir/common" "$port_dir/dreamerv2" "$out/port.new/"
    port_from="$port_dir (a plain folder, commit not checked)"
  else
    say "error: --port-dir $port_dir holds no dreamerv2/agent.py and is no git repository"
    say "hint: git clone https://github.com/esteveste/dreamerV2-pytorch /tmp/dreamerv2-port"
    exit 2
  fi
  find "$out/port.new" -name '__pycache__' -prune -exec rm -rf {} +
  rm -rf "$out/port"
  mv "$out/port.new" "$out/port"
elif [[ -f "$out/port/dreamerv2/agent.py" ]]; then
  port_from="kept from an earlier build"
else
  port_from="absent (no --port-dir): gpu_check.sh skips the port"
fi

rpath="$(readelf -d "$out/maps" | sed -n 's/.*(RUNPATH).*\[\(.*\)\]/\1/p')"
tree_kib="$(cd "$repo" && git ls-files -co --exclude-standard -z | du -cb --files0-from=- 2>/dev/null | tail -1 | cut -f1)"
tree_kib=$(( tree_kib / 1024 ))
# The committed results (docs/results/) need not travel: scripts/results_aside.sh sets them
# aside for the call.
results_kib="$(cd "$repo" && git ls-files -co --exclude-standard -z -- docs/results | du -cb --files0-from=- 2>/dev/null | tail -1 | cut -f1)"
results_kib=$(( ${results_kib:-0} / 1024 ))
out_kib="$(du -sk "$out" | cut -f1)"
{
  echo "torch $torch_version"
  echo "torch_full $torch_full"
  echo "tch $tch_version"
  echo "built $(date -u +%Y-%m-%dT%H:%M:%SZ) from $(cd "$repo" && git rev-parse --short HEAD)$(cd "$repo" && git diff --quiet HEAD -- . 2>/dev/null || echo ' + uncommitted changes')"
  echo "build_python $venv/bin/python"
  echo "build_torch_lib $torch_dir/lib"
  echo "device_torch_lib $device_lib"
  echo "runpath $rpath"
  echo "port $port_from"
  for f in maps parity update; do echo "size_kib $f $(( $(stat -c %s "$out/$f") / 1024 ))"; done
  echo "size_kib target/gpu $out_kib"
  echo "size_kib working_tree $tree_kib"
  echo "size_kib docs/results $results_kib"
} >"$out/BUILD.txt"
cat "$out/BUILD.txt" >&2
if (( out_kib + tree_kib - results_kib > 60 * 1024 )); then
  say "error: target/gpu ($out_kib KiB) and the working tree without docs/results ($(( tree_kib - results_kib )) KiB) exceed 60 MiB of the device tool's 64 MiB"
  exit 1
elif (( out_kib + tree_kib > 60 * 1024 )); then
  say "note: with docs/results ($results_kib KiB) the working tree is over the device tool's limit;" \
    "set it aside for the call: scripts/results_aside.sh out, then back (docs/gpu.md)"
fi

# 5. Parity here, on the CPU, against torch 2.11 (the rpath finds the virtualenv's libraries).
if [[ "$test" == 1 ]]; then
  say "parity test on the CPU against torch $torch_full"
  loaded="$(cd "$src/crates/maps-agent" && env -u LD_LIBRARY_PATH ldd "$out/parity" | awk '/libtorch_cpu/ {print $3}')"
  say "the parity binary loads $loaded"
  (cd "$src/crates/maps-agent" && env -u LD_LIBRARY_PATH MAPS_PARITY_DEVICE=cpu "$out/parity" --test-threads 1 --nocapture)
fi
say "done: carry target/gpu (${out_kib} KiB); run bench/gpu_check.sh there (docs/gpu.md)"
