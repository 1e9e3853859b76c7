"""The first run's compile cost (issue 14, item 7): a script that prints figures.

    python benchmarks/bench_first_run.py [--rounds 2] [--law bekker] [--scenario FILE] [--top 15]
    python benchmarks/bench_first_run.py --against /path/to/other/checkout   # A/B, alternating

Each round runs, in a fresh process with an empty ``NUMBA_CACHE_DIR`` (a temporary directory:
the project's own cache is not touched), the main job's first step
(``scenarios/rocker_bogie_flat_sand.toml``, the law given, h = 1 ms): import, build, then one
``Simulator.advance``, which compiles every kernel the run needs.  Printed per round: the seconds
of that first step, the number of functions Numba compiled (ours and the library overloads they
pull in, from Numba's ``numba:compile`` events), and with ``--top`` the functions of largest
*exclusive* compile time (a function's time minus its callees'), summed over their signatures,
and the functions compiled for more than one signature (a bool or int literal argument, written
as a constant at a call site, is one: Numba compiles the callee once per literal value).
With ``--against`` the rounds alternate between this checkout and the other one, so that machine
drift between the two cancels.  Nothing here asserts a time (DESIGN §2).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

from machine import load, machine_block  # noqa: E402  (benchmarks/machine.py)

_CHILD = r"""
import collections, json, os, sys, time
root, scenario, law, top = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
sys.path.insert(0, root)
from numba.core import event as ev
from rover_sim.scenario import build, load_scenario
r = build(load_scenario(os.path.join(root, scenario), [], law=law))
sim = r.sim
data = sim.create_data()
data.reset(r.q0, r.v0, 0.0, sim.initial_state())
stack, rows = [], []

class Timer(ev.Listener):
    def on_start(self, e):
        f = e.data["dispatcher"].py_func
        stack.append([f"{f.__module__}.{f.__qualname__}", time.perf_counter(), 0.0])

    def on_end(self, e):
        name, t0, inner = stack.pop()
        dt = time.perf_counter() - t0
        rows.append((name, dt - inner))
        if stack:
            stack[-1][2] += dt

ev.register("numba:compile", Timer())
t0 = time.perf_counter()
sim.advance(data)
first = time.perf_counter() - t0
ex = collections.defaultdict(float)
for name, dt in rows:
    ex[name] += dt
best = sorted(ex.items(), key=lambda kv: -kv[1])[:top]
count = collections.Counter(name for name, _ in rows)
again = sorted((kv for kv in count.items() if kv[1] > 1), key=lambda kv: -ex[kv[0]])
print(json.dumps({"first_step_s": first, "compiles": len(rows), "top": best, "again": again}))
"""


def one_round(root: Path, scenario: str, law: str, top: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="rover_sim_numba_") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", _CHILD, str(root), scenario, law, str(top)],
                             capture_output=True, text=True, env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--law", default="bekker")
    ap.add_argument("--scenario", default="scenarios/rocker_bogie_flat_sand.toml")
    ap.add_argument("--top", type=int, default=0, help="functions of largest exclusive compile time")
    ap.add_argument("--against", type=Path, default=None,
                    help="another checkout of rover_sim, timed in alternation with this one")
    args = ap.parse_args(argv)
    roots = [("this checkout", ROOT)] + ([("--against", args.against.resolve())] if args.against else [])
    print("rover_sim first-run compile (benchmarks/bench_first_run.py)")
    print(machine_block())
    print(f"   scenario {args.scenario}, law {args.law}, h = 1 ms: one advance from an empty Numba cache")
    for k in range(args.rounds):
        for label, root in roots:
            r = one_round(root, args.scenario, args.law, args.top)
            print(f"   round {k + 1} {label:<14} first step {r['first_step_s']:6.1f} s, "
                  f"{r['compiles']} functions compiled; {load()}")
            for name, dt in r["top"]:
                print(f"        {dt:6.2f} s  {name}")
            if r["again"]:
                print("        compiled more than once (one signature each): " +
                      ", ".join(f"{name.rsplit('.', 1)[-1]} ×{k}" for name, k in r["again"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
