#!/usr/bin/env python3
"""Writes summary.md for bench/gpu_check.sh from its step outputs (standard library only).

  python3 bench/gpu_summary.py --tmp STEP_OUTPUT_DIR --out OUT_DIR [--mode gpu|cpu]

Reads OUT_DIR/steps.tsv and OUT_DIR/results.jsonl (written by gpu_check.sh), the parity and
training steps' output in STEP_OUTPUT_DIR, and OUT_DIR/train-metrics.jsonl; writes
OUT_DIR/summary.md and prints it.
"""

import argparse
import json
import os
import re

# The test prints this after the harness's "test NAME ... " on the same line.
PARITY = re.compile(r"(\w+) \((\w+), ([\w()0-9]+)\): (\d+) values compared, worst relative error (\S+) \((.+?)\)\s*$")
RESULT = re.compile(r"^test result: (\w+)\. (\d+) passed; (\d+) failed; (\d+) ignored")
PARITY_STEPS = [
    ("parity-cpu", "committed fixtures"),
    ("parity-cuda", "committed fixtures"),
    ("parity-fresh", "fresh seed"),
]


def read(path):
    try:
        with open(path) as f:
            return f.read()
    except OSError:
        return ""


def steps_table(out):
    rows = {}
    for line in read(os.path.join(out, "steps.tsv")).splitlines()[1:]:
        parts = line.split("\t")
        if len(parts) == 3:
            rows[parts[0]] = (parts[1], parts[2])
    return rows


def status(steps, name):
    rc, secs = steps.get(name, ("not run", "0"))
    if rc == "0":
        return f"ok ({secs} s)"
    if rc == "124":
        return f"**timed out** ({secs} s)"
    if rc == "skipped":
        return "skipped (budget spent)"
    if rc == "not run":
        return "not run"
    return f"**rc {rc}** ({secs} s)"


def parity_section(tmp, steps):
    lines = ["## Parity (crates/maps-agent/tests/parity.rs)", "",
             "Bounds: f32 1e-4, bf16 1e-1 of each tensor's largest value (relative errors below).", "",
             "| step | fixtures | case | compute | device | values | worst relative error | where | verdict |",
             "|---|---|---|---|---|---:|---:|---|---|"]
    summaries = []
    for name, fixtures in PARITY_STEPS:
        text = read(os.path.join(tmp, f"{name}.txt"))
        if not text:
            continue
        if name == "parity-fresh":
            fixtures += " " + read(os.path.join(tmp, "parity-fresh.seed")).strip()
        for line in text.splitlines():
            m = PARITY.search(line.strip())
            if m:
                case, compute, device, n, err, where = m.groups()
                bound = 1e-4 if compute == "F32" else 1e-1
                verdict = "within" if float(err) <= bound else "**above**"
                lines.append(f"| {name} | {fixtures} | {case} | {compute} | {device} | {n} | {float(err):.2e} | "
                             f"`{where}` | {verdict} |")
            r = RESULT.match(line.strip())
            if r:
                summaries.append(f"- {name}: test result {r.group(1)}, {r.group(2)} passed, {r.group(3)} failed "
                                 f"({status(steps, name)})")
        if not any(s.startswith(f"- {name}:") for s in summaries):
            summaries.append(f"- {name}: no test result line ({status(steps, name)}); see log.txt")
    return lines + [""] + summaries


def bench_section(out, steps):
    rows = [json.loads(line) for line in read(os.path.join(out, "results.jsonl")).splitlines() if line.strip()]
    lines = ["## Update time (ms per update, best of the timed iterations)", "",
             "maps: crates/maps-agent/benches/update.rs; port: bench/port_bench.py (esteveste/dreamerV2-pytorch "
             "f76e6ef). fp16 is the port's own `precision: 16`; bf16 for the port is its autocast made bfloat16.", "",
             "| case | impl | precision | device | world model | imagination + actor-critic | full update | "
             "port f32 / this | peak RSS MiB |",
             "|---|---|---|---|---:|---:|---:|---:|---:|"]
    port_f32 = {r["case"]: r["train_ms"] for r in rows if r.get("impl") == "port" and r.get("precision") == "f32"}
    for r in rows:
        ratio = ""
        if r["case"] in port_f32 and r.get("train_ms"):
            ratio = f"{port_f32[r['case']] / r['train_ms']:.2f}×"
        lines.append(f"| {r['case']} | {'maps' if r['impl'] == 'rust' else r['impl']} | {r['precision']} | "
                     f"{r.get('device', '')} | {r['wm_ms']:.1f} | {r['behavior_ms']:.1f} | {r['train_ms']:.1f} | "
                     f"{ratio} | {r.get('peak_rss_mib', float('nan')):.0f} |")
    missing = [n for n in steps if (n.startswith("maps-") or n.startswith("port-")) and steps[n][0] != "0"]
    for n in missing:
        lines.append(f"\n- {n}: {status(steps, n)}")
    return lines


def train_section(tmp, out, steps):
    lines = ["## Training run", "", f"- step: {status(steps, 'train')}"]
    text = read(os.path.join(tmp, "train.txt"))
    summary = None
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("{") and '"updates"' in line:
            try:
                summary = json.loads(line)
            except json.JSONDecodeError:
                pass
    if summary:
        ev = summary.get("eval_return")
        ev = f"mean return {ev['mean']:.3f} over {ev['episodes']} episodes" if ev else "none"
        lines.append(f"- ended at step {summary['step']} with {summary['updates']} updates and "
                     f"{summary['train_episodes']} training episodes; stopped by the deadline: {summary['stopped']}; "
                     f"last evaluation: {ev}")
    metrics = []
    for line in read(os.path.join(out, "train-metrics.jsonl")).splitlines():
        try:
            metrics.append(json.loads(line))
        except json.JSONDecodeError:
            pass
    rates = [(m["step"], m["perf/updates_per_s"], m.get("perf/env_steps_per_s")) for m in metrics
             if m.get("perf/updates_per_s")]
    if rates:
        lines.append("- updates per second after the prefill, per log line (step: updates/s, env steps/s): "
                     + ", ".join(f"{s}: {u:.2f}, {e:.0f}" for s, u, e in rates[-6:]))
    evals = [(m["step"], m["eval/return_mean"]) for m in metrics if "eval/return_mean" in m]
    if evals:
        lines.append(f"- evaluations, the last {min(len(evals), 8)} of {len(evals)} (step: mean return): "
                     + ", ".join(f"{s}: {v:.3f}" for s, v in evals[-8:]))
    losses = [m for m in metrics if "train/model_loss" in m]
    if losses:
        last = losses[-1]
        keys = [k for k in sorted(last) if k.startswith("train/") and k.endswith("loss")]
        lines.append(f"- last losses (step {last['step']}): " + ", ".join(f"{k[6:]} {last[k]:.4g}" for k in keys))
    if not text:
        lines.append("- no output (see log.txt)")
    return lines


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tmp", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--mode", default="gpu")
    args = ap.parse_args()
    steps = steps_table(args.out)
    info = read(os.path.join(args.tmp, "info.txt"))
    device = next((l[len("device "):] for l in info.splitlines() if l.startswith("device ")), "unknown")
    torch = next((l for l in info.splitlines() if l.startswith("torch ")), "torch unknown")
    build = next((l for l in info.splitlines() if l.startswith("built ")), "")
    head = [f"# GPU check ({args.mode} mode)", "",
            f"- device: {device}; {torch}",
            f"- build: {build}",
            f"- steps: " + ", ".join(f"{n} {status(steps, n)}" for n in steps), ""]
    body = parity_section(args.tmp, steps) + [""] + bench_section(args.out, steps) + [""] + \
        train_section(args.tmp, args.out, steps)
    text = "\n".join(head + body) + "\n"
    with open(os.path.join(args.out, "summary.md"), "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    main()
