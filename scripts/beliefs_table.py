#!/usr/bin/env python3
"""What a training run's agent believed, step by step: one row per in-training evaluation of a
run directory, beside the agent's belief metrics averaged over the training lines since the
previous evaluation (crates/maps-agent/src/beliefs.rs, docs/metrics.md) and the replay's share
of successful episodes. Made to read a relapse after take-off (docs/learning-check.md).

    python3 scripts/beliefs_table.py RUN_DIR [--from STEP] [--to STEP] [--csv OUT]

Columns: the greedy evaluation (mean return, mean length); training episodes since the last
row (count, share that reached the goal, mean length); the share of the replay's steps that
belong to successful episodes (the replay keeps the whole run in microgrid-cpu); the agent's
means over the window: goal_share (batch steps that earn a reward), reward_pred_goal vs
reward_target_goal, reward_pred_other_max, discount_pred_terminal, value_success vs
return_success, value_timeout, value_post, critic_target, actor_entropy (imagined) and
actor_entropy_post (real states).
"""
import argparse
import csv
import json
import math
import sys

KEYS = [
    "goal_share", "reward_pred_goal", "reward_target_goal", "reward_pred_other",
    "reward_pred_other_max", "discount_pred_terminal", "discount_pred_other_min",
    "value_success", "return_success", "value_timeout", "value_post", "critic_target",
    "imag_reward", "actor_entropy", "actor_entropy_post", "actor_grad_norm", "model_loss",
    "reward_loss",
]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("--from", dest="lo", type=int, default=0)
    ap.add_argument("--to", dest="hi", type=int, default=10**12)
    ap.add_argument("--csv", help="also write every column to this CSV file")
    args = ap.parse_args()

    lines = [json.loads(l) for l in open(f"{args.run_dir}/metrics.jsonl") if l.strip()]
    episodes = list(csv.DictReader(open(f"{args.run_dir}/episodes.csv")))
    train_eps = [e for e in episodes if e["mode"] == "train"]

    rows, window = [], []
    last_eval_step = -1
    for line in lines:
        if any(k.startswith("train/") for k in line):
            window.append(line)
        if "eval/return_mean" not in line:
            continue
        step = line["step"]
        eps = [e for e in train_eps if last_eval_step < int(e["step"]) <= step]
        upto = [e for e in train_eps if int(e["step"]) <= step]
        ok = lambda e: float(e["return"]) > 0
        steps_all = sum(int(e["length"]) for e in upto)
        steps_ok = sum(int(e["length"]) for e in upto if ok(e))
        row = {
            "step": step,
            "eval": line["eval/return_mean"],
            "eval_len": line.get("eval/length_mean", math.nan),
            "train_eps": len(eps),
            "train_success": sum(map(ok, eps)) / len(eps) if eps else math.nan,
            "train_len": sum(int(e["length"]) for e in eps) / len(eps) if eps else math.nan,
            "replay_success_steps": steps_ok / steps_all if steps_all else math.nan,
        }
        for k in KEYS:
            vals = [w[f"train/{k}"] for w in window if f"train/{k}" in w]
            row[k] = sum(vals) / len(vals) if vals else math.nan
        window = []
        last_eval_step = step
        if args.lo <= step <= args.hi:
            rows.append(row)

    shown = [
        ("step", "step", "{:>6}"), ("eval", "eval", "{:.2f}"), ("eval_len", "len", "{:.0f}"),
        ("train_success", "tr ok", "{:.2f}"), ("train_len", "tr len", "{:.0f}"),
        ("replay_success_steps", "rp ok", "{:.3f}"), ("goal_share", "goal%", "{:.4f}"),
        ("reward_pred_goal", "r̂ goal", "{:.3f}"), ("reward_target_goal", "r goal", "{:.3f}"),
        ("reward_pred_other_max", "r̂ oth max", "{:.3f}"),
        ("discount_pred_terminal", "γ̂ term", "{:.3f}"),
        ("value_success", "V succ", "{:.3f}"), ("return_success", "G succ", "{:.3f}"),
        ("value_timeout", "V tout", "{:.3f}"), ("critic_target", "λ-ret", "{:.3f}"),
        ("actor_entropy", "H imag", "{:.3f}"), ("actor_entropy_post", "H real", "{:.3f}"),
    ]
    print(" | ".join(h for _, h, _ in shown))
    for r in rows:
        cells = []
        for k, _, f in shown:
            v = r[k]
            cells.append("—" if isinstance(v, float) and math.isnan(v) else f.format(v))
        print(" | ".join(cells))
    if args.csv:
        with open(args.csv, "w", newline="") as out:
            w = csv.DictWriter(out, fieldnames=list(rows[0]) if rows else ["step"])
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    sys.exit(main())
