#!/usr/bin/python3
"""Order of the time discretisation, observed: the column of
column_collapse_coarse.prm (h = 5 mm) on its first mesh (no remesh: Remesh
interval beyond the end), with a PSPG time scale fixed at 4e-4 s, to
t/tau_c = 0.25 at dt_max = 4e-4, 2e-4, 1e-4 and 5e-5 s, for two laws:
  - a Newtonian fluid (1 Pa s);
  - the flow formulation with a minimum strain rate of 10 1/s, above most
    of the column's strain rates, so that the law is smooth on the scale
    of the flow.
For each, the particles' RMS distance between the final positions of two
successive runs must halve with each halving of the step: backward Euler
in the velocity and the particle update, order 1 (measured 1.00, 1.00 and
1.00, 0.98; doc/results.md, "Orders in the time step"). With the default
time scale (tau from dt itself) the Newtonian runs and one at 2.5e-5 s give
0.67, 0.34 and 0.08: tau's change with dt hides the order. With the
scenes' minimum strain rate (1e-3 1/s) the flow formulation has no order
in this range of steps (doc/results.md, "Why the granular laws show no
order").
Usage: time_step_order.py STEP_PFEM SCENE.prm (in an empty directory)."""
import os
import subprocess
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "contrib"))
import convergence_orders  # noqa: E402
import mesh_study  # noqa: E402

STEPS = ["4e-4", "2e-4", "1e-4", "5e-5"]
SPACING = 5e-3
LAWS = {"newtonian": ["Material/Rheology=newtonian", "Material/Newtonian/Viscosity=1"],
        "flow_formulation_regularised": [
            "Material/Rheology=flow formulation",
            "Material/Viscosity regularisation/Minimum strain rate=10"]}


def run(binary, scene, law, dt):
    directory = "%s_dt_%s" % (law, dt)
    entries = LAWS[law] + ["Remeshing/Remesh interval=1",
                           "Remeshing/Remesh displacement=0",
                           "Flow solver/PSPG time scale=4e-4",
                           "Scene/Normalised end time=0.25",
                           "Time stepping/Maximum time step=" + dt,
                           "Checks/Bounds=",
                           "Output/Directory=" + directory]
    command = [binary, scene, "--quiet", "--overwrite"]
    for entry in entries:
        command += ["--set", entry]
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    return directory


def orders_of(binary, scene, law):
    runs = [run(binary, scene, law, dt) for dt in STEPS]
    distances = []
    for coarse, fine in zip(runs, runs[1:]):
        distance, matched = mesh_study.particle_difference(fine, coarse, SPACING)
        distances.append(distance)
        print("%s -> %s: %d particles, RMS distance %.3g m" % (coarse, fine, matched, distance))
    orders = convergence_orders.difference_orders(distances, 2)
    print("%s: observed orders %s" % (law, ", ".join("%.2f" % p for p in orders)))
    return orders


def main():
    binary, scene = sys.argv[1], sys.argv[2]
    failed = [law for law in LAWS
              if not all(0.9 <= p <= 1.1 for p in orders_of(binary, scene, law))]
    if not failed:
        print("time step order: first, as expected")
        return 0
    print("time step order: not within [0.9, 1.1] for " + ", ".join(failed))
    return 1


if __name__ == "__main__":
    sys.exit(main())
