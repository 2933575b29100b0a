#!/usr/bin/env bash
# The GPU check of docs/gpu.md, in one command of at most ~9 minutes, on a CUDA machine whose
# torch is the one scripts/build_gpu.sh built against (2.11: the lent device). It needs no Rust,
# no crates and no network: the binaries and the thesis port come in target/gpu/.
#
#   bench/gpu_check.sh            on the GPU: every step below, results in $OUT (else target/gpu-check)
#   bench/gpu_check.sh --cpu      dry run on this machine's CPU: every step, tiny, to test the script
#   options: --out DIR, --budget SECONDS (default 540), --skip-port, --skip-train
#
# Steps, each under `timeout`, in this order, skipped when the budget is spent:
#  1. info: the GPU, the torch that the binaries load, BUILD.txt;
#  2. parity (crates/maps-agent/tests/parity.rs, 4 tests): on the CPU, then on CUDA in f32 (bound
#     1e-4) and bf16 (bound 1e-1) on the committed fixtures, then CUDA f32 on fixtures of a fresh
#     seed made by python/dreamer_reference.py with the machine's torch. CUDA runs with
#     NVIDIA_TF32_OVERRIDE=0 (f32 convolutions in f32, not cuDNN's default TF32);
#  3. the update bench (crates/maps-agent/benches/update.rs --json) at the thesis size
#     (`microgrid`: RSSM 600/600/32×32, batch 50×50) and the `atari` preset (conv 48, heads
#     4×400, batch 50×50, 18 actions), f32 and bf16, then the thesis port's update on the same
#     GPU (bench/port_bench.py --device cuda) in f32;
#  4. a 2-minute training run: `maps train --preset macrogrid` (the thesis' Atari-sized network
#     on MacroGrid, batch 50×50) on CUDA, stopped by SIGTERM at 120 s (it checkpoints and exits);
#  5. the port in its own mixed precision (fp16 autocast + GradScaler) and in bf16 autocast;
#  6. summary.md (bench/gpu_summary.py): every number above, maps beside the port.
#
# $OUT gets summary.md, log.txt (everything printed), results.jsonl (one line per timing),
# steps.tsv, train-metrics.jsonl and train-log.txt.
#
# Libraries: the binaries' rpath lists the device's torch lib directory; LD_LIBRARY_PATH is set
# too, from the torch of the first Python that has the expected version: MAPS_GPU_PYTHON,
# /opt/torch/.venv/bin/python3, the build's virtualenv (BUILD.txt), python3.
set -uo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin="${MAPS_GPU_BIN:-$repo/target/gpu}"
mode=gpu
out="${OUT:-}"
budget=540
skip_port=0
skip_train=0
while [[ $# -gt 0 ]]; do
  case "$1" in
    --cpu) mode=cpu; shift ;;
    --out) out="$2"; shift 2 ;;
    --budget) budget="$2"; shift 2 ;;
    --skip-port) skip_port=1; shift ;;
    --skip-train) skip_train=1; shift ;;
    -h|--help) sed -n '2,30p' "$0"; exit 0 ;;
    *) echo "gpu_check.sh: unknown argument '$1'" >&2
       echo "hint: bench/gpu_check.sh [--cpu] [--out DIR] [--budget SECONDS] [--skip-port] [--skip-train]" >&2
       exit 2 ;;
  esac
done
[[ -n "$out" ]] || out="$repo/target/gpu-check"
mkdir -p "$out"
tmp="$(mktemp -d "${TMPDIR:-/tmp}/maps-gpu-check.XXXXXX")"
t0=$SECONDS
exec > >(tee -a "$out/log.txt") 2>&1
say() { echo "gpu_check.sh [$((SECONDS - t0)) s]: $*"; }
export PYTHONUNBUFFERED=1

# A copy may lose the executable bits.
chmod +x "$bin/maps" "$bin/parity" "$bin/update" 2>/dev/null
if [[ ! -x "$bin/maps" || ! -x "$bin/parity" || ! -x "$bin/update" || ! -f "$bin/BUILD.txt" ]]; then
  say "error: no build in $bin"
  say "hint: run scripts/build_gpu.sh here first, and carry target/gpu (docs/gpu.md)"
  exit 2
fi
want="$(awk '$1 == "torch" {print $2}' "$bin/BUILD.txt")"
build_py="$(awk '$1 == "build_python" {print $2}' "$bin/BUILD.txt")"

# The Python whose torch the binaries must load: the version they were built against.
py=""
for cand in "${MAPS_GPU_PYTHON:-}" /opt/torch/.venv/bin/python3 "$build_py" python3; do
  [[ -n "$cand" ]] && command -v "$cand" >/dev/null 2>&1 || continue
  v="$("$cand" -c 'import torch; print(torch.__version__.split("+")[0])' 2>/dev/null)" || continue
  if [[ "$v" == "$want" ]]; then py="$cand"; break; fi
  say "skipping $cand: its torch is $v, the build wants $want"
done
if [[ -z "$py" ]]; then
  say "error: no Python with torch $want found"
  say "hint: MAPS_GPU_PYTHON=/path/to/python3 (the one whose torch scripts/build_gpu.sh built against)"
  exit 2
fi
torch_lib="$("$py" -c 'import torch, os; print(os.path.join(os.path.dirname(torch.__file__), "lib"))')"
export LD_LIBRARY_PATH="$torch_lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
say "mode $mode, budget $budget s, python $py, torch lib $torch_lib, output $out"

if [[ "$mode" == gpu ]]; then
  dev=cuda
  iters=10 warmup=3 threads=8
  cases=(microgrid atari)
  shrink=()
  port_cases=(microgrid atari)
  train=(--preset macrogrid --set agent.device=cuda --steps 250000)
  train_secs=120
else
  # The same steps, tiny: the networks shrunk by --set, the port at its smallest case.
  dev=cpu
  iters=1 warmup=0 threads=2
  cases=(microgrid atari)
  shrink=(--set agent.rssm.hidden=16 --set agent.rssm.deter=16 --set agent.rssm.stoch=4
          --set agent.rssm.classes=4 --set agent.encoder.conv_depth=2 --set agent.decoder.conv_depth=2
          --set agent.heads.layers=1 --set agent.heads.units=16 --set agent.behavior.starts=32)
  port_cases=(microgrid-cpu)
  # More steps than 30 s allow, so that the run ends by SIGTERM as on the GPU.
  train=(--preset macrogrid,tiny --set agent.device=cpu --steps 100000)
  train_secs=30
fi
printf 'step\trc\tseconds\n' >"$out/steps.tsv"
: >"$out/results.jsonl"

# step NAME CAP CMD...: runs CMD under `timeout` (CAP seconds, less if the budget is shorter),
# its output in $tmp/NAME.txt and the log; rc 124 is a timeout, "skipped" a spent budget. A shell
# function as CMD runs as it is, with $cap set, and keeps to it by its own `timeout`s.
step() {
  local name="$1" cap="$2"; shift 2
  local left=$(( budget - (SECONDS - t0) - 15 ))
  if (( left < 10 )); then
    say "$name: skipped (budget spent)"
    printf '%s\tskipped\t0\n' "$name" >>"$out/steps.tsv"
    return 0
  fi
  (( cap > left )) && cap=$left
  say "$name (at most $cap s): $*"
  local s=$SECONDS rc
  if declare -F "$1" >/dev/null; then
    "$@" 2>&1 | tee "$tmp/$name.txt"
  else
    timeout -k 20 "$cap" "$@" 2>&1 | tee "$tmp/$name.txt"
  fi
  rc=${PIPESTATUS[0]}
  printf '%s\t%s\t%s\n' "$name" "$rc" "$((SECONDS - s))" >>"$out/steps.tsv"
  say "$name: rc $rc in $((SECONDS - s)) s"
  return 0
}

# A JSON line of the bench's, tagged with the step, appended to results.jsonl.
record() {
  local name="$1" tag="$2"
  grep -sE '^\{.*"impl"' "$tmp/$name.txt" | tail -1 | sed "s/^{/{\"step\": \"$name\", \"device\": \"$tag\", /" >>"$out/results.jsonl"
}

# 1. info
info() {
  echo "== BUILD.txt"; cat "$bin/BUILD.txt"
  echo "== libraries the maps binary loads, with and without LD_LIBRARY_PATH"
  ldd "$bin/maps" | grep -E 'torch|c10|not found' || true
  env -u LD_LIBRARY_PATH ldd "$bin/maps" | grep -E 'torch_cpu|not found' || true
  echo "== torch"
  timeout 45 "$py" -c 'import torch; print("torch", torch.__version__, "cuda", torch.version.cuda, "available", torch.cuda.is_available()); print("device", torch.cuda.get_device_name(0) if torch.cuda.is_available() else "none")'
  if command -v nvidia-smi >/dev/null; then
    timeout 20 nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm --format=csv
  fi
  nproc
}
step info 60 info

# 2. parity
pkg="$repo/crates/maps-agent"
step parity-cpu 120 env -C "$pkg" MAPS_PARITY_DEVICE=cpu "$bin/parity" --test-threads 1 --nocapture
if [[ "$mode" == gpu ]]; then
  step parity-cuda 120 env -C "$pkg" MAPS_PARITY_DEVICE=cuda NVIDIA_TF32_OVERRIDE=0 "$bin/parity" --test-threads 1 --nocapture
fi
seed=$(( (RANDOM << 15 | RANDOM) % 1000000 ))
fresh="$tmp/fixtures-seed$seed"
step fixtures 90 "$py" "$repo/python/dreamer_reference.py" --out "$fresh" --seed "$seed"
step parity-fresh 120 env -C "$pkg" MAPS_AGENT_FIXTURES="$fresh" MAPS_PARITY_DEVICE="$dev" NVIDIA_TF32_OVERRIDE=0 \
  "$bin/parity" --test-threads 1 --nocapture --skip bf16
echo "seed $seed" >"$tmp/parity-fresh.seed"

# 3. update times, maps then the port (f32)
for case in "${cases[@]}"; do
  for prec in f32 bf16; do
    name="maps-$case-$prec"
    step "$name" 90 "$bin/update" --case "$case" --precision "$prec" --threads "$threads" \
      --iters "$iters" --warmup "$warmup" --json --set "agent.device=\"$dev\"" "${shrink[@]}"
    record "$name" "$dev"
  done
done
port_ok=0
if [[ "$skip_port" == 0 && -f "$bin/port/dreamerv2/agent.py" ]]; then
  port_ok=1
elif [[ "$skip_port" == 0 ]]; then
  say "port: absent from $bin/port (scripts/build_gpu.sh --port-dir DIR); its steps are skipped"
fi
port() {
  local case="$1" prec="$2" name="port-$1-$2"
  step "$name" 120 "$py" "$repo/bench/port_bench.py" --port-dir "$bin/port" --case "$case" \
    --device "$dev" --precision "$prec" --threads "$threads" --iters "$iters" --warmup "$warmup" --json
  record "$name" "$dev"
}
if [[ "$port_ok" == 1 ]]; then
  for case in "${port_cases[@]}"; do port "$case" f32; done
fi

# 4. training
if [[ "$skip_train" == 0 ]]; then
  run="$tmp/run"
  # SIGTERM at train_secs: the run checkpoints and exits with 130; -k: 60 s more to do so.
  train_run() {
    local secs=$train_secs
    (( secs > cap - 70 )) && secs=$(( cap - 70 ))
    (( secs >= 20 )) || { echo "train: too little budget left"; return 124; }
    timeout --preserve-status -k 60 "$secs" "$bin/maps" train "${train[@]}" --seed 1 --run-dir "$run"
    local rc=$?
    # 130: stopped by the SIGTERM at the deadline after a checkpoint, as planned.
    if [[ $rc == 130 ]]; then
      echo "train: stopped at $secs s as planned (exit 130 after its checkpoint)"
      rc=0
    fi
    [[ -f "$run/metrics.jsonl" ]] && cp "$run/metrics.jsonl" "$out/train-metrics.jsonl"
    [[ -f "$run/log.txt" ]] && cp "$run/log.txt" "$out/train-log.txt"
    return $rc
  }
  step train $(( train_secs + 75 )) train_run
fi

# 5. the port's mixed precisions
if [[ "$port_ok" == 1 && "$mode" == gpu ]]; then
  for prec in fp16 bf16; do
    for case in "${port_cases[@]}"; do port "$case" "$prec"; done
  done
fi

# 6. summary
"$py" "$repo/bench/gpu_summary.py" --tmp "$tmp" --out "$out" --mode "$mode"
say "done in $((SECONDS - t0)) s; $out/summary.md"
rm -rf "$tmp"
