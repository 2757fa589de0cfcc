#!/usr/bin/python3
"""Observed orders of l_inf and h_inf in the particle spacing h and in dt_max.

Two halving sequences around one scene, through contrib/validate_columns.py:
  h:  --spacings (default 6, 3, 1.5 mm) at dt_max = 1e-4 s;
  dt: --steps (default 4e-4, 2e-4, 1e-4 s) at h = --dt-spacing (default 3 mm).
For each sequence f1, f2, f3 (coarse to fine, ratio 2) the observed order is
p = log2(|f1 - f2| / |f2 - f3|) and the Richardson estimate of the limit is
f3 + (f3 - f2) / (2^p - 1). Writes doc/convergence_orders.md.
Usage: contrib/convergence_orders.py [SCENE.prm] [--set Section/Entry=value]...
           [--spacings 6 3 1.5] [--steps 4e-4 2e-4 1e-4] [--dt-spacing 3]
           [--jobs N] [--build DIR] [--out DIR] [--collect-only]
Default scene: kcl_test01 with the strain-rate dependent law. Runs go to
<out>/h_<h>mm_dt_<dt>/<scene>/ (a run with a summary.csv there is reused).
"""
import argparse
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import validate_columns  # noqa: E402
from benchmark import machine  # noqa: E402

ROOT = validate_columns.ROOT


def observed_order(values):
    f1, f2, f3 = values
    d12, d23 = abs(f1 - f2), abs(f2 - f3)
    if d12 == 0 or d23 == 0:
        return float("nan"), float("nan")
    p = math.log(d12 / d23) / math.log(2.)
    limit = f3 + (f3 - f2) / (2 ** p - 1) if p > 0 else float("nan")
    return p, limit


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene", nargs="?", default=os.path.join(
        ROOT, "prm", "column_collapse", "kcl_test01.prm"))
    parser.add_argument("--set", action="append", default=None, dest="overrides")
    parser.add_argument("--spacings", type=float, nargs=3, default=[6., 3., 1.5])
    parser.add_argument("--steps", type=float, nargs=3, default=[4e-4, 2e-4, 1e-4])
    parser.add_argument("--dt-spacing", type=float, default=3.)
    parser.add_argument("--jobs", type=int, default=os.cpu_count())
    parser.add_argument("--build", default=os.path.join(ROOT, "build"))
    parser.add_argument("--out", default=os.path.join(ROOT, "runs", "convergence"))
    parser.add_argument("--collect-only", action="store_true")
    args = parser.parse_args()
    overrides = (["Material/Rheology=strain-rate dependent"] if args.overrides is None
                 else args.overrides)

    # (h [mm], dt_max [s]) of each point; a point in both sequences runs once.
    sequences = {"h": [(h, 1e-4) for h in args.spacings],
                 "dt": [(args.dt_spacing, dt) for dt in args.steps]}

    def label(point):
        return "h_%gmm_dt_%g" % point

    def settings(point):
        # dt_max throughout (the scene's larger steps at rest off): the
        # order in dt is that of dt_max.
        return ["Remeshing/Particle spacing=%g" % (1e-3 * point[0]),
                "Time stepping/Maximum time step=%g" % point[1],
                "Time stepping/Maximum time step at rest=0"]

    unique = sorted({p for points in sequences.values() for p in points})
    rows = validate_columns.run_many(
        [(args.scene, label(p), overrides + settings(p), ()) for p in unique],
        args.jobs, args.build, args.out, collect_only=args.collect_only)
    results_of = dict(zip(unique, rows))

    scene = os.path.splitext(os.path.basename(args.scene))[0]
    lines = ["# Observed convergence orders", "",
             "Scene `%s` (%s). Written by `contrib/convergence_orders.py %s`. One thread per "
             "run (%s)." % (scene, ", ".join(overrides) or "as in the file",
                            " ".join(sys.argv[1:]), machine()), ""]
    for name, points in sequences.items():
        fixed = ("dt_max = 1e-4 s" if name == "h" else "h = %g mm" % args.dt_spacing)
        lines += ["## In %s (%s)" % (name, fixed), "",
                  "| %s | l_inf [mm] | h_inf [mm] | volume change | steps | wall time [s] |" % name,
                  "|---|---|---|---|---|---|"]
        results = [results_of[p] for p in points]
        for p, r in zip(points, results):
            value = "%g mm" % p[0] if name == "h" else "%g s" % p[1]
            lines.append("| %s | %s | %s | %s%% | %s | %s |" % (
                value, r["l_inf_mm"] or r["outcome"], r["h_inf_mm"], r["volume_change_pct"],
                r["steps"], r["wall_time_s"]))
        lines.append("")
        if all(r["outcome"] == "ok" for r in results):
            for quantity in ("l_inf_mm", "h_inf_mm"):
                p, limit = observed_order([float(r[quantity]) for r in results])
                lines.append("- %s: observed order %.2f, Richardson limit %.1f mm"
                             % (quantity.replace("_mm", ""), p, limit))
            lines.append("")
    lines += ["An order is only meaningful if the differences shrink monotonically; a "
              "negative or huge value means the sequence is not yet in its asymptotic range "
              "(or the quantity is limited by the particle spacing, as h_inf is by one row "
              "of particles)."]
    validate_columns.write_document(lines, os.path.join(ROOT, "doc", "convergence_orders.md"))
    print("\n".join(lines))
    return 0 if validate_columns.all_ran(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
