#!/usr/bin/env python3
"""Summary table of the runs under results/iie_vs_qmix/runs/<name>/seed<s>/metrics.csv."""
import csv, glob, os, sys

root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "runs")
print("| run | seed | steps reached | test win at the end | best test win (at) | first >= 80% | mean of the last 5 test rows |")
print("|---|---|---|---|---|---|---|")
for path in sorted(glob.glob(os.path.join(root, "*", "seed*", "metrics.csv"))):
    name = path.split(os.sep)[-3]
    seed = path.split(os.sep)[-2].removeprefix("seed")
    rows = [r for r in csv.DictReader(open(path)) if r["test_win_rate"] not in ("", None)]
    if not rows:
        continue
    t = [int(float(r["t_env"])) for r in rows]
    w = [float(r["test_win_rate"]) for r in rows]
    best = max(range(len(w)), key=lambda i: (w[i], -i))
    first = next((t[i] for i in range(len(w)) if w[i] >= 0.8), None)
    last5 = sum(w[-5:]) / len(w[-5:])
    print(f"| {name} | {seed} | {t[-1]} | {w[-1]:.1%} | {w[best]:.1%} ({t[best]}) | "
          f"{first if first is not None else '-'} | {last5:.1%} |")
