#!/usr/bin/python3
"""Compare the dam break's front position with Martin & Moyce (1952).

Runs step-pfem on prm/dam_break.prm (or reads an existing run with --run-dir),
interpolates the simulated front x(t) at the experiment's times and writes
doc/dam_break.md (table) and doc/dam_break_front.png (if matplotlib exists).

Usage: contrib/validate_dam_break.py [--build build] [--run-dir DIR]
"""
import argparse
import csv
import math
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
A, G = 0.05715, 9.81


def read_experiment():
    with open(os.path.join(ROOT, "contrib", "data", "martin_moyce_1952.csv")) as f:
        rows = [line for line in f if not line.startswith("#")]
    return [(float(r["T"]), float(r["Z"])) for r in csv.DictReader(rows)]


def read_front(run_dir):
    with open(os.path.join(run_dir, "time_series.csv")) as f:
        rows = list(csv.DictReader(f))
    return [(0.0, A)] + [(float(r["time_s"]), float(r["front_x_m"])) for r in rows]


def interpolate(series, t):
    for (t0, x0), (t1, x1) in zip(series, series[1:]):
        if t0 <= t <= t1:
            return x0 + (x1 - x0) * (t - t0) / (t1 - t0)
    return None


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--build", default=os.path.join(ROOT, "build"))
    parser.add_argument("--prm", default=os.path.join(ROOT, "prm", "dam_break.prm"))
    parser.add_argument("--run-dir", default=None,
                        help="use this finished run instead of running step-pfem")
    args = parser.parse_args()

    run_dir = args.run_dir
    if run_dir is None:
        run_dir = os.path.join(ROOT, "output", "dam_break")
        subprocess.run([os.path.join(os.path.abspath(args.build), "step-pfem"), args.prm], check=True, cwd=ROOT,
                       stdout=subprocess.DEVNULL)
    front = read_front(run_dir)
    scale = math.sqrt(2 * G / A)
    lines = ["# Dam break: front position against Martin & Moyce (1952)", "",
             f"Scene `{os.path.relpath(args.prm, ROOT)}`; command "
             "`contrib/validate_dam_break.py`. T = t sqrt(2g/a), Z = x_front/a, a = 57.15 mm.",
             "", "| T | Z measured | Z simulated | difference |", "|---|---|---|---|"]
    pairs = []
    for T, Z in read_experiment():
        x = interpolate(front, T / scale)
        if x is None:
            continue
        pairs.append((T, Z, x / A))
        lines.append(f"| {T:.3f} | {Z:.3f} | {x / A:.3f} | {100 * (x / A - Z) / Z:+.1f}% |")
    if not pairs:
        sys.exit("the run is too short to compare with the experiment")
    lines += ["", "The experiment's gate took a finite time to open, and its front was "
              "slowed by the tank bottom; simulations with an instantly removed dam are "
              "known to run somewhat ahead of it.", ""]
    with open(os.path.join(ROOT, "doc", "dam_break.md"), "w") as f:
        f.write("\n".join(lines))
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(5, 4))
        ax.plot([t * scale for t, _ in front], [x / A for _, x in front], label="step-pfem")
        ax.plot([p[0] for p in pairs], [p[1] for p in pairs], "o", label="Martin & Moyce 1952")
        ax.set_xlabel("T = t sqrt(2g/a)")
        ax.set_ylabel("Z = x/a")
        ax.legend()
        fig.tight_layout()
        fig.savefig(os.path.join(ROOT, "doc", "dam_break_front.png"), dpi=120)
    except ImportError:
        print("matplotlib not installed: no figure")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
