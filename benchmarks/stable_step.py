"""Largest stable and accurate step per law: the rocker–bogie on dry sand (a script that prints).

    python benchmarks/stable_step.py                          # all laws, h = 0.5 … 50 ms (reference 0.25 ms)
    python benchmarks/stable_step.py --laws bekker --steps-ms 0.25,1,2,4 --duration 6

The run is scenarios/rocker_bogie_flat_sand.toml (178 kg rocker–bogie, dry sand, Mars gravity,
wheels servoed to 0.8 rad/s after 0.5 s of settling) with each law at its default parameters
(``--law``), for the scenario's duration (10 s) at each step size h.  The reference is the same run at
h = 0.25 ms.  A run at h is

- **stable** when it finishes without :class:`~rover_sim.integrator.SimulationDiverged` (a
  non-finite state or a velocity above the scenario's ``v_max``) and its largest wheel force stays
  below 10 × the reference's (no blow-up that happens to stay finite);
- **accurate** when (DESIGN / issue 8) its final base position is within 2 % of the reference's,
  measured against the distance the reference travelled (|p(h) − p_ref| ≤ 0.02 |p_ref − p_0|), and
  its mean sinkage (all wheels, second half of the run, when the rover drives steadily) is within
  2 % of the reference's or within an absolute floor (``--sink-floor``, 0.01 mm): the rigid
  ``ideal_rolling`` has no soil sinkage, only the residual penetration its Baumgarte term leaves
  (≈ g h² per step, micrometres), whose relative error is meaningless.

The law derivatives G = ∂λ_w/∂u_c enter the linearly implicit step (DESIGN §4); what limits a law
at large h is printed in the last column (diverged, position error, sinkage error).  The table's
"largest ok h" is the largest h of the grid at which the run is stable and accurate with every
smaller h of the grid also ok.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from rover_sim.simulator import SimulationDiverged  # noqa: E402
from rover_sim.scenario import build, load_scenario  # noqa: E402
from rover_sim.simulate import simulate  # noqa: E402

SCENARIO = ROOT / "scenarios" / "rocker_bogie_flat_sand.toml"
LAWS = ("ideal_rolling", "visco_elastic", "coulomb", "bekker", "elastoplastic")
H_REF_MS = 0.25


from machine import machine_block  # noqa: E402  (benchmarks/machine.py)


def run(law: str, h: float, duration: float) -> dict:
    scn = load_scenario(SCENARIO, [f"sim.dt={h!r}", f"sim.duration={duration!r}",
                                   f"record.dt={max(h, 0.01)!r}"], law=law)
    r = build(scn)
    sim, q0, v0 = r.sim, r.q0, r.v0
    t0 = time.perf_counter()
    try:
        tr = simulate(sim, q0, v0, duration, record_every=scn.record_every)
    except SimulationDiverged as exc:
        return {"ok": False, "why": f"diverged at t = {exc.t:.3g} s", "wall": time.perf_counter() - t0}
    wall = time.perf_counter() - t0
    t = tr["time"]
    late = t >= 0.5 * duration
    return {"ok": True, "wall": wall, "p0": tr["base_position"][0], "p": tr["base_position"][-1],
            "sink": float(np.mean(tr["wheel_sinkage"][late])),
            "Fmax": float(np.max(np.abs(tr["wheel_force"]))), "t_end": float(t[-1])}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--laws", default=",".join(LAWS))
    ap.add_argument("--steps-ms", default="0.5,1,2,3,4,5,6,8,10,15,20,30,50",
                    help=f"step sizes to try, ms (the reference h = {H_REF_MS} ms is always run)")
    ap.add_argument("--duration", type=float, default=None, help="s (default: the scenario's)")
    ap.add_argument("--tol", type=float, default=0.02, help="relative accuracy (2 %%)")
    ap.add_argument("--sink-floor", type=float, default=1e-5,
                    help="m: sinkage differences below this are equal (default 0.01 mm)")
    a = ap.parse_args(argv)
    duration = a.duration or load_scenario(SCENARIO).sim.duration
    hs = sorted({float(x) for x in a.steps_ms.split(",")} - {H_REF_MS})
    print("Largest stable and accurate step, rover rocker_bogie, scenario rocker_bogie_flat_sand.toml "
          f"(dry sand, Mars), duration {duration:g} s")
    print(machine_block())
    print(f"accurate: final base position within {a.tol:.0%} of the h = {H_REF_MS} ms run (relative to its "
          f"travel) and mean sinkage (t ≥ {duration / 2:g} s, all wheels) within {a.tol:.0%}")
    summary = []
    for law in a.laws.split(","):
        ref = run(law, H_REF_MS * 1e-3, duration)
        print(f"\nlaw {law}: reference h = {H_REF_MS} ms "
              + (f"travel {np.linalg.norm(ref['p'] - ref['p0']):.4f} m, mean sinkage {ref['sink'] * 1e3:.3f} mm, "
                 f"wall {ref['wall']:.1f} s" if ref["ok"] else f"FAILED: {ref['why']}"), flush=True)
        if not ref["ok"]:
            summary.append((law, None, "reference diverged"))
            continue
        travel = max(float(np.linalg.norm(ref["p"] - ref["p0"])), 1e-9)
        print(f"   {'h [ms]':>7s} {'stable':>6s} {'pos err':>9s} {'sink mm':>8s} {'sink err':>9s} "
              f"{'accurate':>8s} {'wall s':>7s}  note")
        largest, limit, all_ok = None, "", True
        for h_ms in hs:
            r = run(law, h_ms * 1e-3, duration)
            if r["ok"] and r["Fmax"] > 10.0 * ref["Fmax"]:
                r = dict(r, ok=False, why=f"wheel force {r['Fmax']:.3g} N > 10 × reference")
            if not r["ok"]:
                print(f"   {h_ms:7.2f} {'no':>6s} {'':>9s} {'':>8s} {'':>9s} {'':>8s} {r['wall']:7.1f}  "
                      f"{r['why']}", flush=True)
                if all_ok:
                    limit = f"unstable at {h_ms:g} ms ({r['why']})"
                all_ok = False
                continue
            e_pos = float(np.linalg.norm(r["p"] - ref["p"])) / travel
            d_sink = abs(r["sink"] - ref["sink"])
            e_sink = d_sink / max(abs(ref["sink"]), 1e-12)
            sink_ok = e_sink <= a.tol or d_sink <= a.sink_floor
            acc = e_pos <= a.tol and sink_ok
            note = "" if acc else ("position" if e_pos > a.tol else "") + (
                " sinkage" if not sink_ok else "")
            if sink_ok and e_sink > a.tol:
                note = f"sinkage within the {a.sink_floor * 1e3:g} mm floor"
            print(f"   {h_ms:7.2f} {'yes':>6s} {e_pos:9.2%} {r['sink'] * 1e3:8.4f} {e_sink:9.2%} "
                  f"{'yes' if acc else 'no':>8s} {r['wall']:7.1f}  {note}", flush=True)
            if acc and all_ok:
                largest = h_ms
            elif all_ok:
                all_ok = False
                limit = f"inaccurate at {h_ms:g} ms ({note.strip()} error)"
        summary.append((law, largest, limit or f"ok up to the largest step tried ({hs[-1]:g} ms)"))
    print(f"\nsummary (rocker_bogie, dry sand, accurate to {a.tol:.0%} against h = {H_REF_MS} ms):")
    print(machine_block())
    print(f"   {'law':14s} {'largest ok h [ms]':>18s}  first failure")
    for law, largest, limit in summary:
        print(f"   {law:14s} {('%g' % largest) if largest else '< ' + str(hs[0]):>18s}  {limit}")
    print("   target (issue 8): bekker stable and accurate at h ≥ 2 ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
