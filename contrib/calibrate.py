#!/usr/bin/python3
"""The calibration cases: tests 1-3 of both materials with both granular laws.

Runs the 12 collapses with contrib/validate_columns.py (in parallel, runs with
a summary.csv already in --out are not repeated) and writes
  doc/calibration_results.csv  one row per material, test and law;
  doc/calibration.md           the table with the measured deposits, the %
                               errors and the targets of issue 3.
Usage: contrib/calibrate.py [--jobs N] [--build DIR] [--out DIR] [--collect-only]
                            [--set ENTRY=VALUE ...] [--name NAME]
(--collect-only: tabulate the runs found in --out, run nothing. --set: an
entry for every run, e.g. "Remeshing/Free-surface alpha=0.75"; its runs get
their own labels, and the files are doc/NAME.md and doc/NAME_results.csv,
NAME = calibration by default.)
"""
import argparse
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import validate_columns  # noqa: E402
from benchmark import machine  # noqa: E402

ROOT = validate_columns.ROOT
LAWS = [("flow_formulation", []),
        ("strain_rate_dependent", ["Material/Rheology=strain-rate dependent"])]
SCENES = [os.path.join(ROOT, "prm", "column_collapse", "%s_test%02d.prm" % (m, t))
          for t in (1, 2, 3) for m in ("kcl", "al2o3")]


def slug(override):
    """'Remeshing/Free-surface alpha=0.75' -> 'free_surface_alpha_0.75'."""
    return re.sub(r"[^a-z0-9.]+", "_", override.rsplit("/", 1)[-1].lower()).strip("_")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=os.cpu_count())
    parser.add_argument("--build", default=os.path.join(ROOT, "build"))
    parser.add_argument("--out", default=os.path.join(ROOT, "runs", "calibration"))
    parser.add_argument("--collect-only", action="store_true")
    parser.add_argument("--set", action="append", default=[], dest="overrides")
    parser.add_argument("--name", default="calibration")
    args = parser.parse_args()

    rows = []
    for law, overrides in LAWS:
        label = law + "".join("+" + slug(o) for o in args.overrides)
        rows += validate_columns.run_all(SCENES, label, overrides + args.overrides, args.jobs,
                                         args.build, args.out, rerun=False,
                                         collect_only=args.collect_only)
    csv_name, md_name = args.name + "_results.csv", args.name + ".md"
    validate_columns.write_csv(rows, os.path.join(ROOT, "doc", csv_name))

    def target(row):
        test = int(row["scene"][-2:])
        if row["label"].startswith("strain_rate_dependent") or test == 1:
            ok = row["l_inf_error_pct"] and max(abs(float(row["l_inf_error_pct"])),
                                                abs(float(row["h_inf_error_pct"]))) <= 5
            return "within 5%: " + ("yes" if ok else "NO")
        return "(no target)"

    lines = ["# Calibration cases", "",
             "Tests 1-3 of each material with the published constants (not re-tuned), "
             "h = 1.5 mm, dt_max = 1e-4 s (up to 1 ms once the deposit is at rest: the scenes' "
             "`Maximum time step at rest`), t/tau_c = 4, door removed at t = 0%s. "
             % "".join(", " + o for o in args.overrides) +
             "Written by `contrib/calibrate.py`. Wall times: one thread per run, two runs "
             "sharing the two cores of the machine (%s)." % machine(), "",
             "| law | scene | a_i | l_inf [mm] | measured | error | h_inf [mm] | measured | error "
             "| volume change | steps | wall time [s] | target |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    def pct(value):
        return value + "%" if value else ""

    for r in rows:
        lines.append("| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |" % (
            r["label"], r["scene"], r["a_i"], r["l_inf_mm"], r["l_inf_measured_mm"],
            pct(r["l_inf_error_pct"]), r["h_inf_mm"], r["h_inf_measured_mm"],
            pct(r["h_inf_error_pct"]), pct(r["volume_change_pct"]), r["steps"],
            r["wall_time_s"], target(r) if r["outcome"] == "ok" else r["outcome"]))
    lines += ["", "Targets (issue 3): within 5% of the measurement for the flow formulation on "
              "test 1 of each material, and for the strain-rate dependent law on tests 1-3. "
              "'not run': no summary in the run directory (the flow formulation on tests 2 and 3 has "
              "no target). Al2O3's l_inf uses a deposit "
              "thickness of 3 mm (two grains); `doc/results.md` gives its sensitivity."]
    validate_columns.write_document(lines, os.path.join(ROOT, "doc", md_name))
    print("wrote doc/%s and doc/%s" % (csv_name, md_name))
    return 0 if validate_columns.all_ran(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
