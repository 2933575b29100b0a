#!/usr/bin/env bash
# The Slurm path of `maps sweep` against a real Slurm on this machine (docs/experiments.md, "The
# CI test"). Starts a one-node cluster (scripts/slurm_local.sh), submits the sweep of
# crates/maps-cli/tests/slurm/slurm-chain.toml (a pre-training run, a run from scratch, and two
# fine-tuning runs `afterok` on the pre-training task), preempts the pre-training run mid-way
# with `scancel --signal=TERM --full` as a cluster does, and checks that:
#   - it checkpoints and requeues itself, and its dependents keep waiting (reason Dependency,
#     not DependencyNeverSatisfied);
#   - it resumes where it stopped (its log.txt says "resumed at") once Slurm starts it again
#     (Slurm holds a requeued job for 2 minutes, most of this test's 3 to 4 minutes);
#   - every run finishes, a second submission finds nothing to do, and `maps report` writes
#     report.md.
# Stops the daemons at the end. Needs root (or slurm-wlm and munge installed and startable).
#   scripts/slurm_test.sh                 # uses target/debug/maps (built if missing)
#   MAPS_BIN=target/release/maps scripts/slurm_test.sh
set -euo pipefail
cd "$(dirname "$0")/.."
t0=$(date +%s)

maps=${MAPS_BIN:-target/debug/maps}
if [ ! -x "$maps" ]; then
  cargo build -p maps-cli
fi
maps=$(realpath "$maps")
file=$(realpath crates/maps-cli/tests/slurm/slurm-chain.toml)
work=$(mktemp -d /tmp/maps-slurm-test.XXXXXX)
root=$work/runs
sweep=$root/slurm-chain
export MAPS_SLURM_DIR=$work/slurm

say() { echo "slurm_test [$(( $(date +%s) - t0 ))s]: $*" >&2; }

fail() {
  say "FAILED: $*"
  squeue -o '%.12i %.10T %.28r %j' >&2 || true
  for f in "$sweep"/logs/*; do
    [ -f "$f" ] && { echo "--- $f" >&2; tail -n 15 "$f" >&2; }
  done
  echo "--- slurmctld.log" >&2
  tail -n 30 "$MAPS_SLURM_DIR/slurmctld.log" >&2 || true
  exit 1
}

cleanup() {
  scripts/slurm_local.sh stop || true
  rm -rf "$work"
}
trap cleanup EXIT

eval "$(scripts/slurm_local.sh start)"

# `scontrol show job --oneliner` field $2 of job $1 (every task of an array: one per line).
field() { scontrol show job --oneliner "$1" 2>/dev/null | grep -o "$2=[^ ]*" | cut -d= -f2; }

# Waits up to $2 seconds for the shell condition $3, saying $1.
wait_for() {
  local what=$1 limit=$2 cond=$3 start
  start=$(date +%s)
  until eval "$cond"; do
    if [ $(( $(date +%s) - start )) -ge "$limit" ]; then
      fail "timed out after ${limit}s waiting for: $what"
    fi
    sleep 0.5
  done
}

say "submitting"
"$maps" sweep "$file" --scale smoke --root "$root" --backend slurm >"$work/jobs.txt"
cat "$work/jobs.txt" >&2
src=$(awk '$2 == "runs" { print $1 }' "$work/jobs.txt")
dep=$(awk '$2 == "after-pre-seed0" { print $1 }' "$work/jobs.txt")
[ -n "$src" ] && [ -n "$dep" ] || fail "expected a source array and a dependent array"

# Preempt the pre-training run once it is well under way (past its prefill, some updates made).
wait_for "pre-training under way" 120 \
  "grep -q ' 100 updates' '$sweep/pre-seed0/log.txt' 2>/dev/null"
[ "$(field "${src}_0" JobState)" = RUNNING ] || fail "the pre-training task is not running"
say "preempting ${src}_0 with scancel --signal=TERM --full"
scancel --signal=TERM --full "${src}_0"

# It checkpoints and requeues itself; its dependents keep waiting for it.
wait_for "the pre-training task to requeue itself" 60 \
  "[ \"\$(field ${src}_0 JobState)\" = PENDING ] && [ \"\$(field ${src}_0 Restarts)\" = 1 ]"
grep -q "stopped at update" "$sweep/logs/pre-seed0.log" || fail "the run did not stop cleanly"
grep -q "requeueing Slurm job" "$sweep/logs/pre-seed0.log" || fail "the task did not requeue itself"
reason=$(field "$dep" Reason | sort -u)
[ "$reason" = Dependency ] || fail "the dependent array's reason is '$reason', not Dependency"
say "requeued; dependents wait (reason $reason); Slurm starts it again in about 2 minutes"

# Everything finishes: the source resumes, then its dependents run.
wait_for "every job of the sweep to finish" 420 \
  "[ -z \"\$(squeue --noheader --jobs $src,$dep 2>/dev/null)\" ]"
for job in "$src" "$dep"; do
  states=$(field "$job" JobState | sort -u | tr '\n' ' ')
  [ "$states" = "COMPLETED " ] || fail "array $job ended as: $states"
done
grep -q "resumed at update" "$sweep/pre-seed0/log.txt" || fail "pre-seed0 did not resume"
say "all tasks completed; pre-seed0 $(grep -o 'resumed at update [0-9]* of [0-9]*' "$sweep/pre-seed0/log.txt")"

# The sweep agrees: every run finished, nothing left to submit.
finished=$("$maps" sweep "$file" --scale smoke --root "$root" | grep -c 'finished (skipped)' || true)
[ "$finished" = 4 ] || fail "the dry run lists $finished finished runs, not 4"
"$maps" sweep "$file" --scale smoke --root "$root" --backend slurm 2>&1 \
  | grep -q "nothing to submit" || fail "a second submission found work to do"

"$maps" report "$sweep" --out "$work/report" --baseline scratch >/dev/null
[ -s "$work/report/report.md" ] || fail "maps report wrote no report.md"
say "passed in $(( $(date +%s) - t0 ))s"
