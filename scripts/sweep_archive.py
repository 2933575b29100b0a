#!/usr/bin/env python3
"""Carries a sweep's finished runs from one machine (or session) to the next through git.

A `cpu`-scale figure takes 20 core-hours, more than one session of a 2-core machine, and a
session's run directories do not outlive it. `save` copies what a finished run's results and
its dependants need into a small directory that can be committed; `restore` puts it back under
a sweep root, where `maps sweep` then skips those runs as finished (it reads their
`checkpoint/state.json`) and fine-tunes from the sources' agents.

    python3 scripts/sweep_archive.py save    RUNS/EXPERIMENT  ARCHIVE
    python3 scripts/sweep_archive.py restore ARCHIVE          RUNS/EXPERIMENT

What is kept of each finished run (unfinished ones are left out: a session's end kills them
and the next sweep starts them again): config.toml, run.json, metrics.jsonl, episodes.csv,
log.txt, transfer.json, checkpoint/state.json and checkpoint/manifest.json, a line cpu.txt
naming the CPU it finished on (kept from the first save); and
checkpoint/agent/ where other runs read it, that is of every run that is not itself a
fine-tuning run (`finetune.from` empty in its config.toml: sources and pre-training runs).
The replay, TensorBoard events and previous checkpoint are not kept, so a kept fine-tuning
run can be reported (`maps report`) but not evaluated again (`maps eval` says its agent is
missing). `save` adds to an existing archive and never removes a run from it; `restore`
refuses to overwrite a run directory that exists.
"""
import json
import shutil
import sys
import tomllib
from pathlib import Path

FILES = ["config.toml", "run.json", "metrics.jsonl", "episodes.csv", "log.txt", "transfer.json"]
CHECKPOINT_FILES = ["state.json", "manifest.json"]


def fail(message, hint):
    print(f"error: {message}\nhint: {hint}", file=sys.stderr)
    sys.exit(2)


def finished(run):
    state = run / "checkpoint" / "state.json"
    if not state.exists():
        return False
    return bool(json.loads(state.read_text()).get("finished"))


def is_source(run):
    config = tomllib.loads((run / "config.toml").read_text())
    return not config.get("finetune", {}).get("from")


def this_cpu():
    """The CPU this machine reports, as the figures name it: model name, family and model,
    whether it has AVX-512 and AVX-512-BF16, and the number of cores."""
    info = {}
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        key, _, value = line.partition(":")
        info.setdefault(key.strip(), value.strip())
    flags = info.get("flags", "").split()
    return (
        f"{info.get('model name', '?')}, family {info.get('cpu family', '?')} model {info.get('model', '?')}, "
        f"AVX-512 {'yes' if 'avx512f' in flags else 'no'}, AVX-512-BF16 {'yes' if 'avx512_bf16' in flags else 'no'}, "
        f"{len([l for l in Path('/proc/cpuinfo').read_text().splitlines() if l.startswith('processor')])} cores\n"
    )


def save(src, dest):
    if not src.is_dir():
        fail(f"{src} is not a directory", "give the experiment's directory under the sweep root, e.g. runs/ablation-same-task")
    kept, skipped = [], []
    # A run directory has a config.toml (the sweep's logs/ has none).
    for run in sorted(p for p in src.iterdir() if (p / "config.toml").exists()):
        if not finished(run):
            skipped.append(run.name)
            continue
        out = dest / run.name
        (out / "checkpoint").mkdir(parents=True, exist_ok=True)
        for name in FILES:
            if (run / name).exists():
                shutil.copy2(run / name, out / name)
        for name in CHECKPOINT_FILES:
            if (run / "checkpoint" / name).exists():
                shutil.copy2(run / "checkpoint" / name, out / "checkpoint" / name)
        if not (out / "cpu.txt").exists():
            # The run finished on this machine (a restored run keeps the line of its own).
            (out / "cpu.txt").write_text(this_cpu())
        if is_source(run):
            shutil.copytree(run / "checkpoint" / "agent", out / "checkpoint" / "agent", dirs_exist_ok=True)
        kept.append(run.name)
    print(f"saved {len(kept)} finished runs to {dest}; left out {len(skipped)} unfinished: {' '.join(skipped) or '-'}")


def restore(archive, dest):
    if not archive.is_dir():
        fail(f"{archive} is not a directory", "give a directory written by `sweep_archive.py save`")
    dest.mkdir(parents=True, exist_ok=True)
    restored, present = [], []
    for run in sorted(p for p in archive.iterdir() if p.is_dir()):
        if (dest / run.name).exists():
            present.append(run.name)
            continue
        shutil.copytree(run, dest / run.name)
        restored.append(run.name)
    print(f"restored {len(restored)} runs into {dest}; {len(present)} were there already and were left alone")


def main():
    if len(sys.argv) != 4 or sys.argv[1] not in ("save", "restore"):
        fail("usage: sweep_archive.py save|restore FROM TO", "the commands are in the docstring: sed -n 2,22p scripts/sweep_archive.py")
    command, a, b = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3])
    (save if command == "save" else restore)(a, b)


if __name__ == "__main__":
    main()
