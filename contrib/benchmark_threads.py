#!/usr/bin/python3
"""One thread against several: the first steps of the mesh-study column.

Runs the mesh-study geometry (a_i = 10) at h = 1.5, 0.75 and 0.375 mm for
--steps steps from rest with each DEAL_II_NUM_THREADS of --threads, the
thread counts alternating within each repetition, so that a drift of the
machine's speed over minutes hits all of them alike. Keeps the fastest of
--repeat runs per case and writes a table with each count's speed-up over
the first one (doc/benchmark_threads.md). The supernodal factorisation is
the only part of a step that uses the threads.

With --scene, runs that scene file instead of the mesh-study geometry
(--spacings is then ignored). --set Section/Entry=value (repeatable) sets
an entry in every run.

Usage: contrib/benchmark_threads.py [--build DIR] [--steps 10] [--threads 1,2]
                                    [--repeat 3] [--spacings 1p5mm,0p75mm,0p375mm]
                                    [--scene FILE] [--set Section/Entry=value]...
                                    [--output FILE]
"""
import argparse
import os
import shlex
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import benchmark  # noqa: E402
import benchmark_growth  # noqa: E402

ROOT = benchmark.ROOT
SPACINGS = dict(benchmark_growth.SPACINGS)  # tag -> h [m]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", default=os.path.join(ROOT, "build"))
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--threads", default="1,2")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--spacings", default=",".join(SPACINGS),
                        help="comma-separated subset of: " + ", ".join(SPACINGS))
    parser.add_argument("--scene", help="a scene file instead of the mesh-study geometry")
    parser.add_argument("--set", action="append", default=[], dest="overrides",
                        metavar="Section/Entry=value")
    parser.add_argument("--output", default=os.path.join(ROOT, "doc", "benchmark_threads.md"))
    args = parser.parse_args()
    overrides = benchmark.entry_pairs(args.overrides)
    if overrides is None:
        sys.exit("--set: expected Section/Entry=value, got %s" % args.overrides)
    if args.scene and not os.path.isfile(args.scene):
        sys.exit("--scene %r: no such file" % args.scene)
    try:
        thread_counts = [int(t) for t in args.threads.split(",")]
    except ValueError:
        sys.exit("--threads %r: expected a comma-separated list of positive integers"
                 % args.threads)
    if not thread_counts or min(thread_counts) < 1 or args.repeat < 1 or args.steps < 1:
        sys.exit("--threads, --repeat and --steps must be positive")
    binary = os.path.join(args.build, "step-pfem")

    cases = ([("scene", os.path.abspath(args.scene))] if args.scene else
             [(tag, None) for tag in args.spacings.split(",")])
    geometry = ("`%s`" % os.path.relpath(os.path.abspath(args.scene), ROOT) if args.scene
                else "Mesh-study geometry (a_i = 10)")
    lines = ["# One thread against several", "",
             "%s, the first %d steps from rest (fewer where "
             "the scene ends first; the steps are counted in the table); the thread "
             "counts alternate within each of %d repetitions, and the fastest run of each "
             "case is kept. Written by `%s`. Machine: %s; %s." % (
                 geometry, args.steps, args.repeat,
                 shlex.join(["contrib/benchmark_threads.py"] + sys.argv[1:]),
                 benchmark.machine(), benchmark.build_flavour(args.build)),
             "", "| h | mesh nodes | threads | steps | nonlinear iterations | ms per step "
             "| ms of linear solve per step | step speed-up | solve speed-up | peak RSS [MB] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    extra = ("subsection Time stepping\n  set Maximum steps = %d\nend\n" % args.steps +
             benchmark.prm_entries(overrides))
    with tempfile.TemporaryDirectory() as workdir:
        for tag, scene in cases:
            if scene is None:
                if tag not in SPACINGS:
                    sys.exit("--spacings: %r is none of %s" % (tag, ", ".join(SPACINGS)))
                scene = benchmark_growth.mesh_study_scene(tag)
            fastest, peak_rss_kb = {}, {}
            for _ in range(args.repeat):
                for threads in thread_counts:
                    summary, timing, rss_kb = benchmark.run_scene(
                        binary, scene, os.path.join(workdir, "%s_%d" % (tag, threads)),
                        extra, repeat=1, threads=threads)
                    if (threads not in fastest or
                            float(timing["total"]) < float(fastest[threads][1]["total"])):
                        fastest[threads] = (summary, timing)
                    peak_rss_kb[threads] = max(peak_rss_kb.get(threads, 0), rss_kb)
            first = fastest[thread_counts[0]][1]
            for threads in thread_counts:
                summary, timing = fastest[threads]
                rss_kb = peak_rss_kb[threads]
                steps = int(summary["steps"])
                total, solve = float(timing["total"]), float(timing["3c linear solve"])
                spacing = "scene's" if args.scene else "%g mm" % (1e3 * SPACINGS[tag])
                lines.append("| %s | %s | %d | %d | %s | %.1f | %.1f | %.2f | %.2f | %.0f |" % (
                    spacing, summary["mesh_nodes_final"], threads, steps,
                    summary["nonlinear_iterations"], 1e3 * total / steps,
                    1e3 * solve / steps, float(first["total"]) / total,
                    float(first["3c linear solve"]) / solve, rss_kb / 1024))
                print(lines[-1], flush=True)
    lines += ["", "Speed-ups: the time of the first thread count over this one's. "
              "Entries set in every run: %s. " % (
                  ", ".join("`%s = %s`" % pair for pair in overrides) or "none") +
              "The factorisation gives the same results to the bit for every thread "
              "count (`tests/sparse_ldlt`; `doc/intro.md`, section 2)."]
    with open(args.output, "w") as f:
        f.write("\n".join(lines) + "\n")
    print("wrote " + args.output)


if __name__ == "__main__":
    main()
