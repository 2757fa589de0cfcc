#!/usr/bin/python3
"""Observed orders of l_inf, h_inf and the deposit surface in the particle
spacing h and in dt_max.

Two refinement sequences around one scene, through contrib/validate_columns.py:
  h:  --spacings (default 6, 3, 1.5 mm) at dt_max = --h-step (default 1e-4 s);
  dt: --steps (default 4e-4, 2e-4, 1e-4 s) at h = --dt-spacing (default 3 mm).
Each sequence has three or more values, coarse to fine, with one ratio r
between successive values. For three successive values f1, f2, f3 the
observed order is
p = log(|f1 - f2| / |f2 - f3|) / log(r) and the Richardson estimate of the
limit f3 + (f3 - f2) / (r^p - 1). The surface y(x) at the end gives the same
from the RMS differences of successive runs, and each run's RMS difference
to the finest run of its sequence. In dt the runs share their particles, so
the particles' RMS distance between their final positions (particles.csv)
gives a third measure: unlike the surface, which jumps by up to a spacing
where a particle crosses into the next column of width h, it moves
continuously with the solution.

--normalised-end-time T stops every run at t/tau_c = T instead of the scene's
end time, for example during the flow (T = 1), before round-off has grown.
--floor also runs the finest point of each sequence with dt_max 1e-5
relative longer: the RMS difference of its surface to the unperturbed run is
what round-off alone moves it by, so smaller differences resolve nothing.

Usage: contrib/convergence_orders.py [SCENE.prm] [--set Section/Entry=value]...
           [--spacings 6 3 1.5] [--h-step 1e-4] [--steps 4e-4 2e-4 1e-4]
           [--dt-spacing 3] [--normalised-end-time T] [--floor]
           [--jobs N] [--build DIR] [--out DIR] [--output FILE.md] [--collect-only]
Default scene: kcl_test01 with the strain-rate dependent law. Runs go to
<out>/h_<h>mm_dt_<dt>[_tbar_<T>]/<scene>/ (a run with a summary.csv there is
reused). Default output: doc/convergence_orders.md.
"""
import argparse
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import mesh_study  # noqa: E402
import validate_columns  # noqa: E402
from benchmark import machine  # noqa: E402

ROOT = validate_columns.ROOT
FLOOR_FACTOR = 1 + 1e-5


def observed_order(differences, ratio):
    """Order and Richardson increment from two successive differences
    d12 = f1 - f2, d23 = f2 - f3 of a sequence refined by ratio."""
    d12, d23 = differences
    if d12 == 0 or d23 == 0:
        return float("nan"), float("nan")
    p = math.log(abs(d12) / abs(d23)) / math.log(ratio)
    increment = -d23 / (ratio ** p - 1) if p > 0 else float("nan")
    return p, increment


def value_orders(values, ratio):
    """(order, Richardson limit) of each triple of successive values."""
    result = []
    for k in range(len(values) - 2):
        p, increment = observed_order((values[k] - values[k + 1],
                                       values[k + 1] - values[k + 2]), ratio)
        result.append((p, values[k + 2] + increment))
    return result


def difference_orders(differences, ratio):
    """Order of each pair of successive RMS differences (of the surfaces or
    the particles); nan where one of the two is 0."""
    return [math.log(differences[k] / differences[k + 1]) / math.log(ratio)
            if differences[k] > 0 and differences[k + 1] > 0 else float("nan")
            for k in range(len(differences) - 1)]


def refinement_ratio(values):
    """The one ratio between successive values, or None if they have none."""
    ratio = values[0] / values[1]
    if all(abs(a / b / ratio - 1) < 1e-9 for a, b in zip(values, values[1:])):
        return ratio
    return None


def parse_arguments():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene", nargs="?", default=os.path.join(
        ROOT, "prm", "column_collapse", "kcl_test01.prm"))
    parser.add_argument("--set", action="append", default=None, dest="overrides")
    parser.add_argument("--spacings", type=float, nargs="+", default=[6., 3., 1.5])
    parser.add_argument("--h-step", type=float, default=1e-4)
    parser.add_argument("--steps", type=float, nargs="+", default=[4e-4, 2e-4, 1e-4])
    parser.add_argument("--dt-spacing", type=float, default=3.)
    parser.add_argument("--normalised-end-time", type=float)
    parser.add_argument("--floor", action="store_true")
    parser.add_argument("--jobs", type=int, default=os.cpu_count())
    parser.add_argument("--build", default=os.path.join(ROOT, "build"))
    parser.add_argument("--out", default=os.path.join(ROOT, "runs", "convergence"))
    parser.add_argument("--output", default=os.path.join(ROOT, "doc", "convergence_orders.md"))
    parser.add_argument("--collect-only", action="store_true")
    args = parser.parse_args()
    for name in ("spacings", "steps"):
        values = getattr(args, name)
        if (len(values) < 3 or any(a <= b for a, b in zip(values, values[1:]))
                or values[-1] <= 0 or refinement_ratio(values) is None):
            parser.error("--%s: three or more positive values, coarse to fine, with one "
                         "ratio between successive values" % name)
    for name in ("h_step", "dt_spacing"):
        if getattr(args, name) <= 0:
            parser.error("--%s: a positive value" % name.replace("_", "-"))
    if args.normalised_end_time is not None and args.normalised_end_time <= 0:
        parser.error("--normalised-end-time: a positive t/tau_c")
    return args


def main():
    args = parse_arguments()
    overrides = (["Material/Rheology=strain-rate dependent"] if args.overrides is None
                 else args.overrides)
    end_time = args.normalised_end_time

    # A point is (h [mm], dt_max [s]); a point in both sequences runs once.
    sequences = {"h": [(h, args.h_step) for h in args.spacings],
                 "dt": [(args.dt_spacing, dt) for dt in args.steps]}
    floors = {name: (points[-1][0], points[-1][1] * FLOOR_FACTOR)
              for name, points in sequences.items()} if args.floor else {}

    def label(point):
        return "h_%gmm_dt_%g" % point + ("_tbar_%g" % end_time if end_time else "")

    def settings(point):
        # dt_max throughout (the scene's larger steps at rest off): the
        # order in dt is that of dt_max.
        entries = ["Remeshing/Particle spacing=%g" % (1e-3 * point[0]),
                   "Time stepping/Maximum time step=%.10g" % point[1],
                   "Time stepping/Maximum time step at rest=0"]
        if end_time:
            entries.append("Scene/Normalised end time=%g" % end_time)
        return entries

    unique = sorted({p for points in sequences.values() for p in points} | set(floors.values()))
    rows = validate_columns.run_many(
        [(args.scene, label(p), overrides + settings(p), ()) for p in unique],
        args.jobs, args.build, args.out, collect_only=args.collect_only)
    results_of = dict(zip(unique, rows))
    scene = os.path.splitext(os.path.basename(args.scene))[0]

    def run_dir(point):
        return os.path.join(args.out, label(point), scene)

    lines = ["# Observed convergence orders", "",
             "Scene `%s` (%s), %s. Written by `contrib/convergence_orders.py %s`. One thread "
             "per run (%s)." % (scene, ", ".join(overrides) or "as in the file",
                                "to t/tau_c = %g" % end_time if end_time
                                else "to the scene's end time",
                                " ".join(sys.argv[1:]), machine()), ""]
    for name, points in sequences.items():
        lines += sequence_lines(name, points, [results_of[p] for p in points], run_dir,
                                floors.get(name), args)
    lines += ["An order is only meaningful if the differences shrink monotonically and "
              "stay above the round-off floor; a negative or huge value means the sequence "
              "is not yet in its asymptotic range (or the quantity is limited by the "
              "particle spacing, as h_inf is by one row of particles)."]
    validate_columns.write_document(lines, args.output)
    print("\n".join(lines))
    return 0 if validate_columns.all_ran(rows) else 1


def sequence_lines(name, points, results, run_dir, floor_point, args):
    """The table and the orders of one refinement sequence."""
    fixed = ("dt_max = %g s" % args.h_step if name == "h" else "h = %g mm" % args.dt_spacing)
    ran = all(r["outcome"] == "ok" for r in results)
    finest = run_dir(points[-1])
    successive = [None] * len(points)
    if ran:
        successive[1:] = [1e3 * mesh_study.surface_difference(run_dir(b), run_dir(a))
                          for a, b in zip(points, points[1:])]
    # In dt the runs share their particles (one spacing): the particles'
    # RMS distance to the previous and to the finest run, and how many match.
    by_particle = name == "dt" and ran
    spacing = 1e-3 * args.dt_spacing

    def particles_between(a, b):
        return mesh_study.particle_difference(run_dir(a), run_dir(b), spacing)

    def cell(difference):  # in um: the distances of small steps are well below 0.1 mm
        return "%.3f (%d)" % (1e6 * difference[0], difference[1])

    to_previous = ([None] + [particles_between(b, a) for a, b in zip(points, points[1:])]
                   if by_particle else [])

    lines = ["## In %s (%s)" % (name, fixed), "",
             "| %s | l_inf [mm] | h_inf [mm] | volume change | surface to the previous run "
             "[mm] | surface to the finest run [mm] |%s steps | wall time [s] |" % (
                 name, " particles to the previous run [um] (matched) | particles to the "
                 "finest run [um] (matched) |" if by_particle else ""),
             "|---|---|---|---|---|---|%s---|---|" % ("---|---|" if by_particle else "")]
    for k, (p, r, step) in enumerate(zip(points, results, successive)):
        value = "%g mm" % p[0] if name == "h" else "%g s" % p[1]
        to_finest = (1e3 * mesh_study.surface_difference(run_dir(p), finest)
                     if ran and p != points[-1] else None)
        particle_cells = ""
        if by_particle:
            particle_cells = " %s | %s |" % (
                cell(to_previous[k]) if k > 0 else "",
                cell(particles_between(p, points[-1])) if p != points[-1] else "")
        lines.append("| %s | %s | %s | %s%% | %s | %s |%s %s | %s |" % (
            value, r["l_inf_mm"] or r["outcome"], r["h_inf_mm"], r["volume_change_pct"],
            "" if step is None else "%.3f" % step,
            "" if to_finest is None else "%.3f" % to_finest, particle_cells,
            r["steps"], r["wall_time_s"]))
    lines.append("")
    if not ran:
        return lines
    ratio = refinement_ratio([p[0] if name == "h" else p[1] for p in points])
    for quantity in ("l_inf_mm", "h_inf_mm"):
        orders = value_orders([float(r[quantity]) for r in results], ratio)
        lines.append("- %s: observed orders %s" % (quantity.replace("_mm", ""), ", ".join(
            "%.2f (limit %.1f mm)" % order for order in orders)))
    lines.append("- surface: observed orders %s" % ", ".join(
        "%.2f" % p for p in difference_orders(successive[1:], ratio)))
    if by_particle:
        lines.append("- particles: observed orders %s" % ", ".join(
            "%.2f" % p for p in difference_orders([d for d, _ in to_previous[1:]], ratio)))
    if floor_point:
        floor = 1e3 * mesh_study.surface_difference(run_dir(floor_point), finest)
        lines.append("- round-off floor: the finest run with dt_max %g relative longer ends "
                     "%.3f mm RMS from it" % (FLOOR_FACTOR - 1, floor))
        if by_particle:
            lines.append("  (its particles %s um from the finest run's)" %
                         cell(particles_between(floor_point, points[-1])))
    lines.append("")
    return lines


if __name__ == "__main__":
    sys.exit(main())
