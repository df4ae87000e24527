#!/usr/bin/env python3
"""Paired tables of every learning arm against the baseline, from one run's episodes.jsonl.

Per task and per group (the paper's Table 1 groups): successes, the paired difference in points
with its 95% normal interval, the discordant pairs and McNemar's exact p; pooled over all tasks
the same, on all seeds and on each task's later half; learning curves per group (success per
block of 20 episodes of each task in seed order, with 95% Wilson intervals); and the pairs a given
effect would need at 80% power (two-sided 5%, McNemar, Connor's approximation) at the run's
discordance.
Usage: scripts/adaptation-table.py DIR [EFFECT_POINTS]   (default effect 2.1, the paper's mean gain)
"""
import json
import math
import sys
from collections import defaultdict

GROUPS = [
    ("Execution", ["obj_pos", "robot_pose", "obj_rep"]),
    ("Vision", ["table", "texture_w", "texture_s", "noise_w", "noise_s"]),
    ("Semantics", ["object", "recep", "instruct", "mobj_ind", "mobj_ood", "dist_recep", "multi_recep"]),
    ("Control", ["calib_shift"]),
]
Z95, Z80 = 1.959963984540054, 0.8416212335729143


def mcnemar_p(b, c):
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0 ** n
    return min(1.0, 2.0 * tail)


def paired(pairs):
    """pairs: [(baseline 0/1, arm 0/1)] -> (n, base successes, arm successes, mean, low, high, b, c, p)."""
    n = len(pairs)
    d = [a - b for b, a in pairs]
    mean = sum(d) / n
    sd = math.sqrt(sum((x - mean) ** 2 for x in d) / (n - 1)) if n > 1 else 0.0
    half = Z95 * sd / math.sqrt(n)
    b = sum(1 for x in d if x < 0)
    c = sum(1 for x in d if x > 0)
    return n, sum(p[0] for p in pairs), sum(p[1] for p in pairs), mean, mean - half, mean + half, b, c, mcnemar_p(b, c)


def row(label, pairs):
    n, sb, sa, mean, lo, hi, b, c, p = paired(pairs)
    return f"| {label} | {n} | {sb} | {sa} | {100 * mean:+.1f} ({100 * lo:+.1f} to {100 * hi:+.1f}) | {b} / {c} | {p:.3g} |"


def wilson(k, n):
    if n == 0:
        return 0.0, 1.0
    p, z2 = k / n, Z95 ** 2
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z95 * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def curve(outcomes_by_task, block=20):
    """Success per block of `block` episodes of each task (seed order), pooled over the tasks."""
    blocks = defaultdict(list)
    for outcomes in outcomes_by_task:
        for i, o in enumerate(outcomes):
            blocks[i // block].append(o)
    cells = []
    for b in sorted(blocks):
        k, n = sum(blocks[b]), len(blocks[b])
        lo, hi = wilson(k, n)
        cells.append(f"{100 * k / n:.0f} ({100 * lo:.0f}-{100 * hi:.0f})")
    return cells


def pairs_needed(discordance, effect):
    """Connor (1987): pairs for a McNemar test to detect `effect` at 80% power, 5% two-sided."""
    if effect <= 0 or discordance <= effect:
        return float("nan")
    return (Z95 * math.sqrt(discordance) + Z80 * math.sqrt(discordance - effect ** 2)) ** 2 / effect ** 2


def main():
    out = sys.argv[1]
    effect = float(sys.argv[2]) / 100 if len(sys.argv) > 2 else 0.021
    by = defaultdict(dict)  # (task, arm) -> {seed: success}
    for line in open(f"{out}/episodes.jsonl"):
        r = json.loads(line)
        if r["finished"]:
            by[(r["task"], r["arm"])][r["seed"]] = int(r["success"])
    order = [t for _, members in GROUPS for t in members]
    tasks = sorted({t for t, _ in by}, key=lambda t: (order.index(t) if t in order else len(order), t))
    arms = sorted({a for _, a in by if a != "baseline"})
    header = "| | pairs | baseline | arm | delta, points (95% CI) | only baseline / only arm | McNemar p |\n|---|---|---|---|---|---|---|"
    for arm in arms:
        def task_pairs(task, later_half=False):
            base, adapted = by.get((task, "baseline"), {}), by.get((task, arm), {})
            seeds = sorted(set(base) & set(adapted))
            if later_half:
                seeds = seeds[len(seeds) // 2:]
            return [(base[s], adapted[s]) for s in seeds]
        print(f"\n### {arm} against baseline\n\n{header}")
        everything, later = [], []
        for task in tasks:
            pairs = task_pairs(task)
            if pairs:
                print(row(f"`{task}`", pairs))
                everything += pairs
                later += task_pairs(task, True)
        for name, members in GROUPS:
            pairs = [p for t in members if t in tasks for p in task_pairs(t)]
            if pairs and len([t for t in members if t in tasks]) > 1:
                print(row(f"**{name}**", pairs))
        if everything:
            print(row("**pooled**", everything))
            print(row("**pooled, each task's later half**", later))
            n, _, _, _, _, _, b, c, _ = paired(everything)
            need = pairs_needed((b + c) / n, effect)
            print(f"\nDiscordance {100 * (b + c) / n:.1f}% of pairs: a +{100 * effect:.1f}-point effect needs about "
                  f"{need:,.0f} pairs for 80% power (McNemar, 5% two-sided).")
        print(f"\nSuccess per block of 20 episodes of each task in seed order, % (95% Wilson interval):\n")
        for name, members in GROUPS + [("All", tasks)]:
            present = [t for t in members if t in tasks]
            if not present:
                continue
            for who in ("baseline", arm):
                outcomes = [[by[(t, who)][s] for s in sorted(by.get((t, who), {}))] for t in present]
                print(f"- {name}, {who}: " + ", ".join(curve(outcomes)))


if __name__ == "__main__":
    main()
