#!/usr/bin/python3
"""How far round-off moves a deposit: each scene with perturbations far below
any physical meaning.

Every scene runs once as given ("base"), then with gravity 1e-7 m/s^2 higher
and lower (1e-8 relative) and with Delta t_max 1e-5 relative shorter. These
change the solution by round-off at first; where the collapse tips a discrete
decision differently (a remesh, an inserted or removed particle, the last
iteration of a nonlinear solve), the difference can grow. The spread of the
runs is the part of a deposit that a single run cannot resolve: differences
smaller than it (between two settings, or against a measurement) are not
significant.

Writes one table (--output, default doc/perturbation_study.md, and a .csv next
to it): per scene and run l_inf, h_inf, their difference to the base run,
the RMS difference of the final deposit surface to the base run's, nonlinear
iterations, steps and wall time; per scene the range of l_inf and
h_inf, the spread (max - min) / mean, and the range of the error against the
measurement where the shared data has one.

Usage: contrib/perturbation_study.py [--set Section/Entry=value]... [--preset FILE.prm]...
                                     [--label L] [--compare LABEL] [--jobs N]
                                     [--build DIR] [--out DIR] [--runs NAME,...]
                                     [--base-run PATTERN]
                                     [--output FILE.md] [--note TEXT] [--collect-only]
                                     SCENE.prm...
--runs picks some of the perturbations (gravity+1e-7, gravity-1e-7,
dt_max-1e-5; all by default).
--base-run PATTERN takes each scene's base run from an existing run
directory instead of running it ({scene} in PATTERN is the scene's name),
for example a point of a trade-off study:
  --base-run 'output/tradeoff_study/{scene}/POINT/{scene}'
The perturbed runs then read that run's parameters.prm (copied to
<out>/<label>/<scene>.prm), with the --set entries and the presets on top.
--compare LABEL adds, per scene, the means of l_inf and h_inf against those of
the runs under <out>/LABEL/ (for example a preset against the reference
preset), and the range of the differences between single runs.
Otherwise the base runs go first (all scenes in parallel); the perturbed values are read
from the parameters.prm each base run writes. Runs whose summary.csv exists
in <out>/<label>/<run>/<scene>/ are not repeated.
"""
import argparse
import os
import shutil
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import mesh_study  # noqa: E402
import validate_columns  # noqa: E402
from benchmark import machine  # noqa: E402

ROOT = validate_columns.ROOT
percent = validate_columns.percent
GRAVITY = ("Gravity", "Material/Gravity")
DT_MAX = ("Maximum time step", "Time stepping/Maximum time step")
# (run name, entry, function of the base value)
PERTURBATIONS = [("gravity+1e-7", GRAVITY, lambda g: g + 1e-7),
                 ("gravity-1e-7", GRAVITY, lambda g: g - 1e-7),
                 ("dt_max-1e-5", DT_MAX, lambda dt: dt * (1 - 1e-5))]
DESCRIPTIONS = {"gravity+1e-7": "gravity 1e-7 m/s^2 higher",
                "gravity-1e-7": "gravity 1e-7 m/s^2 lower",
                "dt_max-1e-5": "Delta t_max 1e-5 relative shorter"}
COLUMNS = ["scene", "run", "l_inf_mm", "h_inf_mm", "l_inf_vs_base", "h_inf_vs_base",
           "surface_vs_base_mm", "nonlinear_iterations", "steps", "wall_time_s", "outcome"]


def name_of(scene):
    return os.path.splitext(os.path.basename(scene))[0]


def used_value(run_dir, entry):
    """The value of an entry in the parameters.prm that a run wrote."""
    text = open(os.path.join(run_dir, "parameters.prm")).read()
    value = validate_columns.scene_entry(text, entry[0])
    if value is None:
        sys.exit("perturbation_study: no '%s' in %s/parameters.prm" % (entry[0], run_dir))
    return value


def chosen_perturbations(names):
    """The PERTURBATIONS named in a comma-separated list, in their order."""
    wanted = [n.strip() for n in names.split(",") if n.strip()]
    known = [p[0] for p in PERTURBATIONS]
    for name in wanted:
        if name not in known:
            sys.exit("perturbation_study: --runs: unknown perturbation '%s' (allowed: %s)"
                     % (name, ", ".join(known)))
    if not wanted:
        sys.exit("perturbation_study: --runs: give at least one of " + ", ".join(known))
    return [p for p in PERTURBATIONS if p[0] in wanted]


def check_base_run(directory):
    """A base run given by --base-run must have finished."""
    for name in ("summary.csv", "parameters.prm"):
        if not os.path.exists(os.path.join(directory, name)):
            sys.exit("perturbation_study: --base-run: no %s in %s" % (name, directory))


def copied_parameters(directory, label_dir, scene):
    """Copy a base run's parameters.prm to <label_dir>/<scene>.prm, the input
    of the perturbed runs (named after the scene, so are their directories)."""
    os.makedirs(label_dir, exist_ok=True)
    target = os.path.join(label_dir, name_of(scene) + ".prm")
    shutil.copyfile(os.path.join(directory, "parameters.prm"), target)
    return target


def scene_rows(scene, runs):
    """Table rows of one scene, base first; runs: [(run name, outcome,
    summary, run directory)]."""
    base, base_dir = runs[0][2], runs[0][3]
    rows = []
    for run, outcome, summary, run_dir in runs:
        row = dict.fromkeys(COLUMNS, "")
        row.update(scene=name_of(scene), run=run, outcome=outcome)
        if summary:
            row.update(l_inf_mm="%.1f" % (1e3 * summary["l_inf_m"]),
                       h_inf_mm="%.1f" % (1e3 * summary["h_inf_m"]),
                       nonlinear_iterations="%d" % summary["nonlinear_iterations"],
                       steps="%d" % summary["steps"],
                       wall_time_s="%.0f" % summary["wall_time_s"])
            if base:
                row.update(l_inf_vs_base=percent(summary["l_inf_m"], base["l_inf_m"]),
                           h_inf_vs_base=percent(summary["h_inf_m"], base["h_inf_m"]),
                           surface_vs_base_mm="%.2f" % (
                               1e3 * mesh_study.surface_difference(run_dir, base_dir)))
        rows.append(row)
    return rows


def spread_line(scene, runs):
    """One sentence on the range of l_inf and h_inf over the runs of a scene."""
    done = [summary for _, _, summary, _ in runs if summary]
    if len(done) < 2:
        return "- %s: fewer than two runs finished." % name_of(scene)
    parts = []
    measured = validate_columns.measured_deposit(name_of(scene))
    for index, key in enumerate(("l_inf_mm", "h_inf_mm")):
        values = [1e3 * summary[key.replace("_mm", "_m")] for summary in done]
        mean = sum(values) / len(values)
        text = "%s %.1f–%.1f mm (spread %.1f%%" % (key[:5], min(values), max(values),
                                                  100 * (max(values) - min(values)) / mean)
        if measured:
            text += "; against the measured %g mm: %s to %s" % (
                measured[index], percent(min(values), measured[index]),
                percent(max(values), measured[index]))
        parts.append(text + ")")
    return "- %s: %s." % (name_of(scene), "; ".join(parts))


def ensemble(out, label, scene):
    """The summaries of every run of a scene under <out>/<label>/."""
    root = os.path.join(out, label)
    runs = sorted(os.listdir(root)) if os.path.isdir(root) else []
    return [validate_columns.read_summary(os.path.join(root, run, name_of(scene)))
            for run in runs
            if os.path.exists(os.path.join(root, run, name_of(scene), "summary.csv"))]


def comparison_line(scene, runs, other, other_label):
    """The means of l_inf and h_inf over this scene's runs against those of
    another label's runs, and the range of the differences of single runs."""
    done = [summary for _, _, summary, _ in runs if summary]
    if not done or not other:
        return "- %s: no runs to compare with %s." % (name_of(scene), other_label)
    parts = []
    for key in ("l_inf_m", "h_inf_m"):
        mine = [s[key] for s in done]
        theirs = [s[key] for s in other]
        mean, other_mean = sum(mine) / len(mine), sum(theirs) / len(theirs)
        differences = [a / b - 1 for a in mine for b in theirs]
        parts.append("%s mean %.1f mm against %.1f mm (%s; single runs %+.1f%% to %+.1f%%)" % (
            key[:5], 1e3 * mean, 1e3 * other_mean, percent(mean, other_mean),
            100 * min(differences), 100 * max(differences)))
    return "- %s, against %d runs of %s: %s." % (name_of(scene), len(other), other_label,
                                                "; ".join(parts))


def parse_arguments():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenes", nargs="+")
    parser.add_argument("--set", action="append", default=[], dest="overrides")
    parser.add_argument("--preset", action="append", default=[])
    parser.add_argument("--label", default="default")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--build", default=os.path.join(ROOT, "build"))
    parser.add_argument("--out", default=os.path.join(ROOT, "output", "perturbation_study"))
    parser.add_argument("--output", default=os.path.join(ROOT, "doc", "perturbation_study.md"))
    parser.add_argument("--compare", metavar="LABEL",
                        help="also compare the means with the runs of LABEL in --out")
    parser.add_argument("--collect-only", action="store_true",
                        help="tabulate the runs that exist, run nothing")
    parser.add_argument("--runs", default=",".join(p[0] for p in PERTURBATIONS),
                        help="the perturbations to run, comma separated")
    parser.add_argument("--note", action="append", default=[],
                        help="a paragraph to end the document with (how runs were made)")
    parser.add_argument("--base-run", metavar="PATTERN",
                        help="take the base runs from these directories ({scene}: its name)")
    args = parser.parse_args()
    args.scenes = [os.path.abspath(s) for s in args.scenes]
    args.preset = [os.path.abspath(p) for p in args.preset]
    args.perturbations = chosen_perturbations(args.runs)
    return args


def base_runs(args):
    """The base run of each scene: (its row, {scene: run directory},
    {scene: the parameter file of its perturbed runs}) for the scenes whose
    base run finished."""
    scenes = args.scenes
    if args.base_run:
        base_dirs = {s: os.path.abspath(args.base_run.format(scene=name_of(s))) for s in scenes}
        for s in scenes:
            check_base_run(base_dirs[s])
        inputs = {s: copied_parameters(base_dirs[s], os.path.join(args.out, args.label), s)
                  for s in scenes}
        return [{"outcome": "ok"} for s in scenes], base_dirs, inputs
    base = validate_columns.run_many(
        [(s, os.path.join(args.label, "base"), args.overrides, args.preset) for s in scenes],
        args.jobs, args.build, args.out, collect_only=args.collect_only)
    base_dirs = {s: os.path.abspath(os.path.join(args.out, args.label, "base", name_of(s)))
                 for s in scenes}
    return base, base_dirs, {s: s for s, r in zip(scenes, base) if r["outcome"] == "ok"}


def perturbed_runs(args, base_dirs, inputs):
    """Run the perturbations of every scene whose base run finished; return
    (tasks, rows) as validate_columns.run_many() takes and gives them."""
    tasks = []
    for run, entry, change in args.perturbations:
        tasks += [(inputs[s], os.path.join(args.label, run),
                   args.overrides + ["%s=%.12g" % (entry[1],
                                                   change(used_value(base_dirs[s], entry)))],
                   args.preset) for s in args.scenes if s in inputs]
    return tasks, validate_columns.run_many(tasks, args.jobs, args.build, args.out,
                                            collect_only=args.collect_only)


def collected_runs(args, scene, base_row, base_dir, tasks, rows):
    """[(run name, outcome, summary, run directory)] of a scene, base first."""
    def summary(directory, outcome):
        return validate_columns.read_summary(directory) if outcome == "ok" else {}

    runs = [("base", base_row["outcome"], summary(base_dir, base_row["outcome"]), base_dir)]
    for task, row in zip(tasks, rows):
        if name_of(task[0]) == name_of(scene):
            directory = os.path.join(args.out, task[1], name_of(task[0]))
            runs.append((os.path.basename(task[1]), row["outcome"],
                         summary(directory, row["outcome"]), directory))
    return runs


def command_line(args):
    """The command that makes the document, for its first line."""
    return " ".join(["contrib/perturbation_study.py"] +
                    ["--set '%s'" % o for o in args.overrides] +
                    ["--preset " + os.path.relpath(p, ROOT) for p in args.preset] +
                    ["--label " + args.label] +
                    (["--runs " + args.runs] if len(args.perturbations) < len(PERTURBATIONS)
                     else []) +
                    (["--base-run '%s'" % os.path.relpath(args.base_run, ROOT)]
                     if args.base_run else []) +
                    (["--compare " + args.compare] if args.compare else []) +
                    ["--jobs %d" % args.jobs,
                     "--build " + args.build, "--out " + args.out] +
                    [os.path.relpath(s, ROOT) for s in args.scenes])


def document_lines(args, table, lines, comparisons):
    document = ["# Round-off perturbations of the deposit", "",
                "Written by `%s`, one thread per run (%s)." % (command_line(args), machine()),
                "",
                "Runs: base (%s), %s." % (
                    "the run in --base-run" if args.base_run else "as given",
                    ", ".join(DESCRIPTIONS[p[0]] for p in args.perturbations)), "",
                "| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    document += ["| " + " | ".join(str(r[c]) for c in COLUMNS) + " |" for r in table]
    document += ["", "Range over the runs (spread = (max - min) / mean):", ""] + lines
    if comparisons:
        document += ["", "Means over the runs against those of %s (and the differences "
                     "of every pair of single runs):" % args.compare, ""] + comparisons
    for note in args.note:
        document += ["", note]
    return document


def main():
    args = parse_arguments()
    base, base_dirs, inputs = base_runs(args)
    tasks, rows = perturbed_runs(args, base_dirs, inputs)

    table, lines, comparisons = [], [], []
    for scene, base_row in zip(args.scenes, base):
        runs = collected_runs(args, scene, base_row, base_dirs[scene], tasks, rows)
        table += scene_rows(scene, runs)
        lines.append(spread_line(scene, runs))
        if args.compare:
            comparisons.append(comparison_line(scene, runs,
                                               ensemble(args.out, args.compare, scene),
                                               args.compare))

    validate_columns.write_document(document_lines(args, table, lines, comparisons),
                                    args.output)
    validate_columns.write_csv(table, os.path.splitext(args.output)[0] + ".csv", COLUMNS)
    print("\n".join(lines + comparisons))
    return 0 if validate_columns.all_ran(table) else 1


if __name__ == "__main__":
    sys.exit(main())
