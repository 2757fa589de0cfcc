#!/usr/bin/python3
"""Time every phase of a PFEM step and write doc/benchmarks.md.

1. The dam break (prm/dam_break.prm) at about 3 000 and 12 000 water
   particles, both solver variants, to --end-time.
2. Koshizuka & Oka's dam break (prm/dam_break_koshizuka_*.prm) at h = 7.3
   and 3.65 mm to t = 0.3 s, against the peer code of issue 4.
3. The column collapse at 1.5 mm: the first --column-steps steps of KCl
   test 1 (overhead ratio) and, with --full-column, the whole mesh-study
   column (one run, not repeated), also with a kept mesh
   (--remesh-displacements) and larger steps at rest (--rest-time-steps),
   and with each --column-variant (a label and parameter entries, for
   example the single-precision factor).
All on one thread, with Output/Timing on; reads timing.csv, summary.csv and
the peak resident memory (/usr/bin/time -v).

Usage: contrib/benchmark.py [--build build] [--end-time 0.05] [--cases 39,77]
                            [--repeat 3] [--column-steps 150] [--full-column]
                            [--remesh-displacements 0.25] [--rest-time-steps 1e-3]
                            [--column-variant "LABEL|Section/Entry=value|..."]...
"""
import argparse
import csv
import itertools
import math
import os
import platform
import re
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
A = 0.05715  # dam break column width [m]


def read_name_value(path):
    with open(path) as f:
        return {row["name"]: row["value"] for row in csv.DictReader(f)}


def machine():
    cpu = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


def build_flavour(build_dir):
    """How the binaries in build_dir were compiled: portable or -march=native."""
    try:
        with open(os.path.join(build_dir, "CMakeCache.txt")) as f:
            if any(line.startswith("PFEM_NATIVE_ARCH:BOOL=ON") for line in f):
                return "build with PFEM_NATIVE_ARCH=ON (-march=native)"
    except OSError:
        pass
    return "portable build (PFEM_NATIVE_ARCH=OFF, the default)"


# Solver configurations: the default, the simplicial LDLT it replaced, and
# the consistent PSPG with KLU.
VARIANTS = {
    "default (symmetric PSPG, supernodal LDLT)": "",
    "symmetric PSPG, Eigen LDLT": "subsection Flow solver\n"
                                  "  set Direct solver package = Eigen_LDLT\nend\n",
    "consistent PSPG, Amesos KLU": "subsection Flow solver\n  set PSPG inertia residual = true\n"
                                   "  set Direct solver package = Amesos_Klu\nend\n",
}


def run_case(binary, n_across, end_time, workdir, variant=""):
    h = A / n_across
    tag = f"{n_across}_{abs(hash(variant))}"
    extra = (f"subsection Remeshing\n  set Particle spacing = {h!r}\nend\n"
             f"subsection Time stepping\n  set End time = {end_time}\nend\n" + variant)
    summary, timing, rss_kb = run_scene(binary, os.path.join(ROOT, "prm", "dam_break.prm"),
                                        os.path.join(workdir, f"dam_break_{tag}"), extra)
    return h, summary, timing, rss_kb


REPEAT = 3  # runs per case; the fastest is reported (set by --repeat)


def run_scene(binary, scene, outdir, extra="", repeat=None, threads=1):
    """Run scene (plus the entries in extra) with timing on DEAL_II_NUM_THREADS
    = threads, repeat (default REPEAT) times; summary and timing of the
    fastest run, the largest peak RSS."""
    prm = outdir + ".prm"
    with open(prm, "w") as f:
        f.write(f"include {scene}\n"
                f"subsection Output\n  set Directory = {outdir}\n"
                f"  set VTU interval = 10\n  set Print interval = 0\n"
                f"  set Timing = true\n  set Overwrite = true\nend\n" + extra)
    env = dict(os.environ, DEAL_II_NUM_THREADS=str(threads), OMP_NUM_THREADS="1")
    cmd = ["/usr/bin/time", "-v", binary, prm]
    fastest, peak_rss_kb = None, 0
    for _ in range(repeat or REPEAT):
        result = subprocess.run(cmd, env=env, capture_output=True, text=True)
        if result.returncode != 0:
            sys.exit(f"benchmark run failed:\n{result.stdout}\n{result.stderr}")
        peak_rss_kb = max(peak_rss_kb, int(re.search(
            r"Maximum resident set size \(kbytes\): (\d+)", result.stderr).group(1)))
        timing = read_name_value(os.path.join(outdir, "timing.csv"))
        if fastest is None or float(timing["total"]) < float(fastest[1]["total"]):
            fastest = (read_name_value(os.path.join(outdir, "summary.csv")), timing)
    return fastest[0], fastest[1], peak_rss_kb


# The peer code of issue 4 on this machine: ms per step and area change at
# t = 0.3 s, Koshizuka & Oka's dam break.
PEER = {"7p3": ("110-160", 135., "+4%"), "3p65": ("1150", 1150., "+4%")}


def koshizuka_table(binary, workdir):
    lines = ["", "## Koshizuka & Oka dam break against the peer code", "",
             "Water column L = 0.146 m, height 2L, tank 4L, to t = 0.3 s "
             "(`prm/dam_break_koshizuka_*.prm`), one thread, ParaView output every 10 steps, "
             f"fastest of {REPEAT} runs. "
             "Peer: a C++ PFEM code (CGAL + Eigen, PSPG P1-P1, Picard, Eigen SparseLU per "
             "iteration), as measured on this machine (issue 4).", "",
             "| h | particles (with walls) | steps | ms per step | peer ms per step | speed-up "
             "| area change | peer area change | peak RSS [MB] |",
             "|---|---|---|---|---|---|---|---|---|"]
    for tag in ("7p3", "3p65"):
        scene = os.path.join(ROOT, "prm", f"dam_break_koshizuka_{tag}mm.prm")
        summary, timing, rss_kb = run_scene(binary, scene, os.path.join(workdir, "ko_" + tag))
        ms = 1e3 * float(timing["total"]) / int(summary["steps"])
        peer_text, peer_ms, peer_area = PEER[tag]
        lines.append(f"| {tag.replace('p', '.')} mm | {summary['particles_final']} | "
                     f"{summary['steps']} | {ms:.1f} | {peer_text} | {peer_ms / ms:.1f}x | "
                     f"{100 * float(summary['area_change_rel']):+.2f}% | {peer_area} | "
                     f"{rss_kb / 1024:.0f} |")
        print(f"Koshizuka-Oka h = {tag}: {ms:.1f} ms/step", flush=True)
    lines.append("")
    lines.append("Speed-up: the peer's ms per step (mid-range at 7.3 mm) over ours.")
    return lines


def entry_pairs(entries):
    """['Entry=value', ...] -> [(Entry, value), ...], or None if an entry has
    no '=' or no name."""
    pairs = [tuple(part.strip() for part in entry.split("=", 1)) for entry in entries]
    return None if any(len(pair) != 2 or not pair[0] for pair in pairs) else pairs


def parse_variant(text, option):
    """'LABEL|Entry=value|...' -> (LABEL, [(Entry, value), ...]); exits with a
    message naming option when an entry is not Entry=value."""
    label, *entries = text.split("|")
    pairs = entry_pairs(entries)
    if pairs is None:
        sys.exit("%s %r: expected LABEL|Entry=value|..." % (option, text))
    return label, pairs


def prm_entries(pairs):
    """Parameter-file text that sets each (Section/.../Entry, value) of pairs."""
    text = ""
    for path, value in pairs:
        *sections, entry = path.split("/")
        text += "".join(f"subsection {name}\n" for name in sections) + \
            f"  set {entry} = {value}\n" + "end\n" * len(sections)
    return text


def column_table(binary, workdir, column_steps, full_column, remesh_displacements,
                 rest_time_steps, column_variants):
    """Issue 4's column targets: the overhead ratio (step wall time over
    linear-solve time) on the first steps of KCl test 1, and optionally the
    whole mesh-study column at 1.5 mm against the 60 s target. Each case runs
    with a remesh every step, then with each of remesh_displacements (the
    mesh kept until a particle has moved that fraction of h); the whole
    column also with each of rest_time_steps (the maximum time step once the
    deposit is at rest), and, remeshing every step with the first of
    rest_time_steps, with each of column_variants ("LABEL|Section/Entry=value|...";
    a variant's own remesh displacement or time step at rest takes precedence)."""
    lines = ["", "## Column collapse", "",
             f"Flow formulation, 1.5 mm, one thread; KCl test 1: fastest of {REPEAT} runs, "
             "the mesh-study column: one run. "
             "Overhead ratio: wall time of the steps over the time of their linear solves "
             "(target of issue 4: at most 1.5).", "",
             "| scene | variant | remesh displacement | dt at rest [s] | steps | remeshes | "
             "nonlinear iterations | l_inf [mm] | h_inf [mm] | " + " | ".join(COLUMN_PHASES) +
             " | total [s] | overhead ratio | peak RSS [MB] |",
             "|" + "---|" * (len(COLUMN_PHASES) + 12)]
    steps_limit = f"subsection Time stepping\n  set Maximum steps = {column_steps}\nend\n"
    runs = [("kcl_test01", "", steps_limit, REPEAT, f, 0.) for f in [0.] + remesh_displacements]
    if full_column:
        runs += [("mesh_study_1p5mm", "", "", 1, f, rest)
                 for f, rest in itertools.product([0.] + remesh_displacements,
                                                  [0.] + rest_time_steps)]
        first_rest = rest_time_steps[0] if rest_time_steps else 0.
        for label, pairs in column_variants:
            entries = dict(pairs)
            f = float(entries.get("Remeshing/Remesh displacement", 0.))
            rest = float(entries.get("Time stepping/Maximum time step at rest", first_rest))
            runs.append(("mesh_study_1p5mm", label, prm_entries(pairs), 1, f, rest))
    for index, (name, label, extra, repeat, f, rest) in enumerate(runs):
        scene = os.path.join(ROOT, "prm", "column_collapse", name + ".prm")
        more = "subsection Output\n  set VTU interval = 0\nend\n" + \
            f"subsection Remeshing\n  set Remesh displacement = {f:g}\nend\n" + \
            f"subsection Time stepping\n  set Maximum time step at rest = {rest:g}\nend\n" + \
            extra
        outdir = os.path.join(workdir, f"{name}_{index}")
        summary, timing, rss_kb = run_scene(binary, scene, outdir, more, repeat)
        total = float(timing["total"])
        ratio = total / float(timing["3c linear solve"])
        lines.append(
            f"| {name}{'' if name != 'kcl_test01' else f' (first {column_steps} steps)'}"
            f" | {label or 'none'} | {f:g} | {f'{rest:g}' if rest > 0 else 'off'}"
            f" | {summary['steps']} | {summary['remeshes']}"
            f" | {summary['nonlinear_iterations']}"
            f" | {1e3 * float(summary['l_inf_m']):.1f} | {1e3 * float(summary['h_inf_m']):.1f}"
            " | " + " | ".join(f"{float(timing.get(p, 0.)):.2f}" for p in COLUMN_PHASES) +
            f" | {total:.1f} | {ratio:.2f} | {rss_kb / 1024:.0f} |")
        print(f"{name} {label}, remesh displacement {f:g}, dt at rest {rest:g}: {total:.1f} s, "
              f"overhead ratio {ratio:.2f}", flush=True)
    lines += ["", "Variant: none, or the entries of a `--column-variant`:"] + \
        [f"- {label}: `" + "`, `".join(f"{path}={value}" for path, value in pairs) + "`"
         for label, pairs in (column_variants if full_column else [])] + \
        ["", "Remeshes: new meshes (Delaunay, alpha shape, DoFs) after the first one "
              "(`remeshes` of summary.csv); with a remesh displacement f > 0 the other steps "
              "move the last mesh with the particles (`Remeshing/Remesh displacement`). "
              "dt at rest: `Time stepping/Maximum time step at rest` (off: dt_max "
              "throughout), the bound of the step once no particle is faster than the rest "
              "speed (1 mm/s).",
              "", "Phases in seconds. The whole mesh-study column (a_i = 10, t/tau_c = 4, "
              "dt_max 1e-4 s) has the target of 60 s (issue 4)." if full_column else
              "The whole mesh-study column: `--full-column` (about 10 minutes)."]
    return lines


COLUMN_PHASES = ["1 Delaunay + alpha shape", "2 triangulation rebuild", "3a DoF + sparsity setup",
                 "3b assembly", "3c linear solve"]


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--build", default=os.path.join(ROOT, "build"))
    parser.add_argument("--end-time", type=float, default=0.05)
    parser.add_argument("--cases", default="39,77",
                        help="particles across the column width a (39: ~3 000, 77: ~12 000)")
    parser.add_argument("--output", default=os.path.join(ROOT, "doc", "benchmarks.md"))
    parser.add_argument("--repeat", type=int, default=REPEAT,
                        help="runs per case; the fastest is reported")
    parser.add_argument("--column-steps", type=int, default=150,
                        help="steps of the KCl test 1 column for the overhead ratio")
    parser.add_argument("--full-column", action="store_true",
                        help="also time the whole mesh-study column at 1.5 mm (one run)")
    parser.add_argument("--rest-time-steps", default="1e-3",
                        help="the whole column also runs with these Time stepping/Maximum "
                             "time step at rest values (comma-separated; empty: none)")
    parser.add_argument("--remesh-displacements", default="0.25",
                        help="column cases also run with these Remeshing/Remesh displacement "
                             "values (comma-separated; empty: none)")
    parser.add_argument("--column-variant", action="append", default=[],
                        help="with --full-column, the whole column also runs with these "
                             "entries: \"LABEL|Section/Entry=value|...\" (repeatable)")
    args = parser.parse_args()
    globals()["REPEAT"] = args.repeat

    binary = os.path.join(args.build, "step-pfem")
    cases = [int(n) for n in args.cases.split(",")]
    rows = []
    phases = None
    with tempfile.TemporaryDirectory() as workdir:
        koshizuka = koshizuka_table(binary, workdir)
        column = column_table(binary, workdir, args.column_steps, args.full_column,
                              [float(f) for f in args.remesh_displacements.split(",") if f],
                              [float(r) for r in args.rest_time_steps.split(",") if r],
                              [parse_variant(v, "--column-variant")
                               for v in args.column_variant])
        for label, variant in VARIANTS.items():
            for n in cases:
                h, summary, timing, rss_kb = run_case(binary, n, args.end_time, workdir,
                                                      variant)
                steps = int(summary["steps"])
                if phases is None:
                    phases = sorted(k for k in timing if k != "total")
                per_step = {k: 1e3 * float(v) / steps for k, v in timing.items()}
                rows.append((label, n, h, summary, steps, per_step, rss_kb))
                print(f"{label}, a/h = {n}: {summary['material_particles_final']} "
                      f"material particles, {steps} steps, {per_step['total']:.1f} ms/step",
                      flush=True)

    lines = ["# Benchmarks", "",
             "Dam break (prm/dam_break.prm), one thread (`DEAL_II_NUM_THREADS=1`), "
             f"simulated to t = {args.end_time} s, ParaView output every 10 steps.",
             f"Machine: {machine()}; {build_flavour(args.build)}.", "",
             "Command: `contrib/benchmark.py" +
             (f" --end-time {args.end_time}" if args.end_time != 0.05 else "") +
             (" --full-column" if args.full_column else "") +
             (f" --remesh-displacements {args.remesh_displacements}"
              if args.remesh_displacements != "0.25" else "") +
             (f" --rest-time-steps {args.rest_time_steps}"
              if args.full_column and args.rest_time_steps != "1e-3" else "") +
             "".join(f' --column-variant "{v}"' for v in args.column_variant) + "`", "",
             f"Milliseconds per time step (mean over the run), by phase, of the fastest of "
             f"{REPEAT} runs of each case:", ""]
    header = ["solver", "a/h", "h [mm]", "material particles", "mesh nodes", "cells",
              "steps"] + \
             phases + ["total", "peak RSS [MB]"]
    lines.append("| " + " | ".join(header) + " |")
    lines.append("|" + "---|" * len(header))
    for label, n, h, summary, steps, per_step, rss_kb in rows:
        values = [label, str(n), f"{1e3 * h:.3f}", summary["material_particles_final"],
                  summary["mesh_nodes_final"], summary["cells_final"], str(steps)]
        values += [f"{per_step.get(p, 0.):.2f}" for p in phases]
        values += [f"{per_step['total']:.2f}", f"{rss_kb / 1024:.0f}"]
        lines.append("| " + " | ".join(values) + " |")
    lines += ["", "Counts are at the end of the run; mesh nodes are the material and wall "
              "particles in the mesh (3 DoFs each with P1-P1). One Picard iteration per "
              "step (Newtonian). The total includes everything the program does "
              "(scene set-up, measures, CSV output).", ""]
    for label in VARIANTS:
        sel = [r for r in rows if r[0] == label]
        if len(sel) >= 2:
            (_, _, _, s0, _, p0, _), (_, _, _, s1, _, p1, _) = sel[0], sel[-1]
            exponent = math.log(p1["total"] / p0["total"]) / \
                math.log(float(s1["mesh_nodes_final"]) / float(s0["mesh_nodes_final"]))
            lines.append(f"- {label}: cost per step grows like N^{exponent:.2f} "
                         "(N = mesh nodes, between the two sizes).")
    lines += ["", "Wall times on this shared 2-core VM drift between runs by up to about 30% "
              "(all phases alike, over minutes), hence the fastest of several runs. Compare "
              "phases within one table, and rerun before concluding on a few per cent. "
              "`valgrind --tool=callgrind` gives repeatable instruction counts for such "
              "comparisons.", ""]
    lines += koshizuka
    lines += column
    lines += ["", "Notes on what was tried, and the column collapse timings: "
              "`doc/benchmark_notes.md`.", ""]
    with open(args.output, "w") as f:
        f.write("\n".join(lines))
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
