#!/usr/bin/env python3
"""Prints one run's learning curve as a Markdown table, finished or not.

    python3 scripts/run_curve.py RUN [EVERY]

One row per EVERY agent steps (default 10000), from the run's metrics.jsonl and episodes.csv:
the minutes since the run's first line (wall-clock, so they say what the machine did, not what
one quiet core does), the greedy evaluation at that step (`-` where none ran), the training
episodes and the successful ones (return > 0) so far, and the reward head's mean prediction
on the goal steps of the last logged batch against their target (`train/reward_pred_goal`,
`train/reward_target_goal`).
"""
import csv
import json
import sys
from pathlib import Path


def curve(run, every):
    evals, goal, first_time = {}, {}, None
    for line in (run / "metrics.jsonl").read_text().splitlines():
        row = json.loads(line)
        first_time = first_time if first_time is not None else row["time"]
        step = row["step"]
        if "eval/return_mean" in row:
            evals[step] = (row["eval/return_mean"], (row["time"] - first_time) / 60)
        if "train/reward_pred_goal" in row:
            goal[step] = (row["train/reward_pred_goal"], row["train/reward_target_goal"])
    episodes = [(int(r["step"]), float(r["return"])) for r in csv.DictReader(open(run / "episodes.csv"))
                if r["mode"] == "train"]
    rows = []
    for step in sorted(s for s in evals if s % every == 0):
        done = [ret for s, ret in episodes if s <= step]
        logged = [s for s in goal if s <= step]
        pred = goal[max(logged)] if logged else None
        ret, minutes = evals[step]
        rows.append((step, minutes, ret, len(done), sum(r > 0 for r in done), pred))
    return rows


def main():
    if len(sys.argv) not in (2, 3):
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    run = Path(sys.argv[1])
    every = int(sys.argv[2]) if len(sys.argv) == 3 else 10_000
    print("| step | minutes | greedy return | training episodes | successes | reward head on goal steps (target) |")
    print("|---:|---:|---:|---:|---:|---|")
    for step, minutes, ret, n, wins, pred in curve(run, every):
        head = f"{pred[0]:.3f} ({pred[1]:.3f})" if pred else "-"
        print(f"| {step / 1000:g}k | {minutes:.0f} | {ret:.2f} | {n} | {wins} | {head} |")


if __name__ == "__main__":
    main()
