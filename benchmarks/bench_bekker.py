"""Speed of the Bekker / Wong–Reece law and steady-state solver (a script, not a test).

    python benchmarks/bench_bekker.py [--repeats N] [--soils dry_sand,lunar_nominal,...]

Prints the machine, then
1. microseconds for one ``BekkerLaw.evaluate`` on six wheels (forces and G), median and min of
   many repeats of the law's kernel (compiled by Numba through ``contact_laws._jit``; with
   ``ROVER_SIM_JIT=0`` the same kernel interpreted), for the default parameters,
   lateral/bulldozing variants and six rocker–bogie wheels (sizes from the URDF), the first call
   of the kernel in this process (compile, or load from Numba's cache), and ``wong_reece`` (the
   same row kernel, forces only) on the six wheels;
2. the steady-state solve for 10 slips against the oracle ``steady_state_reference`` (quad +
   brentq, tests/oracles/bekker_reference.py), side by side: times, ratio and the largest relative
   difference per output column.

Issue 15: the rocker–bogie rows with every feature switch on, their ratio to the default
(target ≤ 1.5×), also with the soil's n2 and n_β, and with the wheels creeping inside the
standstill blend (where ``shear_state`` evaluates its two extra kernel rows).

Targets (from the issues): one six-wheel evaluation ≤ 100 µs (issue 4), ≤ 20 µs compiled (the
bekker share of issue 8's 100 µs step); steady state ≥ 100× faster than the quad+root version
with the same answer to 0.1 %.  The numbers are measured on the machine the
script runs on; the load average is printed because other work on the machine moves them.
"""
from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from contact_laws import _jit, make_law  # noqa: E402
from contact_laws.base import ContactProblem  # noqa: E402
from contact_laws.base import scalars  # noqa: E402
from contact_laws.bekker import bekker_evaluate, steady_state, wong_reece  # noqa: E402
from contact_laws.kinematics import slip_angle, slip_ratio  # noqa: E402
from contact_laws.soil import get_soil  # noqa: E402


from machine import machine_block  # noqa: E402  (benchmarks/machine.py)
from tests.oracles.bekker_reference import steady_state_reference  # noqa: E402


def timed(f, repeats: int) -> tuple[float, float, float]:
    """(median, min, 90th percentile) wall time of f() in seconds."""
    for _ in range(max(10, repeats // 20)):
        f()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    ts.sort()
    return statistics.median(ts), ts[0], ts[int(0.9 * (len(ts) - 1))]


def six_wheels(nw: int = 6) -> ContactProblem:
    """Six rover wheels rolling at 10 cm/s with slips −0.3…0.6, sinking slightly, some side slip."""
    r = np.full(nw, 0.15)
    b = np.full(nw, 0.10)
    s = np.linspace(-0.3, 0.6, nw)
    v_x = np.full(nw, 0.1)
    omega = v_x / (r * (1 - s))
    u_c = np.zeros((nw, 6))
    u_c[:, 0] = v_x - r * omega
    u_c[:, 1] = np.linspace(-0.01, 0.01, nw)
    u_c[:, 2] = -0.002
    u_c[:, 4] = omega
    return ContactProblem(h=2e-3, t=0.0, r=r, b=b, z=np.linspace(0.01, 0.03, nw),
                          in_contact=np.ones(nw, bool), u_c=u_c, omega=omega, v_x=v_x,
                          v_y=u_c[:, 1], v_z=u_c[:, 2], slip=slip_ratio(v_x, r * omega),
                          slip_angle=slip_angle(v_x, u_c[:, 1]))


# issue 15: every feature switch on (shear_state too: moving wheels skip its rows, f = 1)
FEATURES_ON = {"skid_reversal": True, "combined_slip": True, "front_bulldozing": True,
               "grouser_height": 0.01, "grouser_count": 24, "shear_state": True}
SOIL_ON = dataclasses.replace(get_soil("dry_sand"), n1=0.3, n2=0.5, n_beta=0.4)


def rocker_bogie_wheels(seed: int = 0, rest: bool = False) -> ContactProblem:
    """The six rocker–bogie wheels (radius and width from models/urdf/rocker_bogie.urdf) at
    h = 1 ms: sinkage 20–30 mm, slips 0.1–0.5, 8–15 cm/s, a little side slip, roll and sinking
    (``rest``: the same wheels creeping at 0.1–1 mm/s, inside the standstill blend)."""
    from rover_sim.model import load_rover

    wheels = load_rover(Path(__file__).resolve().parent.parent / "models/urdf/rocker_bogie.urdf").wheels
    r = np.array([w.radius for w in wheels])
    b = np.array([w.width for w in wheels])
    nw = r.size
    rng = np.random.default_rng(seed)
    s = rng.uniform(0.1, 0.5, nw)
    v_x = rng.uniform(0.08, 0.15, nw) * (0.01 if rest else 1.0)
    omega = v_x / (r * (1 - s))
    u_c = np.zeros((nw, 6))
    u_c[:, 0] = v_x - r * omega
    u_c[:, 1] = rng.uniform(-0.01, 0.01, nw)
    u_c[:, 2] = rng.uniform(-0.005, 0.002, nw)
    u_c[:, 3] = rng.uniform(-0.02, 0.02, nw)
    u_c[:, 4] = omega
    v_y = u_c[:, 1] - r * u_c[:, 3]
    z = rng.uniform(0.02, 0.03, nw)
    return ContactProblem(h=1e-3, t=0.0, r=r, b=b, z=z, in_contact=np.ones(nw, bool), u_c=u_c,
                          omega=omega, v_x=v_x, v_y=v_y, v_z=u_c[:, 2].copy(),
                          slip=slip_ratio(v_x, r * omega), slip_angle=slip_angle(v_x, v_y),
                          depth=z.copy())


def _kernel_args(law, p: ContactProblem):
    """The arguments of ``bekker_evaluate`` (LawKernel.evaluate) for the problem ``p``."""
    k = law.kernel()
    nw = p.nw
    st = law.pack_state(law.initial_state(nw), nw)
    sc = scalars(p)
    return (p.h, p.gravity, k.prm, k.tab, np.ascontiguousarray(p.r, dtype=float),
            np.ascontiguousarray(p.b, dtype=float), sc, np.ascontiguousarray(p.in_contact),
            np.ascontiguousarray(p.u_c), np.zeros((1, 1)), np.zeros((nw, 6)), st,
            np.empty_like(st), np.empty((nw, 6)), np.empty((nw, 6, 6)), np.zeros((nw, 6), bool),
            np.zeros((nw, 6)), np.zeros((nw, 6), bool))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3000, help="evaluations timed per variant")
    ap.add_argument("--soils", default="dry_sand,lunar_nominal,clayey_soil",
                    help="comma-separated presets for the steady-state comparison")
    args = ap.parse_args(argv)
    print(machine_block())

    soil = get_soil("dry_sand")
    p = six_wheels()
    rb = rocker_bogie_wheels()
    law = make_law("bekker", {}, soil)
    t0 = time.perf_counter()
    law.evaluate(p, None)
    first = time.perf_counter() - t0
    repeats = args.repeats if _jit.ENABLED else max(args.repeats // 50, 20)   # interpreted: slow
    print(f"\n1. BekkerLaw.evaluate, {p.nw} wheels, soil dry_sand, h = {p.h} s "
          f"(forces + G = ∂lam_w/∂u_c), {repeats} repeats; kernel "
          f"{'compiled' if _jit.ENABLED else 'INTERPRETED (ROVER_SIM_JIT=0)'}")
    print(f"   {'':56s} {'µs':>17s}")
    print(f"   {'variant':56s} {'median':>8s} {'min':>8s}")
    variants = [("default (lateral on, bulldozing off)", {}, p),
                ("lateral off", {"lateral": False}, p),
                ("lateral + bulldozing", {"bulldozing": True}, p),
                ("default, n_quad = 16", {"n_quad": 16}, p),
                ("rocker-bogie wheels (URDF), h = 1 ms", {}, rb),
                ("rocker-bogie, bulldozing + rebound 0.3", {"bulldozing": True, "rear_ratio": 0.3}, rb),
                ("rocker-bogie, issue-15 features on", FEATURES_ON, rb),
                ("rocker-bogie, features + n2, n_beta", FEATURES_ON, rb, SOIL_ON),
                ("rocker-bogie, features, wheels at rest (hold blend)", FEATURES_ON, rocker_bogie_wheels(
                    rest=True))]
    base = None
    for label, params, prob, *sl in variants:
        law = make_law("bekker", params, sl[0] if sl else soil)
        st = law.initial_state(prob.nw)
        cm, cl, _ = timed(lambda: law.evaluate(prob, st), repeats)
        if label.startswith("rocker-bogie wheels"):
            base = cm
        ratio = f"  {cm / base:4.2f}× the rocker-bogie default" if base and label.startswith(
            "rocker-bogie,") else ""
        print(f"   {label + f' (n_quad {law.n_quad})':56s} {cm * 1e6:8.1f} {cl * 1e6:8.1f}{ratio}")
    print(f"   first call in this process (compile, or load from Numba's cache): {first * 1e3:.0f} ms")
    # the kernel alone, as the fused step calls it (no ContactProblem → array conversion)
    print("   the law kernel alone (bekker_evaluate, what the fused step calls), rocker-bogie wheels:")
    base_k = None
    for label, params, prob, *sl in variants[4:]:
        law = make_law("bekker", params, sl[0] if sl else soil)
        kargs = _kernel_args(law, prob)
        km, kl, _ = timed(lambda: bekker_evaluate(*kargs), repeats)
        base_k = km if base_k is None else base_k
        print(f"   {'  ' + label:56s} {km * 1e6:8.2f} {kl * 1e6:8.2f}  {km / base_k:4.2f}×")
    law = make_law("bekker", {}, soil)
    med, lo, p90 = timed(lambda: wong_reece(p.z, p.slip, p.r, p.b, soil, beta=p.slip_angle,
                                            n_quad=law.n_quad, lateral=True), repeats)
    print(f"   {'wong_reece, the same row kernel (forces only, lateral)':56s} {med * 1e6:8.1f} "
          f"{lo * 1e6:8.1f}")
    print("   targets: ≤ 100 µs per six-wheel evaluation (issue 4), ≤ 20 µs compiled (issue 8)")

    slips = np.linspace(-0.5, 0.9, 10)
    r, b, W = 0.15, 0.10, 100.0
    print(f"\n2. steady state, 10 slips {slips[0]:g}…{slips[-1]:g}, wheel r = {r} m, b = {b} m, W = {W} N")
    print("   difference: |fast − ref| / |ref| for the sinkage; for forces and torque / max(|ref|, 1 % of W"
          " (× r))")
    print(f"   {'soil':14s} {'ref ms':>9s} {'fast ms':>9s} {'ratio':>7s}   max rel. difference "
          "(sinkage, drawbar pull, torque, load)")
    for name in args.soils.split(","):
        s = get_soil(name.strip())
        ref_t, _, _ = timed(lambda: steady_state_reference(s, r, b, W, slips), 3)
        ref = steady_state_reference(s, r, b, W, slips)
        fast_t, _, _ = timed(lambda: steady_state(s, r, b, W, slips), 100)
        fast = steady_state(s, r, b, W, slips)
        floor = 0.01 * W
        diffs = [np.max(np.abs(fast["sinkage_m"] - ref["sinkage_m"]) / ref["sinkage_m"])]
        for key, fl in (("drawbar_pull_N", floor), ("torque_Nm", floor * r), ("normal_load_N", floor)):
            diffs.append(np.max(np.abs(fast[key] - ref[key]) / np.maximum(np.abs(ref[key]), fl)))
        print(f"   {name:14s} {ref_t * 1e3:9.1f} {fast_t * 1e3:9.3f} {ref_t / fast_t:7.0f}   "
              + ", ".join(f"{d:.1e}" for d in diffs))
    print("   target: ratio ≥ 100, differences ≤ 1e-3")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
