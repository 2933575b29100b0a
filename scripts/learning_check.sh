#!/usr/bin/env bash
# Learning check (docs/learning-check.md): trains a CPU preset (default `microgrid-cpu`) on
# its task (the preset's env.task: MicroGrid, DoorKey-5x5, for microgrid-cpu; DoorKey-5x5 in
# MacroGrid's render for macrogrid-cpu) for one or more seeds, evaluates each final agent greedily on 20 episodes,
# prints one row per seed (steps and minutes to the first in-training evaluation at the
# threshold, the final return) and fails unless every final mean return is at least 0.9.
# Not part of the fast test suite: each run takes minutes.
#
#   scripts/learning_check.sh [--seeds N | --seed S[,S…]] [--jobs J] [--preset P] [--task T]
#                             [--root DIR] [--episodes N] [--threshold X]
#                             [--max-median-minutes M] [--max-minutes M] [--dry-run]
#                             [-- extra `maps train` arguments, e.g. --set train.steps=60000]
#
# --task T trains on T instead of the preset's env.task. --dry-run prints the task and the
# commands each seed would run, and exits without training.
#
# --seeds N draws N fresh seeds at random from 100–999,999 (never the ones presets were tuned
# on, which are below 100); --seed lists them. J runs go at once (default 2: one per core; the
# presets use one libtorch thread). --max-median-minutes / --max-minutes also fail the check
# when the median / slowest wall-clock to the threshold exceeds them. Without --root the runs
# go to a temporary directory that is removed afterwards; an existing --root is resumed (the
# same command continues a killed check, seed by seed). A seed passes when its final mean
# return and its last three in-training evaluations are all at least the threshold.
# MAPS_BIN=PATH uses that binary instead of building target/release/maps (run a check from a
# copy, so that a rebuild never changes a running check).
set -euo pipefail
cd "$(dirname "$0")/.."

seeds=""
count=1
jobs=2
preset=microgrid-cpu
task=""
dry_run=""
root=""
episodes=20
threshold=0.9
max_median=""
max_minutes=""
extra=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --seeds) count="$2"; shift 2 ;;
    --seed) seeds="${2//,/ }"; shift 2 ;;
    --jobs) jobs="$2"; shift 2 ;;
    --preset) preset="$2"; shift 2 ;;
    --root|--run-dir) root="$2"; shift 2 ;;
    --episodes) episodes="$2"; shift 2 ;;
    --threshold) threshold="$2"; shift 2 ;;
    --max-median-minutes) max_median="$2"; shift 2 ;;
    --max-minutes) max_minutes="$2"; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    --task) task="$2"; shift 2 ;;
    --dry-run) dry_run=1; shift ;;
    -h|--help) sed -n '2,25p' "$0"; exit 0 ;;
    *) echo "error: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
if [[ -z "$seeds" ]]; then
  # Fresh seeds, distinct, from the shell's generator (seeded by the clock).
  seeds=$(python3 -c "import random, sys; print(*random.sample(range(100, 1_000_000), int(sys.argv[1])))" "$count")
fi

if [[ -n "${MAPS_BIN:-}" ]]; then
  maps=$MAPS_BIN
else
  cargo build --release -q -p maps-cli
  maps=target/release/maps
fi

# The preset's task (env.task of its resolved configuration) unless --task names one.
if [[ -z "$task" ]]; then
  config=$("$maps" config show --preset "$preset")  # an unknown preset stops here, with maps' error
  task=$(python3 -c 'import sys, tomllib; print(tomllib.loads(sys.argv[1])["env"]["task"])' "$config")
fi

if [[ -n "$dry_run" ]]; then
  echo "learning check (dry run): preset $preset on $task, seeds $seeds, $jobs at a time"
  for seed in $seeds; do
    dir="${root:-TMPDIR}/seed-$seed"
    echo "$maps train --preset $preset --task $task --seed $seed --run-dir $dir${extra[*]+ ${extra[*]}}"
    echo "$maps eval --run-dir $dir --episodes $episodes --json"
  done
  exit 0
fi

if [[ -z "$root" ]]; then
  root=$(mktemp -d /tmp/maps-learning-check.XXXXXX)
  trap 'rm -rf "$root"' EXIT
fi
mkdir -p "$root"

# One seed: train (or resume), evaluate, and write its row as JSON to $root/seed-S.json.
one() {
  local seed=$1 dir="$root/seed-$1"
  if ! "$maps" train --preset "$preset" --task "$task" --seed "$seed" --run-dir "$dir" \
    ${extra[@]+"${extra[@]}"} >"$root/seed-$seed.log" 2>&1; then
    echo "error: seed $seed: maps train failed; its output is in $root/seed-$seed.log" >&2
    tail -n 5 "$root/seed-$seed.log" >&2
    return 1
  fi
  "$maps" eval --run-dir "$dir" --episodes "$episodes" --json >"$root/seed-$seed.eval.json"
  python3 - "$dir" "$seed" "$threshold" "$root/seed-$seed.eval.json" \
    >"$root/seed-$seed.json" <<'EOF'
import json, sys
run_dir, seed, threshold, eval_path = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
lines = [json.loads(l) for l in open(f"{run_dir}/metrics.jsonl")]
t0 = lines[0]["time"]
first = next((l for l in lines if l.get("eval/return_mean", -1) >= threshold), None)
evals = [l["eval/return_mean"] for l in lines if "eval/return_mean" in l]
stats = json.load(open(eval_path))["stats"]
print(json.dumps({
    "seed": seed,
    "steps": max(l["step"] for l in lines),
    "updates": int(max((l.get("progress/updates", 0) for l in lines), default=0)),
    "steps_to_threshold": first and first["step"],
    "minutes_to_threshold": first and (first["time"] - t0) / 60,
    # From the run's own clock, so that a resumed check reports the whole run.
    "train_minutes": (lines[-1]["time"] - t0) / 60,
    "final": stats["mean"], "final_std": stats["std"], "final_min": stats["min"],
    "mean_length": stats["mean_length"],
    "last_evals": evals[-3:],
}))
EOF
  echo "learning check: seed $seed done" >&2
}

echo "learning check: preset $preset on $task, seeds $seeds, $jobs at a time, runs in $root" >&2
running=0
for seed in $seeds; do
  one "$seed" &
  running=$((running + 1))
  if (( running >= jobs )); then
    wait -n || true
    running=$((running - 1))
  fi
done
wait

python3 - "$root" "$threshold" "$preset" "${max_median:-inf}" "${max_minutes:-inf}" "$task" $seeds <<'EOF'
import json, statistics, sys
root, threshold, preset, max_median, max_minutes = sys.argv[1], float(sys.argv[2]), sys.argv[3], float(sys.argv[4]), float(sys.argv[5])
task, seeds = sys.argv[6], sys.argv[7:]
import os
missing = [s for s in seeds if not os.path.exists(f"{root}/seed-{s}.json")]
rows = [json.load(open(f"{root}/seed-{s}.json")) for s in seeds if s not in missing]
print(f"preset {preset} on {task}, threshold {threshold}: first in-training evaluation at or above it, "
      "and the final greedy evaluation\n")
print("| seed | steps to threshold | minutes to threshold | final return (± std, min) | last 3 evaluations | trained | minutes |")
print("|---:|---:|---:|---|---|---:|---:|")
for r in rows:
    steps = "never" if r["steps_to_threshold"] is None else f"{r['steps_to_threshold']:,}"
    mins = "—" if r["minutes_to_threshold"] is None else f"{r['minutes_to_threshold']:.1f}"
    last = ", ".join(f"{v:.3f}" for v in r.get("last_evals", []))
    print(f"| {r['seed']} | {steps} | {mins} | {r['final']:.3f} ± {r['final_std']:.3f}, {r['final_min']:.3f} | {last} | "
          f"{r['steps']:,} steps, {r['updates']:,} updates | {r['train_minutes']:.1f} |")
minutes = [r["minutes_to_threshold"] if r["minutes_to_threshold"] is not None else float("inf") for r in rows]
minutes += [float("inf")] * len(missing)
median = statistics.median(minutes)
print(f"\nminutes to threshold: median {median:.1f}, slowest {max(minutes):.1f}")
fails = [f"seed {s}: no result (see {root}/seed-{s}.log)" for s in missing]
fails += [f"seed {r['seed']}: final return {r['final']:.3f} < {threshold}" for r in rows if r["final"] < threshold]
fails += [f"seed {r['seed']}: an evaluation of the last three below {threshold}" for r in rows
          if len(r.get("last_evals", [])) < 3 or min(r["last_evals"]) < threshold]
if median > max_median:
    fails.append(f"median minutes to threshold {median:.1f} > {max_median}")
if max(minutes) > max_minutes:
    fails.append(f"slowest minutes to threshold {max(minutes):.1f} > {max_minutes}")
print("PASS" if not fails else "FAIL: " + "; ".join(fails))
sys.exit(1 if fails else 0)
EOF
