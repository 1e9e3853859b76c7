"""rover_sim speed figures: every rover × law, the steady-state solver, a sweep, and MuJoCo.

    python benchmarks/run_benchmarks.py                 # everything (≈ 20 s on 2 cores; ≈ 4 min with ROVER_SIM_JIT=0)
    python benchmarks/run_benchmarks.py --quick         # fewer steps and repeats
    python benchmarks/run_benchmarks.py --rovers rocker_bogie --laws bekker,coulomb --no-sweep

A script that prints; nothing here is a test and nothing asserts a time (DESIGN §2).  MuJoCo is
a benchmark-only dependency (``pip install -e .[bench]``); without it section 4 says so and the rest
runs.  Every table is printed with the machine (platform, CPU model, cores, versions) and the load
average at the time, because other work on the machine moves the numbers: read the medians, and
compare runs made at similar load.

1. Per rover × law at its scenario's default step (1 ms), from a state reached after settling and
   starting to drive: µs per step (median over repeats of the mean over N steps of the run loop
   ``simulate()``, wall clock; and the thread CPU time, less sensitive to other processes),
   real-time factor RTF = h / (wall time per step), peak memory of the run (tracemalloc: the
   Python/NumPy allocations of one ``simulate()`` of N steps, trace included), and the split
   between Pinocchio's passes (``Simulator.dynamics_passes``) and the rest of the step
   (``Simulator.kernel_step``: for a built-in law one fused compiled call), timed around those
   two calls (clock reads between them: the sum is a little above the untimed step; the trace
   recording is the difference).
2. The single-wheel steady-state solve (``bekker.steady_state``) against the plain scipy ``quad``
   + ``brentq`` implementation of the same equations (``tests/oracles/bekker_reference.py``), 10 slips,
   side by side: times, ratio, largest relative difference.
3. A 10-slip test-bed sweep through the CLI, ``rover-sim sweep ... --jobs 2``, wall time.
4. MuJoCo stepping the same rocker–bogie URDF at the same step size and gravity (free base,
   ground plane, wheel cylinders against it, the mimic differential as MuJoCo's equality, steering
   locked, wheel velocity servos with the scenario's gain and torque limit, same mass), driving
   on flat ground; µs per ``mj_step``, and the ``coulomb`` and ``ideal_rolling`` rocker–bogie run
   loops timed in alternation with it, round by round, as ratios (median over rounds).

Rovers: ``rocker_bogie`` (scenarios/rocker_bogie_flat_sand.toml: dry sand, Mars gravity, wheels
servoed to 0.8 rad/s), ``four_wheel`` (four_wheel_skid_turn.toml: sandy loam, skid turn),
``single_wheel_testbed`` (single_wheel_slip_sweep.toml: the rig at 20 % slip; for
``ideal_rolling`` at 0 % slip, since rolling without slip contradicts a prescribed slip).  Laws
other than the scenario's get their default parameters (``--law``), the scenario's soil stays.
"""
from __future__ import annotations

import argparse
import gc
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from rover_sim.scenario import build, load_scenario  # noqa: E402
from rover_sim.run import Run, run, simulate  # noqa: E402

ROVERS = {
    "rocker_bogie": "scenarios/rocker_bogie_flat_sand.toml",
    "four_wheel": "scenarios/four_wheel_skid_turn.toml",
    "single_wheel_testbed": "scenarios/single_wheel_slip_sweep.toml",
}
LAWS = ("ideal_rolling", "visco_elastic", "coulomb", "bekker", "elastoplastic")
SETTLE_S = {"rocker_bogie": 1.6, "four_wheel": 1.4, "single_wheel_testbed": 0.5}  # s of sim time
PHASES = ("dynamics", "step")


from machine import load, machine_block  # noqa: E402  (benchmarks/machine.py)


# ------------------------------------------------------------------------- 1. step table
def build_for(rover: str, law: str):
    overrides = ["testbed.slip=0.0"] if (rover == "single_wheel_testbed" and law == "ideal_rolling") else []
    scn = load_scenario(ROOT / ROVERS[rover], overrides, law=law)
    r = build(scn)
    return scn, r.sim, r.q0, r.v0


def settle(sim, q, v, seconds: float):
    """(q, v, state, t) after ``seconds`` of the run loop from (q, v)."""
    data = run(Run(sim, q, v, int(round(seconds / sim.h)) - 1))
    return data.q.copy(), data.v.copy(), data.state, data.t


def run_from(sim, q, v, state, t, n_steps: int, record_every: int):
    """The run loop with a trace recorder from a snapshot (a law never mutates a state: reusable)."""
    return simulate(sim, q, v, n_steps * sim.h, record_every=record_every, t0=t, state=state)


def phase_split(sim, q, v, state, t, n_steps: int) -> dict:
    """µs per step of Pinocchio's passes and of the rest of the step (the fused kernel, or the
    generic path's kernels and law calls), timed around the two calls of ``Simulator.advance``:
    the timing wraps the step, nothing inside it is timed."""
    data = sim.create_data()
    data.reset(q, v, t, state)
    acc = {p: 0.0 for p in PHASES}
    clock = time.perf_counter
    for _ in range(n_steps):
        t0 = clock()
        sim.dynamics_passes(data)
        t1 = clock()
        sim.kernel_step(data)
        acc["dynamics"] += t1 - t0
        acc["step"] += clock() - t1
    return {p: acc[p] / n_steps for p in PHASES}


def bench_step(rover: str, law: str, n_steps: int, repeats: int) -> dict:
    scn, sim, q0, v0 = build_for(rover, law)
    rec = scn.record_every
    q, v, state, t = settle(sim, q0, v0, SETTLE_S[rover])
    run_from(sim, q, v, state, t, min(50, n_steps), rec)          # warm caches
    wall, cpu = [], []
    gc.collect()
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.thread_time()
        run_from(sim, q, v, state, t, n_steps, rec)
        cpu.append((time.thread_time() - c0) / (n_steps + 1))
        wall.append((time.perf_counter() - w0) / (n_steps + 1))
    splits = {p: [] for p in PHASES}
    for _ in range(max(3, repeats // 2)):
        one = phase_split(sim, q, v, state, t, n_steps)
        for p in PHASES:
            splits[p].append(one[p])
    # memory of one run
    tracemalloc.start()
    run_from(sim, q, v, state, t, n_steps, rec)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    med = statistics.median(wall)
    return {"rover": rover, "law": law, "h": sim.h, "nv": sim.model.nv, "nw": sim.nw,
            "us": med * 1e6, "us_min": min(wall) * 1e6, "cpu_us": statistics.median(cpu) * 1e6,
            "rtf": sim.h / med, "peak_MB": peak / 1e6,
            "split": ({p: statistics.median(splits[p]) * 1e6 for p in PHASES} if splits else None),
            "load": os.getloadavg()[0]}


def print_step_table(rows: list[dict], n_steps: int, repeats: int) -> None:
    print(f"\n1. Step cost per rover × law (run loop simulate(), N = {n_steps} steps from a driving state, "
          f"median of {repeats} repeats)")
    print(machine_block())
    hdr = (f"   {'rover':22s} {'law':14s} {'h [ms]':>6s} {'µs/step':>8s} {'min':>7s} {'CPU µs':>7s} "
           f"{'RTF':>6s} {'peak MB':>7s} | " + " ".join(f"{p:>10s}" for p in PHASES) + f" {'load':>5s}")
    print(hdr)
    for r in rows:
        sp = r["split"]
        cells = (" ".join(f"{sp[p]:5.0f} {100 * sp[p] / sum(sp.values()):3.0f}%" for p in PHASES)
                 if sp else " ".join(f"{'-':>10s}" for _ in PHASES))
        print(f"   {r['rover']:22s} {r['law']:14s} {r['h'] * 1e3:6.2f} {r['us']:8.1f} {r['us_min']:7.1f} "
              f"{r['cpu_us']:7.1f} {r['rtf']:6.2f} {r['peak_MB']:7.2f} | {cells} {r['load']:5.2f}")
    print("   RTF: simulated seconds per wall second (> 1 is faster than real time); 'min' is the "
          "fastest repeat; CPU µs: thread CPU time.\n"
          "   split: µs/step and share of Pinocchio's passes ('dynamics') and the rest of the step ('step': "
          "the fused kernel), timed around the two calls, median of the repeats; 'load': 1-min load "
          "average after the row.")
    print("   targets (issue 14): rocker_bogie bekker RTF ≥ 40, elastoplastic ≥ 15; every rover × law RTF ≥ 10")


# ------------------------------------------------------------------- 2. steady state
def bench_steady(soils: list[str]) -> list[dict]:
    from contact_laws.bekker import steady_state
    from tests.oracles.bekker_reference import steady_state_reference
    from contact_laws.soil import get_soil

    slips = np.linspace(-0.5, 0.9, 10)
    r, b, W = 0.15, 0.10, 164.8   # the single-wheel rig's wheel and its own weight
    out = []
    for name in soils:
        soil = get_soil(name)
        t_ref = []
        for _ in range(3):
            t0 = time.perf_counter()
            ref = steady_state_reference(soil, r, b, W, slips)
            t_ref.append(time.perf_counter() - t0)
        t_fast = []
        for _ in range(50):
            t0 = time.perf_counter()
            fast = steady_state(soil, r, b, W, slips)
            t_fast.append(time.perf_counter() - t0)
        floor = 0.01 * W
        diffs = {"sinkage_m": np.nanmax(np.abs(fast["sinkage_m"] - ref["sinkage_m"]) / ref["sinkage_m"])}
        for key, fl in (("drawbar_pull_N", floor), ("torque_Nm", floor * r), ("normal_load_N", floor)):
            diffs[key] = np.nanmax(np.abs(fast[key] - ref[key]) / np.maximum(np.abs(ref[key]), fl))
        out.append({"soil": name, "ref_ms": statistics.median(t_ref) * 1e3,
                    "fast_ms": statistics.median(t_fast) * 1e3, "diffs": diffs, "r": r, "b": b, "W": W,
                    "slips": slips})
    return out


def print_steady(rows: list[dict]) -> None:
    r0 = rows[0]
    print(f"\n2. Single-wheel steady state, law bekker (defaults), 10 slips {r0['slips'][0]:g}…"
          f"{r0['slips'][-1]:g}, wheel r = {r0['r']} m, b = {r0['b']} m, load W = {r0['W']} N: "
          "bekker.steady_state vs the oracle tests/oracles/bekker_reference.py (quad + brentq)")
    print(machine_block())
    print("   difference: |fast − ref|/ref for the sinkage; forces and torque relative to max(|ref|, 1 % of W (× r))")
    print(f"   {'soil':14s} {'ref ms':>9s} {'fast ms':>9s} {'ratio':>7s}   max rel. difference: "
          "sinkage, drawbar pull, torque, load")
    for r in rows:
        d = r["diffs"]
        print(f"   {r['soil']:14s} {r['ref_ms']:9.1f} {r['fast_ms']:9.3f} {r['ref_ms'] / r['fast_ms']:7.0f}   "
              + ", ".join(f"{d[k]:.1e}" for k in ("sinkage_m", "drawbar_pull_N", "torque_Nm", "normal_load_N")))
    print("   target: ratio ≥ 100 with differences ≤ 1e-3")


# ------------------------------------------------------------------------- 3. sweep
def bench_sweep(jobs: int) -> dict:
    slips = ",".join(f"{s:.1f}" for s in np.linspace(0.0, 0.9, 10))
    scn = ROOT / ROVERS["single_wheel_testbed"]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "sweep.csv"
        cmd = [sys.executable, "-m", "rover_sim", "sweep", str(scn), "--slips", slips, "-o", str(out),
               "--jobs", str(jobs)]
        env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=str(ROOT))
        wall = time.perf_counter() - t0
        rows = out.read_text().count("\n") - 1 if out.exists() else 0
    return {"wall": wall, "rc": proc.returncode, "rows": rows, "slips": slips, "jobs": jobs,
            "stderr": proc.stderr.strip().splitlines()[-1:] if proc.returncode else []}


def print_sweep(s: dict) -> None:
    print(f"\n3. Test-bed slip sweep: rover-sim sweep scenarios/single_wheel_slip_sweep.toml "
          f"--slips {s['slips']} --jobs {s['jobs']}")
    print("   (rover single_wheel_testbed, law bekker, soil azimi_2013, h = 1 ms, each slip run until "
          "steady, min 1 s, window 0.25 s)")
    print(machine_block())
    status = "ok" if s["rc"] == 0 else f"exit {s['rc']}: {' '.join(s['stderr'])}"
    print(f"   wall time {s['wall']:.2f} s for {s['rows']} rows (whole command: interpreter start, "
          f"imports, workers) — {status}")
    print("   target: < 10 s")


# ------------------------------------------------------------------------- 4. MuJoCo
def mujoco_model(h: float, gravity: float, gain: float, limit: float, mu: float):
    """The rocker–bogie URDF compiled by MuJoCo (converted MJCF written to a temp dir)."""
    import mujoco

    src = (ROOT / "models/urdf/rocker_bogie.urdf").read_text()
    tag = src.index(">", src.index("<robot")) + 1
    src = src[:tag] + ('\n  <mujoco><compiler discardvisual="true" fusestatic="false"/></mujoco>'
                       ) + src[tag:]
    spec = mujoco.MjSpec.from_string(src)
    root = spec.worldbody.first_body()
    root.add_freejoint()
    root.pos = [0.0, 0.0, 0.53]   # wheels (r 0.125 at z −0.40 in the chassis frame) just above z = 0
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1],
                            friction=[mu, 0.005, 0.0001])
    spec.option.timestep = h
    spec.option.gravity = [0.0, 0.0, -gravity]
    for j in spec.joints:
        if "steer" in j.name:             # held straight, like the scenario's steering holds
            e = spec.add_equality()
            e.type = mujoco.mjtEq.mjEQ_JOINT
            e.name1 = j.name
            e.data[:5] = [0.0] * 5
        elif "wheel" in j.name:           # the scenario's speed servo: τ = gain (ω* − ω), |τ| ≤ limit
            a = spec.add_actuator()
            a.trntype = mujoco.mjtTrn.mjTRN_JOINT
            a.target = j.name
            a.set_to_velocity(kv=gain)
            a.forcelimited = True
            a.forcerange = [-limit, limit]
    model = spec.compile()
    tmp = tempfile.mkdtemp(prefix="rover_sim_mjcf_")
    (Path(tmp) / "rocker_bogie.xml").write_text(spec.to_xml())   # the converted MJCF, for inspection
    return model, Path(tmp) / "rocker_bogie.xml"


def bench_mujoco(n_steps: int, repeats: int) -> dict | None:
    """MuJoCo's mj_step, and rover_sim's coulomb and ideal_rolling rocker–bogie steps timed in
    alternation, round after round: the machine is shared, its speed drifts by tens of per cent
    over minutes, and a ratio of two times measured in the same round cancels that drift."""
    try:
        import mujoco
    except ImportError:
        return None
    scn = load_scenario(ROOT / ROVERS["rocker_bogie"], law="coulomb")
    cmd = scn.commands[0]
    model, xml = mujoco_model(scn.sim.dt, scn.sim.gravity, cmd.gain, cmd.limit, 0.6)
    data = mujoco.MjData(model)
    h = model.opt.timestep
    target = cmd.values[-1]
    for k in range(int(round(SETTLE_S["rocker_bogie"] / h))):     # settle, then the same ramp
        data.ctrl[:] = float(np.interp(k * h, cmd.times, cmd.values))
        mujoco.mj_step(model, data)
    data.ctrl[:] = target
    ours = {}
    for law in ("coulomb", "bekker", "elastoplastic", "ideal_rolling"):
        _, sim, q0, v0 = build_for("rocker_bogie", law)
        snap = settle(sim, q0, v0, SETTLE_S["rocker_bogie"])
        run_from(sim, *snap, min(50, n_steps), scn.record_every)     # warm caches
        ours[law] = (sim, snap)

    def timed(fn, steps):
        t0, c0 = time.perf_counter(), time.thread_time()
        fn()
        return (time.perf_counter() - t0) / steps, (time.thread_time() - c0) / steps

    def mj():
        for _ in range(n_steps):
            mujoco.mj_step(model, data)

    rounds = {"mujoco": [], **{law: [] for law in ours}}
    for _ in range(repeats):
        rounds["mujoco"].append(timed(mj, n_steps))
        for law, (sim, snap) in ours.items():   # simulate() runs n_steps + 1 steps
            rounds[law].append(timed(lambda: run_from(sim, *snap, n_steps, scn.record_every),
                                     n_steps + 1))
    mj_wall = [w for w, _ in rounds["mujoco"]]
    mj_cpu = [c for _, c in rounds["mujoco"]]
    out = {"us": statistics.median(mj_wall) * 1e6, "cpu_us": statistics.median(mj_cpu) * 1e6,
           "h": h, "mass": float(model.body_mass.sum()), "nv": model.nv, "ncon": int(data.ncon),
           "speed": float(data.qvel[0]), "xml": str(xml), "gravity": -model.opt.gravity[2],
           "rounds": repeats, "ours": {}}
    for law in ours:
        cpu = [c for _, c in rounds[law]]
        out["ours"][law] = {"cpu_us": statistics.median(cpu) * 1e6,
                            "ratio": statistics.median(c / m for c, m in zip(cpu, mj_cpu)),
                            "ratio_hi": max(c / m for c, m in zip(cpu, mj_cpu))}
    return out


def print_mujoco(mj: dict | None) -> None:
    print("\n4. MuJoCo on the same rocker_bogie URDF, flat ground, same h and gravity, wheels "
          "servoed as in the scenario")
    print(machine_block())
    if mj is None:
        print("   mujoco is not installed (pip install -e .[bench]): skipped")
        return
    print(f"   MuJoCo: h = {mj['h'] * 1e3:g} ms, g = {mj['gravity']:g} m/s², mass {mj['mass']:.1f} kg, "
          f"nv {mj['nv']}, {mj['ncon']} contacts, driving at {mj['speed']:.3f} m/s: "
          f"{mj['us']:.1f} µs per mj_step (CPU {mj['cpu_us']:.1f} µs)  (MJCF: {mj['xml']})")
    print(f"   timed in alternation with rover_sim's run loop, {mj['rounds']} rounds; ratio = median "
          f"over rounds of (rover_sim CPU / MuJoCo CPU) in the same round, and the worst round")
    for law, r in mj["ours"].items():
        print(f"   rover_sim rocker_bogie {law:14s} h = {mj['h'] * 1e3:g} ms: CPU {r['cpu_us']:7.1f} µs/step "
              f"= {r['ratio']:5.2f} × MuJoCo (worst round {r['ratio_hi']:.2f} ×)")
    print("   target (issue 14): coulomb ≤ 2 × MuJoCo")


# ------------------------------------------------------------------------------- main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rovers", default=",".join(ROVERS))
    ap.add_argument("--laws", default=",".join(LAWS))
    ap.add_argument("--steps", type=int, default=1000, help="steps per timed run")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per rover × law")
    ap.add_argument("--quick", action="store_true", help="300 steps, 3 repeats")
    ap.add_argument("--soils", default="dry_sand,azimi_2013,lunar_nominal",
                    help="soils for the steady-state comparison")
    ap.add_argument("--no-steady", action="store_true")
    ap.add_argument("--no-sweep", action="store_true")
    ap.add_argument("--no-mujoco", action="store_true")
    ap.add_argument("--jobs", type=int, default=2, help="processes for the sweep")
    a = ap.parse_args(argv)
    if a.quick:
        a.steps, a.repeats = 300, 3
    print("rover_sim benchmarks (benchmarks/run_benchmarks.py)")
    print(machine_block())
    rows = []
    for rover in a.rovers.split(","):
        for law in a.laws.split(","):
            rows.append(bench_step(rover, law, a.steps, a.repeats))
            r = rows[-1]
            print(f"   ... {rover} {law}: {r['us']:.1f} µs/step, RTF {r['rtf']:.2f}", flush=True)
    print_step_table(rows, a.steps, a.repeats)
    if not a.no_steady:
        print_steady(bench_steady(a.soils.split(",")))
    if not a.no_sweep:
        print_sweep(bench_sweep(a.jobs))
    if not a.no_mujoco:
        print_mujoco(bench_mujoco(a.steps, max(a.repeats, 7)))
    print(f"\nprocess peak RSS {_maxrss_mb():.0f} MB; {load()}")
    return 0


def _maxrss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


if __name__ == "__main__":
    raise SystemExit(main())
