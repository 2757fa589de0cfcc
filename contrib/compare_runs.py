#!/usr/bin/python3
"""Compare the runs of the same scenes in two run directories, A and B.

A and B are label directories of contrib/validate_columns.py
(<out>/<label>/), each with one <scene>/ per run. Per scene the table
gives steps, step cuts, nonlinear iterations, l_inf, h_inf and the volume
change of A and B, the time of B's first step longer than --dt-max (if
any), whether the time series agree (time, dt, iterations) up to that step,
the largest difference of the final surface heights (profile.csv, at the x
both profiles have) and where it is, and the wall times.
--slow-share S: also the share of A's nonlinear iterations in steps in
which no particle is faster than S [m/s].

Usage: contrib/compare_runs.py A B SCENE... [--dt-max 1e-4] [--slow-share 1e-3]
           [--table FILE.md]
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from validate_columns import read_csv, read_summary  # noqa: E402


def first_longer_step(rows, dt_max):
    """Index of the first row whose dt exceeds dt_max, or None."""
    return next((i for i, r in enumerate(rows) if float(r["dt_s"]) > dt_max * (1 + 1e-6)),
                None)


def agree_before(a, b, end):
    keys = ("time_s", "dt_s", "nonlinear_iterations")
    return all(a[i][k] == b[i][k] for i in range(min(end, len(a), len(b))) for k in keys)


def largest_profile_difference(run_a, run_b):
    """(|y_B - y_A|, x) at the largest difference of the two final profiles."""
    pa, pb = ({float(r["x_m"]): float(r["y_m"]) for r in read_csv(os.path.join(run, "profile.csv"))}
              for run in (run_a, run_b))
    return max(((abs(pb[x] - pa[x]), x) for x in pa.keys() & pb.keys()), default=(0., 0.))


def slow_iterations(rows, speed):
    return sum(float(r["nonlinear_iterations"]) for r in rows
               if float(r["max_velocity_m_s"]) < speed)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a")
    parser.add_argument("b")
    parser.add_argument("scenes", nargs="+")
    parser.add_argument("--dt-max", type=float, default=1e-4)
    parser.add_argument("--slow-share", type=float, default=None)
    parser.add_argument("--table", default=None)
    args = parser.parse_args()

    lines = ["| scene | steps A / B | step cuts A / B | iterations A / B | change | "
             "l_inf A / B [mm] | "
             "h_inf A / B [mm] | volume change A / B | B's first longer step at t [s] | "
             "identical before | largest profile difference [mm] at x [mm] | "
             "wall time A / B [s] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    total_a = total_b = slow_a = 0.
    for scene in args.scenes:
        name = os.path.splitext(os.path.basename(scene))[0]
        run_a, run_b = os.path.join(args.a, name), os.path.join(args.b, name)
        sa, sb = read_summary(run_a), read_summary(run_b)
        ta = read_csv(os.path.join(run_a, "time_series.csv"))
        tb = read_csv(os.path.join(run_b, "time_series.csv"))
        first = first_longer_step(tb, args.dt_max)
        profile_change, profile_x = largest_profile_difference(run_a, run_b)
        ia, ib = sa["nonlinear_iterations"], sb["nonlinear_iterations"]
        total_a, total_b = total_a + ia, total_b + ib
        if args.slow_share is not None:
            slow_a += slow_iterations(ta, args.slow_share)
        lines.append(
            f"| {name} | {sa['steps']:.0f} / {sb['steps']:.0f} | "
            f"{sa['step_cuts']:.0f} / {sb['step_cuts']:.0f} | "
            f"{ia:.0f} / {ib:.0f} | {100 * (ib / ia - 1):+.0f}% | "
            f"{1e3 * sa['l_inf_m']:.3f} / {1e3 * sb['l_inf_m']:.3f} | "
            f"{1e3 * sa['h_inf_m']:.3f} / {1e3 * sb['h_inf_m']:.3f} | "
            f"{100 * sa['area_change_rel']:+.2f}% / {100 * sb['area_change_rel']:+.2f}% | "
            f"{tb[first]['time_s'] if first is not None else '-'} | "
            f"{'yes' if agree_before(ta, tb, first if first is not None else len(tb)) else 'NO'} | "
            f"{1e3 * profile_change:.3f} at {1e3 * profile_x:.1f} | "
            f"{sa['wall_time_s']:.0f} / {sb['wall_time_s']:.0f} |")
    lines += ["", f"Nonlinear iterations in all: {total_a:.0f} (A) and {total_b:.0f} (B), "
              f"{100 * (total_b / total_a - 1):+.1f}%."]
    if args.slow_share is not None:
        lines.append(f"Share of A's iterations in steps with no particle faster than "
                     f"{args.slow_share:g} m/s: {100 * slow_a / total_a:.1f}% "
                     f"({slow_a:.0f} of {total_a:.0f}).")
    text = "\n".join(lines) + "\n"
    if args.table:
        with open(args.table, "w") as f:
            f.write(text)
    print(text, end="")


if __name__ == "__main__":
    main()
