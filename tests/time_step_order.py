#!/usr/bin/python3
"""Order of the time discretisation, observed: the column of
column_collapse_coarse.prm (h = 5 mm) as a Newtonian fluid (1 Pa s), on its
first mesh (no remesh: Remesh interval beyond the end), with a PSPG time
scale fixed at 4e-4 s, to t/tau_c = 0.25 at dt_max = 4e-4, 2e-4, 1e-4 and
5e-5 s. The particles' RMS distance between the final positions of two
successive runs must halve with each halving of the step: backward Euler
in the velocity and the particle update, order 1 (measured 1.00 and 1.00,
doc/results.md, "Orders in the time step"). With the default time scale
(tau from dt itself) the same runs and one at 2.5e-5 s give 0.67, 0.34
and 0.08: tau's change with dt hides the order.
Usage: time_step_order.py STEP_PFEM SCENE.prm (in an empty directory)."""
import math
import os
import subprocess
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "contrib"))
import mesh_study  # noqa: E402

STEPS = ["4e-4", "2e-4", "1e-4", "5e-5"]
SPACING = 5e-3


def run(binary, scene, dt):
    directory = "dt_" + dt
    subprocess.run([binary, scene, "--quiet", "--overwrite",
                    "--set", "Output/Directory=" + directory,
                    "--set", "Material/Rheology=newtonian",
                    "--set", "Material/Newtonian/Viscosity=1",
                    "--set", "Remeshing/Remesh interval=1",
                    "--set", "Remeshing/Remesh displacement=0",
                    "--set", "Flow solver/PSPG time scale=4e-4",
                    "--set", "Scene/Normalised end time=0.25",
                    "--set", "Time stepping/Maximum time step=" + dt,
                    "--set", "Checks/Bounds="],
                   check=True, stdout=subprocess.DEVNULL)
    return directory


def main():
    binary, scene = sys.argv[1], sys.argv[2]
    runs = [run(binary, scene, dt) for dt in STEPS]
    distances = []
    for coarse, fine in zip(runs, runs[1:]):
        distance, matched = mesh_study.particle_difference(fine, coarse, SPACING)
        distances.append(distance)
        print("%s -> %s: %d particles, RMS distance %.3g m" % (coarse, fine, matched, distance))
    orders = [math.log(a / b) / math.log(2) for a, b in zip(distances, distances[1:])]
    print("observed orders: " + ", ".join("%.2f" % p for p in orders))
    if all(0.9 <= p <= 1.1 for p in orders):
        print("time step order: first, as expected")
        return 0
    print("time step order: not within [0.9, 1.1]")
    return 1


if __name__ == "__main__":
    sys.exit(main())
