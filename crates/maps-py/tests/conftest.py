"""Shared fixtures of the Python package's tests (scripts/test.sh runs them after installing the
package; docs/python.md#tests).

`MAPS_LIVE_SEED` fixes the seed base of the live comparisons (fresh each run otherwise; the
header of the run prints it), `MAPS_BUILDER_DUMP` names the built `builder_dump` example
(`cargo run -p maps-py --example builder_dump` otherwise).
"""

import os
import random
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
SEED_BASE = int(os.environ.get("MAPS_LIVE_SEED") or random.randrange(2**31))


def pytest_report_header(config):
    return f"maps live seed base: {SEED_BASE} (rerun with MAPS_LIVE_SEED={SEED_BASE})"


@pytest.fixture
def rng(request):
    """A generator seeded from the run's seed base and the test's name."""
    return random.Random(f"{SEED_BASE}:{request.node.name}")


@pytest.fixture(scope="session")
def builder_dump():
    """Runs the Rust example that prints the batch builder's augmentation (a JSON object)."""
    binary = os.environ.get("MAPS_BUILDER_DUMP")
    cmd = [binary] if binary else ["cargo", "run", "-q", "-p", "maps-py", "--example", "builder_dump", "--"]

    def run(**flags):
        args = []
        for k, v in flags.items():
            if v is not None:
                args += [f"--{k.replace('_', '-')}", str(v)]
        out = subprocess.run(cmd + args, check=True, capture_output=True, text=True, cwd=ROOT)
        import json
        return json.loads(out.stdout)

    return run
