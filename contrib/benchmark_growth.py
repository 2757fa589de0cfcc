#!/usr/bin/python3
"""Cost per step and peak memory against the particle count (issue 4).

The geometry of the publication's mesh study (a_i = 10, l_i = 24 mm) at
h = 1.5, 0.75 and 0.375 mm (about 3 500, 12 000 and 45 000 particles), for
--steps steps from rest, one thread (--threads N: N), with Output/Timing. Run twice: with the
granular flow formulation (b1 = 1; several nonlinear iterations per step)
and with water (one linear solve per step), so that the growth of one solve
and of one step can both be read. Writes doc/benchmark_growth.md.

--solver "LABEL|Entry=value|..." (repeatable) runs each law once per such
set of `Flow solver` entries, for example
--solver "direct" --solver "block AMG|Linear solver=block AMG|Linear reduction=1e-2";
an entry with a section path sets that section's entry instead, for example
--solver "particle order|Remeshing/Cell order=particles".
--preset FILE (repeatable) reads a parameter file after the scene, before
the --solver entries. --steps 0 runs each case to the scene's end (whole
collapses, one run each, no ParaView output; otherwise the fastest of
three, ParaView output every 10 steps).

Usage: contrib/benchmark_growth.py [--build DIR] [--steps 10] [--laws water,...]
                                   [--spacings 1.5,0.75,0.375] [--preset FILE]... [--solver LABEL|ENTRY=VALUE|...]...
                                   [--threads N] [--output FILE]
"""
import argparse
import math
import os
import shlex
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import benchmark  # noqa: E402

ROOT = benchmark.ROOT
SPACINGS = [("1p5mm", 1.5e-3), ("0p75mm", 0.75e-3), ("0p375mm", 0.375e-3)]
LAWS = [("flow formulation", ""),
        ("water", "subsection Material\n  set Rheology = newtonian\nend\n")]


def mesh_study_scene(tag):
    """The committed mesh-study scene of spacing tag ("1p5mm", ...)."""
    return os.path.join(ROOT, "prm", "column_collapse", "mesh_study_%s.prm" % tag)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", default=os.path.join(ROOT, "build"))
    parser.add_argument("--steps", type=int, default=10,
                        help="steps from rest per case; 0: to the scene's end")
    parser.add_argument("--spacings", default="1.5,0.75,0.375",
                        help="comma-separated subset of the spacings in mm: 1.5, 0.75, 0.375")
    parser.add_argument("--preset", action="append", default=[],
                        help="parameter file read after the scene (repeatable)")
    parser.add_argument("--laws", default="water,flow formulation",
                        help="comma-separated subset of: water, flow formulation")
    parser.add_argument("--solver", action="append", default=[],
                        help="LABEL|Entry=value|...: Flow solver entries of one variant "
                        "(Section/Entry=value: an entry of another section)")
    parser.add_argument("--threads", type=int, default=1,
                        help="DEAL_II_NUM_THREADS of the runs (the supernodal LDLT uses them)")
    parser.add_argument("--output", default=os.path.join(ROOT, "doc", "benchmark_growth.md"))
    args = parser.parse_args()
    if args.threads < 1:
        sys.exit("--threads %d: must be at least 1" % args.threads)
    if args.steps < 0:
        sys.exit("--steps %d: must be at least 0 (0: to the scene's end)" % args.steps)
    spacings = [(tag, h) for tag, h in SPACINGS if "%g" % (1e3 * h) in args.spacings.split(",")]
    if len(spacings) < 2:
        sys.exit("--spacings %s: need at least two of 1.5, 0.75, 0.375" % args.spacings)
    presets = ""
    for preset in args.preset:
        if not os.path.isfile(preset):
            sys.exit("--preset %s: no such file" % preset)
        presets += "include %s\n" % os.path.abspath(preset)
    laws = [l for l in LAWS if l[0] in args.laws.split(",")]
    if args.solver:
        variants = [benchmark.parse_variant(text, "--solver") for text in args.solver]
        laws = [("%s, %s" % (law, label),
                 extra + benchmark.prm_entries((entry if "/" in entry else "Flow solver/" + entry,
                                                value) for entry, value in entries))
                for law, extra in laws for label, entries in variants]
    binary = os.path.join(args.build, "step-pfem")

    lines = ["# Growth of the cost with the particle count", "",
             "Mesh-study geometry (a_i = 10), %s, %s. "
             "Written by `%s`. Machine: %s; %s." % (
                 "the first %d steps from rest" % args.steps if args.steps else
                 "whole collapses (one run each)",
                 "one thread" if args.threads == 1 else "%d threads" % args.threads,
                 shlex.join(["contrib/benchmark_growth.py"] + sys.argv[1:]),
                 benchmark.machine(), benchmark.build_flavour(args.build)),
             ""]
    header = ["| law | h | particles | mesh nodes | steps | step cuts | nonlinear iterations "
              "| ms per step | ms of linear solve per step | peak RSS [MB] |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as workdir:
        for index, (law, extra) in enumerate(laws):
            lines += header  # one table per law and variant
            points = []
            for tag, h in spacings:
                scene = mesh_study_scene(tag)
                # A step cap, or for whole collapses no ParaView output (it
                # would cost as much as a step every ten steps at 0.375 mm).
                run_entries = ("subsection Time stepping\n  set Maximum steps = %d\nend\n"
                               % args.steps if args.steps else
                               "subsection Output\n  set VTU interval = 0\nend\n")
                summary, timing, rss_kb = benchmark.run_scene(
                    binary, scene, os.path.join(workdir, "%d_%s" % (index, tag)),
                    presets + extra + run_entries, repeat=None if args.steps else 1,
                    threads=args.threads)
                steps = int(summary["steps"])
                ms = 1e3 * float(timing["total"]) / steps
                solve = 1e3 * float(timing.get("3c linear solve", 0.)) / steps
                points.append((int(summary["mesh_nodes_final"]), ms))
                # Whole collapses take ~10 ms a step at 1.5 mm: one decimal.
                ms_format = "%.0f" if args.steps else "%.1f"
                row = ("| %s | %g mm | %s | %s | %d | %s | %s | " + ms_format + " | "
                       + ms_format + " | %.0f |")
                lines.append(row % (
                    law, 1e3 * h, summary["particles_final"], summary["mesh_nodes_final"], steps,
                    summary["step_cuts"], summary["nonlinear_iterations"], ms, solve,
                    rss_kb / 1024))
                print(lines[-1], flush=True)
            lines.append("")
            lines.append("- %s: cost per step grows like %s." % (law, " and ".join(
                "N^%.2f from %d to %d mesh nodes" % (math.log(t1 / t0) / math.log(n1 / n0), n0, n1)
                for (n0, t0), (n1, t1) in zip(points, points[1:]))))
            lines.append("")
    if args.steps:
        lines.append("The first steps from rest are the hardest for the nonlinear iteration "
                     "(many iterations and step cuts), so the granular rows are the worst "
                     "case of a collapse, not its mean.")
    else:
        lines.append("Whole collapses: the cost per step is the mean over the run, and the "
                     "mesh nodes are those at the end.")
    with open(args.output, "w") as f:
        f.write("\n".join(lines) + "\n")
    print("wrote " + args.output)


if __name__ == "__main__":
    main()
