"""Speed of ``rover-sim fit`` (a script, not a test): a 50-row, 5-parameter fit.

    python benchmarks/bench_fit.py [--repeats N] [--weights std|scale]

Synthetic data, made by the same law (the Bekker steady state) from a known soil: 50 conditions
(5 loads × 10 slips from −0.5 to 0.8, wheel r = 0.1 m, b = 0.08 m), drawbar pull, sinkage and
torque with 2 % Gaussian noise and its σ in the ``_std`` columns; fitted: k_φ, φ, K, n, c from a
start away from the truth (``rover_sim.fit.fit``, as the CLI calls it).  Prints the machine, the
load average, then per repeat the wall time, solver evaluations and the parameters against the
truth.  Target (issue 15): under 30 s on this project's machine.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from machine import cpu_model, versions  # noqa: E402

from contact_laws.soil import get_soil  # noqa: E402
from rover_sim import fit as F  # noqa: E402
from rover_sim.conditions import predict, read_conditions  # noqa: E402

TRUTH = dataclasses.replace(get_soil("dry_sand"), n=1.0, k_c=0.0, k_phi=2.0e6, cohesion=500.0,
                            friction_angle=math.radians(31.0), K=0.012)
START = dataclasses.replace(TRUTH, n=1.1, k_phi=1.53e6, cohesion=1040.0,
                            friction_angle=math.radians(28.0), K=0.025)
NAMES = "k_phi,phi,K,n,cohesion"


def make_data(directory: str, seed: int = 1) -> str:
    head = "id,radius_m,width_m,load_N,slip,slip_angle_deg"
    rows = [(f"r{k}", W, s) for k, (W, s) in enumerate(
        (W, s) for W in (30.0, 40.0, 50.0, 60.0, 70.0) for s in np.linspace(-0.5, 0.8, 10))]
    plain = os.path.join(directory, "plain.csv")
    with open(plain, "w") as fh:
        fh.write(head + "\n" + "".join(f"{i},0.1,0.08,{W},{s:.6f},0\n" for i, W, s in rows))
    c = read_conditions(plain)
    p = predict(c, TRUTH)
    rng = np.random.default_rng(seed)
    qs = ("drawbar_pull_N", "sinkage_m", "torque_Nm")
    path = os.path.join(directory, "bench50.csv")
    with open(path, "w") as fh:
        fh.write(head + "," + ",".join(f"{q},{q}_std" for q in qs) + "\n")
        for i, (rid, W, s) in enumerate(rows):
            cells = []
            for q in qs:
                sd = 0.02 * abs(p[q][i]) + (1e-5 if q == "sinkage_m" else 0.002 * W)
                cells += [f"{p[q][i] + rng.normal() * sd:.12g}", f"{sd:.6g}"]
            fh.write(f"{rid},0.1,0.08,{W},{s:.6f},0," + ",".join(cells) + "\n")
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--weights", default="std", choices=("std", "scale"))
    a = ap.parse_args(argv)
    print(f"machine: {cpu_model()}, {os.cpu_count()} CPUs; {versions()}")
    print(f"load average: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with tempfile.TemporaryDirectory() as d:
        cond = read_conditions(make_data(d))
        specs = F.parse_params(NAMES, START)
        t0 = time.perf_counter()
        predict(cond, START)                       # first call: compile or load the kernels
        print(f"first prediction (kernel compile/load): {time.perf_counter() - t0:.2f} s")
        t0 = time.perf_counter()
        for _ in range(5):
            predict(cond, START)
        print(f"one prediction of the 50 rows: {(time.perf_counter() - t0) / 5 * 1e3:.1f} ms")
        times = []
        for k in range(a.repeats):
            t0 = time.perf_counter()
            res = F.fit(cond, START, specs, weights=a.weights)
            times.append(time.perf_counter() - t0)
            err = ", ".join(f"{s.name} {res.values[s.name]:.4g} (true {s.from_soil(TRUTH):.4g}, "
                            f"σ {res.sigma[s.name]:.2g})" for s in specs)
            print(f"repeat {k + 1}: {times[-1]:.2f} s, {res.nfev} evaluations; {err}")
    print(f"50-row 5-parameter fit: median {statistics.median(times):.2f} s, max {max(times):.2f} s "
          f"(target < 30 s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
