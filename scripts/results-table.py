#!/usr/bin/env python3
"""Markdown tables for docs/RESULTS.md from the runs of scripts/table1.sh.

Table 1: per task, baseline and TT-VLA with the learned and the oracle estimator (success %),
group averages, deltas and pooled paired statistics (from each run's results.json). Ablations
(and the TTRL baseline): per task and setting, baseline vs adapted successes, discordant pairs
and McNemar's exact p.
Usage: scripts/results-table.py [OUT]   (default out/table1)
"""
import json
import os
import sys

GROUPS = [
    ("Execution", ["obj_pos", "robot_pose", "obj_rep"]),
    ("Vision", ["table", "texture_w", "texture_s", "noise_w", "noise_s"]),
    ("Semantics", ["object", "recep", "instruct", "mobj_ind", "mobj_ood", "dist_recep", "multi_recep"]),
]


def load(path):
    with open(path) as f:
        return json.load(f)


def rates(results):
    return {(t["task"], t["arm"]): (t["successes"], t["episodes"]) for t in results["tasks"]}


def comparison(results, task):
    for c in results["comparisons"]:
        if c["task"] == task:
            return c
    return None


def pct(v):
    return f"{100 * v:.1f}"


def table1(out):
    runs = {name: load(os.path.join(out, name, "results.json")) for name in ("learned", "oracle")
            if os.path.exists(os.path.join(out, name, "results.json"))}
    if "learned" not in runs:
        return "(no learned run yet)\n"
    rows = [("baseline", "learned", "baseline")] + [(f"+ TT-VLA ({n})", n, "ttvla") for n in runs]
    lines = []
    for group, tasks in GROUPS:
        lines.append(f"\n**{group}**\n")
        lines.append("| arm | " + " | ".join(tasks) + " | avg |")
        lines.append("|---|" + "---|" * (len(tasks) + 1))
        avgs, per_task = {}, {}
        for label, run, arm in rows:
            r = rates(runs[run])
            cells, vals = [], []
            for t in tasks:
                s, n = r.get((t, arm), (0, 0))
                vals.append(s / n if n else 0.0)
                cells.append(pct(s / n) if n else "-")
            avgs[label], per_task[label] = sum(vals) / len(vals), vals
            lines.append(f"| {label} | " + " | ".join(cells) + f" | {pct(avgs[label])} |")
        for label, run, arm in rows[1:]:
            d = avgs[label] - avgs["baseline"]
            rel = f"{100 * d / avgs['baseline']:+.0f}%" if avgs["baseline"] > 0 else "n/a"
            deltas = [f"{100 * (a - b):+.1f}" for a, b in zip(per_task[label], per_task["baseline"])]
            lines.append(f"| delta {label} | " + " | ".join(deltas) + f" | {100 * d:+.1f} ({rel}) |")
    lines.append("")
    lines.append("| estimator | pairs | only baseline | only TT-VLA | delta (points, 95% CI) | McNemar p |")
    lines.append("|---|---|---|---|---|---|")
    for name, res in runs.items():
        c = comparison(res, "pooled")
        lines.append(f"| {name} | {c['pairs']} | {c['only_first']} | {c['only_second']} | "
                     f"{100 * c['delta']:+.1f} ({100 * c['delta_ci95'][0]:+.1f} to {100 * c['delta_ci95'][1]:+.1f}) | "
                     f"{c['mcnemar_p']:.3g} |")
    return "\n".join(lines) + "\n"


def ablations(out):
    base = os.path.join(out, "ablations")
    lines = ["| task | setting | baseline | TT-VLA | only baseline / only TT-VLA | McNemar p |",
             "|---|---|---|---|---|---|"]
    learned = load(os.path.join(out, "learned", "results.json")) if os.path.exists(
        os.path.join(out, "learned", "results.json")) else None
    for task in ("robot_pose", "table", "object"):
        settings = [("K = 1", f"{task}-k1"), ("K = 4", f"{task}-k4"), ("K = 8 (Table 1)", None),
                    ("K = 16", f"{task}-k16"), ("GAE, K = 8", f"{task}-gae"),
                    ("TTRL baseline (K = 1)", f"{task}-ttrl")]
        for label, folder in settings:
            path = os.path.join(base, folder, "results.json") if folder else None
            res = learned if folder is None else (load(path) if os.path.exists(path) else None)
            if res is None:
                continue
            r = rates(res)
            c = comparison(res, task)
            if c is None or (task, "ttvla") not in r:
                continue
            (bs, bn), (ts, tn) = r[(task, "baseline")], r[(task, "ttvla")]
            lines.append(f"| {task} | {label} | {bs}/{bn} | {ts}/{tn} | {c['only_first']} / {c['only_second']} | "
                         f"{c['mcnemar_p']:.3g} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else "out/table1"
    print("## Table 1\n" + table1(out) + "\n## Ablations\n\n" + ablations(out))
