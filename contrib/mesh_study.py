#!/usr/bin/python3
"""Mesh study: the a_i = 10 column of the publication at several particle spacings.

Runs prm/column_collapse/mesh_study_<h>mm.prm for each spacing (a spacing
without its own scene runs mesh_study_1p5mm.prm with the spacing overridden),
in parallel, through contrib/validate_columns.py, and writes
  doc/mesh_study.md                     l_inf, h_inf, volume change, cost per
                                        spacing; differences between successive
                                        spacings; observed order in h;
  doc/figures/mesh_study_profiles.png   the final deposit profiles overlaid.
Usage: contrib/mesh_study.py [--spacings 1.5 0.75 0.375] [--jobs N]
                             [--build DIR] [--out DIR] [--collect-only]
(--collect-only: tabulate the runs found in --out, run nothing.)
"""
import argparse
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import validate_columns  # noqa: E402
from benchmark import machine  # noqa: E402

ROOT = validate_columns.ROOT
SCENES = os.path.join(ROOT, "prm", "column_collapse")


def tag(spacing_mm):
    return ("%g" % spacing_mm).replace(".", "p") + "mm"


def scene_and_overrides(spacing_mm):
    own = os.path.join(SCENES, "mesh_study_%s.prm" % tag(spacing_mm))
    if os.path.exists(own):
        return own, []
    return (os.path.join(SCENES, "mesh_study_1p5mm.prm"),
            ["Remeshing/Particle spacing=%g" % (1e-3 * spacing_mm)])


def read_profile(run_dir):
    rows = validate_columns.read_csv(os.path.join(run_dir, "profile.csv"))
    return [(float(r["x_m"]), float(r["y_m"])) for r in rows]


def interpolate(profile, x):
    """y of the piecewise linear profile at x (0 beyond its ends)."""
    for (x0, y0), (x1, y1) in zip(profile, profile[1:]):
        if x0 <= x <= x1:
            return y0 + (y1 - y0) * (x - x0) / (x1 - x0) if x1 > x0 else y0
    return 0.


def profile_difference(a, b, h_inf):
    """RMS of y_a - y_b over the union of both profiles' x, relative to h_inf."""
    xs = sorted({x for x, _ in a} | {x for x, _ in b})
    if not xs:
        return float("nan")
    squares = [(interpolate(a, x) - interpolate(b, x)) ** 2 for x in xs]
    return math.sqrt(sum(squares) / len(squares)) / h_inf


def surface_difference(run_dir, reference_dir):
    """RMS difference [m] of the final deposit surfaces y(x) of two runs, at
    the first run's x (the reference's surface interpolated, its first y
    before its first x, 0 beyond its last). Unlike profile_difference(), not
    relative and not on the union of both runs' x: the trade and perturbation
    studies' measure."""
    a, b = read_profile(run_dir), read_profile(reference_dir)
    if not a or not b:
        return float("nan")
    x_first, y_first = b[0]

    def at(x):
        return y_first if x <= x_first else interpolate(b, x)

    return math.sqrt(sum((y - at(x)) ** 2 for x, y in a) / len(a))


def read_particles(run_dir):
    """The final material particles of a run, {id: (x0, y0, x, y)} [m]:
    where each started (or was inserted) and where it ended."""
    path = os.path.join(run_dir, "particles.csv")
    if not os.path.exists(path):
        return {}
    return {int(float(r["id"])): tuple(float(r[k]) for k in ("x0_m", "y0_m", "x_m", "y_m"))
            for r in validate_columns.read_csv(path)}


def particle_difference(run_dir, reference_dir, spacing):
    """RMS distance [m] between the final positions of the particles both
    runs have, and how many those are. Both have a particle if it has the
    same id and started within spacing/4 of the same place in both: an
    initial one that neither run removed, or one inserted at (nearly) the
    same place and time. A particle moves continuously with the solution,
    unlike the surface y(x), which jumps when a particle crosses into
    another column of width h; so this measure can show an order where the
    surface's jumps hide it. Only runs of one spacing share particles."""
    a, b = read_particles(run_dir), read_particles(reference_dir)
    limit = (spacing / 4) ** 2
    common = [i for i in a.keys() & b.keys()
              if (a[i][0] - b[i][0]) ** 2 + (a[i][1] - b[i][1]) ** 2 <= limit]
    if not common:
        return float("nan"), 0
    total = sum((a[i][2] - b[i][2]) ** 2 + (a[i][3] - b[i][3]) ** 2 for i in common)
    return math.sqrt(total / len(common)), len(common)


def plot_profiles(curves, path, title):
    """The final deposit surfaces of curves = [(legend label, run directory)]
    overlaid, into the PNG path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    figure, axes = plt.subplots(figsize=(8, 3.2))
    for label, run_dir in curves:
        profile = read_profile(run_dir)
        axes.plot([1e3 * x for x, _ in profile], [1e3 * y for _, y in profile], label=label)
    axes.set_xlabel("x [mm]")
    axes.set_ylabel("deposit surface y [mm]")
    axes.set_title(title)
    axes.legend()
    axes.grid(alpha=0.3)
    figure.tight_layout()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    figure.savefig(path, dpi=120)
    plt.close(figure)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spacings", type=float, nargs="+", default=[1.5, 0.75, 0.375],
                        help="particle spacings in mm, coarse to fine")
    parser.add_argument("--jobs", type=int, default=os.cpu_count())
    parser.add_argument("--build", default=os.path.join(ROOT, "build"))
    parser.add_argument("--out", default=os.path.join(ROOT, "runs", "mesh_study"))
    parser.add_argument("--collect-only", action="store_true")
    args = parser.parse_args()

    # One run per spacing, each under its own label.
    spacings = sorted(args.spacings, reverse=True)
    scenes = [scene_and_overrides(s) for s in spacings]
    rows = validate_columns.run_many(
        [(scene, "h_" + tag(s), overrides, ()) for s, (scene, overrides) in zip(spacings, scenes)],
        args.jobs, args.build, args.out, collect_only=args.collect_only)

    runs = []
    for s, row in zip(spacings, rows):
        run_dir = os.path.join(args.out, row["label"], row["scene"])
        if row["outcome"] == "ok":
            runs.append((s, run_dir, validate_columns.read_summary(run_dir)))

    lines = ["# Mesh study", "",
             "The a_i = 10 column of the publication (l_i = 24 mm, h_i = 240 mm, b1 = 1, "
             "rho = 1000 kg/m^3), flow formulation, dt_max = 1e-4 s, t/tau_c = 4. "
             "Written by `contrib/mesh_study.py %s`. One thread per run (%s)."
             % (" ".join(sys.argv[1:]), machine()), "",
             "| h [mm] | material particles | steps | step cuts | nonlinear iterations "
             "| l_inf [mm] | h_inf [mm] | volume change | wall time [s] |",
             "|---|---|---|---|---|---|---|---|---|"]
    for s, _, m in runs:
        lines.append("| %g | %d | %d | %d | %d | %.1f | %.1f | %+.2f%% | %.0f |" % (
            s, m["material_particles_final"], m["steps"], m["step_cuts"],
            m["nonlinear_iterations"], 1e3 * m["l_inf_m"], 1e3 * m["h_inf_m"],
            100 * m["area_change_rel"], m["wall_time_s"]))
    for s, row in zip(spacings, rows):
        if row["outcome"] != "ok":
            lines.append("| %g | %s | | | | | | | |" % (s, row["outcome"]))

    if len(runs) >= 2:
        lines += ["", "Differences between successive spacings (relative to the finer run; "
                  "profile: RMS of the surface height difference over h_inf of the finer run):",
                  "", "| h coarse -> fine [mm] | l_inf | h_inf | profile |", "|---|---|---|---|"]
        for (s0, d0, m0), (s1, d1, m1) in zip(runs, runs[1:]):
            lines.append("| %g -> %g | %+.2f%% | %+.2f%% | %.2f%% |" % (
                s0, s1, 100 * (m0["l_inf_m"] / m1["l_inf_m"] - 1),
                100 * (m0["h_inf_m"] / m1["h_inf_m"] - 1),
                100 * profile_difference(read_profile(d0), read_profile(d1), m1["h_inf_m"])))
    if len(runs) >= 3:
        lines += ["", "Observed order in h from the last three spacings, "
                  "p = log(|f1 - f2| / |f2 - f3|) / log(h1/h2):", ""]
        (s1, _, a), (s2, _, b), (s3, _, c) = runs[-3:]
        for name in ("l_inf_m", "h_inf_m"):
            d12, d23 = abs(a[name] - b[name]), abs(b[name] - c[name])
            order = (math.log(d12 / d23) / math.log(s1 / s2)) if d12 > 0 and d23 > 0 \
                else float("nan")
            lines.append("- %s: %.2f" % (name.replace("_m", ""), order))
    lines += ["", "Target (issue 3): under 2% between 0.75 and 0.375 mm. "
              "![profiles](figures/mesh_study_profiles.png)"]

    if runs:
        plot_profiles([("h = %g mm" % s, d) for s, d, _ in runs],
                      os.path.join(ROOT, "doc", "figures", "mesh_study_profiles.png"),
                      "Mesh study, a_i = 10, t/tau_c = 4")
    validate_columns.write_document(lines, os.path.join(ROOT, "doc", "mesh_study.md"))
    print("\n".join(lines))
    return 0 if validate_columns.all_ran(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
