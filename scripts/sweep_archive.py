#!/usr/bin/env python3
"""Carries a sweep's finished runs from one machine (or session) to the next through git.

A `cpu`-scale figure takes 20 core-hours, more than one session of a 2-core machine, and a
session's run directories do not outlive it. `save` copies what a finished run's results and
its dependants need into a small directory that can be committed; `restore` puts it back under
a sweep root, where `maps sweep` then skips those runs as finished (it reads their
`checkpoint/state.json`) and fine-tunes from the sources' agents.

    python3 scripts/sweep_archive.py save    RUNS/EXPERIMENT  ARCHIVE
    python3 scripts/sweep_archive.py restore ARCHIVE          RUNS/EXPERIMENT
    python3 scripts/sweep_archive.py rows    ARCHIVE  [THRESHOLD] [--into FILE.md]

`rows` prints one Markdown table row per finished run of a directory (an archive or a sweep's
experiment directory), from its log.txt: when it finished (UTC), the minutes it ran (the sum of
its segments, each from a start or resume to the segment's last line, so time between sessions
does not count), its last three evaluations, and its first evaluation at or above THRESHOLD
(default 0.9) with the updates made by then. With `--into FILE.md` it replaces the table in
that file whose header starts with `| run |` instead of printing, and keeps the rest of the file.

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
import re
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


LINE = re.compile(r"^(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ) (.*)$")
EVAL = re.compile(r"^eval at step (\d+): return (-?[\d.]+)")
STEP = re.compile(r"^step (\d+): (\d+) updates")


def updates_by(updates_at, step):
    """Updates made by `step`, from the log's progress lines (every 1,000 steps): exact on such
    a line, else interpolated between the two around it (updates come every train_every steps,
    so the error is under one update). None when no line follows the step."""
    if step in updates_at:
        return updates_at[step]
    before = max((s for s in updates_at if s < step), default=None)
    after = min((s for s in updates_at if s > step), default=None)
    if before is None or after is None:
        return None
    u0, u1 = updates_at[before], updates_at[after]
    return round(u0 + (u1 - u0) * (step - before) / (after - before))


def summarize(log_text, threshold):
    """One run's row values from its log.txt: (finished, minutes, segments, last three
    evaluations, (step, updates) of the first evaluation >= threshold or None)."""
    from datetime import datetime

    def when(stamp):
        return datetime.strptime(stamp, "%Y-%m-%dT%H:%M:%SZ")

    segments, evals, updates_at, finished_at = [], [], {}, None
    for line in log_text.splitlines():
        m = LINE.match(line)
        if not m:
            continue
        stamp, text = when(m.group(1)), m.group(2)
        if text.startswith("started ") or text.startswith("resumed "):
            segments.append([stamp, stamp])
        elif segments:
            segments[-1][1] = stamp
        if e := EVAL.match(text):
            evals.append((int(e.group(1)), float(e.group(2))))
        if s := STEP.match(text):
            updates_at[int(s.group(1))] = int(s.group(2))
        if text.startswith("finished:"):
            finished_at = stamp
    minutes = sum((end - start).total_seconds() for start, end in segments) / 60
    first = next(((step, updates_by(updates_at, step)) for step, ret in evals if ret >= threshold), None)
    return finished_at, minutes, len(segments), [r for _, r in evals[-3:]], first


def table(directory, threshold):
    """The Markdown table `rows` prints, as a list of lines."""
    if not directory.is_dir():
        fail(f"{directory} is not a directory", "give an archive or a sweep's experiment directory, e.g. docs/results/ablation-same-task/runs")
    lines = [f"| run | finished (UTC) | minutes | last three evaluations | first >= {threshold} (updates by then) |",
             "|---|---|---:|---|---|"]
    for run in sorted(p for p in directory.iterdir() if (p / "log.txt").exists()):
        finished_at, minutes, segments, last, first = summarize((run / "log.txt").read_text(), threshold)
        if finished_at is None:
            continue
        resumed = f" ({segments} segments)" if segments > 1 else ""
        passed = "never" if first is None else f"{first[0]:,} ({first[1]:,})" if first[1] is not None else f"{first[0]:,}"
        lines.append(f"| {run.name} | {finished_at:%Y-%m-%d %H:%M} | {minutes:.1f}{resumed} | "
                     f"{', '.join(f'{r:.3f}' for r in last)} | {passed} |")
    return lines


def replace_table(document, lines):
    """Replaces the table in a Markdown file whose header line starts with `| run |` (through its
    last consecutive line starting with `|`) by `lines`; the rest of the file is kept as it is."""
    if not document.is_file():
        fail(f"{document} is not a file", "give the Markdown file that holds the runs' table, e.g. docs/results/ablation-same-task/runs/README.md")
    old = document.read_text().split("\n")
    start = next((i for i, line in enumerate(old) if line.startswith("| run |")), None)
    if start is None:
        fail(f"{document} has no table whose header starts with '| run |'",
             "print the table with `sweep_archive.py rows DIR` and paste it into the file once; --into then keeps it current")
    end = start
    while end < len(old) and old[end].startswith("|"):
        end += 1
    document.write_text("\n".join(old[:start] + lines + old[end:]))
    print(f"{document}: table replaced, {len(lines) - 2} runs (was {end - start - 2})")


def main():
    usage = "usage: sweep_archive.py save|restore FROM TO, or sweep_archive.py rows DIR [THRESHOLD] [--into FILE.md]"
    hint = "the commands are in the docstring: sed -n 2,35p scripts/sweep_archive.py"
    args = sys.argv[1:]
    if args[:1] == ["rows"]:
        into = None
        if "--into" in args:
            at = args.index("--into")
            if at + 1 >= len(args):
                fail("--into needs a file", "give the Markdown file whose '| run |' table to replace")
            into = Path(args[at + 1])
            del args[at:at + 2]
        if not 2 <= len(args) <= 3:
            fail(usage, hint)
        try:
            threshold = float(args[2]) if len(args) == 3 else 0.9
        except ValueError:
            fail(f"threshold {args[2]!r} is not a number", "give a return such as 0.9")
        lines = table(Path(args[1]), threshold)
        if into is None:
            print("\n".join(lines))
        else:
            replace_table(into, lines)
        return
    if len(args) != 3 or args[0] not in ("save", "restore"):
        fail(usage, hint)
    command, a, b = args[0], Path(args[1]), Path(args[2])
    (save if command == "save" else restore)(a, b)


if __name__ == "__main__":
    main()
