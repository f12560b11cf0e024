#!/usr/bin/env python3
"""Stalled test points per run (issue 14's stall probes).

A test point is stalled when its greedy test episodes last, on average, at least 90% of the
step limit: the allies keep away from the built-in AI until the episode is cut. Prints one
markdown row per run: final test win rate, first test point at >= 95% wins, stalled points
out of all test points after the first (the untrained policy's), and the first and last
stalled step.

Usage: scripts/stall_points.py --limit 60 RUN_DIR...   (a run dir holds metrics.csv)
"""

import argparse
import csv
import pathlib
import re
import sys


def test_rows(run):
    with open(run / "metrics.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get("test_win_rate")]
    if not rows:
        sys.exit(f"{run}/metrics.csv: no test rows")
    return rows


def seed_of(run):
    recipe = (run / "recipe.toml").read_text() if (run / "recipe.toml").exists() else ""
    m = re.search(r"^seed = (\d+)$", recipe, re.M)
    return m.group(1) if m else "?"


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--limit", type=float, required=True, help="the env's step limit")
    p.add_argument("runs", nargs="+", type=pathlib.Path)
    a = p.parse_args()
    print("| run | seed | final test wins % | first >= 95% | stalled test points | stalled from / to |")
    print("|---|---|---|---|---|---|")
    for run in a.runs:
        rows = test_rows(run)
        later = rows[1:]
        stalled = [r for r in later if float(r["test_ep_length_mean"]) >= 0.9 * a.limit]
        first95 = next((r["t_env"] for r in rows if float(r["test_win_rate"]) >= 0.95), "never")
        span = f"{stalled[0]['t_env']} / {stalled[-1]['t_env']}" if stalled else "-"
        name = run.parent.parent.parent.name if run.parent.name == "run" else run.name
        final = 100 * float(rows[-1]["test_win_rate"])
        print(
            f"| {name} | {seed_of(run)} | {final:.1f} | {first95} "
            f"| {len(stalled)} of {len(later)} | {span} |"
        )


if __name__ == "__main__":
    main()
