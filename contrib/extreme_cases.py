#!/usr/bin/python3
"""Run the code at the extremes of its parameters and write doc/extreme_cases.md.

Each case is the coarse KCl test-1 column (prm/column_collapse/kcl_test01.prm
at h = 5 mm, dt_max = 5e-4 s, t/tau_c = 4) with one group of entries pushed
to an end of its range. A case must either run to its end (or its step cap)
or stop with a clear, specific message (exit code 3); never crash, hang (a
wall-time limit), or write NaN. Per case: outcome, steps, volume change,
particle count change, max velocity, and the message if it stopped.

Usage: contrib/extreme_cases.py [--jobs N] [--build DIR] [--out DIR]
                                [--timeout SECONDS] [--only NAME,...]
                                [--set "Section/Entry=value"]...
--set applies an entry to every case (before the case's own entries), for
example to run the matrix with another solver.
"""
import argparse
import concurrent.futures
import math
import os
import re
import shlex
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from benchmark import machine  # noqa: E402
from validate_columns import read_csv, write_document  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BASE = os.path.join(ROOT, "prm", "column_collapse", "kcl_test01.prm")
# dt_max throughout (the scene's larger steps at rest off), as when the
# table was made: the time-step cases probe dt_max itself.
COARSE = ["Remeshing/Particle spacing=5e-3", "Time stepping/Maximum time step=5e-4",
          "Time stepping/Maximum time step at rest=0"]
SMALL_COLUMN = ["Scene/Block width=0.01", "Scene/Block height=0.01"]

# name, what it probes, overrides (applied after COARSE)
CASES = [
    ("base", "the coarse column itself", []),
    ("aspect_0.3", "a_i = 0.3 (l_i = 100 mm, h_i = 30 mm)", ["Scene/Block height=0.03"]),
    ("aspect_20", "a_i = 20 (l_i = 10 mm, h_i = 200 mm, h = 2.5 mm)",
     ["Scene/Block width=0.01", "Scene/Block height=0.2", "Remeshing/Particle spacing=2.5e-3"]),
    ("friction_0.2", "b1 = 0.2", ["Material/Flow formulation/Friction b1=0.2"]),
    ("friction_2", "b1 = 2", ["Material/Flow formulation/Friction b1=2"]),
    ("cohesion_0", "b2 = 0 Pa", ["Material/Flow formulation/Cohesion b2=0"]),
    ("cohesion_1e3", "b2 = 1e3 Pa", ["Material/Flow formulation/Cohesion b2=1e3"]),
    ("rigid_static_zone", "eps_min = 1e-7 1/s (mu_max ~ 1e9 Pa s)",
     ["Material/Viscosity regularisation/Minimum strain rate=1e-7"]),
    ("soft_static_zone", "eps_min = 10 1/s (nearly inviscid)",
     ["Material/Viscosity regularisation/Minimum strain rate=10"]),
    ("viscosity_cap_1e10", "viscosity cap 1e10 Pa s",
     ["Material/Viscosity regularisation/Type=viscosity cap",
      "Material/Viscosity regularisation/Maximum viscosity=1e10"]),
    ("viscosity_cap_1", "viscosity cap 1 Pa s",
     ["Material/Viscosity regularisation/Type=viscosity cap",
      "Material/Viscosity regularisation/Maximum viscosity=1"]),
    ("papanastasiou_1e6", "Papanastasiou m = 1e6 s",
     ["Material/Viscosity regularisation/Type=Papanastasiou",
      "Material/Viscosity regularisation/Papanastasiou exponent=1e6"]),
    ("bulk_modulus_1e5", "kappa = 1e5 Pa", ["Material/Bulk modulus=1e5"]),
    ("bulk_modulus_1e12", "kappa = 1e12 Pa", ["Material/Bulk modulus=1e12"]),
    ("dt_1e-6", "dt_max = 1e-6 s (first 2000 steps)",
     ["Time stepping/Maximum time step=1e-6", "Time stepping/Maximum steps=2000"]),
    ("dt_1e-3", "dt_max = 1e-3 s", ["Time stepping/Maximum time step=1e-3"]),
    ("alpha_1.0", "alpha = 1.0 (insertion radius 0.9)",
     ["Remeshing/Alpha=1.0", "Remeshing/Insertion radius=0.9"]),
    ("alpha_3", "alpha = 3.0", ["Remeshing/Alpha=3.0"]),
    ("free_surface_alpha_0.1", "free-surface alpha = 0.1 (triangles of exposed particles cut)",
     ["Remeshing/Free-surface alpha=0.1"]),
    ("free_surface_alpha_1.2", "free-surface alpha = 1.2 = alpha (the rule has no effect)",
     ["Remeshing/Free-surface alpha=1.2"]),
    ("spacing_0.2mm", "h = 0.2 mm (10 mm x 10 mm column, first 50 steps)",
     SMALL_COLUMN + ["Remeshing/Particle spacing=2e-4", "Time stepping/Maximum steps=50"]),
    ("spacing_5mm_small", "h = 5 mm on the 10 mm x 10 mm column (2 x 2 particles)",
     SMALL_COLUMN),
    ("kept_mesh_0.5", "mesh kept until a particle has moved h/2 (Remesh displacement 0.5)",
     ["Remeshing/Remesh displacement=0.5"]),
    ("kept_mesh_0.5_dt_1e-3", "Remesh displacement 0.5 with dt_max = 1e-3 s",
     ["Remeshing/Remesh displacement=0.5", "Time stepping/Maximum time step=1e-3"]),
    ("iteration_limit_1", "one nonlinear iteration per step, accepted (semi-implicit)",
     ["Flow solver/At iteration limit=accept", "Flow solver/Maximum nonlinear iterations=1"]),
    ("iteration_limit_1_dt_1e-3", "one accepted nonlinear iteration per step, dt_max = 1e-3 s",
     ["Flow solver/At iteration limit=accept", "Flow solver/Maximum nonlinear iterations=1",
      "Time stepping/Maximum time step=1e-3"]),
    ("gravity_off", "g = 0 (end time 0.345 s, as t/tau_c = 4 with gravity)",
     ["Material/Gravity=0", "Scene/Normalised end time=0", "Time stepping/End time=0.345"]),
]


def run_case(binary, out, timeout, case, extra=()):
    name, _, overrides = case
    directory = os.path.join(out, name)
    os.makedirs(directory, exist_ok=True)
    command = [binary, BASE, "--quiet", "--overwrite", "--set", "Output/Directory=" + directory,
               "--set", "Output/VTU interval=0", "--set", "Output/Checkpoint interval=0"]
    for o in COARSE + list(extra) + overrides:
        command += ["--set", o]
    try:
        result = subprocess.run(command, capture_output=True, text=True, timeout=timeout,
                                env=dict(os.environ, DEAL_II_NUM_THREADS="1"))
    except subprocess.TimeoutExpired:
        return {"outcome": "TIMEOUT after %d s (hang?)" % timeout}
    stderr = result.stderr.strip().splitlines()
    row = {"exit": result.returncode, "stderr_lines": len(stderr)}
    summary_file = os.path.join(directory, "summary.csv")
    if result.returncode == 0 and os.path.exists(summary_file):
        summary = {r["name"]: r["value"] for r in read_csv(summary_file)}
        series = read_csv(os.path.join(directory, "time_series.csv"))
        has_nan = any(not math.isfinite(float(v)) for r in series for v in r.values()) or \
            any(not math.isfinite(float(v)) for v in summary.values())
        fallbacks = re.search(r"note: on (\d+) meshes a solve of Supernodal_LDLT_single",
                              result.stdout)
        ran = "ran to its end" + (" (%s meshes fell back to the double factor)" %
                                  fallbacks.group(1) if fallbacks else "")
        row.update(outcome="NaN in results" if has_nan else ran,
                   steps=summary["steps"], time=summary["final_time_s"],
                   volume="%+.2f%%" % (100 * float(summary["area_change_rel"])),
                   particles="%+d" % (int(summary["particles_final"]) - int(series[0]["particles"])),
                   max_velocity="%.3g" % float(summary["max_velocity_m_s"]),
                   cuts=summary["step_cuts"])
    elif result.returncode == 3:
        row.update(outcome="stopped: " + (stderr[-1] if stderr else "?"))
    else:
        row.update(outcome="FAILED (exit %d): %s" % (result.returncode,
                                                      stderr[-1] if stderr else ""))
    return row


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=os.cpu_count())
    parser.add_argument("--build", default=os.path.join(ROOT, "build"))
    parser.add_argument("--out", default=os.path.join(ROOT, "runs", "extreme_cases"))
    parser.add_argument("--timeout", type=float, default=1800)
    parser.add_argument("--only", default="")
    parser.add_argument("--table", default=os.path.join(ROOT, "doc", "extreme_cases.md"))
    parser.add_argument("--set", action="append", default=[], metavar="ENTRY=VALUE",
                        help="an entry for every case (repeatable)")
    args = parser.parse_args()
    cases = [c for c in CASES if not args.only or c[0] in args.only.split(",")]
    binary = os.path.join(args.build, "step-pfem")

    with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(lambda c: run_case(binary, args.out, args.timeout, c, args.set),
                             cases))

    lines = ["# Extreme cases", "",
             "The coarse KCl test-1 column (h = 5 mm, dt_max = 5e-4 s, t/tau_c = 4, flow "
             "formulation b1 = 1.13) with one group of entries at an end of its range. "
             "Written by `%s`. Machine: %s." % (
                 shlex.join(["contrib/extreme_cases.py"] + sys.argv[1:]), machine()), "",
             "| case | what | outcome | steps | t [s] | step cuts | volume change "
             "| particle change | max velocity [m/s] |",
             "|---|---|---|---|---|---|---|---|---|"]
    for (name, what, _), r in zip(cases, rows):
        lines.append("| %s | %s | %s | %s | %s | %s | %s | %s | %s |" % (
            name, what, r["outcome"], r.get("steps", ""), r.get("time", ""), r.get("cuts", ""),
            r.get("volume", ""), r.get("particles", ""), r.get("max_velocity", "")))
        print(lines[-1], flush=True)
    write_document(lines, args.table)
    bad = [r for r in rows if r["outcome"].startswith(("FAILED", "TIMEOUT", "NaN"))]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
