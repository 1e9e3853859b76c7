"""The single-wheel test bed at steady state: slip sweeps and the ``wheel`` answer.

A test-bed scenario (``[testbed]``, see :mod:`rover_sim.scenario`) holds the carriage at speed V
and the wheel at the spin that realises the slip s (:func:`rover_sim.scenario.rig_speeds`); the
vertical slider is free and carries the wheel load W.  Like a real rig, the measurements are the
constraint forces (DESIGN §4):

- ``drawbar_pull_N`` = −λ_carriage: the rail must hold the carriage back with −DP when the soil
  pushes the wheel forward with DP, so DP > 0 means the wheel pulls forward;
- ``torque_Nm`` = λ_wheel: the torque the spin constraint (the motor) applies to the wheel;
- ``sinkage_m``: the wheel's sinkage; ``normal_load_N``: the soil's normal force on the wheel.

Steady state is detected, not assumed: the four channels are averaged over consecutive windows of
``[testbed] window`` seconds, and the run is steady when each channel's mean changed by at most
``tol`` (relative to the larger of its magnitude and a floor: 0.1 mm of sinkage, 5 % of W for
forces, 5 % of W·r for torque) across each of the last two window pairs, and at least
``min_time`` has passed.  The row reported is the last window's mean.  A run that is not steady by
``max_time`` returns its last window with ``steady = False`` (the CLI warns).

``wheel_table`` answers ``rover-sim wheel``: a law with a ``steady_state(r, b, W, slips)`` method
(or the Bekker law, through :func:`contact_laws.bekker.steady_state`) is solved directly; any other
law runs this dynamic test bed with the given radius, width and load.
"""
from __future__ import annotations

import concurrent.futures as cf
import csv
import ctypes
import io
import multiprocessing as mp
import os
import signal
import sys
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .simulator import SimulationDiverged
from .run import run
from .scenario import Scenario, ScenarioError, build, scenario_from_dict

COLUMNS = ("slip", "sinkage_m", "drawbar_pull_N", "torque_Nm", "normal_load_N")
EXTRA_COLUMNS = ("steady", "time_s", "carriage_speed_m_s", "wheel_speed_rad_s")
TESTBED_URDF = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                            "models", "urdf", "single_wheel_testbed.urdf")


@dataclass(frozen=True)
class SteadyRow:
    slip: float
    sinkage_m: float          # m
    drawbar_pull_N: float     # N, > 0: the wheel pulls forward
    torque_Nm: float          # N·m, supplied by the motor
    normal_load_N: float      # N
    steady: bool = True       # False: max_time reached first (or the solver did not converge)
    time_s: float = float("nan")              # s of simulated time used
    carriage_speed_m_s: float = float("nan")
    wheel_speed_rad_s: float = float("nan")

    def values(self, columns: Sequence[str]) -> list:
        return [getattr(self, c) for c in columns]


# ------------------------------------------------------------------------- force sanity
def force_limit(sim) -> float:
    """N or N·m: larger contact or constraint forces in a trace mean the run has blown up
    (``rover-sim run`` checks the trace against it); 1000 × the rover's weight, at least 1e6.
    Contradictory constraints are caught in the step itself (the KKT rank check)."""
    return max(1e6, 1e3 * sim.model.total_mass * sim.gravity)


def first_excess(values: np.ndarray, limit: float) -> int | None:
    """Index of the first sample (leading axis) where some |value| exceeds ``limit``."""
    bad = np.abs(values.reshape(values.shape[0], -1)) > limit
    rows = np.flatnonzero(bad.any(axis=1))
    return int(rows[0]) if rows.size else None


def excess_message(what: str, value: float, limit: float) -> str:
    return f"{what} reached {value:.3g} (limit {limit:.3g}): the step is unstable"


# ------------------------------------------------------------------------------ detection
class _Windows:
    """Window means of the measured channels and the steadiness test of the module docstring."""

    def __init__(self, n_steps: int, floors: np.ndarray, tol: float):
        self.n, self.floors, self.tol = n_steps, floors, tol
        self.sum = np.zeros_like(floors)
        self.count = 0
        self.means: list[np.ndarray] = []

    def add(self, x: np.ndarray) -> bool:
        """Add one step's measurements; True when a window just closed."""
        self.sum += x
        self.count += 1
        if self.count < self.n:
            return False
        self.means.append(self.sum / self.count)
        self.sum = np.zeros_like(self.floors)
        self.count = 0
        return True

    def steady(self) -> bool:
        if len(self.means) < 3:
            return False
        for a, b in ((self.means[-3], self.means[-2]), (self.means[-2], self.means[-1])):
            scale = np.maximum(np.abs(b), self.floors)
            if np.any(np.abs(b - a) > self.tol * scale):
                return False
        return True


class SteadyState:
    """The run-loop observer of the test bed: window means of the measured channels (sinkage,
    drawbar pull = −λ_carriage, torque = λ_wheel, normal load) and the steadiness test of the
    module docstring; stops the run when steady (after ``min_time``)."""

    def __init__(self, r, progress: Callable[[float], None] | None = None):
        sim, rig, tb = r.sim, r.rig, r.scenario.testbed
        rows = sim.row_names
        self.i_car = rows.index(f"velocity:{rig['carriage_joint']}")
        self.i_whl = rows.index(f"velocity:{rig['wheel_joint']}")
        self.iw = rig["wheel_index"]
        W, rad = rig["load_N"], rig["radius"]
        self.win = _Windows(max(1, int(round(tb.window / sim.h))),
                            np.array([1e-4, 0.05 * W, 0.05 * W * rad, 0.05 * W]), tb.tol)
        self.min_time, self.h = tb.min_time, sim.h
        self.progress = progress
        self.steady, self.t = False, 0.0

    def after_step(self, r, data) -> bool:
        lam_rows = data.mu / self.h
        x = np.array([data.contact.z[self.iw], -lam_rows[self.i_car], lam_rows[self.i_whl],
                      data.lam_out[self.iw, 2]])
        self.t = data.t
        if self.win.add(x):
            if self.progress is not None:
                self.progress(self.t)
            if self.t >= self.min_time - 1e-12 and self.win.steady():
                self.steady = True
                return True
        return False


def run_to_steady(scn: Scenario, slip: float | None = None,
                  progress: Callable[[float], None] | None = None) -> SteadyRow:
    """Run the test bed of ``scn`` (at ``slip``, default its own) until steady (module doc)."""
    if scn.testbed is None:
        raise ScenarioError(scn.file, "testbed", "missing: this scenario is not a test bed")
    r = build(scn, slip)
    rig = r.rig
    obs = SteadyState(r, progress)
    run(r.with_steps(int(round(scn.testbed.max_time / r.h)) - 1), [obs])
    m = obs.win.means[-1] if obs.win.means else np.full(4, np.nan)
    return SteadyRow(rig["slip"], float(m[0]), float(m[1]), float(m[2]), float(m[3]), obs.steady,
                     obs.t, rig["v"], rig["omega"])


# ---------------------------------------------------------------------------------- sweeps
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _worker_init(parent: int) -> None:
    """A sweep worker: leaves Ctrl-C to the parent (which cancels it: no traceback per process),
    dies on SIGTERM (not the parent's Python handler, inherited by fork), and dies with its
    parent whatever kills it: Linux's PR_SET_PDEATHSIG sends it SIGKILL when the parent goes,
    even by ``kill -9``.  The workers stay in the parent's process group, so a ``kill`` of the
    group (a CI timeout, a shell's job control) reaches them too."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no libc prctl
            pass
    if os.getppid() != parent:  # the parent died before prctl took hold: nobody to work for
        os._exit(1)


def _pool_context():
    # fork: the worker is the child of this process's main thread (what PDEATHSIG watches)
    return mp.get_context("fork") if sys.platform.startswith("linux") else None


def _one(raw: Mapping[str, Any], file: str, base_dir: str, slip: float) -> SteadyRow:
    return run_to_steady(scenario_from_dict(raw, file, base_dir), slip)


def sweep(scn: Scenario, slips: Sequence[float], jobs: int = 1,
          on_row: Callable[[SteadyRow], None] | None = None) -> list[SteadyRow]:
    """One steady-state row per slip, in the order given; ``jobs`` > 1 uses processes."""
    for s in slips:
        if not (-1.0 <= s <= 1.0) or s != s:
            raise ScenarioError(scn.file, "--slips", f"slip {s!r} outside [-1, 1]")
    if scn.testbed is None:
        raise ScenarioError(scn.file, "testbed", "missing: a slip sweep needs the [testbed] table")
    if jobs <= 1 or len(slips) <= 1:
        out = []
        for s in slips:
            out.append(run_to_steady(scn, s))
            if on_row:
                on_row(out[-1])
        return out
    base_dir = os.path.dirname(os.path.abspath(scn.file))
    ex = cf.ProcessPoolExecutor(max_workers=min(jobs, len(slips)), mp_context=_pool_context(),
                                initializer=_worker_init, initargs=(os.getpid(),))
    try:
        futs = [ex.submit(_one, dict(scn.raw), scn.file, base_dir, float(s)) for s in slips]
        out = []
        for f in futs:
            out.append(f.result())
            if on_row:
                on_row(out[-1])
        ex.shutdown()
        return out
    except BaseException:
        _kill(ex)
        raise


def _kill(ex: cf.ProcessPoolExecutor) -> None:
    """Stop a pool now (Ctrl-C or a failed slip): cancel queued slips, end running workers."""
    procs = list((getattr(ex, "_processes", None) or {}).values())  # no public API for this
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.terminate()
    for p in procs:
        p.join(5.0)
        if p.is_alive():  # stuck in a compiled kernel that ignores SIGTERM: no choice
            p.kill()
            p.join()


# ------------------------------------------------------------------------- wheel command
def _steady_from_solver(law, r: float, b: float, W: float, slips: Sequence[float],
                        gravity: float = 9.81):
    """The law's own steady-state solver (``law.steady_state(r, b, W, slips, gravity=…)``, a
    mapping of columns), or None if it has none."""
    fn = law.steady_state      # the optional hook of ContactLaw (None when the law has none)
    return fn(r, b, W, list(slips), gravity=gravity) if callable(fn) else None


def _rows_from_solver(result: Mapping[str, Any]) -> list[SteadyRow]:
    cols = {c: np.atleast_1d(np.asarray(result[c], float)) for c in COLUMNS}
    ok = np.atleast_1d(result.get("converged", np.ones(cols["slip"].shape, bool)))
    return [SteadyRow(*(float(cols[c][i]) for c in COLUMNS), steady=bool(ok[i]))
            for i in range(cols["slip"].size)]


def wheel_scenario(law: str, soil: Mapping[str, Any], radius: float, width: float, load: float,
                   params: Mapping[str, Any] | None = None, gravity: float = 9.81,
                   dt: float = 1e-3, max_time: float = 20.0, speed: float = 0.1) -> Scenario:
    """The dynamic test bed for one wheel: the rig URDF with radius, width and load replaced."""
    raw = {"name": "wheel",
           "model": {"urdf": TESTBED_URDF, "wheel_radius": radius, "wheel_width": width},
           "terrain": {"kind": "flat"}, "soil": dict(soil),
           "contact": {"law": law, "params": dict(params or {})},
           "sim": {"dt": dt, "duration": max_time, "gravity": gravity},
           "testbed": {"speed": speed, "load_N": load, "max_time": max_time}}
    return scenario_from_dict(raw, "rover-sim wheel", os.getcwd())


def wheel_table(scn: Scenario, slips: Sequence[float], jobs: int = 1) -> tuple[list[SteadyRow], str]:
    """Steady rows for the wheel of ``scn`` (see :func:`wheel_scenario`) and how they were found."""
    tb = scn.testbed
    r, b = scn.model.wheel_radius, scn.model.wheel_width
    result = _steady_from_solver(scn.law, r, b, tb.load_N, slips, scn.sim.gravity)
    if result is not None:
        return _rows_from_solver(result), f"steady-state solver of law '{scn.law.name}'"
    return sweep(scn, slips, jobs), "dynamic test bed"


# ---------------------------------------------------------------------------------- output
def rows_to_csv(rows: Sequence[SteadyRow], extra: Sequence[str] = EXTRA_COLUMNS) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    cols = list(COLUMNS) + list(extra)
    w.writerow(cols)
    for row in rows:
        w.writerow([_fmt(x) for x in row.values(cols)])
    return buf.getvalue()


def _fmt(x: Any) -> str:
    if isinstance(x, bool):
        return "1" if x else "0"
    return f"{x:.10g}"


def read_csv(text: str) -> dict[str, np.ndarray]:
    """Columns of a sweep/wheel CSV as float arrays (for tests and scripts)."""
    rows = list(csv.reader(io.StringIO(text)))
    head, body = rows[0], rows[1:]
    return {h: np.array([float(r[i]) for r in body]) for i, h in enumerate(head)}


def plot_sweep(rows: Sequence[SteadyRow], path: str, title: str = "") -> None:
    """Drawbar pull, torque and sinkage against slip (PNG, written atomically)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .trace import atomic_write

    s = np.array([r.slip for r in rows])
    order = np.argsort(s)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), constrained_layout=True)
    for ax, attr, label in zip(axes, ("drawbar_pull_N", "torque_Nm", "sinkage_m"),
                               ("drawbar pull [N]", "torque [N·m]", "sinkage [mm]")):
        y = np.array([getattr(r, attr) for r in rows]) * (1e3 if attr == "sinkage_m" else 1.0)
        ax.plot(s[order], y[order], "o-")
        ax.set_xlabel("slip ratio [-]")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"), suffix=".png")
    plt.close(fig)
