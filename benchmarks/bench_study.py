"""Throughput of ``rover-sim study`` (a script, not a test): 100 short runs on Dask.

    python benchmarks/bench_study.py [--runs 100] [--duration 1.0] [--engines jobs1,jobs2,scheduler2]

The study: a Monte Carlo of 100 samples (``soil.cohesion`` log-normal) of the main job
(``scenarios/rocker_bogie_flat_sand.toml``: rocker–bogie, bekker, mars_regolith, dt 1 ms), each
run ``--duration`` s of simulated time.  Three engines, each on a fresh table:

1. ``--jobs 1``: a LocalCluster with one single-threaded worker process;
2. ``--jobs 2``: two worker processes;
3. ``--scheduler``: a LocalCluster of two workers started here first, reached by its address
   (the path a user's existing cluster takes).

Like ``rover-sim study``, the script starts the forkserver the local workers are forked from
before it reads the study (:func:`rover_sim.study.prestart`: the imports and the base scenario's
kernels load on the other core meanwhile) and waits until it is ready, so that no engine pays it;
for ``--scheduler`` it asks the cluster's workers to load them (:func:`rover_sim.study.prewarm`)
and then checks the study again, as the command does.

Printed per engine: the end-to-end wall time of :func:`rover_sim.study.execute` (cluster start,
each worker's import of rover_sim and Numba cache load, every run, every table write) and runs
per minute from it; the steady throughput, (n − 1) / (time of the last row − time of the first),
which leaves out the once-per-worker start; the mean per-run wall time the workers measured; and
"at once", Σ per-run wall / the time the runs took: the runs in progress at once (2 when each of
two workers has a core; below, or a longer per-run time, when other processes take the cores).
First, unless ``--ceiling 0``, the machine's own ceiling without Dask: N runs in one plain
process alone, then two such processes at once; 2 × t_alone / t_pair is the most two workers
can give over one here and now.  Targets (issue 19): ``--jobs 2`` ≥ 1.8 × ``--jobs 1``; the scheduler path within 20 % of the
local one.  By default the engines take turns, jobs 1, jobs 2, scheduler, three times, and the
ratios of each ``--jobs 2`` to the ``--jobs 1`` just before it, and of each scheduler run to the
``--jobs 2`` just before it, are printed with their medians (this VM's speed drifts by tens of
per cent within minutes).  On a 2-core machine shared with other work the parallel figure is bounded by the
cores the others leave: the load average is printed before and after.
"""
from __future__ import annotations

import argparse
import logging
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT))

from machine import cpu_model, load, versions  # noqa: E402

from rover_sim import study as S  # noqa: E402


def _study_file(d: str, runs: int, duration: float) -> str:
    path = os.path.join(d, "bench.toml")
    with open(path, "w") as fh:
        fh.write(f"""[study]
name = "bench_study"
scenario = "{ROOT / 'scenarios' / 'rocker_bogie_flat_sand.toml'}"
set = ["sim.duration={duration!r}"]
[monte_carlo]
samples = {runs}
seed = 1
[monte_carlo.vary]
"soil.cohesion" = {{ dist = "lognormal", median = 1100.0, sigma = 0.6 }}
""")
    return path


def _noop() -> None:
    pass


def _forkserver_ready() -> float:
    """Seconds until the forkserver has imported and warmed up (a no-op child forked from it):
    so that no engine below pays what `rover-sim study` hides behind checking the study."""
    import multiprocessing

    t0 = time.perf_counter()
    if "forkserver" in multiprocessing.get_all_start_methods():
        p = multiprocessing.get_context("forkserver").Process(target=_noop)
        p.start()
        p.join()
    return time.perf_counter() - t0


def measure(study, d: str, label: str, jobs: int, scheduler: str | None) -> dict:
    out = S.outputs(study, os.path.join(d, f"{label}.csv"))
    stamps: list[float] = []
    t0 = time.perf_counter()
    oc = S.execute(study, out, jobs, scheduler, on_row=lambda row: stamps.append(time.perf_counter()))
    wall = time.perf_counter() - t0
    n = len(stamps)
    walls = [float(r["wall_s"]) for r in oc.rows.values()]
    bad = sum(r["status"] in ("failed", "diverged") for r in oc.rows.values())
    span = stamps[-1] - stamps[0]
    steady = (n - 1) / span * 60.0 if n > 1 else float("nan")
    # runs in progress at once: Σ run wall / span (≈ workers when each has a core of its own)
    return {"label": label, "n": n, "wall": wall, "rpm": n / wall * 60.0, "steady": steady,
            "first": stamps[0] - t0, "per_run": sum(walls) / len(walls), "bad": bad,
            "conc": sum(walls) * (n - 1) / n / span if n > 1 else float("nan")}


_CEILING = """
import sys, time
sys.path.insert(0, {root!r})
from rover_sim.study import load_study, run_case, _task
st = load_study({study!r})
run_case(_task(st, st.cases[0], ""))          # import, kernel load
t0 = time.perf_counter()
for c in st.cases[:{n}]:
    run_case(_task(st, c, ""))
print(time.perf_counter() - t0)
"""


def ceiling(study_file: str, n: int) -> tuple[float, list[float]]:
    """The machine's own parallel ceiling, without Dask: ``n`` runs in one plain process alone,
    then in two such processes at once (seconds each)."""
    import subprocess

    code = _CEILING.format(root=str(ROOT), study=study_file, n=n)

    def start():
        return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)

    alone = float(start().communicate()[0])
    pair = [start(), start()]
    return alone, [float(p.communicate()[0]) for p in pair]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--duration", type=float, default=1.0, help="s of simulated time per run")
    ap.add_argument("--ceiling", type=int, default=30, metavar="N",
                    help="also time N runs in one plain process alone and in two at once "
                         "(no Dask: what the machine allows; 0 = skip)")
    ap.add_argument("--engines", default=",".join(["jobs1,jobs2,scheduler2"] * 3),
                    help="comma-separated, in order (repeat one to see the machine's drift)")
    args = ap.parse_args()
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores; {versions()}")
    print(f"before: {load()}")
    print(f"study: {args.runs} runs of rocker_bogie_flat_sand.toml (rover rocker_bogie, law bekker, "
          f"soil mars_regolith ± cohesion, dt 1 ms, {args.duration:g} s each = "
          f"{int(round(args.duration / 1e-3))} steps)")
    res = []
    with tempfile.TemporaryDirectory() as d:
        path = _study_file(d, args.runs, args.duration)
        S.prestart(path)  # as `rover-sim study` does: the workers' forkserver warms up meanwhile
        t0 = time.perf_counter()
        study = S.load_study(path)
        checked = time.perf_counter() - t0
        ready = _forkserver_ready() + checked
        print(f"reading and checking the study: {checked:.2f} s; the workers' forkserver ready "
              f"{ready:.2f} s after it started (imports and the kernels' load, on the other core)")
        if args.ceiling:
            alone, pair = ceiling(study.file, args.ceiling)
            print(f"machine ceiling without Dask: {args.ceiling} runs in one process {alone:.2f} s "
                  f"alone, {pair[0]:.2f} s and {pair[1]:.2f} s as two processes at once: two "
                  f"cores give {2 * alone / max(pair):.2f}× one ({load()})", flush=True)
        from distributed import LocalCluster

        for k, label in enumerate(args.engines.split(",")):
            tag = f"{label}#{k}"
            if label == "scheduler2":
                with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=":0",
                                  silence_logs=logging.ERROR) as cluster:
                    # as `rover-sim study --scheduler` does: the workers load the kernels
                    # while the study is checked (untimed here, as for the local engines)
                    S.prewarm(cluster.scheduler_address, path)
                    study = S.load_study(path)
                    res.append(measure(study, d, tag, 2, cluster.scheduler_address))
            else:
                res.append(measure(study, d, tag, int(label[len("jobs"):]), None))
            print(f"  {tag} done ({load()})", flush=True)
    print(f"{'engine':<14}{'runs':>6}{'wall s':>9}{'runs/min':>10}{'steady runs/min':>17}"
          f"{'first row s':>13}{'run s':>8}{'at once':>9}{'failed':>8}")
    for r in res:
        print(f"{r['label']:<14}{r['n']:>6}{r['wall']:>9.1f}{r['rpm']:>10.1f}{r['steady']:>17.1f}"
              f"{r['first']:>13.1f}{r['per_run']:>8.3f}{r['conc']:>9.2f}{r['bad']:>8}")
    by = {}
    for r in res:  # the best of each engine's repeats
        key_ = r["label"].split("#")[0]
        if key_ not in by or r["steady"] > by[key_]["steady"]:
            by[key_] = r
    import statistics

    for num, den, target in (("jobs2", "jobs1", "target >= 1.8×"),
                             ("scheduler2", "jobs2", "target within 20 %")):
        pairs = [(a, b) for a, b in zip(res, res[1:])
                 if a["label"].startswith(den + "#") and b["label"].startswith(num + "#")]
        for key, what in (("rpm", "end to end"), ("steady", "steady")) if pairs else ():
            xs = [b[key] / a[key] for a, b in pairs]
            print(f"{num} / the {den} just before it ({what}), {len(xs)} pair(s): median "
                  f"{statistics.median(xs):.2f} ({', '.join(f'{x:.2f}' for x in xs)}; {target})")
    print("ratios from the best repeat of each engine:")
    if "jobs1" in by and "jobs2" in by:
        for key, what in (("rpm", "end to end"), ("steady", "steady")):
            x = by["jobs2"][key] / by["jobs1"][key]
            print(f"--jobs 2 / --jobs 1 ({what}): {x:.2f}× (target >= 1.8×)")
    for key, what in (("rpm", "end to end"), ("steady", "steady")):
        if "scheduler2" not in by or "jobs2" not in by:
            break
        x = by["scheduler2"][key] / by["jobs2"][key]
        print(f"--scheduler / --jobs 2 ({what}): {x:.2f} (target within 20 %)")
    print(f"after: {load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
