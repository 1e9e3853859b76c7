"""One run loop for every use: the CLI, the test bed, ``rover_sim.testing`` and the benchmarks.

:func:`rover_sim.scenario.build` returns a :class:`Run` (the constant :class:`Simulator`, the
initial state, the commands, the test-bed rig if any, the step count and the recording plan);
:func:`run` advances it and calls its observers after every step (Brax's "record first, render
later": observers copy what they keep from :class:`~rover_sim.simulator.SimData`, nothing is
attached to the simulator).  Observers:

- :class:`TraceRecorder`: the trace channels of DESIGN §6, every ``record_every`` steps; its
  ``n_records``-th record ends the run;
- :class:`RunStats`: the summary's figures, accumulated without a trace;
- :class:`Progress`: a callback with the step index;
- :class:`LawRecorder`: the law's inputs and outputs (problem, state, u_next, applied wrench);
- the test bed's steady-state detector (:mod:`rover_sim.testbed`).

An observer has ``start(run, data)`` (optional), ``after_step(run, data) -> bool`` (True stops
the run after this step) and ``finish(run, data)`` (optional, after the last step of a run that
did not raise; :class:`rover_sim.plausibility.Plausibility` reports there what held all run).
Without an observer that stops it, the run takes ``n_steps + 1`` steps (a record at t = duration
needs the step that starts there: its forces).
"""
from __future__ import annotations

import dataclasses
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from .simulator import SimData, Simulator


@dataclass(frozen=True)
class Run:
    """What a scenario builds: everything :func:`run` needs, nothing it computes."""

    sim: Simulator
    q0: np.ndarray
    v0: np.ndarray
    n_steps: int                         # steps of the duration (h = sim.h)
    record_every: int = 10
    t0: float = 0.0
    commands: tuple = ()
    rig: dict[str, Any] | None = None    # test bed: joints, speeds, load, extra force
    scenario: Any = None

    @property
    def h(self) -> float:
        return self.sim.h

    @property
    def duration(self) -> float:
        return self.n_steps * self.sim.h

    def with_steps(self, n_steps: int, record_every: int | None = None) -> "Run":
        return dataclasses.replace(self, n_steps=int(n_steps),
                                   record_every=self.record_every if record_every is None else int(record_every))


def run(r: Run, observers: Sequence[Any] = (), data: SimData | None = None,
        state: Any = None) -> SimData:
    """Advance ``r`` from its initial state until an observer stops it or ``n_steps + 1`` steps
    are done; returns the :class:`SimData` (its state is the last step's)."""
    sim = r.sim
    data = sim.create_data() if data is None else data
    data.reset(r.q0, r.v0, r.t0, state)
    for obs in observers:
        start = getattr(obs, "start", None)
        if start is not None:
            start(r, data)
    after = [obs.after_step for obs in observers]
    for _ in range(r.n_steps + 1):
        sim.advance(data)
        stop = False
        for fn in after:
            if fn(r, data):
                stop = True
        if stop:
            break
    for obs in observers:
        finish = getattr(obs, "finish", None)
        if finish is not None:
            finish(r, data)
    return data


# ------------------------------------------------------------------------------- observers
@dataclass
class Trace:
    channels: dict[str, np.ndarray]
    wheel_names: list[str]
    row_names: list[str]
    energy_J: float          # actuator work ∫ τ·v dt, positive part (energy drawn), J
    body_names: list = field(default_factory=list)   # links with body contact (body_* channels)

    def __getitem__(self, key):
        return self.channels[key]


class TraceRecorder:
    """The trace channels of DESIGN §6 (``time, q, v, base_position, wheel_sinkage, wheel_slip,
    wheel_slip_angle, wheel_force (t, l, n), wheel_torque``) plus contact flags, frames, points,
    joint efforts and joint-row multipliers, sampled every ``record_every`` steps: row k holds
    the state at t_k and what acted over the step from it.  ``wheel_torque = r F_t − M_l`` of the
    applied wrench: the soil torque about the axle the motor has to supply.  Ends the run at its
    last record (t = duration)."""

    def __init__(self, record_every: int | None = None, n_records: int | None = None,
                 law_extras: bool | None = None):
        self.every, self.n_rec = record_every, n_records
        self.law_extras = law_extras   # None: the scenario's [record] law_extras
        self.trace: Trace | None = None

    def start(self, r: Run, data: SimData) -> None:
        sim = r.sim
        self.every = int(self.every or r.record_every)
        if self.n_rec is None:
            self.n_rec = r.n_steps // self.every + 1
        n, nw, nq, nv = self.n_rec, sim.nw, sim.model.nq, sim.model.nv
        self.ch = {
            "time": np.empty(n), "q": np.empty((n, nq)), "v": np.empty((n, nv)),
            "base_position": np.empty((n, 3)), "wheel_sinkage": np.empty((n, nw)),
            "wheel_slip": np.empty((n, nw)), "wheel_slip_angle": np.empty((n, nw)),
            "wheel_force": np.empty((n, nw, 3)), "wheel_torque": np.empty((n, nw)),
            "wheel_in_contact": np.empty((n, nw), dtype=bool),
            "wheel_frame": np.empty((n, nw, 3, 3)), "wheel_contact_point": np.empty((n, nw, 3)),
            "joint_effort": np.empty((n, nv)), "row_force": np.empty((n, len(sim.row_names))),
        }
        self._ex = sim.extras if sim.extras.body_names else None
        if self._ex is not None:   # which bodies touch the ground (rover_sim.body_contact)
            nb = len(self._ex.body_names)
            self.ch["body_in_contact"] = np.zeros((n, nb), dtype=bool)
            self.ch["body_force"] = np.zeros((n, nb, 3))
        self.i, self.energy, self._r = 0, 0.0, sim.contact.r
        # a deformable terrain: its cells at the end, and snapshots evenly over the records
        self._td = data.terrain
        self._snap = set()
        if self._td is not None:
            m = min(self._td.terrain.snapshots, n)
            self._snap = {int(round(x)) for x in np.linspace(0, n - 1, m)} if m > 1 else {n - 1}
        self._floating, self._h = sim.model.floating, sim.h
        if self.law_extras is None:
            self.law_extras = r.scenario is not None and r.scenario.record.law_extras
        self._law_keys = None          # the law's extras, known at the first sample
        self.trace = Trace(self.ch, [w.name for w in sim.model.wheels], list(sim.row_names), 0.0,
                           list(sim.extras.body_names))

    def after_step(self, r: Run, data: SimData) -> bool:
        k = data.k - 1
        if k % self.every == 0:
            ch, i, cs, lam = self.ch, self.i, data.contact, data.lam_out
            ch["time"][i] = data.t_prev
            ch["q"][i] = data.q_prev
            ch["v"][i] = data.v_prev
            ch["base_position"][i] = data.q_prev[:3] if self._floating else cs.W_p_O.mean(axis=0)
            ch["wheel_sinkage"][i] = cs.z
            ch["wheel_slip"][i] = cs.slip
            ch["wheel_slip_angle"][i] = cs.slip_angle
            ch["wheel_force"][i] = lam[:, :3]
            ch["wheel_torque"][i] = self._r * lam[:, 0] - lam[:, 4]
            ch["wheel_in_contact"][i] = cs.in_contact
            ch["wheel_frame"][i] = cs.W_R_C
            ch["wheel_contact_point"][i] = cs.W_p_C
            ch["joint_effort"][i] = data.tau
            ch["row_force"][i] = data.mu / self._h
            if self._ex is not None:
                ch["body_in_contact"][i], ch["body_force"][i] = self._ex.body_state(data.xw)
            if self.law_extras:
                self._record_law_extras(r.sim, data, i)
            if i in self._snap:
                self._td.snapshot(data.t)
            self.i += 1
            if self.i == self.n_rec:
                return True
        self.energy += self._h * max(data.power, 0.0)
        self.trace.energy_J = self.energy
        return False

    def _record_law_extras(self, sim: Simulator, data: SimData, i: int) -> None:
        """``law_<name>`` (N, nw): the law's per-wheel diagnostics (``LawOutput.extras``) of the
        step just taken, from its Python ``evaluate`` on the inputs the step's kernel had (the
        compiled step does not compute them)."""
        problem, state = law_inputs(sim, data, copy=False)
        extras = sim.law.evaluate(problem, state).extras
        if self._law_keys is None:
            self._law_keys = [k for k, v in extras.items() if np.shape(v) == (sim.nw,)]
            for k in self._law_keys:
                self.ch["law_" + k] = np.zeros((self.n_rec, sim.nw))
        for k in self._law_keys:
            self.ch["law_" + k][i] = extras[k]

    def result(self) -> Trace:
        """The trace of the records made (all of them when the run ended normally)."""
        tr = self.trace
        ch = {k: v[:self.i] for k, v in self.ch.items()}
        if self._td is not None:
            from .deformable import trace_channels

            ch.update(trace_channels(self._td))
        return Trace(ch, tr.wheel_names, tr.row_names, self.energy, tr.body_names)


class RunStats:
    """The figures of the run summary, accumulated while the run goes, so that a run holds no
    trace for them (``rover-sim run --no-trace``, and a run of any length): sampled like the
    trace (every ``record_every`` steps, record i at t_i), it keeps the base path length
    Σ‖Δp_xy‖, the first and last base position, each wheel's largest sinkage, the means over the
    records i ≥ ⌈0.1 (n−1)⌉ ("after the first 10 %") of slip, F_t, F_n and wheel torque
    ``r F_t − M_l``, the mean slip of the wheels in contact over those records, the positive
    work of the prescribed-velocity rows Σ_i max(λ_i v_i, 0)(t_{i+1} − t_i) (a test bed's
    motors), the mean joint-row forces over the records i ≥ ⌈0.75 (n−1)⌉ (the rig's
    measurements), the actuator energy ∫ max(τ·v, 0) dt of every step, and the first record
    whose wheel force, row force or joint effort exceeds ``force_limit`` (a blow-up the velocity
    check missed).  Its last record ends the run, as :class:`TraceRecorder`'s does."""

    def __init__(self, force_limit: float = np.inf):
        self.force_limit = force_limit

    def start(self, r: Run, data: SimData) -> None:
        sim = r.sim
        self.every, self._h = int(r.record_every), sim.h
        self.n_rec = r.n_steps // self.every + 1
        self.i_late = int(np.ceil(0.1 * (self.n_rec - 1) - 1e-9))
        self.i_rig = int(np.ceil(0.75 * (self.n_rec - 1) - 1e-9))
        self._floating, self._r = sim.model.floating, sim.contact.r
        self.wheel_names = [w.name for w in sim.model.wheels]
        self.row_names = list(sim.row_names)
        self._vel = [(i, sim.model.iv(n.split(":", 1)[1])) for i, n in enumerate(self.row_names)
                     if n.startswith("velocity:")]
        nw, nr = sim.nw, len(self.row_names)
        self.i, self.path, self.energy_J, self.row_work_J = 0, 0.0, 0.0, 0.0
        self.p_first = self.p_last = None
        self.t_first = self.t_last = 0.0
        self.max_sinkage = np.full(nw, -np.inf)
        self.n_late, self.n_rig, self.n_on, self.on_slip_sum = 0, 0, 0, 0.0
        self.late_sum = {k: np.zeros(nw) for k in ("slip", "F_t", "F_n", "torque")}
        self.rig_sum = np.zeros(nr)
        self._P_prev: np.ndarray | None = None
        self.excess: tuple[str, float, float] | None = None   # (channel, t, |value|)

    def after_step(self, r: Run, data: SimData) -> bool:
        if (data.k - 1) % self.every == 0:
            self._record(data)
            if self.i == self.n_rec:
                return True
        self.energy_J += self._h * max(data.power, 0.0)
        return False

    def _record(self, data: SimData) -> None:
        cs, lam, t = data.contact, data.lam_out, data.t_prev
        p = data.q_prev[:3].copy() if self._floating else cs.W_p_O.mean(axis=0)
        rows = data.mu / self._h
        if self.i == 0:
            self.p_first, self.t_first = p, t
        else:
            self.path += float(np.hypot(*(p[:2] - self.p_last[:2])))
        if self._vel:
            P = np.array([rows[i] * data.v_prev[iv] for i, iv in self._vel])
            if self._P_prev is not None:
                self.row_work_J += float(np.maximum(self._P_prev, 0.0).sum()) * (t - self.t_last)
            self._P_prev = P
        self.max_sinkage = np.maximum(self.max_sinkage, cs.z)
        if self.i >= self.i_late:
            self.n_late += 1
            for key_, x in (("slip", cs.slip), ("F_t", lam[:, 0]), ("F_n", lam[:, 2]),
                            ("torque", self._r * lam[:, 0] - lam[:, 4])):
                self.late_sum[key_] += x
            on = np.asarray(cs.in_contact, bool)
            self.on_slip_sum += float(cs.slip[on].sum())
            self.n_on += int(on.sum())
        if self.i >= self.i_rig:
            self.n_rig += 1
            self.rig_sum += rows
        if self.excess is None:
            for name, x in (("wheel force", lam[:, :3]), ("row force", rows),
                            ("joint effort", data.tau)):
                m = float(np.abs(x).max()) if np.size(x) else 0.0
                if m > self.force_limit:
                    self.excess = (name, float(t), m)
                    break
        self.p_last, self.t_last = p, t
        self.i += 1

    def late_mean(self, key_: str) -> np.ndarray:
        return self.late_sum[key_] / max(self.n_late, 1)

    @property
    def mean_slip(self) -> float:
        """Mean slip of the wheels in contact after the first 10 % (NaN if none was)."""
        return self.on_slip_sum / self.n_on if self.n_on else float("nan")

    def rig_mean(self, row: str) -> float:
        return float(self.rig_sum[self.row_names.index(row)] / max(self.n_rig, 1))


def record_bytes(sim: Simulator) -> int:
    """Bytes one :class:`TraceRecorder` record holds: the float64 channels of its ``start``
    (time, q, v, base position, per wheel sinkage, slip, slip angle, force 3, torque, frame 9,
    contact point 3, joint efforts, row forces) and one bool per wheel."""
    nw, nq, nv, nrows = sim.nw, sim.model.nq, sim.model.nv, len(sim.row_names)
    floats = 1 + nq + nv + 3 + nw * (1 + 1 + 1 + 3 + 1 + 9 + 3) + nv + nrows
    return 8 * floats + nw


def trace_bytes(r: Run, record_every: int | None = None) -> int:
    """Bytes the trace of ``r`` takes in memory once recorded (every ``record_every`` steps,
    default the run's): what :class:`TraceRecorder` allocates at the start."""
    every = int(record_every or r.record_every)
    return (r.n_steps // every + 1) * record_bytes(r.sim)


@dataclass
class Progress:
    """Calls ``callback(k)`` after step k."""

    callback: Callable[[int], None]

    def after_step(self, r: Run, data: SimData) -> bool:
        self.callback(data.k - 1)
        return False


@dataclass
class LawRecorder:
    """Records the law's inputs and outputs of a real run: ``records`` gets
    ``(problem, state, u_next, lam_applied)`` of every ``every``-th step from time ``t_from`` on
    (copies; the problem's dynamics operator, if the law needs one, frozen as
    :class:`rover_sim.testing.FrozenDynamics`; the state in the law's own form)."""

    every: int = 1
    t_from: float = -np.inf
    records: list = field(default_factory=list)

    def after_step(self, r: Run, data: SimData) -> bool:
        k = data.k - 1
        if k % self.every or data.t_prev < self.t_from - 1e-12:
            return False
        problem, state = law_inputs(r.sim, data)
        self.records.append((problem, state, data.u_next.copy(), data.lam_out.copy()))
        return False


ANNOUNCE_AFTER_S = 2.0   # a first step still running after this long is compiling (a cold cache)


def warm_up(sim: Simulator, q0: np.ndarray, v0: np.ndarray,
            announce: Callable[[], None] | None = None, after: float = ANNOUNCE_AFTER_S) -> float:
    """Seconds of one step, discarded: the first step of a process compiles the Numba kernels (or
    loads them from Numba's cache), which is not simulation time.  It runs on a data of its own:
    the run that follows is unchanged.  ``announce`` is called once, from a timer thread, if the
    step is still running after ``after`` seconds (loading from the cache takes under one: the
    kernels are being compiled), so that a user is told before the wait, not after it."""
    timer = threading.Timer(after, announce) if announce is not None else None
    if timer is not None:
        timer.daemon = True
        timer.start()
    t0 = time.perf_counter()
    try:
        sim.step(sim.create_data(), q0, v0, 0.0, None)
    except Exception:  # noqa: BLE001 - the run itself reports whatever this step would raise
        pass
    finally:
        if timer is not None:
            timer.cancel()
    return time.perf_counter() - t0


def law_inputs(sim: Simulator, data: SimData, copy: bool = True):
    """``(problem, state)`` the law saw in the step ``data`` just took (the dynamics operator
    frozen as :class:`rover_sim.testing.FrozenDynamics` for a law that needs one).  ``copy``:
    arrays of their own, to keep (``LawRecorder``); False: views of ``data``, valid until the
    next step (a recorder that evaluates the law at once)."""
    from .testing import FrozenDynamics

    dyn = None
    if sim.law.needs_dynamics:
        d = sim.dynamics(data)
        dyn = FrozenDynamics(d.delassus().copy(), d.u_free().copy())
    problem = sim.problem(data.contact.copy() if copy else data.contact, data.t_prev, dyn)
    if copy:
        problem = dataclasses.replace(problem, r=np.array(problem.r), b=np.array(problem.b))
    return problem, sim.law_state(data.state_prev)


def simulate(sim: Simulator, q0: np.ndarray, v0: np.ndarray, duration: float,
             record_every: int = 10, progress: Callable[[int], None] | None = None,
             t0: float = 0.0, state: Any = None) -> Trace:
    """:func:`run` of ``sim`` from (q0, v0) for ``duration`` with a :class:`TraceRecorder`."""
    rec = TraceRecorder(record_every)
    obs = [rec] + ([Progress(progress)] if progress is not None else [])
    run(Run(sim, q0, v0, int(round(duration / sim.h)), record_every, t0), obs, state=state)
    return rec.result()


def record_law(sim: Simulator, q: np.ndarray, v: np.ndarray, seconds: float, every: int = 1,
               t_from: float = -np.inf) -> list:
    """Run ``sim`` from (q, v) for ``seconds`` and return :class:`LawRecorder`'s records."""
    rec = LawRecorder(every, t_from)
    n = int(round(seconds / sim.h))
    run(Run(sim, q, v, max(n - 1, 0)), [rec])
    return rec.records
