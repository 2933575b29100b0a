#!/usr/bin/env bash
# The test command of README.md: installs the pinned references, runs the whole test suite,
# then the live differential tests against the real Python packages on fresh random seeds.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh

# The packages are installed, so a test that finds them missing must fail rather than skip
# (ale-py for the Atari bridge; tensorboard for tests/open_loop.rs, which reads the events a
# training run wrote with TensorBoard's own reader).
export MAPS_REQUIRE_ALE=1
export MAPS_REQUIRE_TENSORBOARD=1

# Every cargo command selects the whole workspace, so that features unify the same way each
# time and nothing is compiled twice.
if cargo nextest --version >/dev/null 2>&1; then
  cargo nextest run --workspace --no-fail-fast
else
  cargo test --workspace --no-fail-fast
fi

# Live differential test: fresh seeds every run, at least 200 episodes across sizes.
live=$(mktemp -d)
trap 'rm -rf "$live"' EXIT
seed_base=${MAPS_LIVE_SEED:-$(( (RANDOM << 15 | RANDOM) ))}

# The environment fuzz at full size: 10⁶ random steps (out-of-range actions, steps past episode
# ends and resets among them) over every native and augmented task id, on a fresh seed, in
# release (about 15 s; the tests above run a smaller one). Only maps-augment and its
# dependencies are built in release for it.
cargo run -q --release -p maps-augment --example env_fuzz -- --steps 1000000 --seed "$seed_base"

echo "live minigrid comparison, seed base $seed_base" >&2
python3 python/minigrid_dump.py --out "$live/minigrid.jsonl" --episodes 240 --seed-base "$seed_base" --sizes 5,6,8,16
MAPS_MINIGRID_LIVE="$live/minigrid.jsonl" cargo test -q --workspace --test differential -- --nocapture

# The CLI's rollout against Python minigrid on fresh random seeds, actions and observation modes.
# (The test run above built target/debug/maps for the CLI's own tests.)
python3 python/compare_rollout.py --maps target/debug/maps --cases 60 --seed-base "$seed_base"

# The Python package maps-rl (installed by setup.sh above) through pytest, on the same fresh seeds:
# observations against minigrid, check_env over every native id and one id per augmentation
# family, make_vec's autoreset against SyncVectorEnv, maps.augment against the Rust batch builder
# (its builder_dump example, built by the test run above), typed errors, the examples of
# docs/python.md (about 30 s).
cargo build -q --workspace --example builder_dump
MAPS_LIVE_SEED="$seed_base" MAPS_BUILDER_DUMP=target/debug/examples/builder_dump \
  python3 -m pytest -q -p no:cacheprovider crates/maps-py/tests

# The agent's maths against the PyTorch reference, on fixtures made now from a fresh seed.
python3 python/dreamer_reference.py --out "$live/agent" --seed "$(( seed_base % 100000 ))"
MAPS_AGENT_FIXTURES="$live/agent" cargo test -q --workspace --test parity

# The archive's summary rows, on committed runs: a run resumed once counts its two segments only,
# and the updates at its first evaluation >= 0.9 are interpolated between progress lines.
rows=$(python3 scripts/sweep_archive.py rows docs/results/ablation-same-task/runs)
grep -qF '| source-seed2 | 2026-12-22 05:49 | 27.7 (2 segments) | 0.478, 0.415, 0.919 | 72,500 (10,600) |' <<<"$rows" \
  || { echo "sweep_archive.py rows: source-seed2's row changed:"; echo "$rows"; exit 1; }
# `rows --into` replaces a file's '| run |' table, whatever its length, and keeps the text around it.
printf '# runs\n\n| run | old header |\n|---|---|\n| stale | row |\n\nThe text after.\n' > "$live/runs.md"
python3 scripts/sweep_archive.py rows docs/results/ablation-same-task/runs --into "$live/runs.md" >/dev/null
diff <(printf '# runs\n\n%s\n\nThe text after.\n' "$rows") "$live/runs.md" \
  || { echo "sweep_archive.py rows --into: the file differs from its text around the fresh table"; exit 1; }

# maps-eval's statistics against rliable on fresh random score matrices (about 25 s, most of it
# scipy's Mann-Whitney test inside rliable's probability-of-improvement bootstrap).
python3 python/rliable_reference.py --out "$live/rliable.json" --seed "$(( seed_base % 100000 ))" --reps 1000 --poi-reps 1000
MAPS_RLIABLE_FIXTURE="$live/rliable.json" cargo test -q --workspace --test rliable

# `maps sweep --backend slurm` through a real one-node Slurm (installed with apt-get if missing):
# a pre-train → fine-tune chain with afterok, one run preempted mid-way that requeues itself and
# resumes, then `maps report` (about 2.5 minutes, 2 of them Slurm's fixed delay before a requeued
# job may start again; docs/experiments.md).
MAPS_BIN=target/debug/maps bash scripts/slurm_test.sh
