#!/usr/bin/python3
"""Issue 4's overhead ratio on whole column collapses; writes doc/overhead_ratio.md.

Runs each scene to its end with its own settings and Output/Timing on (one
thread per run unless --threads, --jobs runs at a time, through
contrib/validate_columns.py)
and tabulates the time of each phase, the total and the overhead ratio:
the total over the time of the linear solves (target: at most 1.5).
Usage: contrib/overhead_ratio.py SCENE.prm... [--jobs N] [--build DIR]
           [--out DIR] [--preset FILE.prm]... [--set Section/Entry=value]...
           [--table FILE] [--collect-only] [--threads N]
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import validate_columns  # noqa: E402
from benchmark import COLUMN_PHASES, machine, read_name_value  # noqa: E402

ROOT = validate_columns.ROOT
TARGET = 1.5
LABEL = "timing"  # runs go to <out>/timing/<scene>/


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenes", nargs="+")
    parser.add_argument("--jobs", type=int, default=os.cpu_count())
    parser.add_argument("--build", default=os.path.join(ROOT, "build"))
    parser.add_argument("--out", default=os.path.join(ROOT, "runs", "overhead_ratio"))
    parser.add_argument("--set", action="append", default=[], dest="overrides")
    parser.add_argument("--preset", action="append", default=[], dest="presets",
                        help="parameter file read after each scene (before --set)")
    parser.add_argument("--table", default=os.path.join(ROOT, "doc", "overhead_ratio.md"))
    parser.add_argument("--collect-only", action="store_true")
    parser.add_argument("--threads", type=int, default=1,
                        help="DEAL_II_NUM_THREADS of each run")
    args = parser.parse_args()
    if args.threads < 1:
        sys.exit("--threads %d: must be at least 1" % args.threads)
    overrides = ["Output/Timing=true", "Output/VTU interval=0"] + args.overrides
    presets = [os.path.abspath(p) for p in args.presets]
    rows = validate_columns.run_all(args.scenes, LABEL, overrides, args.jobs, args.build,
                                    args.out, rerun=False, collect_only=args.collect_only,
                                    presets=presets, threads=args.threads)
    settings = ["`%s`" % os.path.relpath(p, ROOT) for p in presets] + [
        "`%s`" % o for o in args.overrides]

    lines = ["# Overhead ratio of whole column collapses", "",
             "Each scene to its end with its own settings%s, Output/Timing on, %s per "
             "run, %d runs at a time. Written by `contrib/overhead_ratio.py %s`. Machine: %s."
             % ("" if not settings else " and " + ", ".join(settings),
                "one thread" if args.threads == 1 else "%d threads" % args.threads, args.jobs,
                " ".join(sys.argv[1:]), machine()), "",
             "Phases in seconds. Overhead ratio: the total over the linear solves (issue 4's "
             "target: at most %g)." % TARGET, "",
             "| scene | a_i | mesh nodes at the end | steps | nonlinear iterations | "
             + " | ".join(COLUMN_PHASES) + " | total [s] | overhead ratio |",
             "|" + "---|" * (len(COLUMN_PHASES) + 7)]
    met = 0
    for scene, row in zip(args.scenes, rows):
        name = os.path.splitext(os.path.basename(scene))[0]
        directory = os.path.join(args.out, LABEL, name)
        if row["outcome"] != "ok":
            lines.append("| %s | %s | %s |" % (name, row["a_i"], row["outcome"]) +
                         " |" * (len(COLUMN_PHASES) + 4))
            continue
        timing = read_name_value(os.path.join(directory, "timing.csv"))
        summary = read_name_value(os.path.join(directory, "summary.csv"))
        total, solve = float(timing["total"]), float(timing["3c linear solve"])
        met += total / solve <= TARGET
        lines.append("| %s | %s | %s | %s | %s | %s | %.1f | %.2f |" % (
            name, row["a_i"], summary["mesh_nodes_final"], summary["steps"],
            summary["nonlinear_iterations"],
            " | ".join("%.1f" % float(timing.get(p, 0.)) for p in COLUMN_PHASES), total,
            total / solve))
    lines += ["", "%d of %d runs meet the target." % (met, sum(r["outcome"] == "ok"
                                                             for r in rows))]
    validate_columns.write_document(lines, args.table)
    print("\n".join(lines))
    return 0 if validate_columns.all_ran(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
