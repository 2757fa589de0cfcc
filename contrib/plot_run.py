#!/usr/bin/python3
"""Turn the CSV files of step-pfem runs into PNGs (python3-matplotlib).

For one run directory (as written by step-pfem):
  deposit.png  the initial column, the simulated final surface y(x) and, if
               the scene is a calibration experiment, the measured l_inf and
               h_inf;
  history.png  the column height at the wall and the front position over
               normalised time t / tau_c, tau_c = sqrt(h_i / g).
For a validation table (contrib/validate_columns.py --csv):
  runout_vs_aspect.png  normalised runout (l_inf - l_i)/l_i and height
               h_inf / l_i against a_i on log-log axes, simulated and measured.

Usage: contrib/plot_run.py RUN_DIR...            (figures into each RUN_DIR)
       contrib/plot_run.py --table TABLE.csv --out FIGURE.png
"""
import argparse
import math
import os
import re
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from validate_columns import (ROOT, measured_deposit, parse_parameters, read_csv,  # noqa: E402
                              read_summary)


def read_parameters(run_dir):
    """{'Section/Entry': value} from the parameters.prm the run wrote."""
    with open(os.path.join(run_dir, "parameters.prm")) as f:
        return parse_parameters(f)


def save(figure, path):
    figure.tight_layout()
    figure.savefig(path + ".tmp.png", dpi=120)
    os.replace(path + ".tmp.png", path)
    plt.close(figure)


def plot_deposit(run_dir, name):
    prm = read_parameters(run_dir)
    l_i, h_i = float(prm["Scene/Block width"]), float(prm["Scene/Block height"])
    profile = read_csv(os.path.join(run_dir, "profile.csv"))
    summary = read_summary(run_dir)

    figure, axes = plt.subplots(figsize=(8, 3.2))
    axes.plot([0, 1e3 * l_i, 1e3 * l_i], [1e3 * h_i, 1e3 * h_i, 0], "k--", lw=1,
              label="initial column")
    axes.plot([float(r["x_m"]) * 1e3 for r in profile],
              [float(r["y_m"]) * 1e3 for r in profile], "C0-", label="simulated surface")
    axes.plot([1e3 * summary["l_inf_m"]], [0], "C0o", label="simulated l_inf, h_inf")
    axes.axhline(1e3 * summary["h_inf_m"], color="C0", lw=0.5)
    known = measured_deposit(name)  # [mm]
    if known:
        axes.plot([known[0]], [0], "rx", ms=9, label="measured l_inf, h_inf")
        axes.axhline(known[1], color="r", lw=0.8, ls=":")
    axes.set_xlabel("x [mm]")
    axes.set_ylabel("y [mm]")
    axes.set_title(name)
    axes.set_aspect("equal")
    axes.set_xlim(0, max(1e3 * summary["l_inf_m"], known[0] if known else 0, 1e3 * l_i) * 1.1)
    axes.set_ylim(-2, 1e3 * max(h_i, summary["h_inf_m"]) * 1.2)
    axes.legend(fontsize=7, loc="upper right")
    save(figure, os.path.join(run_dir, "deposit.png"))


def plot_history(run_dir, name):
    prm = read_parameters(run_dir)
    l_i, h_i = float(prm["Scene/Block width"]), float(prm["Scene/Block height"])
    tau_c = math.sqrt(h_i / float(prm["Material/Gravity"]))
    rows = read_csv(os.path.join(run_dir, "time_series.csv"))
    t = [float(r["time_s"]) / tau_c for r in rows]

    figure, axes = plt.subplots(figsize=(6, 3.5))
    axes.plot(t, [float(r["height_at_wall_m"]) / h_i for r in rows], label="height at wall / h_i")
    axes.plot(t, [float(r["front_x_m"]) / l_i for r in rows], label="front / l_i")
    axes.set_xlabel("t / tau_c")
    axes.set_title(name)
    axes.grid(alpha=0.3)
    axes.legend()
    save(figure, os.path.join(run_dir, "history.png"))


def plot_table(table, out):
    """Runout and height against a_i (log-log), one series per label."""
    rows = [r for r in read_csv(table) if r["l_inf_mm"]]
    setups = {(r["material"].lower(), int(r["test"])): r
              for r in read_csv(os.path.join(ROOT, "contrib", "data", "column_collapse_setups.csv"))}

    def l_i(scene):
        match = re.match(r"(kcl|al2o3)_test(\d+)$", scene)
        return float(setups[(match.group(1), int(match.group(2)))]["l_i_mm"]) if match else None

    figure, (left, right) = plt.subplots(1, 2, figsize=(9, 3.8))
    for k, label in enumerate(sorted({r["label"] for r in rows})):
        series = [r for r in rows if r["label"] == label and l_i(r["scene"])]
        a = [float(r["a_i"]) for r in series]
        left.loglog(a, [(float(r["l_inf_mm"]) - l_i(r["scene"])) / l_i(r["scene"]) for r in series],
                    "o", color="C%d" % k, label="simulated, " + label)
        right.loglog(a, [float(r["h_inf_mm"]) / l_i(r["scene"]) for r in series],
                     "o", color="C%d" % k, label="simulated, " + label)
    measured_rows = {r["scene"]: r for r in rows if r["l_inf_measured_mm"]}.values()
    a = [float(r["a_i"]) for r in measured_rows]
    left.loglog(a, [(float(r["l_inf_measured_mm"]) - l_i(r["scene"])) / l_i(r["scene"])
                    for r in measured_rows], "kx", ms=9, label="measured")
    right.loglog(a, [float(r["h_inf_measured_mm"]) / l_i(r["scene"]) for r in measured_rows],
                 "kx", ms=9, label="measured")
    left.set_xlabel("a_i = h_i / l_i")
    left.set_ylabel("(l_inf - l_i) / l_i")
    right.set_xlabel("a_i = h_i / l_i")
    right.set_ylabel("h_inf / l_i")
    for axes in (left, right):
        axes.grid(alpha=0.3, which="both")
    left.legend(fontsize=7)
    save(figure, out)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="*")
    parser.add_argument("--table")
    parser.add_argument("--out", default="runout_vs_aspect.png")
    args = parser.parse_args()
    if not args.runs and not args.table:
        parser.error("give run directories or --table")
    for run_dir in args.runs:
        name = os.path.basename(os.path.normpath(run_dir))
        plot_deposit(run_dir, name)
        plot_history(run_dir, name)
        print("wrote", os.path.join(run_dir, "deposit.png"), "and history.png")
    if args.table:
        plot_table(args.table, args.out)
        print("wrote", args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
