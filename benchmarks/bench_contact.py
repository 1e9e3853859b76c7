"""Speed of the wheel–terrain contact geometry against Pinocchio's dynamics (a script, not a test).

    python benchmarks/bench_contact.py [--rover rocker_bogie] [--repeats 300] [--number 200]

Prints the machine, then for the rover on Flat and Slope terrain the microseconds per
``WheelContact.compute`` (all contact quantities of every wheel): the compiled kernel with q into a
``ContactData`` made once (``out=cd``, the run loop's call: placements from its own forward
kinematics, every field written in place), the same without ``out`` (a new ``ContactData``:
a buffer and its 14 views, per call), and the compiled kernel without q (placements read from ``data.oMi``); then Pinocchio's ``crba``, ``nonLinearEffects``, both in one call site and
``computeAllTerms`` at the same state.  Each figure is over ``--repeats`` runs of ``--number``
calls: median and min of the per-call wall time, and min of the per-call thread CPU time (less
sensitive to other processes on the machine).  The ratio column divides by crba + nle, the sum
of the two calls timed separately (the smaller reference: the pair in one lambda adds a tuple).

Then the target ratio in ``--rounds`` alternating rounds (this VM's speed drifts by tens of
per cent within minutes): each round times ``compute(..., out=cd)``, ``crba`` and
``nonLinearEffects`` back to back, and the ratio is of that round's figures; median and worst.
Then where the in-place call's time goes: the kernel's arithmetic (timed by a compiled loop that
calls it 1000 times, so no dispatch), the forward kinematics alone the same way, and Numba's
dispatch (a no-op kernel with the same six arguments).  Last, the first call of the compiled path in a new process, with Numba's cache empty
(compilation) and with it filled (loading the machine code).

Issue 3's target: all contact quantities of the six rocker–bogie wheels well under the cost of
one crba + nonLinearEffects call.
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from contact_laws import _jit  # noqa: E402
from machine import machine_block  # noqa: E402  (benchmarks/machine.py)
from rover_sim.contact import WheelContact  # noqa: E402
from rover_sim.model import load_rover  # noqa: E402
from rover_sim.simulate import place_on_terrain  # noqa: E402
from rover_sim.terrain import Flat, Slope  # noqa: E402

TERRAINS = {"flat": Flat(0.0), "slope": Slope(math.radians(15), math.radians(30), 0.0)}

# the first compiled call in a fresh process; prints seconds
_FIRST_CALL = """
import time, sys
t0 = time.perf_counter()
sys.path.insert(0, {root!r})
from rover_sim.contact import WheelContact
from rover_sim.model import load_rover
from rover_sim.terrain import Flat
m = load_rover({urdf!r}); d = m.create_data(); q = m.neutral(); v = q[:m.nv] * 0.0
d.compute(q, v)
wc = WheelContact(m, Flat())
t1 = time.perf_counter()
wc.compute(d, v, q)
wc.compute(d, v)
print(time.perf_counter() - t1, t1 - t0)
"""


def timed(f, repeats: int, number: int) -> tuple[float, float, float]:
    """(median, min) wall time per call and min thread CPU time per call, seconds."""
    for _ in range(number):
        f()
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.thread_time()
        for _ in range(number):
            f()
        wall.append((time.perf_counter() - t0) / number)
        cpu.append((time.thread_time() - c0) / number)
    return statistics.median(wall), min(wall), min(cpu)


def alternating(wc, cd, data, q, v, pm, pd, rounds: int, number: int) -> list[float]:
    """Per round, the best of 20 runs of ``number`` calls of each of compute(out=cd), crba and
    nonLinearEffects, timed back to back; returns compute ÷ (crba + nle) of every round."""
    calls = (lambda: wc.compute(data, v, q, cd), lambda: pin.crba(pm, pd, q),
             lambda: pin.nonLinearEffects(pm, pd, q, v))
    ratios = []
    for _ in range(rounds):
        best = []
        for f in calls:
            runs = []
            for _ in range(20):
                t0 = time.perf_counter()
                for _ in range(number):
                    f()
                runs.append(time.perf_counter() - t0)
            best.append(min(runs))
        ratios.append(best[0] / (best[1] + best[2]))
    data.compute(q, v)  # crba/nle leave data.J as it was; this keeps the state explicit
    return ratios


def breakdown(wc, cd, data, q, v, repeats: int) -> dict[str, float]:
    """µs per call: the kernel's arithmetic, the forward kinematics alone, Numba's dispatch of
    the kernel's six arguments, and the whole in-place ``compute``."""
    from numba import njit

    from rover_sim import contact as C
    from rover_sim._fk import N_FLOAT, N_INT, fk_placements

    @njit(cache=False)
    def kernel_loop(q, v, J, ti, tf, raw):
        s = 0.0
        for _ in range(1000):
            s += C._contact_q_plane(q, v, J, ti, tf, raw)
        return s

    @njit(cache=False)
    def fk_loop(q, ti, tf):
        nc = ti[0, 0]
        s = 0.0
        for _ in range(1000):
            M = np.empty((nc, 3, 4))
            fk_placements(q, ti[1:1 + nc, :N_INT], tf[:nc, :N_FLOAT], M)
            s += M[0, 0, 0]
        return s

    @njit(cache=False)
    def noop(q, v, J, ti, tf, raw):
        return 0.0

    J, ti, tf, raw = data.pin_data.J, wc._ti, wc._tf, cd._raw
    loops = {"arithmetic": lambda: kernel_loop(q, v, J, ti, tf, raw),
             "forward kinematics": lambda: fk_loop(q, ti, tf)}
    out = {k: timed(f, repeats, 1)[1] * 1e3 for k, f in loops.items()}  # 1000 calls: s → µs
    out["dispatch (no-op, 6 arguments)"] = timed(lambda: noop(q, v, J, ti, tf, raw), repeats, 2000)[1] * 1e6
    out["compute(data, v, q, out=cd)"] = timed(lambda: wc.compute(data, v, q, cd), repeats, 2000)[1] * 1e6
    return out


def first_call(urdf: str, cache_dir: str) -> tuple[float, float]:
    """(first compute calls, imports + model) in seconds, in a new process using ``cache_dir``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", _FIRST_CALL.format(root=str(ROOT), urdf=urdf)],
                         env=env, capture_output=True, text=True, check=True).stdout.split()
    return float(out[0]), float(out[1])


def driving_state(model, terrain, rng):
    """The rover placed on the terrain with its wheels 5 mm in, moving and turning a little."""
    q = place_on_terrain(model, terrain, 0.3, -0.2, 0.4, sink=0.005)
    v = rng.normal(0.0, 0.05, model.nv)
    for w in model.wheels:
        v[w.iv] = 2.0 + 0.1 * rng.normal()
    return q, v


def row(label: str, t: tuple[float, float, float], ref: float | None = None) -> str:
    """One table line in µs; the ratio is of medians, to ``ref`` (s)."""
    med, lo, cpu = (x * 1e6 for x in t)
    ratio = f"{t[0] / ref:10.2f}" if ref else " " * 10
    return f"   {label:44s} {med:9.2f} {lo:8.2f} {cpu:8.2f} {ratio}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rover", default="rocker_bogie", help="URDF stem in models/urdf")
    ap.add_argument("--repeats", type=int, default=300, help="timed runs per figure")
    ap.add_argument("--number", type=int, default=200, help="calls per timed run")
    ap.add_argument("--rounds", type=int, default=15, help="alternating rounds for the ratio")
    ap.add_argument("--no-compile", action="store_true", help="skip the first-call measurements")
    args = ap.parse_args(argv)
    print(machine_block())
    urdf = str(ROOT / "models" / "urdf" / f"{args.rover}.urdf")
    model = load_rover(urdf)
    pm = model.pin_model
    data = model.create_data()
    rng = np.random.default_rng(0)
    print(f"\nrover {args.rover}: nv {model.nv}, {pm.njoints - 1} joints, {model.nw} wheels; "
          f"Numba {'enabled' if _jit.ENABLED else 'DISABLED (ROVER_SIM_JIT=0): the kernels run interpreted'}; "
          f"{args.repeats} runs × {args.number} calls")
    head = f"   {'':44s} {'median µs':>9s} {'min µs':>8s} {'CPU µs':>8s} {'÷ crba+nle':>10s}"
    for tname, terrain in TERRAINS.items():
        q, v = driving_state(model, terrain, rng)
        data.compute(q, v)
        wc = WheelContact(model, terrain)
        cd = wc.create_data()
        cs = wc.compute(data, v, q, out=cd)
        pd = data.pin_data
        crba = timed(lambda: pin.crba(pm, pd, q), args.repeats, args.number)
        nle = timed(lambda: pin.nonLinearEffects(pm, pd, q, v), args.repeats, args.number)
        both = timed(lambda: (pin.crba(pm, pd, q), pin.nonLinearEffects(pm, pd, q, v)),
                     args.repeats, args.number)
        cat = timed(lambda: pin.computeAllTerms(pm, pd, q, v), args.repeats, args.number)
        data.compute(q, v)  # the contact calls read data.J of this state
        ref = crba[0] + nle[0]
        print(f"\nterrain {tname} ({type(terrain).__name__}), {int(cs.in_contact.sum())} of "
              f"{model.nw} wheels in contact")
        print(head)
        print(row("compute(data, v, q, out=cd) compiled", timed(
            lambda: wc.compute(data, v, q, cd), args.repeats, args.number), ref))
        print(row("compute(data, v, q) compiled, new ContactData", timed(
            lambda: wc.compute(data, v, q), args.repeats, args.number), ref))
        print(row("compute(data, v, out=cd) compiled, oMi", timed(
            lambda: wc.compute(data, v, None, cd), args.repeats, args.number), ref))
        print(row("pin.crba", crba, ref))
        print(row("pin.nonLinearEffects", nle, ref))
        print(f"   {'pin.crba + pin.nonLinearEffects (sum)':44s} {ref * 1e6:9.2f}")
        print(row("pin.crba, pin.nonLinearEffects in one lambda", both, ref))
        print(row("pin.computeAllTerms", cat, ref))
        if tname == "flat":
            ratios = alternating(wc, cd, data, q, v, pm, pd, args.rounds, args.number)
            parts = breakdown(wc, cd, data, q, v, max(20, args.repeats // 10)) if _jit.ENABLED else {}
    print(f"\n   flat, {args.rounds} alternating rounds of {args.number} calls × 20: "
          f"compute(data, v, q, out=cd) ÷ (crba + nle) median {statistics.median(ratios):.2f}, "
          f"worst {max(ratios):.2f}")
    print("   target (issue 3): compute(data, v, q, out=cd) well under crba + nle")
    if parts:
        print("\n   flat, where the in-place call goes (min µs per call):")
        for k, x in parts.items():
            print(f"     {k:44s} {x:7.2f}")
    if _jit.ENABLED and not args.no_compile:
        with tempfile.TemporaryDirectory() as cache:
            cold, imp = first_call(urdf, cache)
            warm, _ = first_call(urdf, cache)
        print(f"\nfirst compiled calls in a new process (compute with q, then without q): "
              f"{cold:.2f} s with Numba's cache empty (compilation), {warm * 1e3:.1f} ms with it "
              f"filled; imports + model load {imp:.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
