#!/usr/bin/env bash
# Learning check (docs/learning-check.md): trains the `microgrid-cpu` preset on MicroGrid
# (DoorKey-5x5) with a fixed seed, evaluates the final agent greedily on 20 episodes and fails
# unless their mean return is at least 0.9. Not part of the fast test suite: it takes minutes.
#
#   scripts/learning_check.sh [--seed N] [--run-dir DIR] [--episodes N] [--threshold X]
#                             [-- extra `maps train` arguments, e.g. --set agent.threads=1]
#
# Without --run-dir the run goes to a temporary directory that is removed afterwards. An
# existing --run-dir is resumed (the same command continues a killed check).
set -euo pipefail
cd "$(dirname "$0")/.."

seed=0
run_dir=""
episodes=20
threshold=0.9
extra=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --seed) seed="$2"; shift 2 ;;
    --run-dir) run_dir="$2"; shift 2 ;;
    --episodes) episodes="$2"; shift 2 ;;
    --threshold) threshold="$2"; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    -h|--help) sed -n '2,11p' "$0"; exit 0 ;;
    *) echo "error: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done

cargo build --release -q -p maps-cli
maps=target/release/maps

if [[ -z "$run_dir" ]]; then
  run_dir=$(mktemp -d /tmp/maps-learning-check.XXXXXX)
  trap 'rm -rf "$run_dir"' EXIT
  # mktemp made the directory; `maps train` wants a new or a run directory.
  rmdir "$run_dir"
fi

echo "learning check: microgrid-cpu on microgrid, seed $seed, run dir $run_dir" >&2
start=$(date +%s)
"$maps" train --preset microgrid-cpu --task microgrid --seed "$seed" --run-dir "$run_dir" \
  ${extra[@]+"${extra[@]}"} >/dev/null
trained=$(date +%s)
eval_json=$("$maps" eval --run-dir "$run_dir" --episodes "$episodes" --json)

# Steps, updates and wall-clock of the run, the first in-training evaluation at or above the
# threshold, and the final greedy evaluation.
python3 - "$run_dir" "$threshold" "$eval_json" "$((trained - start))" <<'EOF'
import json, sys
run_dir, threshold, eval_json, train_s = sys.argv[1], float(sys.argv[2]), sys.argv[3], int(sys.argv[4])
lines = [json.loads(l) for l in open(f"{run_dir}/metrics.jsonl")]
t0 = lines[0]["time"]
steps = max(l["step"] for l in lines)
updates = max((l.get("progress/updates", 0) for l in lines), default=0)
first = next((l for l in lines if l.get("eval/return_mean", -1) >= threshold), None)
stats = json.loads(eval_json)["stats"]
print(f"trained {steps} steps ({int(updates)} updates) in {train_s} s")
if first is None:
    print(f"no in-training evaluation reached {threshold}")
else:
    print(f"first in-training evaluation >= {threshold}: step {first['step']}, "
          f"{first['time'] - t0:.0f} s after the start, return {first['eval/return_mean']:.3f}")
print(f"final evaluation: return {stats['mean']:.4f} ± {stats['std']:.4f} (std) over "
      f"{stats['episodes']} episodes, min {stats['min']:.4f}, mean length {stats['mean_length']:.1f}")
ok = stats["mean"] >= threshold
print("PASS" if ok else f"FAIL: mean return {stats['mean']:.4f} < {threshold}")
sys.exit(0 if ok else 1)
EOF
