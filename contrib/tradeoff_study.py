#!/usr/bin/python3
"""The speed-accuracy trade: one scene over the knobs that trade one for the other.

Around a base point, every knob is varied one at a time (spacing, dt_max,
discretisation, nonlinear tolerance, alpha, nonlinear solver, regularisation,
remesh displacement, free-surface alpha, nonlinear velocity scale, volume
correction, Newton fraction, maximum time step at rest, a fixed number of
nonlinear iterations per step (iteration_limit: 0 solves to the tolerance),
the stopping test on the estimated error (error_estimate), the precision
of the direct solver's factor (factor) and the backward error its
solutions are refined to (backward_error);
--grid full takes the product of the varied knobs' values instead). Each
run writes one row of <out>/tradeoff.csv: wall time, steps, step cuts,
nonlinear iterations, l_inf, h_inf, the profile difference to the reference run (the
finest point of the grid: the smallest spacing, dt and tolerance), the
volume change and the error against the measurement where the scene has
one. Then doc/tradeoff_<scene>.md (ending with the observed orders of every
halving sequence in h and dt_max that the grid holds) and a
PNG of wall time against error with the Pareto front marked; with a single
knob varied (one at a time), also a PNG of its runs' final deposit surfaces.

Usage: contrib/tradeoff_study.py SCENE.prm [--jobs N] [--build DIR] [--out DIR]
           [--spacings 3e-3,1.5e-3,0.75e-3] [--extra-spacings 0.75e-3] [--quick]
           [--vary KNOB,...] [--reference-from-varied] [--values KNOB=V1,V2,...]
           [--reference KNOB=V,...] [--collect-only]
--quick: a coarse demonstration grid (spacings 5 and 3 mm) that runs in minutes.
--vary: vary only the named knobs (with the base point and the reference run);
the table and figure then get the knob names as a suffix (and "_full" with
--grid full). --reference-from-varied: the reference refines only the varied
knobs (with --vary h, the finest spacing at the base point's dt_max and
tolerance). --values dt_max=4e-4,2e-4: the grid takes only those values of
the knob (with --grid full, to keep the product affordable); the reference
stays the finest of the knob's values, so it is run in addition.
--reference v_scale=1e-2: the reference run takes these knob values instead
of the finest run's (for a finest run that cannot be made at the base
point, such as the stalled start of KCl 1 at 0.375 mm).
--collect-only: tabulate the runs that exist (and draw the figures), run
nothing; the others are listed as not run.
"""
import argparse
import csv
import itertools
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import mesh_study  # noqa: E402
import validate_columns  # noqa: E402
from benchmark import machine  # noqa: E402

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = validate_columns.ROOT


def iteration_limit(value):
    """The entries of the knob iteration_limit: 0 solves each step to the
    tolerance (the default); N > 0 takes the N-th Picard solution."""
    if value == "0":
        return []
    return ["Flow solver/At iteration limit=accept",
            "Flow solver/Maximum nonlinear iterations=" + value]


def knobs(spacings, quick):
    """(name, entry, values, base value) of every knob of the study; an entry
    is a Section/Name, or a function of the value that gives the settings.
    --quick: the coarse spacings, two steps and the knobs that are cheap to
    vary."""
    dt_values = ["5e-4", "2.5e-4"] if quick else ["4e-4", "2e-4", "1e-4", "5e-5"]
    all_knobs = [
        ("h", "Remeshing/Particle spacing", spacings,
         spacings[0] if quick else spacings[len(spacings) // 2]),
        ("dt_max", "Time stepping/Maximum time step", dt_values, dt_values[0] if quick else "1e-4"),
        ("discretisation", "Flow solver/Discretisation", ["P1-P1 PSPG", "Taylor-Hood"],
         "P1-P1 PSPG"),
        ("tolerance", "Flow solver/Nonlinear tolerance", ["1e-2", "1e-3", "1e-4", "1e-6"], "1e-4"),
        ("alpha", "Remeshing/Alpha", ["1.1", "1.2", "1.4", "1.8"], "1.2"),
        ("nonlinear_solver", "Flow solver/Nonlinear solver", ["Picard", "Anderson"], "Anderson"),
        ("eps_min", "Material/Viscosity regularisation/Minimum strain rate",
         ["1e-4", "1e-3", "1e-2"], "1e-3"),
        ("remesh", "Remeshing/Remesh displacement", ["0", "0.1", "0.25", "0.5"], "0"),
        ("fs_alpha", "Remeshing/Free-surface alpha", ["0", "0.75"], "0"),
        ("v_scale", "Flow solver/Nonlinear velocity scale", ["0", "1e-3", "1e-2"], "0"),
        ("volume_correction", "Remeshing/Volume correction time", ["0", "0.01"], "0"),
        ("newton", "Flow solver/Newton fraction", ["0", "0.5"], "0"),
        ("dt_rest", "Time stepping/Maximum time step at rest", ["0", "1e-3"], "0"),
        ("iteration_limit", iteration_limit, ["0", "3", "2"], "0"),
        ("error_estimate", "Flow solver/Nonlinear error estimate", ["false", "true"], "false"),
        ("factor", "Flow solver/Direct solver package",
         ["Supernodal_LDLT", "Supernodal_LDLT_single"], "Supernodal_LDLT"),
        # Matters for the float factor only (--grid full --vary factor,backward_error).
        ("backward_error", "Flow solver/Direct backward error", ["1e-12", "1e-6"], "1e-12"),
    ]
    if quick:
        all_knobs = [k for k in all_knobs if k[0] not in ("discretisation", "eps_min")]
    return all_knobs


def settings(all_knobs, point):
    """The --set arguments (Section/Entry=value) of a point."""
    entries = {name: entry for name, entry, _, _ in all_knobs}
    result = []
    for name, value in point.items():
        entry = entries[name]
        result += entry(value) if callable(entry) else ["%s=%s" % (entry, value)]
    return result


def base_point(all_knobs):
    return {name: b for name, _, _, b in all_knobs}


def grid(all_knobs, full, vary=None, reference_from_varied=False, grid_values=None,
         reference=None):
    """The runs, and the reference: the base point with the smallest spacing,
    time step and tolerance of the grid (reference_from_varied: of those
    among the varied knobs only). vary: the knobs to vary (None: all); full:
    every combination of their values, the other knobs at the base point.
    grid_values: {knob: values} that the varied knobs take instead of all
    their values; the reference is still the finest of all of them.
    reference: {knob: value} that the reference takes instead."""
    base = base_point(all_knobs)
    grid_values = grid_values or {}
    varied = [(name, grid_values.get(name, values), b) for name, _, values, b in all_knobs
              if vary is None or name in vary]
    points = []
    if full:
        for values in itertools.product(*[v for _, v, _ in varied]):
            points.append(dict(base, **dict(zip([n for n, _, _ in varied], values))))
    else:
        points.append(dict(base))
        for name, values, b in varied:
            points += [dict(base, **{name: v}) for v in values if v != b]
    refined = [name for name in ("h", "dt_max", "tolerance")
               if not (reference_from_varied and vary) or name in vary]
    finest = dict(base, **{name: min(values, key=float) for name, _, values, _ in all_knobs
                           if name in refined})
    finest.update(reference or {})
    if finest not in points:
        points.append(finest)
    return points, finest


# Knobs added after the first studies: at these values they are left out of
# the run labels, so that the runs made before them are still found.
UNLABELLED_DEFAULTS = {"remesh": "0", "fs_alpha": "0", "v_scale": "0",
                       "volume_correction": "0", "newton": "0", "dt_rest": "0",
                       "iteration_limit": "0", "factor": "Supernodal_LDLT",
                       "backward_error": "1e-12", "error_estimate": "false"}


def label(point):
    return "_".join("%s-%s" % (k, str(v).replace(" ", "")) for k, v in sorted(point.items())
                    if UNLABELLED_DEFAULTS.get(k) != v)


def halving_sequences(table, run_dirs, knob, knob_names):
    """The runs of the table that differ only in knob, grouped by the values of
    the other knobs, each group sorted coarse to fine: [(fixed, [(row, run)])]
    for the groups of at least three values, each half the one before."""
    groups = {}
    for row, run in zip(table, run_dirs):
        fixed = tuple((k, row[k]) for k in knob_names if k != knob)
        groups.setdefault(fixed, []).append((row, run))
    sequences = []
    for fixed, runs in groups.items():
        runs.sort(key=lambda run: -float(run[0][knob]))
        values = [float(row[knob]) for row, _ in runs]
        if len(runs) >= 3 and all(abs(a / b - 2.) < 1e-6 for a, b in zip(values, values[1:])):
            sequences.append((fixed, runs))
    return sequences


def order(coarse, fine):
    """Observed order from two successive differences of a halving sequence
    ("n/a" where one of them is zero)."""
    return "%.2f" % math.log2(coarse / fine) if coarse > 0 and fine > 0 else "n/a"


def observed_orders(table, run_dirs, knob_names, varied):
    """Markdown lines: for each halving sequence in h or dt_max, l_inf and the
    RMS difference between the surfaces of successive runs, with the orders
    they give (log2 of the ratio of successive differences)."""
    lines = []
    for knob in ("h", "dt_max"):
        for fixed, runs in halving_sequences(table, run_dirs, knob, knob_names):
            # From summary.csv, not from the table's 0.1 mm: rounding would
            # distort the orders of differences of a few tenths of a mm.
            l_inf = [1e3 * validate_columns.read_summary(run)["l_inf_m"] for _, run in runs]
            l_steps = [abs(a - b) for a, b in zip(l_inf, l_inf[1:])]
            surface_steps = [1e3 * mesh_study.surface_difference(a, b)
                             for (_, a), (_, b) in zip(runs, runs[1:])]
            lines.append("| %s | %s | %s | %s | %s | %s | %s |" % (
                knob, ", ".join("%s %s" % kv for kv in fixed if kv[0] in varied) or "base point",
                ", ".join(row[knob] for row, _ in runs),
                ", ".join("%.1f" % v for v in l_inf),
                ", ".join(order(a, b) for a, b in zip(l_steps, l_steps[1:])),
                ", ".join("%.2f" % d for d in surface_steps),
                ", ".join(order(a, b) for a, b in zip(surface_steps, surface_steps[1:]))))
    if not lines:
        return []
    return ["", "## Observed orders", "",
            "Each sequence halves h or dt_max with the other knobs fixed. Orders are "
            "log2 of the ratio of successive differences, from l_inf (unrounded) and from the RMS "
            "difference between the deposit surfaces of successive runs; an order means "
            "something only where the differences shrink steadily.", "",
            "| knob | fixed | values | l_inf [mm] | l_inf orders | surface differences "
            "[mm] | surface orders |", "|---|---|---|---|---|---|---|"] + lines


def is_number(text):
    try:
        float(text)
        return True
    except ValueError:
        return False


def pareto(points):
    """Indices of the points no other point beats in both time and error."""
    front = []
    for i, (t, e) in enumerate(points):
        if not any((t2 <= t and e2 <= e) and (t2, e2) != (t, e) for t2, e2 in points):
            front.append(i)
    return front


def parse_grid_values(options, all_knobs, vary):
    """--values KNOB=V1,V2 options as {knob: [values]}; the knob must be one
    of the varied ones (vary; empty: all) and each value one of its own."""
    known = {name: values for name, _, values, _ in all_knobs if not vary or name in vary}
    grid_values = {}
    for option in options:
        name, _, text = option.partition("=")
        values = [v for v in text.split(",") if v]
        if name not in known or not values or any(v not in known[name] for v in values):
            sys.exit("--values %s: expected KNOB=V1,V2,... with KNOB one of the varied knobs "
                     "(%s) and values among its own (%s)" % (
                         option, ", ".join(known),
                         ",".join(known[name]) if name in known else "not a varied knob"))
        grid_values[name] = values
    return grid_values


def parse_reference(text, all_knobs):
    """--reference KNOB=V,KNOB=V as {knob: value}, each value one of its knob's."""
    known = {name: values for name, _, values, _ in all_knobs}
    reference = {}
    for item in [i for i in text.split(",") if i]:
        name, _, value = item.partition("=")
        if name not in known or value not in known[name]:
            sys.exit("--reference %s: expected KNOB=V with KNOB one of %s and V among its "
                     "values (%s)" % (item, ", ".join(known),
                                      ",".join(known[name]) if name in known else "-"))
        reference[name] = value
    return reference


def parse_arguments():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene")
    parser.add_argument("--jobs", type=int, default=os.cpu_count())
    parser.add_argument("--build", default=os.path.join(ROOT, "build"))
    parser.add_argument("--out", default=os.path.join(ROOT, "runs", "tradeoff"))
    parser.add_argument("--spacings", default="3e-3,1.5e-3,0.75e-3")
    parser.add_argument("--grid", choices=["one-at-a-time", "full"], default="one-at-a-time")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--vary", default="",
                        help="comma-separated knobs to vary (default: all)")
    parser.add_argument("--extra-spacings", default="",
                        help="further spacings run at the base point only, not part of "
                             "the reference (e.g. a finer one too costly for the grid)")
    parser.add_argument("--values", action="append", default=[], metavar="KNOB=V1,V2,...",
                        help="the values a varied knob takes in the grid (a subset of its "
                             "values, to make a full grid affordable); the reference run "
                             "is still the finest of all its values. May be repeated")
    parser.add_argument("--reference-from-varied", action="store_true",
                        help="the reference run refines only the varied knobs among spacing, "
                             "dt_max and tolerance (e.g. --vary h: the finest spacing at the "
                             "base point's dt_max and tolerance)")
    parser.add_argument("--reference", default="", metavar="KNOB=V,KNOB=V",
                        help="knob values of the reference run that replace those of the "
                             "finest run (e.g. v_scale=1e-2 when the finest run at the base "
                             "point cannot be made); each value must be one of its knob's")
    parser.add_argument("--collect-only", action="store_true",
                        help="tabulate the runs that exist, run nothing")
    return parser.parse_args()


class Study:
    """The grid of one invocation: its knobs, points and names."""

    def __init__(self, args):
        self.spacings = ["5e-3", "3e-3"] if args.quick else args.spacings.split(",")
        self.all_knobs = knobs(self.spacings, args.quick)
        self.knob_names = [name for name, _, _, _ in self.all_knobs]
        self.vary = [k for k in args.vary.split(",") if k]
        unknown = [k for k in self.vary if k not in self.knob_names]
        if unknown:
            sys.exit("--vary: unknown knob(s) %s; known: %s" % (
                ", ".join(unknown), ", ".join(self.knob_names)))
        grid_values = parse_grid_values(args.values, self.all_knobs, self.vary)
        self.points, self.finest = grid(self.all_knobs, args.grid == "full", self.vary or None,
                                        args.reference_from_varied, grid_values,
                                        parse_reference(args.reference, self.all_knobs))
        self.points += [dict(base_point(self.all_knobs), h=h)
                        for h in args.extra_spacings.split(",") if h]
        self.suffix = (("_quick" if args.quick else "") +
                       "".join("_" + k for k in sorted(self.vary)) +
                       ("_full" if args.grid == "full" else ""))
        self.scene_name = os.path.splitext(os.path.basename(args.scene))[0]
        self.out = os.path.join(args.out, self.scene_name)

    def run_dir(self, point):
        return os.path.join(self.out, label(point), self.scene_name)


def run_points(args, study):
    """Run every point (all in one pool, so that --jobs runs go at a time);
    return their validate_columns rows."""
    tasks = [(args.scene, label(point), settings(study.all_knobs, point), ())
             for point in study.points]
    return validate_columns.run_many(tasks, args.jobs, args.build, study.out,
                                     collect_only=args.collect_only)


def table_rows(study, rows):
    """(table, run directories, failed points) of the finished runs; the
    profile difference is to the reference run."""
    reference = study.run_dir(study.finest)
    table, run_dirs, failed = [], [], []
    for point, row in zip(study.points, rows):
        if row["outcome"] != "ok":
            failed.append((point, row["outcome"]))
            continue
        run = study.run_dir(point)
        run_dirs.append(run)
        table.append(dict(point, wall_time_s=row["wall_time_s"], steps=row["steps"],
                          step_cuts=row["step_cuts"],
                          nonlinear_iterations=row["nonlinear_iterations"],
                          l_inf_mm=row["l_inf_mm"], h_inf_mm=row["h_inf_mm"],
                          profile_difference_mm="%.2f" % (
                              1e3 * mesh_study.surface_difference(run, reference)),
                          volume_change_pct=row["volume_change_pct"],
                          l_inf_error_pct=row["l_inf_error_pct"],
                          h_inf_error_pct=row["h_inf_error_pct"],
                          reference="yes" if point == study.finest else ""))
    return table, run_dirs, failed


def plot_front(table, cost_error, front, scene_name, png):
    """Wall time against the profile difference, the Pareto front marked.
    The reference run (difference 0 by definition) is drawn as a vertical
    line at its wall time, not as a point on the logarithmic axis."""
    figure, axes = plt.subplots(figsize=(6, 4))
    others = [(t, e) for (t, e), r in zip(cost_error, table) if r["reference"] != "yes"]
    axes.loglog([t for t, _ in others], [max(e, 1e-3) for _, e in others], "o", ms=4)
    fp = sorted(cost_error[i] for i in front if table[i]["reference"] != "yes")
    axes.loglog([t for t, _ in fp], [max(e, 1e-3) for _, e in fp], "r-o", ms=5,
                label="Pareto front")
    for r in table:
        if r["reference"] == "yes":
            axes.axvline(float(r["wall_time_s"]), color="k", ls="--", lw=1,
                         label="reference run (difference 0)")
    axes.set_xlabel("wall time [s]")
    axes.set_ylabel("profile difference to the reference run [mm]")
    axes.set_title(scene_name)
    axes.grid(alpha=0.3, which="both")
    axes.legend()
    figure.tight_layout()
    os.makedirs(os.path.dirname(png), exist_ok=True)
    figure.savefig(png, dpi=120)


def plot_varied_profiles(study, table, run_dirs):
    """One knob varied: its runs' final surfaces overlaid, finest value
    last. Returns the PNG's path."""
    knob = study.vary[0]
    runs = sorted(zip(table, run_dirs),
                  key=lambda run: -float(run[0][knob]) if is_number(run[0][knob]) else 0)
    curves = [("%s = %s" % (knob, r[knob]), run_dir) for r, run_dir in runs]
    png = os.path.join(ROOT, "doc", "figures",
                       "tradeoff_%s%s_profiles.png" % (study.scene_name, study.suffix))
    mesh_study.plot_profiles(curves, png, "%s, final deposit surfaces" % study.scene_name)
    return png


def description(args, study, png, profiles_png):
    """The document's paragraph on how it was made."""
    return ("Written by `contrib/tradeoff_study.py %s%s%s%s%s%s%s%s`. %s; the reference is the "
            "finest run of the grid%s%s%s. Pareto "
            "front (wall time against profile difference) marked with *. Figure: `%s`.%s "
            "Machine: %s." % (
                os.path.relpath(args.scene, ROOT), " --quick" if args.quick else "",
                "" if args.quick else " --spacings " + args.spacings,
                " --extra-spacings " + args.extra_spacings if args.extra_spacings else "",
                " --vary " + args.vary if study.vary else "",
                " --grid full" if args.grid == "full" else "",
                " --reference-from-varied" if args.reference_from_varied else "",
                "".join(" --values " + v for v in args.values) +
                (" --reference " + args.reference if args.reference else ""),
                "Every combination of the varied knobs' values, the others at the base point"
                if args.grid == "full" else "One knob varied at a time around the base point",
                " (the extra spacings are not part of it)" if args.extra_spacings else "",
                " in the varied knobs (the others at the base point)"
                if args.reference_from_varied else "",
                (" (with --values: at the smallest spacing, dt_max and tolerance of the knobs, "
                 "outside the values that the grid takes)" if args.values else "") +
                (", with %s" % args.reference.replace(",", ", ") if args.reference else ""),
                os.path.relpath(png, ROOT),
                " Final deposit surfaces: `%s`." % os.path.relpath(profiles_png, ROOT)
                if profiles_png else "", machine()))


def main():
    args = parse_arguments()
    study = Study(args)
    table, run_dirs, failed = table_rows(study, run_points(args, study))
    if not table:
        sys.exit("tradeoff_study: no finished run to tabulate under %s" % study.out)
    columns = list(table[0].keys())
    with open(os.path.join(study.out, "tradeoff.csv"), "w", newline="") as f:
        writer = csv.DictWriter(f, columns)
        writer.writeheader()
        writer.writerows(table)

    # Error: the profile difference to the reference run (the measurement has
    # only two numbers and its own scatter).
    cost_error = [(float(r["wall_time_s"]), float(r["profile_difference_mm"])) for r in table]
    front = pareto(cost_error)
    png = os.path.join(ROOT, "doc", "figures",
                       "tradeoff_%s%s.png" % (study.scene_name, study.suffix))
    plot_front(table, cost_error, front, study.scene_name, png)
    profiles_png = (plot_varied_profiles(study, table, run_dirs)
                    if len(study.vary) == 1 and args.grid != "full" and table else None)

    md = os.path.join(ROOT, "doc", "tradeoff_%s%s.md" % (study.scene_name, study.suffix))
    lines = ["# Speed-accuracy trade: %s%s" % (study.scene_name,
                                               " (quick grid)" if args.quick else ""), "",
             description(args, study, png, profiles_png), "",
             "| " + " | ".join(columns) + " | front |", "|" + "---|" * (len(columns) + 1)]
    for i, r in enumerate(table):
        lines.append("| " + " | ".join(str(r[c]) for c in columns) + " | %s |" %
                     ("*" if i in front else ""))
    lines += observed_orders(table, run_dirs, study.knob_names, study.vary or study.knob_names)
    if failed:
        lines += ["", "Runs that did not reach their end (not in the table or the figure):", ""]
        lines += ["- %s: %s" % (", ".join("%s = %s" % kv for kv in sorted(point.items())), outcome)
                  for point, outcome in failed]
    with open(md, "w") as f:
        f.write("\n".join(lines) + "\n")
    print("wrote", md, "and", png)
    return 0


if __name__ == "__main__":
    sys.exit(main())
