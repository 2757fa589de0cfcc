#!/usr/bin/python3
"""Compare two tables of contrib/validate_columns.py, scene by scene.

A and B are the tables (.csv or the .md document) of two validation runs of
the same scenes, for example the scenes' settings and a faster solver path.
Per scene common to both: l_inf and h_inf of A and B and B's change against
A in per cent, the volume changes, the step cuts and the wall times. Then
the range of the changes, how many exceed --threshold per cent, the range
of each run's volume changes and how many exceed 1% (issue 3's target),
and the totals of cuts, nonlinear iterations and wall time.

Usage: contrib/compare_validation.py A B [--threshold 1] [--table FILE.md]
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from validate_columns import COLUMNS, read_csv, write_document  # noqa: E402


def read_markdown(path):
    """The rows of the scene table in a validate_columns.py document."""
    rows = []
    with open(path) as f:
        for line in f:
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if line.startswith("| ") and len(cells) == len(COLUMNS) and cells[0] != "scene":
                rows.append(dict(zip(COLUMNS, cells)))
    return rows


def read_table(path):
    rows = read_markdown(path) if path.endswith(".md") else read_csv(path)
    return {r["scene"]: r for r in rows if r["outcome"] == "ok"}


def change(b, a, key):
    return 100 * (float(b[key]) / float(a[key]) - 1)


def comparison(a_rows, b_rows, threshold):
    scenes = [s for s in a_rows if s in b_rows]
    lines = ["| scene | l_inf A [mm] | l_inf B [mm] | change | h_inf A [mm] | h_inf B [mm] "
             "| change | volume change A | volume change B | cuts A | cuts B "
             "| wall time A [s] | wall time B [s] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    changes = {"l_inf_mm": [], "h_inf_mm": []}
    for s in scenes:
        a, b = a_rows[s], b_rows[s]
        for key in changes:
            changes[key].append((change(b, a, key), s))
        lines.append("| %s | %s | %s | %+.1f%% | %s | %s | %+.1f%% | %s%% | %s%% | %s | %s | %s | %s |"
                     % (s, a["l_inf_mm"], b["l_inf_mm"], changes["l_inf_mm"][-1][0],
                        a["h_inf_mm"], b["h_inf_mm"], changes["h_inf_mm"][-1][0],
                        a["volume_change_pct"], b["volume_change_pct"], a["step_cuts"],
                        b["step_cuts"], a["wall_time_s"], b["wall_time_s"]))
    lines.append("")
    for key, name in (("l_inf_mm", "l_inf"), ("h_inf_mm", "h_inf")):
        low, high = min(changes[key]), max(changes[key])
        over = sum(abs(c) > threshold for c, _ in changes[key])
        lines.append("- %s: %+.1f%% (%s) to %+.1f%% (%s); %d of %d scenes by more than %g%%."
                     % (name, low[0], low[1], high[0], high[1], over, len(scenes), threshold))
    for label, rows in (("A", a_rows), ("B", b_rows)):
        volume = [(float(rows[s]["volume_change_pct"]), s) for s in scenes]
        low, high = min(volume), max(volume)
        lines.append("- volume change of %s: %+.2f%% (%s) to %+.2f%% (%s); above 1%% in size on "
                     "%d of %d scenes." % (label, low[0], low[1], high[0], high[1],
                                           sum(abs(v) > 1 for v, _ in volume), len(scenes)))
    for key, name in (("step_cuts", "step cuts"), ("nonlinear_iterations", "nonlinear iterations"),
                      ("wall_time_s", "sum of the wall times [s]")):
        total_a = sum(float(a_rows[s][key]) for s in scenes)
        total_b = sum(float(b_rows[s][key]) for s in scenes)
        lines.append("- %s: %.0f (A), %.0f (B)." % (name, total_a, total_b))
    return lines


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("a")
    parser.add_argument("b")
    parser.add_argument("--threshold", type=float, default=1.)
    parser.add_argument("--table")
    args = parser.parse_args()
    lines = comparison(read_table(args.a), read_table(args.b), args.threshold)
    if args.table:
        write_document(["# Two validation runs compared", "",
                        "A: `%s`; B: `%s`. Changes are B against A." % (args.a, args.b), ""]
                       + lines, args.table)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
