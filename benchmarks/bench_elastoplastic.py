"""Cost of one step (evaluate + advance) of the elastoplastic law for six wheels (its kernels).

    PYTHONPATH=. python benchmarks/bench_elastoplastic.py [--steps N] [--repeat R] [--no-compile]
                                                          [--whole-step]

1. Synthetic: six wheels rolling at 0.2 m/s and 30 % slip on dry sand, sunk 35 mm, a slow vertical
   oscillation so that the state keeps changing (loading, unloading, remoulding), h = 1 ms; the
   ``bekker`` law on the same problems for reference.
2. Recorded: the ContactProblems of a real run (rocker–bogie, scenarios/rocker_bogie_flat_sand.toml
   with ``--law elastoplastic``, t = 1.6–2.2 s: driving at full wheel speed, 22–26 mm sinkage;
   the state ``run_benchmarks.bench_step`` times), replayed open loop.
3. Numba compile time of the two kernels: the first evaluate + advance in a fresh process with an
   empty cache (``NUMBA_CACHE_DIR`` a new temporary directory), and with the cache written by it.
4. ``--whole-step``: the whole simulator step of that scenario (``run_benchmarks.bench_step``),
   with the law phase from the integrator's timing hook, compiled and with ``ROVER_SIM_JIT=0``
   (the same kernels interpreted: ~20× slower for this law, so a tenth of the steps, one repeat).

Times are per step: the minimum over R repeats of the mean over N steps, wall clock and thread CPU
time (less sensitive to other processes; the machine is shared, so the load is printed).  The law
has one implementation, its kernels: sections 1–2 time them compiled (``contact_laws._jit``), or
interpreted when run with ``ROVER_SIM_JIT=0`` (the header says which).  Never a timed assertion in
the tests (DESIGN §2).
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
from contact_laws.base import ContactProblem  # noqa: E402
from contact_laws.kinematics import slip_ratio  # noqa: E402
from contact_laws.soil import get_soil  # noqa: E402

from machine import load, machine_block  # noqa: E402  (benchmarks/machine.py)

FLAT = ROOT / "scenarios" / "rocker_bogie_flat_sand.toml"


def problem(k: int, h: float, nw: int = 6) -> ContactProblem:
    r, b = np.full(nw, 0.15), np.full(nw, 0.10)
    v_x = np.full(nw, 0.2)
    omega = v_x / (r * 0.7)
    z = 0.035 + 0.0005 * np.sin(2 * np.pi * 2.0 * k * h + np.arange(nw))
    v_z = -0.0005 * 2 * np.pi * 2.0 * np.cos(2 * np.pi * 2.0 * k * h + np.arange(nw))
    u_c = np.column_stack([v_x - r * omega, np.zeros(nw), v_z, np.zeros(nw), omega, np.zeros(nw)])
    return ContactProblem(h=h, t=k * h, r=r, b=b, z=z, in_contact=np.ones(nw, bool), u_c=u_c,
                          omega=omega, v_x=v_x, v_y=np.zeros(nw), v_z=v_z,
                          slip=slip_ratio(v_x, r * omega), slip_angle=np.zeros(nw))


def record_run(t_from: float = 1.6, t_to: float = 2.2):
    """The law, its state at ``t_from`` and the (problem, u_next) of every step to ``t_to``."""
    from rover_sim.scenario import build, load_scenario
    from rover_sim.testing import record_law

    run = build(load_scenario(FLAT, [f"sim.duration={t_to}"], law="elastoplastic"))
    records = record_law(run.sim, run.q0, run.v0, t_to, 1, t_from)
    return run.sim.law, records[0][1], [(p, u_next) for p, _, u_next, _ in records]


def time_chain(law, start, steps, repeat: int) -> tuple[float, float]:
    """(wall, thread CPU) seconds per step of evaluate + advance along ``steps`` from ``start``."""
    ev, adv = law.evaluate, law.advance
    wall, cpu = [], []
    for _ in range(repeat):
        state = start
        w0, c0 = time.perf_counter(), time.thread_time()
        for P, u in steps:
            out = ev(P, state)
            state = adv(P, state, u, out.lam_w)
        cpu.append((time.thread_time() - c0) / len(steps))
        wall.append((time.perf_counter() - w0) / len(steps))
    return min(wall), min(cpu)


def synthetic(law_name: str, steps: int):
    law = make_law(law_name, {}, get_soil("dry_sand"))
    problems = [problem(k, 1e-3) for k in range(steps + 50)]
    state = law.initial_state(6)
    for P in problems[:50]:                      # warm-up: first contact, caches, compilation
        state = law.advance(P, state, P.u_c, law.evaluate(P, state).lam_w)
    return law, state, [(P, P.u_c) for P in problems[50:]]


_COLD = """
import time
t0 = time.perf_counter()
import numpy as np
from contact_laws import make_law
from contact_laws.base import ContactProblem
t1 = time.perf_counter()
from contact_laws.soil import get_soil
law = make_law("elastoplastic", {}, get_soil("dry_sand"))
nw, r = 6, np.full(6, 0.15)
omega = np.full(nw, 2.0)
u_c = np.column_stack([0.2 - r * omega, np.zeros(nw), np.full(nw, -0.01), np.zeros(nw), omega,
                       np.zeros(nw)])
P = ContactProblem(h=1e-3, t=0.0, r=r, b=np.full(nw, 0.1), z=np.full(nw, 0.03),
                   in_contact=np.ones(nw, bool), u_c=u_c, omega=omega, v_x=np.full(nw, 0.2),
                   v_y=np.zeros(nw), v_z=np.full(nw, -0.01), slip=np.full(nw, 0.3),
                   slip_angle=np.zeros(nw))
S = law.initial_state(nw)
t2 = time.perf_counter()
o = law.evaluate(P, S)
t3 = time.perf_counter()
law.advance(P, S, P.u_c, o.lam_w)
t4 = time.perf_counter()
print(f"{t1 - t0:.3f} {t3 - t2:.3f} {t4 - t3:.3f}")
"""


def compile_times() -> list[tuple[str, str]]:
    """Import, first evaluate, first advance [s] in fresh processes: empty cache, then warm."""
    out = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(ROOT))
        for what in ("cold cache", "warm cache"):
            res = subprocess.run([sys.executable, "-c", _COLD], env=env, cwd=ROOT,
                                 capture_output=True, text=True, check=True)
            out.append((what, res.stdout.strip()))
    return out


def whole_step(steps: int, repeat: int) -> list[tuple[str, dict]]:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from run_benchmarks import bench_step

    rows = [("compiled (default)", bench_step("rocker_bogie", "elastoplastic", steps, repeat))]
    code = ("import sys, json; sys.path.insert(0, 'benchmarks'); from run_benchmarks import bench_step; "
            f"print(json.dumps(bench_step('rocker_bogie', 'elastoplastic', {max(steps // 10, 20)}, 1)))")
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         env=dict(os.environ, ROVER_SIM_JIT="0", PYTHONPATH=str(ROOT)), check=True)
    import json
    rows.append(("ROVER_SIM_JIT=0 (interp.)", json.loads(res.stdout.strip().splitlines()[-1])))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-compile", action="store_true", help="skip the compile-time section")
    ap.add_argument("--whole-step", action="store_true", help="also time the whole simulator step")
    a = ap.parse_args()
    print(machine_block())
    mode = "compiled" if _jit.ENABLED else "interpreted (ROVER_SIM_JIT=0)"
    print(f"\nkernels: {mode}")
    print(f"\n1. synthetic six wheels, evaluate + advance per step (min of {a.repeat} × {a.steps}):")
    print("                              wall µs   CPU µs")
    rows = {}
    for name in ("bekker", "elastoplastic"):
        law, state, steps = synthetic(name, a.steps)
        rows[name] = time_chain(law, state, steps, a.repeat)
        print(f"  {name:26s} {rows[name][0] * 1e6:8.1f} {rows[name][1] * 1e6:8.1f}")
    print(f"  elastoplastic / bekker: ×{rows['elastoplastic'][1] / rows['bekker'][1]:.1f} (CPU time); "
          f"{load()}")

    print("\n2. recorded rocker–bogie run (flat sand, t = 1.6–2.2 s, 600 steps), evaluate + advance:")
    law, start, steps = record_run()
    w_j, c_j = time_chain(law, start, steps, a.repeat)
    print(f"  elastoplastic {w_j * 1e6:8.1f} µs wall {c_j * 1e6:8.1f} µs CPU; {load()}")

    if not a.no_compile:
        print("\n3. fresh process: import, first evaluate, first advance [s]")
        for what, line in compile_times():
            imp, ev, adv = line.split()
            print(f"  {what:11s} import {imp} s   first evaluate {ev} s   first advance {adv} s")

    if a.whole_step:
        print(f"\n4. whole step, rocker–bogie flat sand, elastoplastic (bench_step, {a.steps} steps "
              f"× {a.repeat}; split from the timing hook):")
        for label, r in whole_step(a.steps, a.repeat):
            sp = r["split"] or {}
            print(f"  {label:26s} {r['us']:7.1f} µs/step (min {r['us_min']:.1f}, CPU "
                  f"{r['cpu_us']:.1f})  RTF {r['rtf']:5.2f}  law {sp.get('law', float('nan')):6.1f} µs"
                  f"  dynamics {sp.get('dynamics', float('nan')):5.1f} contact "
                  f"{sp.get('contact', float('nan')):5.1f} solve {sp.get('solve', float('nan')):5.1f}"
                  f"  (load {r['load']:.2f})")


if __name__ == "__main__":
    main()
