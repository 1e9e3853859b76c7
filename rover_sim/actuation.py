"""Actuation: schedules, joint commands, and the joint rows ``A v = b(t)`` they and the URDF imply.

A :class:`JointCommand` drives joints with a :class:`Schedule` (a value over time):

- ``speed``: a servo ``τ = k (ω*(t + h) − v_{k+1})``, saturated at ``limit``.  Unsaturated, its
  damping ``D = k`` is taken implicitly by the step (``M̃ = M + h D − …``), so a stiff servo does
  not limit h; saturated, ``τ = ± limit`` is explicit.
- ``torque``: an effort ``τ*(t)`` (N·m or N) over [t, t + h].
- ``velocity``: a row ``e_jᵀ v_{k+1} = ω*(t + h)`` (prescribed motion: a test-bed carriage).
- ``hold``: a row ``e_jᵀ v_{k+1} = θ̇*(t) + α (θ*(t + h) − θ_j)/h`` (Baumgarte at the velocity
  level: the position error decays by 1 − α per step; continuous joints take the shortest way
  round).

Each URDF ``<mimic>`` pair is a row ``v_j − m v_k = −α φ/h`` with ``φ = q_j − m q_k − offset``.

Wheel commands are in the rover's forward sense: a wheel joint whose positive spin rolls backwards
(a mirrored axle, ``Wheel.sign = −1``, :mod:`rover_sim.model`) gets every command negated
(``ω* → σ ω*``, ``τ* → σ τ*``, ``θ* → σ θ*``), here and nowhere else: such joints read a
negated copy of their command's value, so the kernel is the same for every rover.

:class:`Actuation` compiles the commands once into the constant tables of :func:`actuate`, the
kernel every step calls: per step only the values of the schedules with more than one knot are
evaluated in Python, and not even those once every schedule is past its last knot.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from contact_laws._jit import njit

KINDS = ("speed", "torque", "velocity", "hold")


@dataclass(frozen=True)
class Schedule:
    """A value over time: piecewise linear through ``(times, values)``, held outside."""

    times: tuple[float, ...]
    values: tuple[float, ...]

    @classmethod
    def constant(cls, value: float) -> "Schedule":
        return cls((0.0,), (float(value),))

    def __call__(self, t: float) -> float:
        ts, fs = self.times, self.values
        if len(ts) == 1:
            return fs[0]
        if not t < ts[-1]:
            return float(fs[-1]) if t == t else math.nan
        if t <= ts[0]:
            return float(fs[0])
        j = bisect.bisect_right(ts, t) - 1
        if ts[j] == t:
            return float(fs[j])
        slope = (fs[j + 1] - fs[j]) / (ts[j + 1] - ts[j])
        return float(slope * (t - ts[j]) + fs[j])

    def rate(self, t: float) -> float:
        """Slope at t (a held position that moves); 0 outside the knots."""
        ts = self.times
        if len(ts) == 1 or not ts[0] <= t < ts[-1]:
            return 0.0
        j = bisect.bisect_right(ts, t) - 1
        return (self.values[j + 1] - self.values[j]) / (ts[j + 1] - ts[j])


@dataclass(frozen=True)
class JointCommand:
    """Actuation of one or more joints (module docstring for the kinds)."""

    kind: str
    joints: tuple[str, ...]
    value: Schedule
    gain: float = 20.0      # N·m·s/rad, speed servo
    limit: float = math.inf  # N·m, speed servo torque limit


# ops[k] = [op, i_v, i_q, i_q2, row, command, continuous]; vals[k] = [gain, limit, multiplier, offset]
OP_MIMIC, OP_HOLD, OP_SPEED, OP_TORQUE, OP_VELOCITY = 0, 1, 2, 3, 4
_OP = {"hold": OP_HOLD, "speed": OP_SPEED, "torque": OP_TORQUE, "velocity": OP_VELOCITY}


@njit
def actuate(q, v, cmd_val, cmd_rate, h, alpha, ops, vals, f, D, b_J):
    """Explicit efforts f, implicit servo damping D (diagonal) and the row targets b_J.

    ``cmd_val[c]``: command c's schedule value (at t + h for speed, velocity and hold, at t for
    torque); ``cmd_rate[c]``: its slope at t (holds)."""
    for j in range(f.shape[0]):
        f[j] = 0.0
        D[j] = 0.0
    for k in range(ops.shape[0]):
        op, iv, iq, iq2, row, c = ops[k, 0], ops[k, 1], ops[k, 2], ops[k, 3], ops[k, 4], ops[k, 5]
        if op == OP_MIMIC:
            phi = q[iq] - vals[k, 2] * q[iq2] - vals[k, 3]
            b_J[row] = -alpha * phi / h
        elif op == OP_HOLD:
            if ops[k, 6]:      # continuous joint: q = (cos θ, sin θ), shortest way round
                err = cmd_val[c] - math.atan2(q[iq + 1], q[iq])
                err = (err + math.pi) % (2.0 * math.pi) - math.pi
            else:
                err = cmd_val[c] - q[iq]
            b_J[row] = cmd_rate[c] + alpha * err / h
        elif op == OP_VELOCITY:
            b_J[row] = cmd_val[c]
        elif op == OP_SPEED:
            gain, limit = vals[k, 0], vals[k, 1]
            tau = gain * (cmd_val[c] - v[iv])
            if abs(tau) >= limit:
                f[iv] += limit if tau > 0.0 else -limit
            else:
                f[iv] += tau
                D[iv] += gain
        else:                  # OP_TORQUE
            f[iv] += cmd_val[c]


class Actuation:
    """The constant actuation of a simulator: the joint rows ``A_J`` and the tables of
    :func:`actuate`.  ``row_names[i]`` names row i (``mimic:J``, ``velocity:J``, ``hold:J``)."""

    def __init__(self, model, commands: Sequence[JointCommand]):
        self.commands = tuple(commands)
        pm = model.pin_model
        continuous = {pm.names[j] for j in range(1, pm.njoints) if pm.joints[j].nq == 2}
        sign = {w.joint: getattr(w, "sign", 1.0) for w in model.wheels}
        rows, names, ops, vals = [], [], [], []
        negated: list[int] = []  # commands that have a negated copy, slot len(commands) + i

        def new_row(iv_a, iv_b=None, m=0.0):
            row = np.zeros(model.nv)
            row[iv_a] = 1.0
            if iv_b is not None:
                row[iv_b] -= m
            rows.append(row)
            return len(rows) - 1

        for mm in model.mimics:
            k = new_row(model.iv(mm.joint), model.iv(mm.mimicked), mm.multiplier)
            names.append(f"mimic:{mm.joint}")
            ops.append([OP_MIMIC, 0, model.iq(mm.joint), model.iq(mm.mimicked), k, 0, 0])
            vals.append([0.0, 0.0, mm.multiplier, mm.offset])
        for c, cmd in enumerate(self.commands):
            if cmd.kind not in KINDS:
                raise ValueError(f"commands.kind: unknown '{cmd.kind}' (one of {', '.join(KINDS)})")
            for j in cmd.joints:
                iv, iq = model.iv(j), model.iq(j)  # KeyError names the joint
                k = 0
                if cmd.kind in ("velocity", "hold"):
                    k = new_row(iv)
                    names.append(f"{cmd.kind}:{j}")
                slot = c
                if sign.get(j, 1.0) < 0.0:
                    if c not in negated:
                        negated.append(c)
                    slot = len(self.commands) + negated.index(c)
                ops.append([_OP[cmd.kind], iv, iq, 0, k, slot, int(j in continuous)])
                vals.append([cmd.gain, cmd.limit, 0.0, 0.0])
        self.A_J = np.array(rows, dtype=float).reshape(-1, model.nv)
        self.row_names = tuple(names)
        self.ops = np.array(ops, dtype=np.int64).reshape(-1, 7)
        self.vals = np.array(vals, dtype=float).reshape(-1, 4)
        # at which time each command is read (module docstring), and from when all are constant
        self._late = tuple(cmd.kind != "torque" for cmd in self.commands)
        self._hold = tuple(cmd.kind == "hold" for cmd in self.commands)
        self.t_const = max((cmd.value.times[-1] for cmd in self.commands), default=-math.inf)
        self._negated = np.array(negated, dtype=np.int64)
        self._val_end = self._with_negated(np.array([float(cmd.value.values[-1])
                                                      for cmd in self.commands]))
        self._zero = np.zeros(len(self.commands) + len(negated))
        self._rate0 = self._with_negated(np.zeros(len(self.commands)))  # −0 in negated slots
        # before t_const only the schedules with more than one knot change: each with its slot,
        # read time, whether its slope is a hold's, and its negated slot (−1: none)
        self._live = tuple(
            (c, cmd.value, late, hold,
             len(self.commands) + negated.index(c) if c in negated else -1)
            for c, (cmd, late, hold) in enumerate(zip(self.commands, self._late, self._hold))
            if len(cmd.value.times) > 1)
        for a in (self.A_J, self.ops, self.vals):  # (cmd values stay writeable: one kernel type)
            a.flags.writeable = False

    @property
    def n_rows(self) -> int:
        return self.A_J.shape[0]

    def values(self, t: float, h: float) -> tuple[np.ndarray, np.ndarray]:
        """``(cmd_val, cmd_rate)`` for the step from t (read-only arrays past ``t_const``)."""
        if t >= self.t_const:
            return self._val_end, self._zero
        # a one-knot schedule's value is its last one and its slope 0: start from those (fresh
        # arrays) and evaluate only the others (8 µs → 2.7 µs a step on the main job's ramp)
        th = t + h
        val, rate = self._val_end.copy(), self._rate0.copy()
        for c, sched, late, hold, c_neg in self._live:
            x = sched(th if late else t)
            val[c] = x
            if hold:
                rate[c] = sched.rate(t)
            if c_neg >= 0:
                val[c_neg], rate[c_neg] = -x, -rate[c]
        return val, rate

    def _with_negated(self, x: np.ndarray) -> np.ndarray:
        """The command values followed by the negated copies mirrored wheels read."""
        return np.concatenate([x, -x[self._negated]]) if len(self._negated) else x
