#!/usr/bin/python3
"""The presets of prm/presets/ on low and high columns.

Runs every scene with each preset through contrib/validate_columns.py
(in parallel; runs whose summary.csv exists in --out are not repeated) and
writes doc/presets.md: per scene and preset l_inf, h_inf, their difference to
the reference preset, the error against the measurement, the volume change,
steps, iterations and wall time, and the time as a fraction of the
reference's.
Usage: contrib/preset_study.py [SCENE.prm...] [--set Section/Entry=value]...
                               [--presets A,B+C,...] [--jobs N] [--build DIR]
                               [--out DIR] [--output FILE.md] [--collect-only]
Default scenes: tests 1 (a_i ~ 0.7) and 3 (a_i ~ 5) of both materials, with the
strain-rate dependent law. --presets names files of prm/presets/ (default
fast, balanced, reference and the two solver presets); B+C reads B and then
C after the scene. The list must contain reference.
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import validate_columns  # noqa: E402
from benchmark import machine  # noqa: E402

ROOT = validate_columns.ROOT
percent = validate_columns.percent
PRESETS = ["fast", "balanced", "reference", "kept_mesh_float", "two_iterations"]
# The matplotlib marker of each preset in turn, and its name in the caption.
MARKERS = [("o", "circles"), ("s", "squares"), ("^", "triangles"), ("D", "diamonds"),
           ("v", "down triangles"), ("p", "pentagons"), ("h", "hexagons"), ("*", "stars")]


DEFAULT_SCENES = [os.path.join(ROOT, "prm", "column_collapse", "%s_test%02d.prm" % (m, t))
                  for t in (1, 3) for m in ("kcl", "al2o3")]
DEFAULT_SETTINGS = ["Material/Rheology=strain-rate dependent"]


def preset_marker(index):
    """(marker, name) of the index-th preset of the list."""
    return MARKERS[index % len(MARKERS)]


def preset_files(label):
    """The files of a preset label: "fast+kept_mesh_float" reads fast.prm,
    then kept_mesh_float.prm."""
    files = [os.path.join(ROOT, "prm", "presets", name + ".prm") for name in label.split("+")]
    for path in files:
        if not os.path.isfile(path):
            sys.exit("error: --presets: no preset file %s" % path)
    return files


def plot(rows, scenes, presets, path):
    """Wall time (as a fraction of the reference preset's) against the
    error (the larger of l_inf and h_inf): against the reference preset
    (left) and against the measurement (right), with each scene's Pareto
    front."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from tradeoff_study import pareto

    figure, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    markers = {preset: preset_marker(i)[0] for i, preset in enumerate(presets)}
    for index, scene in enumerate(scenes):
        reference = rows[(scene, "reference")]
        if reference["outcome"] != "ok":
            continue
        color = "C%d" % index
        measured = []
        for preset in presets:
            r = rows[(scene, preset)]
            if r["outcome"] != "ok":
                continue
            time = float(r["wall_time_s"]) / float(reference["wall_time_s"])
            deviation = max(abs(float(r[k]) / float(reference[k]) - 1.)
                            for k in ("l_inf_mm", "h_inf_mm")) * 100.
            axes[0].plot(time, deviation, markers[preset], color=color,
                         label=scene if preset == presets[0] else None)
            if r["l_inf_error_pct"] and r["h_inf_error_pct"]:
                error = max(abs(float(r["l_inf_error_pct"])), abs(float(r["h_inf_error_pct"])))
                axes[1].plot(time, error, markers[preset], color=color,
                             label=scene if preset == presets[0] else None)
                measured.append((time, error))
        front = sorted(measured[i] for i in pareto(measured))
        if front:
            axes[1].plot(*zip(*front), "--", color=color, lw=1)
            axes[1].plot(*zip(*front), "o", ms=12, mfc="none", color=color)
    for preset, marker in markers.items():
        axes[0].plot([], [], marker, color="gray", label=preset)
    axes[0].set_ylabel("largest difference to the reference preset [%]")
    axes[1].set_ylabel("largest error against the measurement [%]")
    for axis in axes:
        axis.set_xscale("log")
        axis.set_xlabel("wall time / wall time of the reference preset")
        axis.grid(True, which="both", alpha=0.3)
        axis.legend(fontsize=7)
    figure.tight_layout()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    figure.savefig(path, dpi=110)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenes", nargs="*", default=DEFAULT_SCENES)
    parser.add_argument("--set", action="append", default=None, dest="overrides")
    parser.add_argument("--jobs", type=int, default=os.cpu_count())
    parser.add_argument("--build", default=os.path.join(ROOT, "build"))
    parser.add_argument("--out", default=os.path.join(ROOT, "runs", "presets"))
    parser.add_argument("--presets", default=",".join(PRESETS))
    parser.add_argument("--output", default=os.path.join(ROOT, "doc", "presets.md"))
    parser.add_argument("--collect-only", action="store_true")
    args = parser.parse_args()
    overrides = DEFAULT_SETTINGS if args.overrides is None else args.overrides
    presets = args.presets.split(",")
    if "reference" not in presets:
        sys.exit("error: --presets must contain reference")

    figure = os.path.splitext(os.path.basename(args.output))[0] + "_time_error.png"
    tasks = [(scene, preset, overrides, preset_files(preset))
             for preset in presets for scene in args.scenes]
    rows = {(row["scene"], row["label"]): row
            for row in validate_columns.run_many(tasks, args.jobs, args.build, args.out,
                                                 collect_only=args.collect_only)}

    lines = ["# Presets", "",
             "`prm/presets/{%s}.prm` (a+b: a.prm, then b.prm), read after the scene "
             "(`step-pfem SCENE.prm prm/presets/fast.prm`). Settings: %s. Written by "
             "`contrib/preset_study.py %s`. One thread per run, two runs at a time (%s)."
             % (",".join(sorted({name for label in presets for name in label.split("+")})),
                ", ".join(overrides) or "the scenes' own", " ".join(sys.argv[1:]), machine()),
             "",
             "| scene | a_i | preset | l_inf [mm] | vs reference | h_inf [mm] | vs reference "
             "| l_inf vs measured | h_inf vs measured | volume change | steps | iterations "
             "| wall time [s] | time / reference |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for scene in (os.path.splitext(os.path.basename(s))[0] for s in args.scenes):
        reference = rows[(scene, "reference")]
        for preset in presets:
            r = rows[(scene, preset)]
            if r["outcome"] != "ok":
                lines.append("| %s | %s | %s | %s | | | | | | | | | | |"
                             % (scene, r["a_i"], preset, r["outcome"]))
                continue
            versus = ["", "", ""]
            if reference["outcome"] == "ok":
                versus = [percent(float(r["l_inf_mm"]), float(reference["l_inf_mm"])),
                          percent(float(r["h_inf_mm"]), float(reference["h_inf_mm"])),
                          "%.3f" % (float(r["wall_time_s"]) / float(reference["wall_time_s"]))]
            lines.append("| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s%% | %s | %s | %s | %s |"
                         % (scene, r["a_i"], preset, r["l_inf_mm"], versus[0], r["h_inf_mm"],
                            versus[1], r["l_inf_error_pct"] and r["l_inf_error_pct"] + "%",
                            r["h_inf_error_pct"] and r["h_inf_error_pct"] + "%",
                            r["volume_change_pct"], r["steps"], r["nonlinear_iterations"],
                            r["wall_time_s"], versus[2]))
    lines += ["", "Target (issue 5): 'fast' within 5% of the reference preset in l_inf and "
              "h_inf, in a small fraction of its time.", "",
              "![wall time against error](figures/%s)" % figure, "",
              "Left: each preset's largest difference (l_inf or h_inf) to the reference "
              "preset, against its wall time as a fraction of the reference's (%s). "
              "Right: the largest error "
              "against the measurement; each scene's Pareto front (the presets that no "
              "other preset beats in both time and error) is circled and dashed."
              % ", ".join("%s %s" % (preset_marker(i)[1], preset)
                          for i, preset in enumerate(presets))]
    scenes = [os.path.splitext(os.path.basename(s))[0] for s in args.scenes]
    plot(rows, scenes, presets, os.path.join(os.path.dirname(os.path.abspath(args.output)),
                                             "figures", figure))
    validate_columns.write_document(lines, args.output)
    print("\n".join(lines))
    return 0 if validate_columns.all_ran(rows.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
