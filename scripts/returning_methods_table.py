"""Per method, over seeds: final test win rate, the first t_env at >= 80% and >= 95%, and the
mean test win rate over the whole run (the area under the curve, which tells a faster
curriculum from a slower one when every method ends near 100%). Issue 16, Fig. 4a-d.

    python3 scripts/returning_methods_table.py 'results/returning_methods/runs/combat_3m_*'
"""

import csv
import glob
import statistics
import sys
from collections import defaultdict


def first_at(rows, level):
    for r in rows:
        if float(r["test_win_rate"]) >= level:
            return f"{float(r['t_env']) / 1000:.0f}k"
    return "never"


def main(pattern):
    by_method = defaultdict(list)
    for path in sorted(glob.glob(f"{pattern}/seed*/run/*/metrics.csv")):
        method = path.split("/runs/")[1].split("/seed")[0]
        seed = path.split("/seed")[1].split("/")[0]
        rows = [r for r in csv.DictReader(open(path)) if r.get("test_win_rate", "") != ""]
        if rows:
            by_method[method].append((seed, rows))
    print("| runs | seeds | env steps | final test win % (mean) | mean over the run % | first >= 80% | first >= 95% |")
    print("|---|---|---|---|---|---|---|")
    for method, seeds in sorted(by_method.items()):
        finals = [100 * float(rows[-1]["test_win_rate"]) for _, rows in seeds]
        steps = [f"{float(rows[-1]['t_env']) / 1000:.0f}k" for _, rows in seeds]
        means = [100 * statistics.mean(float(r["test_win_rate"]) for r in rows) for _, rows in seeds]
        print(
            f"| {method} | {' '.join(s for s, _ in seeds)} "
            f"| {' / '.join(steps)} "
            f"| {statistics.mean(finals):.1f} ({' / '.join(f'{f:.1f}' for f in finals)}) "
            f"| {statistics.mean(means):.1f} ({' / '.join(f'{m:.1f}' for m in means)}) "
            f"| {' / '.join(first_at(rows, 0.8) for _, rows in seeds)} "
            f"| {' / '.join(first_at(rows, 0.95) for _, rows in seeds)} |"
        )


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "results/returning_methods/runs/combat_3m_*")
