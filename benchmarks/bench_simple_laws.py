"""Speed of the simple laws' kernels (``ideal_rolling``, ``visco_elastic``, ``coulomb``).

    python benchmarks/bench_simple_laws.py [--repeats N] [--no-compile-time]

A script that prints; nothing asserts a time.  For each rover × law it runs the scenario with
that law for a few seconds of simulated time and records every 10th step's contact problem, the
law's state, ``u_next`` and the applied wrench (the step's Delassus operator and free velocity
frozen into the problem, so ``coulomb``'s figures exclude the W build, which is the
integrator's).  Then it times ``evaluate`` + ``advance`` (the compiled kernels) over all recorded
steps: µs per call, mean over the recorded steps, best of ``--repeats`` passes, wall clock and
thread CPU time.  For ``coulomb`` also the linear solves per step and the share of steps the
Gauss–Seidel fallback finishes (``Coulomb.active_set``).  Last, the first-call compile time of
the kernels in a fresh process with an empty Numba cache, and the load time from that cache.

Rovers: ``rocker_bogie`` (scenarios/rocker_bogie_flat_sand.toml: settling, then the wheels
servoed to 0.8 rad/s) and ``four_wheel`` (four_wheel_skid_turn.toml: skid turn, sliding wheels),
the law replacing the scenario's with its default parameters.  Targets (issue 8 and the task):
``coulomb`` evaluate + advance ≤ ~10 µs for six wheels, the others ≤ ~5 µs.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from contact_laws import _jit, make_law  # noqa: E402
from rover_sim.scenario import build, load_scenario  # noqa: E402
from rover_sim.testing import record_law  # noqa: E402

from machine import machine_block  # noqa: E402  (benchmarks/machine.py)

ROVERS = {"rocker_bogie": ("scenarios/rocker_bogie_flat_sand.toml", 2.5),
          "four_wheel": ("scenarios/four_wheel_skid_turn.toml", 3.0)}   # s of simulated time
LAWS = ("ideal_rolling", "visco_elastic", "coulomb")
EVERY = 10


def record(rover: str, law: str):
    path, seconds = ROVERS[rover]
    r = build(load_scenario(ROOT / path, law=law))
    return r.sim.h, r.sim.nw, record_law(r.sim, r.q0, r.v0, seconds, EVERY)


def per_call(fn, records, repeats: int) -> tuple[float, float]:
    """(wall, thread CPU) µs per evaluate + advance: best over passes of the mean over records."""
    fn(records[:5])  # warm up (and compile, if the cache is cold)
    wall, cpu = [], []
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.thread_time()
        fn(records)
        cpu.append((time.thread_time() - c0) / len(records))
        wall.append((time.perf_counter() - w0) / len(records))
    return min(wall) * 1e6, min(cpu) * 1e6


def runner(law):
    def compiled(records):
        for p, s, u_next, lam in records:
            law.evaluate(p, s)
            law.advance(p, s, u_next, lam)

    return compiled


COMPILE_SNIPPET = r"""
import sys, time
sys.path.insert(0, {root!r})
t0 = time.perf_counter()
import numpy as np
from contact_laws import make_law
from contact_laws.simple import CoulombState
from contact_laws.base import ContactProblem, delassus_rows
t_import = time.perf_counter() - t0

class Dyn:
    def __init__(self, nw):
        self.W = np.eye(6 * nw) * 0.01
        self.u = np.zeros((nw, 6))
    def delassus(self, rows=None): return delassus_rows(self.W, rows)
    def u_free(self): return self.u

nw = 6
z = np.full(nw, 0.003)
on = np.ones(nw, bool)
u = np.zeros((nw, 6))
p = ContactProblem(h=1e-3, t=0.0, r=np.full(nw, 0.1), b=np.full(nw, 0.1), z=z, in_contact=on,
                   u_c=u, omega=z, v_x=z, v_y=z, v_z=z, slip=z, slip_angle=z, dyn=Dyn(nw), depth=z)
out = []
for name in ("coulomb", "visco_elastic", "ideal_rolling"):
    law = make_law(name)
    s = law.initial_state(nw)
    t0 = time.perf_counter()
    lam = law.evaluate(p, s).lam_w
    law.advance(p, s, u, lam)
    out.append((name, time.perf_counter() - t0))
print(repr((t_import, out)))
"""


def compile_times() -> tuple[list, list]:
    """First evaluate + advance per law in a fresh process: cold Numba cache, then warm."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, ROVER_SIM_JIT="1")
        code = COMPILE_SNIPPET.format(root=str(ROOT))
        runs = []
        for _ in range(2):
            res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                 text=True, check=True)
            runs.append(eval(res.stdout.strip().splitlines()[-1]))
    return runs[0], runs[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20, help="timed passes over the recorded steps")
    ap.add_argument("--no-compile-time", action="store_true", help="skip the cold-cache compile")
    args = ap.parse_args(argv)
    print(machine_block())
    if not _jit.ENABLED:
        print("ROVER_SIM_JIT=0: the kernels run interpreted, nothing compiled to time")
        return 1
    print(f"\nevaluate + advance per step, µs (mean over the recorded steps, best of "
          f"{args.repeats} passes); every {EVERY}th step recorded; coulomb excludes the Delassus "
          "build")
    print(f"{'rover':13s} {'law':14s} {'h':>6s} {'nw':>3s} {'steps':>5s} "
          f"{'wall':>8s} {'CPU':>7s}   coulomb: solves/step, fallback")
    for rover in ROVERS:
        for name in LAWS:
            h, nw, records = record(rover, name)
            law = make_law(name)
            jit_wall, jit_cpu = per_call(runner(law), records, args.repeats)
            extra = ""
            if name == "coulomb":
                stats = [law.active_set(p, s) for p, s, _, _ in records
                         if p.in_contact.any()]
                solves = np.mean([st[3] for st in stats])
                fallback = np.mean([st[4] for st in stats])
                extra = f"   {solves:.2f}, {100 * fallback:.1f} %"
            print(f"{rover:13s} {name:14s} {h * 1e3:4g}ms {nw:3d} {len(records):5d} "
                  f"{jit_wall:8.2f} {jit_cpu:7.2f}{extra}")
    print("targets: coulomb ≤ ~10 µs for six wheels, visco_elastic / ideal_rolling ≤ ~5 µs")
    if not args.no_compile_time:
        cold, warm = compile_times()
        print("\nfirst evaluate + advance in a fresh process (6 wheels), seconds: "
              "cold Numba cache (compiles) / warm cache (loads)")
        for (name, c), (_, w) in zip(cold[1], warm[1]):
            print(f"   {name:14s} {c:7.2f} / {w:5.3f}")
        print(f"   (import of contact_laws: {cold[0]:.2f} / {warm[0]:.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
