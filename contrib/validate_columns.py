#!/usr/bin/python3
"""Run column collapse scenes (in parallel) and write one validation table.

Every scene runs through step-pfem into <out>/<label>/<scene>/. The table has,
per scene: a_i, the simulated l_inf and h_inf, the measured values where
contrib/data/calibration_results.csv has them, the % errors, the volume change,
steps, step cuts, nonlinear iterations and the wall time.

Usage:
  contrib/validate_columns.py [--jobs N] [--build DIR] [--out DIR] [--label L]
                              [--set Section/Entry=value]... [--preset FILE.prm]...
                              [--table FILE.md]
                              [--csv FILE.csv] [--rerun] [--collect-only] SCENE.prm...

Unless --no-plots: contrib/plot_run.py draws deposit.png and history.png in
every run directory, and (with --csv) runout against a_i next to the table.

Example (tests 1-3 of KCl on both cores):
  contrib/validate_columns.py prm/column_collapse/kcl_test0[123].prm
A scene whose summary.csv exists is not run again unless --rerun is given.
"""
import argparse
import concurrent.futures
import csv
import os
import re
import shlex
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from benchmark import machine  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COLUMNS = ["scene", "label", "a_i", "l_inf_mm", "h_inf_mm", "l_inf_measured_mm",
           "h_inf_measured_mm", "l_inf_error_pct", "h_inf_error_pct",
           "volume_change_pct", "steps", "step_cuts", "nonlinear_iterations",
           "wall_time_s", "outcome"]


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(line for line in f if not line.startswith("#")))


def parse_parameters(lines):
    """{'Section/Entry': value}, in file order, from lines of a parameter file
    (such as the parameters.prm a run writes, or --print-parameters)."""
    values, sections = {}, []
    for line in lines:
        line = line.split("#")[0].strip()
        if line.startswith("subsection "):
            sections.append(line[len("subsection "):].strip())
        elif line == "end":
            sections.pop()
        elif line.startswith("set ") and "=" in line:
            key, value = line[4:].split("=", 1)
            values["/".join(sections + [key.strip()])] = value.strip()
    return values


def read_summary(run_dir):
    """The summary.csv of a run as {name: value}, values as floats."""
    return {r["name"]: float(r["value"]) for r in read_csv(os.path.join(run_dir, "summary.csv"))}


def measured_deposit(scene_name):
    """(l_inf_mm, h_inf_mm) measured for a scene named kcl_testNN or
    al2o3_testNN, if it is a calibration experiment; else None."""
    match = re.match(r"(kcl|al2o3)_test(\d+)$", scene_name)
    if not match:
        return None
    for r in read_csv(os.path.join(ROOT, "contrib", "data", "calibration_results.csv")):
        if (r["material"].lower(), int(r["test"])) == (match.group(1), int(match.group(2))):
            return float(r["l_inf_mm"]), float(r["h_inf_mm"])
    return None


def scene_entry(prm_text, name):
    match = re.search(r"^\s*set\s+" + re.escape(name) + r"\s*=\s*(\S+)", prm_text, re.M)
    return float(match.group(1)) if match else None


def entry_value(prm_text, overrides, name, key):
    """The number of entry `name` in the scene text, unless an override
    "key=value" sets it."""
    value = scene_entry(prm_text, name)
    for o in overrides:
        k, _, v = o.partition("=")
        if k == key:
            value = float(v)
    return value


def block_size(prm_file, overrides):
    """(width, height) of the column, from the scene and the overrides."""
    text = open(prm_file).read()
    return (entry_value(text, overrides, "Block width", "Scene/Block width"),
            entry_value(text, overrides, "Block height", "Scene/Block height"))


def aspect_ratio(prm_file, overrides):
    width, height = block_size(prm_file, overrides)
    return height / width if width and height else float("nan")


def estimated_cost(prm_file, overrides):
    """Particles times steps, up to a factor: the column's area over h^2
    times the square root of its height (the end time is t/tau_c with
    tau_c = sqrt(h_i/g)). Only used to start the longest runs first."""
    width, height = block_size(prm_file, overrides)
    spacing = entry_value(open(prm_file).read(), overrides, "Particle spacing",
                          "Remeshing/Particle spacing") or 1.
    return width * height * height ** 0.5 / spacing ** 2 if width and height else 0.


def run_scene(binary, prm_file, directory, overrides, rerun, collect_only=False, presets=(),
              threads=1):
    """Run one scene (followed by the preset files) unless its summary exists;
    return (outcome, summary dict)."""
    summary_file = os.path.join(directory, "summary.csv")
    if collect_only and not os.path.exists(summary_file):
        return "not run", {}
    if rerun or not os.path.exists(summary_file):
        os.makedirs(directory, exist_ok=True)
        command = [binary, prm_file] + list(presets) + ["--quiet", "--overwrite",
                   "--set", "Output/Directory=" + directory]
        for o in overrides:
            command += ["--set", o]
        with open(os.path.join(directory, "run.log"), "w") as log:
            status = subprocess.call(command, stdout=log, stderr=subprocess.STDOUT,
                                     env=dict(os.environ, DEAL_II_NUM_THREADS=str(threads)))
        if status != 0 and not os.path.exists(summary_file):
            last = open(os.path.join(directory, "run.log")).read().strip().splitlines()
            return "failed (exit %d): %s" % (status, last[-1] if last else ""), {}
    return "ok", read_summary(directory)


def table_row(prm_file, label, overrides, outcome, summary):
    name = os.path.splitext(os.path.basename(prm_file))[0]
    row = dict.fromkeys(COLUMNS, "")
    row.update(scene=name, label=label, a_i="%.2f" % aspect_ratio(prm_file, overrides),
               outcome=outcome)
    if summary:
        l_inf, h_inf = 1e3 * summary["l_inf_m"], 1e3 * summary["h_inf_m"]
        row.update(l_inf_mm="%.1f" % l_inf, h_inf_mm="%.1f" % h_inf,
                   volume_change_pct="%+.2f" % (100 * summary["area_change_rel"]),
                   steps="%d" % summary["steps"], step_cuts="%d" % summary["step_cuts"],
                   nonlinear_iterations="%d" % summary["nonlinear_iterations"],
                   wall_time_s="%.0f" % summary["wall_time_s"])
    measured = measured_deposit(name)
    if measured:
        l_m, h_m = measured
        row.update(l_inf_measured_mm="%g" % l_m, h_inf_measured_mm="%g" % h_m)
        if summary:
            row.update(l_inf_error_pct="%+.1f" % (100 * (l_inf / l_m - 1)),
                       h_inf_error_pct="%+.1f" % (100 * (h_inf / h_m - 1)))
    return row


def run_many(tasks, jobs, build, out, rerun=False, collect_only=False, threads=1):
    """Run (prm_file, label, overrides, presets) tasks in parallel, each into
    <out>/<label>/<scene>/ on `threads` threads; return their table rows in
    the order of tasks."""
    binary = os.path.join(build, "step-pfem")
    rows = [None] * len(tasks)
    with concurrent.futures.ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {}
        # Longest first, so that no long run starts when the others are done.
        order = sorted(range(len(tasks)),
                       key=lambda i: -estimated_cost(tasks[i][0], tasks[i][2]))
        for i in order:
            prm_file, label, overrides, presets = tasks[i]
            name = os.path.splitext(os.path.basename(prm_file))[0]
            directory = os.path.abspath(os.path.join(out, label, name))
            futures[pool.submit(run_scene, binary, prm_file, directory, overrides, rerun,
                                collect_only, presets, threads)] = i
        for future in concurrent.futures.as_completed(futures):
            i = futures[future]
            prm_file, label, overrides, _ = tasks[i]
            outcome, summary = future.result()
            rows[i] = table_row(prm_file, label, overrides, outcome, summary)
            print("%-22s %-24s %s" % (rows[i]["scene"], label, " ".join(
                "%s=%s" % (k, rows[i][k]) for k in ("l_inf_mm", "h_inf_mm", "l_inf_error_pct",
                                                    "h_inf_error_pct", "wall_time_s", "outcome"))),
                  flush=True)
    return rows


def run_all(scenes, label, overrides, jobs, build, out, rerun, collect_only=False,
            presets=(), threads=1):
    """run_many() for scenes that share one label, overrides and presets."""
    return run_many([(s, label, overrides, presets) for s in scenes], jobs, build, out,
                    rerun, collect_only, threads)


def all_ran(rows):
    """True unless a run failed (runs not made under --collect-only are fine)."""
    return all(r["outcome"] in ("ok", "not run") for r in rows)


def percent(value, reference):
    """The relative difference of value to reference, as "+1.2%"."""
    return "%+.1f%%" % (100 * (value / reference - 1))


def write_csv(rows, path, columns=COLUMNS):
    with open(path + ".tmp", "w", newline="") as f:
        writer = csv.DictWriter(f, columns)
        writer.writeheader()
        writer.writerows(rows)
    os.replace(path + ".tmp", path)


def write_markdown(rows, path, title, command, footer=()):
    lines = ["# " + title, "", "Written by `%s`." % command, "",
             "| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(str(r[c]) for c in COLUMNS) + " |" for r in rows]
    if footer:
        lines += [""] + list(footer)
    write_document(lines, path)


def write_document(lines, path):
    """The lines as a text file, written to a temporary name and renamed."""
    with open(path + ".tmp", "w") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(path + ".tmp", path)


def plot_results(rows, args):
    """deposit.png and history.png per run; runout_vs_aspect.png next to --csv."""
    import plot_run
    for row in rows:
        directory = os.path.join(args.out, row["label"], row["scene"])
        if row["outcome"] == "ok" and os.path.exists(os.path.join(directory, "parameters.prm")):
            plot_run.plot_deposit(directory, row["scene"])
            plot_run.plot_history(directory, row["scene"])
    if args.csv:
        plot_run.plot_table(args.csv, os.path.splitext(args.csv)[0] + ".png")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenes", nargs="+")
    parser.add_argument("--jobs", type=int, default=os.cpu_count())
    parser.add_argument("--build", default=os.path.join(ROOT, "build"))
    parser.add_argument("--out", default=os.path.join(ROOT, "runs", "validation"))
    parser.add_argument("--label", default="default")
    parser.add_argument("--set", action="append", default=[], dest="overrides")
    parser.add_argument("--preset", action="append", default=[], dest="presets",
                        help="a parameter file read after each scene (repeatable)")
    parser.add_argument("--table", default=None, help="Markdown table to write")
    parser.add_argument("--csv", default=None, help="CSV table to write")
    parser.add_argument("--rerun", action="store_true")
    parser.add_argument("--no-plots", action="store_true",
                        help="skip the PNGs of contrib/plot_run.py")
    parser.add_argument("--collect-only", action="store_true",
                        help="run nothing: tabulate the runs that exist ('not run' for the others)")
    args = parser.parse_args()

    start = time.time()
    rows = run_all(args.scenes, args.label, args.overrides, args.jobs, args.build,
                   args.out, args.rerun, collect_only=args.collect_only,
                   presets=[os.path.abspath(p) for p in args.presets])
    if args.csv:
        write_csv(rows, args.csv)
    if not args.no_plots:
        plot_results(rows, args)
    if args.collect_only:
        elapsed = "%d of %d scenes ran; the sum of their wall times is %.0f s (--collect-only)" % (
            sum(r["outcome"] == "ok" for r in rows), len(rows),
            sum(float(r["wall_time_s"]) for r in rows if r["wall_time_s"]))
    else:
        elapsed = "%d scenes in %.0f s with %d jobs (wall time of the whole set, on %s)" % (
            len(rows), time.time() - start, args.jobs, machine())
    if args.table:
        write_markdown(rows, args.table, "Column collapse validation",
                       shlex.join(["contrib/validate_columns.py"] + sys.argv[1:]),
                       footer=[elapsed + "."])
    print(elapsed)
    return 0 if all_ran(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
