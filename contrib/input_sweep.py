#!/usr/bin/python3
"""Every parameter at values outside or at the edge of its range; writes doc/input_sweep.md.

Each entry that `step-pfem --print-parameters` declares (but Output/Directory)
is set, one at a time, on the coarse KCl test-1 column of
contrib/extreme_cases.py (with the law whose subsection holds the entry),
run for at most 20 steps: numbers to 0, -1,
1e-300, 1e300, nan, inf and -inf; booleans to "maybe"; text and selections
to "", "zzz" and 1e300. Each run must end in one of three ways:
  rejected  exit 1, one line on stderr that names the entry;
  stopped   exit 3, one line "numerical failure: step N at t = ...";
  ran       exit 0, finite results.
Anything else (a crash, a hang, NaN in the results, several lines, a
rejection that does not name the entry) is a failure: the table lists it
and the script exits 1.

Usage: contrib/input_sweep.py [--jobs N] [--build DIR] [--out DIR]
                              [--timeout SECONDS] [--table FILE]
"""
import argparse
import concurrent.futures
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import extreme_cases  # noqa: E402
from benchmark import machine  # noqa: E402
from validate_columns import parse_parameters, write_document  # noqa: E402

ROOT = extreme_cases.ROOT
STEPS = "Time stepping/Maximum steps=20"


def declared_entries(binary):
    """{Section/Entry: default} of every entry, from --print-parameters."""
    text = subprocess.run([binary, "--print-parameters"], capture_output=True, text=True,
                          check=True).stdout
    return parse_parameters(text.splitlines())


def sweep_values(default):
    try:
        float(default)
        return ["0", "-1", "1e-300", "1e300", "nan", "inf", "-inf"]
    except ValueError:
        return ["maybe"] if default in ("true", "false") else ["", "zzz", "1e300"]


# A law's own entries are only read when the scene uses that law.
LAWS = {"Newtonian": "newtonian", "Flow formulation": "flow formulation",
        "Strain-rate dependent": "strain-rate dependent", "mu(I)": "mu(I)",
        "Bingham": "bingham"}


def law_of(entry):
    """The Material/Rheology setting under which entry is read, if any."""
    parts = entry.split("/")
    if len(parts) == 3 and parts[0] == "Material" and parts[1] in LAWS:
        return ["Material/Rheology=" + LAWS[parts[1]]]
    return []


def classify(entry, row):
    """rejected, stopped or ran; anything else is FAILED (with the reason)."""
    outcome = row["outcome"]
    one_line = row.get("stderr_lines", 0) <= 1
    if row.get("exit") == 1 and one_line and entry.split("/")[-1] in outcome:
        return "rejected", outcome.split("): ", 1)[-1]
    if outcome.startswith("stopped: ") and one_line:
        return "stopped", outcome[len("stopped: "):]
    if outcome == "ran to its end" and one_line:
        return "ran", ""
    return "FAILED", outcome


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=os.cpu_count())
    parser.add_argument("--build", default=os.path.join(ROOT, "build"))
    parser.add_argument("--out", default=os.path.join(ROOT, "runs", "input_sweep"))
    parser.add_argument("--timeout", type=float, default=300)
    parser.add_argument("--table", default=os.path.join(ROOT, "doc", "input_sweep.md"))
    args = parser.parse_args()
    binary = os.path.join(args.build, "step-pfem")

    runs = [(entry, value) for entry, default in declared_entries(binary).items()
            if entry != "Output/Directory" for value in sweep_values(default)]

    def run(index_and_run):
        index, (entry, value) = index_and_run
        case = ("run_%03d" % index, "", [STEPS] + law_of(entry) + ["%s=%s" % (entry, value)])
        return classify(entry, extreme_cases.run_case(binary, args.out, args.timeout, case))

    with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
        results = list(pool.map(run, enumerate(runs)))

    by_entry = {}
    for (entry, value), (outcome, message) in zip(runs, results):
        by_entry.setdefault(entry, []).append((value, outcome, message))
    counts = {o: sum(r[0] == o for r in results) for o in ("rejected", "stopped", "ran", "FAILED")}
    lines = ["# Input sweep", "",
             "Every entry of the parameter file, one at a time, at values outside or at the "
             "edge of its range, on the coarse KCl test-1 column of `contrib/extreme_cases.py` "
             "(h = 5 mm; an entry of a law's subsection with that law), at most 20 steps. "
             "Written by `contrib/input_sweep.py`. Machine: %s." % machine(), "",
             "%d runs: %d rejected (exit 1, one line naming the entry), %d stopped (exit 3, "
             "one line with the step and time), %d ran (finite results), %d failed."
             % (len(runs), counts["rejected"], counts["stopped"], counts["ran"],
                counts["FAILED"]), "",
             "| entry | rejected | ran | stopped, with the message |", "|---|---|---|---|"]
    for entry, rows in by_entry.items():
        def values(outcome):
            return ", ".join("`%s`" % v if v else '`""`' for v, o, _ in rows if o == outcome)
        stops = "; ".join("`%s`: %s" % (v, m.replace("|", "\\|")) for v, o, m in rows
                          if o in ("stopped", "FAILED"))
        lines.append("| %s | %s | %s | %s |" % (entry, values("rejected"), values("ran"), stops))
    write_document(lines, args.table)
    failed = [(r, res) for r, res in zip(runs, results) if res[0] == "FAILED"]
    for (entry, value), (_, message) in failed:
        print("FAILED: %s = %r: %s" % (entry, value, message))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
