#!/usr/bin/python3
"""The start of a collapse under variants of the nonlinear and linear solvers.

Runs the first --steps steps of SCENE at the trade study's base point
(tradeoff_study.py; --spacing sets its particle spacing), once per variant,
each variant one or more entries changed. Writes doc/startup_<scene>_<h>.md:
step cuts, nonlinear iterations counting those of the failed attempts (read
from the run's log), and the time reached.

Usage: contrib/startup_study.py SCENE.prm [--spacing 0.75e-3] [--steps 12]
           [--variants 0,7] [--jobs N] [--build DIR] [--out DIR]

--variants picks variants by their index in VARIANTS (default: all; 0 is
the base point).
"""
import argparse
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tradeoff_study  # noqa: E402
import validate_columns  # noqa: E402
from benchmark import machine  # noqa: E402

ROOT = validate_columns.ROOT

# (label, entries changed); the first is the base point itself.
VARIANTS = [
    ("base point", []),
    ("Anderson depth = 10 (5)", ["Flow solver/Anderson depth=10"]),
    ("Newton fraction = 0.5 (0)", ["Flow solver/Newton fraction=0.5"]),
    ("Nonlinear solver = Picard (Anderson)", ["Flow solver/Nonlinear solver=Picard"]),
    ("Maximum nonlinear iterations = 200 (50)", ["Flow solver/Maximum nonlinear iterations=200"]),
    ("Direct backward error = 1e-14 (1e-12), 20 refinement steps",
     ["Flow solver/Direct backward error=1e-14", "Flow solver/Maximum refinement steps=20"]),
    ("Direct solver package = Eigen_LDLT (Supernodal_LDLT)",
     ["Flow solver/Direct solver package=Eigen_LDLT"]),
    ("Nonlinear velocity scale = 1e-2 m/s (0)", ["Flow solver/Nonlinear velocity scale=1e-2"]),
    ("Nonlinear velocity scale = 1e-3 m/s (0)", ["Flow solver/Nonlinear velocity scale=1e-3"]),
    ("Step growth factor = 1.25 (2)", ["Time stepping/Step growth factor=1.25"]),
    ("Minimum strain rate = 1e-2 1/s (1e-3)",
     ["Material/Viscosity regularisation/Minimum strain rate=1e-2"]),
    ("Minimum strain rate = 1e-4 1/s (1e-3)",
     ["Material/Viscosity regularisation/Minimum strain rate=1e-4"]),
]

FAILED_SOLVE = re.compile(r"did not converge in (\d+) iterations")


def base_overrides(spacing):
    all_knobs = tradeoff_study.knobs([spacing], False)
    point = dict(tradeoff_study.base_point(all_knobs), h=spacing)
    return tradeoff_study.settings(all_knobs, point)


def failed_iterations(directory):
    """Iterations spent in failed attempts, from the run's log."""
    with open(os.path.join(directory, "run.log")) as log:
        return sum(int(m.group(1)) for m in FAILED_SOLVE.finditer(log.read()))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene")
    parser.add_argument("--spacing", default="0.75e-3")
    parser.add_argument("--steps", type=int, default=12)
    parser.add_argument("--variants", default="",
                        help="comma-separated indices into VARIANTS (default: all)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count())
    parser.add_argument("--build", default=os.path.join(ROOT, "build"))
    parser.add_argument("--out", default=os.path.join(ROOT, "runs", "startup"))
    args = parser.parse_args()

    common = base_overrides(args.spacing) + ["Time stepping/Maximum steps=%d" % args.steps,
                                             "Output/VTU interval=0"]
    try:
        chosen = ([int(i) for i in args.variants.split(",")] if args.variants
                  else list(range(len(VARIANTS))))
        if not all(0 <= i < len(VARIANTS) for i in chosen):
            raise ValueError
    except ValueError:
        sys.exit("--variants: comma-separated indices from 0 to %d" % (len(VARIANTS) - 1))
    # One directory per spacing and variant, so that studies at two spacings
    # do not take each other's runs.
    tasks = [(args.scene, "h-%s/variant%d" % (args.spacing, i), common + VARIANTS[i][1], ())
             for i in chosen]
    rows = validate_columns.run_many(tasks, args.jobs, args.build, args.out)
    if not validate_columns.all_ran(rows):
        return 1

    scene = os.path.splitext(os.path.basename(args.scene))[0]
    lines = ["# The start of %s at h = %s m" % (scene, args.spacing), "",
             "Written by `contrib/startup_study.py %s --spacing %s --steps %d%s`: the first "
             "%d steps at the trade study's base point, one variant at a time (defaults in "
             "parentheses). Iterations count those of the failed attempts. One thread per "
             "run (%s)." % (args.scene, args.spacing, args.steps,
                            " --variants " + args.variants if args.variants else "",
                            args.steps, machine()), "",
             "| variant | step cuts | nonlinear iterations, failed included | t reached [ms] "
             "| iterations per simulated ms | wall time [s] |", "|---|---|---|---|---|---|"]
    for i, (_, label, _, _) in zip(chosen, tasks):
        name = VARIANTS[i][0]
        directory = os.path.join(args.out, label, scene)
        summary = validate_columns.read_summary(directory)
        iterations = int(summary["nonlinear_iterations"]) + failed_iterations(directory)
        t_ms = 1e3 * summary["final_time_s"]
        lines.append("| %s | %d | %d | %.3g | %.0f | %.0f |" % (
            name, summary["step_cuts"], iterations, t_ms, iterations / t_ms,
            summary["wall_time_s"]))
    md = os.path.join(ROOT, "doc", "startup_%s_%s.md" % (scene, args.spacing))
    with open(md, "w") as f:
        f.write("\n".join(lines) + "\n")
    print("wrote", md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
