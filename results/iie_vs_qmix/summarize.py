#!/usr/bin/env python3
"""Summary table of the runs under results/iie_vs_qmix/runs/<name>/seed<s>/metrics.csv
(`--curves` adds every run's test win rates)."""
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

# --curves: every run's test win rate (%) per test row, for the note
if "--curves" in sys.argv:
    print()
    for path in sorted(glob.glob(os.path.join(root, "*", "seed*", "metrics.csv"))):
        name, seed = path.split(os.sep)[-3], path.split(os.sep)[-2]
        rows = [r for r in csv.DictReader(open(path)) if r["test_win_rate"] not in ("", None)]
        wins = " ".join(f"{float(r['test_win_rate']) * 100:.0f}" for r in rows)
        print(f"- `{name}` {seed} (0k, 10k, ...): {wins}")

# --paired: per map and seed, QMIX against IIE (same seed: identical until IIE's imagination
# starts after pretraining)
if "--paired" in sys.argv:
    def stats(path):
        rows = [r for r in csv.DictReader(open(path)) if r["test_win_rate"] not in ("", None)]
        t = [int(float(r["t_env"])) for r in rows]
        w = [float(r["test_win_rate"]) for r in rows]
        first = next((t[i] for i in range(len(w)) if w[i] >= 0.8), None)
        return first, w[-1], t[-1]
    print()
    print("| map | seed | QMIX first >= 80% | IIE first >= 80% | QMIX at the end (steps) | IIE at the end (steps) |")
    print("|---|---|---|---|---|---|")
    for qmix in sorted(glob.glob(os.path.join(root, "*_sparse_qmix", "seed*", "metrics.csv"))):
        iie = qmix.replace("_sparse_qmix", "_sparse_iie")
        if not os.path.exists(iie):
            continue
        m = qmix.split(os.sep)[-3].removesuffix("_sparse_qmix")
        seed = qmix.split(os.sep)[-2].removeprefix("seed")
        (qf, qw, qt), (jf, jw, jt) = stats(qmix), stats(iie)
        fmt = lambda f: f"{f // 1000}k" if f is not None else "never"
        print(f"| {m} | {seed} | {fmt(qf)} | {fmt(jf)} | {qw:.1%} ({qt // 1000}k) | {jw:.1%} ({jt // 1000}k) |")
