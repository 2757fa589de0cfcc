#!/usr/bin/python3
"""Area change of the water scenes against Remeshing/Free-surface alpha.

Runs Koshizuka & Oka's dam break (prm/dam_break_koshizuka_{7p3,3p65}mm.prm,
to t = 0.3 s) once per value of the free-surface alpha (0 = off) and writes
doc/free_surface_alpha.md: the final area change, its largest value over the
run, steps, step cuts, the largest speed and the most isolated particles.

Usage: contrib/free_surface_alpha_study.py [--build DIR] [--out DIR] [--jobs N]
                                           [--values 0,0.1,0.3,0.6,0.7,0.75,0.8,0.9]
"""
import argparse
import concurrent.futures
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from benchmark import machine  # noqa: E402
from validate_columns import read_csv, write_document  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENES = [("7.3 mm", "dam_break_koshizuka_7p3mm.prm"), ("3.65 mm", "dam_break_koshizuka_3p65mm.prm")]


def run(binary, out, scene, value):
    directory = os.path.join(out, "%s_%s" % (os.path.splitext(scene)[0], value))
    command = [binary, os.path.join(ROOT, "prm", scene), "--quiet", "--overwrite",
               "--set", "Output/Directory=" + directory, "--set", "Output/VTU interval=0",
               "--set", "Remeshing/Free-surface alpha=" + value]
    result = subprocess.run(command, capture_output=True, text=True,
                            env=dict(os.environ, DEAL_II_NUM_THREADS="1"))
    if result.returncode != 0:
        return {"outcome": "FAILED: " + result.stderr.strip()[-200:]}
    summary = {r["name"]: r["value"] for r in read_csv(os.path.join(directory, "summary.csv"))}
    series = read_csv(os.path.join(directory, "time_series.csv"))
    initial = float(summary["area_initial_m2"])
    changes = [float(r["area_after_remesh_m2"]) / initial - 1. for r in series]
    return {"outcome": "ok",
            "final": float(summary["area_change_rel"]),
            "largest": max(changes, key=abs),
            "steps": summary["steps"], "cuts": summary["step_cuts"],
            "speed": max(float(r["max_velocity_m_s"]) for r in series),
            "isolated": max(int(float(r["isolated"])) for r in series)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", default=os.path.join(ROOT, "build"))
    parser.add_argument("--out", default=os.path.join(ROOT, "runs", "free_surface_alpha"))
    parser.add_argument("--jobs", type=int, default=os.cpu_count())
    parser.add_argument("--values", default="0,0.1,0.3,0.6,0.7,0.75,0.8,0.9")
    args = parser.parse_args()
    values = args.values.split(",")
    binary = os.path.join(args.build, "step-pfem")
    tasks = [(label, scene, v) for label, scene in SCENES for v in values]
    with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(lambda t: run(binary, args.out, t[1], t[2]), tasks))

    lines = ["# Area change against the free-surface alpha", "",
             "Koshizuka & Oka's dam break (`prm/dam_break_koshizuka_*.prm`, to t = 0.3 s) "
             "with `Remeshing/Free-surface alpha` set to each value (0: the rule off; the "
             "scenes use 0.75). Written by `contrib/free_surface_alpha_study.py`. "
             "Machine: %s." % machine(), "",
             "| h | free-surface alpha | area change at t = 0.3 s | largest area change "
             "| steps | step cuts | max speed [m/s] | most isolated particles |",
             "|---|---|---|---|---|---|---|---|"]
    for (label, _, value), r in zip(tasks, rows):
        if r["outcome"] != "ok":
            lines.append("| %s | %s | %s | | | | | |" % (label, value, r["outcome"]))
            continue
        lines.append("| %s | %s | %+.2f%% | %+.2f%% | %s | %s | %.2f | %d |" % (
            label, "off" if float(value) == 0 else value, 100 * r["final"],
            100 * r["largest"], r["steps"], r["cuts"], r["speed"], r["isolated"]))
        print(lines[-1], flush=True)
    lines += ["", "The largest area change is over all steps, after each remesh. Issue 4's "
              "target: under 1% by t = 0.3 s. At 7.3 mm (800 water particles) one triangle "
              "is 0.06% of the area; see `doc/results.md`, \"Area of the water scenes\"."]
    write_document(lines, os.path.join(ROOT, "doc", "free_surface_alpha.md"))
    return 0 if all(r["outcome"] == "ok" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
