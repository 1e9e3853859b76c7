"""The semi-implicit (linearly implicit) Euler step of DESIGN §4, and the actuators that drive it.

At step k with step size h, with everything evaluated at (q_k, v_k):

    M̃ Δv = h (f − c + A_wᵀ λ_w) + Âᵀ μ,        Â (v_k + Δv) = b̂,        v_{k+1} = v_k + Δv
    M̃ = M + h D − h A_wᵀ G A_w,                G = ∂λ_w/∂u_c (block diagonal per wheel)

``μ = h λ̂`` are the constraint impulses; ``λ̂`` are outputs (on the test bed the carriage row's
multiplier is the drawbar pull, the wheel-spin row's the axle torque).  ``D`` is the damping of
the speed servos, taken implicitly (``τ = k (ω* − v_{k+1})``) for the same reason ``G`` is: a stiff
servo must not limit the step.  ``Â`` stacks

- the joint rows ``A``: mimic couplings ``v_j − m v_k`` (target ``−α φ(q)/h`` so that the
  position residual ``φ = q_j − m q_k − offset`` decays by ``1 − α`` per step: Baumgarte at the
  velocity level), prescribed velocities ``e_jᵀ v = ω*(t)`` and held positions
  ``e_jᵀ v = θ̇*(t) + α (θ*(t) − θ_j)/h``;
- the rows a constraint law asks for (ideal rolling), with their targets.

The KKT system is solved through its Schur complement: ``X = M̃⁻¹ [r, Âᵀ]`` in one LAPACK call,
``(Â M̃⁻¹ Âᵀ + ε I) μ = b̂ − Â v_k − Â M̃⁻¹ r``.  The tiny ``ε`` (relative 1e-10) makes redundant
rows (six rolling wheels on one rigid chassis) solvable without changing a consistent answer.
Unilateral rows are handled by an active set: a wheel whose normal impulse would pull is released
and the system solved again.  Then ``q_{k+1} = pin.integrate(q_k, h v_{k+1})``.

The integrator never asks which law it holds: a law's needs reach it through :class:`LawOutput`
(``G``, ``rows``) and ``needs_dynamics`` (the Delassus operator of the step, built lazily).

Two implementations of the same step: :meth:`Simulator._step_compiled` (the default when Numba is
available: the kernels of :mod:`rover_sim._kernels`) and the NumPy/LAPACK path below it (the
reference, and what ``ROVER_SIM_JIT=0`` runs).  ``tests/test_step_jit.py`` holds them to the same
step from the same state.
"""
from __future__ import annotations

import bisect
import dataclasses
import functools
import math
import time
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import pinocchio as pin

from contact_laws import _jit
from contact_laws.base import ContactLaw, ContactProblem, LawOutput, delassus_rows, wrench_rows

from . import _kernels as K
from .contact import ContactState, WheelContact
from .model import RoverData, RoverModel
from .terrain import Terrain


class SimulationDiverged(RuntimeError):
    def __init__(self, step: int, t: float, what: str):
        super().__init__(f"simulation diverged at step {step} (t = {t:.6g} s): {what}")
        self.step, self.t, self.what = step, t, what


# ------------------------------------------------------------------------------- schedules
@dataclass(frozen=True)
class Schedule:
    """A value over time: piecewise linear through ``(times, values)``, held outside."""

    times: tuple[float, ...]
    values: tuple[float, ...]

    @classmethod
    def constant(cls, value: float) -> "Schedule":
        return cls((0.0,), (float(value),))

    def __call__(self, t: float) -> float:
        ts = self.times
        if len(ts) == 1:
            return self.values[0]
        # np.interp's arithmetic, without its array conversions (~5 µs a call on tuples)
        fs = self.values
        if not t < ts[-1]:
            return float(fs[-1]) if t == t else float(np.interp(t, ts, fs))
        if t <= ts[0]:
            return float(fs[0])
        j = bisect.bisect_right(ts, t) - 1
        if ts[j] == t:
            return float(fs[j])
        slope = (fs[j + 1] - fs[j]) / (ts[j + 1] - ts[j])
        return float(slope * (t - ts[j]) + fs[j])

    def rate(self, t: float) -> float:
        """Slope at t (for held positions that move)."""
        if len(self.times) == 1:
            return 0.0
        i = int(np.searchsorted(self.times, t, side="right")) - 1
        if i < 0 or i >= len(self.times) - 1:
            return 0.0
        return (self.values[i + 1] - self.values[i]) / (self.times[i + 1] - self.times[i])


@dataclass(frozen=True)
class JointCommand:
    """Actuation of one or more joints.

    kind: ``speed`` (servo ``τ = gain (ω* − v)``, saturated at ``limit``), ``torque`` (effort
    ``τ*(t)`` in N·m or N), ``velocity`` (prescribed velocity: a constraint row), ``hold``
    (prescribed position: a constraint row with Baumgarte).
    """

    kind: str
    joints: tuple[str, ...]
    value: Schedule
    gain: float = 20.0      # N·m·s/rad, speed servo
    limit: float = math.inf  # N·m, speed servo torque limit


KINDS = ("speed", "torque", "velocity", "hold")


@dataclass
class StepResult:
    q: np.ndarray
    v: np.ndarray
    state: Any
    contact: ContactState        # the simulator's ContactData: the next step overwrites it (.copy())
    lam_applied: np.ndarray      # (nw, 6) wrench on the wheels at C over the step
    tau: np.ndarray              # (nv,) actuator efforts applied (servo and torque commands)
    row_names: list[str]         # names of the joint rows
    lam_rows: np.ndarray         # multipliers λ̂ of the joint rows (forces / torques)
    v_abs_max: float | None = None  # max |v|, NaN if v is not finite (the compiled step sets it)
    power: float | None = None      # τ·v, W (the compiled step sets it)


class _Factor:
    """One factorisation of the step's M̃ (n × n), reused for every right-hand side of the step.

    Cholesky (LAPACK ``potrf``) when M̃ is symmetric — the mass matrix with the servo damping and
    a law whose G is symmetric (or absent) — and positive definite; otherwise LU (``getrf``).
    Raw LAPACK: NumPy's ``linalg.solve`` costs ~10 µs of wrapping at n = 20, the factorisation
    itself ~1.5 µs.  The triangular solves are BLAS ``trsm`` rather than LAPACK ``getrs``:
    OpenBLAS runs ``getrs`` multi-threaded at any size, and on a busy machine a thread hand-off
    now and then costs milliseconds for a 20 × 20 solve."""

    __slots__ = ("_c", "_perm", "_chol")

    def __init__(self, M_t: np.ndarray, symmetric: bool):
        if symmetric:
            c, info = _potrf(M_t)           # upper: M̃ = Uᵀ U
            if info == 0:
                self._c, self._perm, self._chol = c, None, True
                return
        lu, piv, info = _getrf(M_t)         # P M̃ = L U, piv 0-based row interchanges
        if info < 0:  # pragma: no cover - bad argument, never for a square float matrix
            raise np.linalg.LinAlgError("getrf: illegal argument")
        if info > 0:
            raise np.linalg.LinAlgError("Singular matrix")
        perm = list(range(M_t.shape[0]))
        for i, p in enumerate(piv.tolist()):
            if p != i:
                perm[i], perm[p] = perm[p], perm[i]
        self._c, self._perm, self._chol = lu, perm, False

    def solve(self, B: np.ndarray) -> np.ndarray:
        """M̃⁻¹ B for B (n,) or (n, k)."""
        vec = B.ndim == 1
        if vec:
            B = B[:, None]
        c = self._c
        if self._chol:
            y = _trsm(1.0, c, B, trans_a=1)                  # Uᵀ y = B
            x = _trsm(1.0, c, y, overwrite_b=1)              # U x = y
        else:
            y = _trsm(1.0, c, B[self._perm], lower=1, diag=1, overwrite_b=1)  # L y = P B
            x = _trsm(1.0, c, y, overwrite_b=1)              # U x = y
        return x[:, 0] if vec else x


def _lapack(name):
    from scipy.linalg import blas, lapack

    return getattr(lapack, name, None) or getattr(blas, name)


_potrf, _getrf, _trsm = (_lapack(n) for n in ("dpotrf", "dgetrf", "dtrsm"))


def _small_solve(S: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x = S⁻¹ b for the small Schur systems (LU with partial pivoting, as np.linalg.solve)."""
    return _Factor(S, False).solve(b)


class _Dynamics:
    """The step's Delassus operator for laws with ``needs_dynamics`` (lazy).

    With F = M̃⁻¹ (factored once, shared with the final solve of the step), the joint rows A_J
    and their Schur complement S = A_J F A_Jᵀ + ε I:
    ``P = F A_wᵀ − F A_Jᵀ S⁻¹ A_J F A_wᵀ`` maps a wheel impulse to Δv with the joint rows held,
    ``W = A_w P`` and ``u_free = A_w (v + Δv_free)``.  The final step reuses ``dv_free`` and
    ``P``: for an explicit wrench λ_w the step's Δv is exactly ``dv_free + h P λ_w``."""

    def __init__(self, sim: "Simulator", M_t, r1, A_J, b_J, v, A_w):
        self._args = (sim, M_t, r1, A_J, b_J, v, A_w)
        self._W = None
        self._u_free = None
        self.factor = None      # _Factor of M_t, once built
        self.dv_free = None     # Δv with λ_w = 0 (joint rows enforced)
        self.P = None           # (nv, 6 nw)
        self.mu_free = None     # joint-row impulses with λ_w = 0
        self.mu_P = None        # (n_J, 6 nw): joint-row impulses per unit wheel impulse

    def _build(self):
        sim, M_t, r1, A_J, b_J, v, A_w = self._args
        nw6, nJ = A_w.shape[0], A_J.shape[0]
        if self.factor is None:
            self.factor = _Factor(M_t, True)
        X = self.factor.solve(np.concatenate([r1[:, None], A_w.T, sim._A_J_T], axis=1))
        Xr, XA_w, XA = X[:, 0], X[:, 1:1 + nw6], X[:, 1 + nw6:]
        if nJ:
            S = A_J @ XA
            S.flat[::nJ + 1] += sim._eps(S)
            rhs = np.empty((nJ, 1 + nw6))
            rhs[:, 0] = b_J - A_J @ v - A_J @ Xr
            np.negative(A_J @ XA_w, out=rhs[:, 1:])
            sol = _small_solve(S, rhs)
            mu, mu_P = sol[:, 0], sol[:, 1:]
            dv = Xr + XA @ mu
            P_Aw = XA_w + XA @ mu_P
        else:
            dv, P_Aw = Xr, XA_w
            mu, mu_P = np.zeros(0), np.zeros((0, nw6))
        W = A_w @ P_Aw
        W += W.T
        W *= 0.5
        self._W = W
        self._u_free = (A_w @ (v + dv)).reshape(-1, 6)
        self.dv_free, self.P, self.mu_free, self.mu_P = dv, P_Aw, mu, mu_P

    def delassus(self, rows=None):
        if self._W is None:
            self._build()
        return delassus_rows(self._W, rows)

    def u_free(self):
        if self._u_free is None:
            self._build()
        return self._u_free


_NO_FACTOR = np.empty((0, 0))


@functools.lru_cache(maxsize=64)
def _wrench_rows(nw: int, rows) -> np.ndarray:
    """:func:`contact_laws.base.wrench_rows`, once per (nw, rows): a law asks every step."""
    sel = wrench_rows(nw, rows)
    sel.flags.writeable = False
    return sel


class _CompiledDynamics:
    """:class:`_Dynamics`' operator through :func:`rover_sim._kernels.dyn_build` (lazy; once per
    set of rows asked for)."""

    def __init__(self, M, c, f, D, h, A_w, A_J, b_J, v):
        self._args = (M, c, f, D, h, A_w, A_J, b_J, v)
        self.built = False
        self._W = {}
        self._u_free = None
        self.Lr = _NO_FACTOR     # the Cholesky factor of M̃ (reversed order), once built

    def _build(self, rows):
        M, c, f, D, h, A_w, A_J, b_J, v = self._args
        sel = _wrench_rows(A_w.shape[0] // 6, rows)
        W, u_free = np.empty((sel.size, sel.size)), np.empty((A_w.shape[0] // 6, 6))
        Lr = np.empty((M.shape[0], M.shape[0]))
        if not K.dyn_build(M, c, f, D, h, A_w, sel, A_J, b_J, v, W, u_free, Lr):
            raise np.linalg.LinAlgError("Singular matrix")
        self._W[rows], self._u_free, self.Lr, self.built = W, u_free, Lr, True
        return W

    def delassus(self, rows=None):
        rows = None if rows is None else tuple(rows)
        W = self._W.get(rows)
        return W if W is not None else self._build(rows)

    def u_free(self):
        if not self.built:
            self._build(None)
        return self._u_free

    def seconds(self) -> float:
        """Time of the builds done (the timing hook moves it from the law's phase to the solve's)."""
        saved = (dict(self._W), self._u_free, self.Lr)
        t0 = time.perf_counter()
        for rows in saved[0]:
            self._build(rows)
        dt = time.perf_counter() - t0
        self._W, self._u_free, self.Lr = saved
        return dt


class Simulator:
    """Steps a rover with a contact law on a terrain.

    Constant after construction but for its workspaces (Pinocchio's ``data`` and the contact's
    :class:`~rover_sim.contact.ContactData`), which every :meth:`step` overwrites: the arrays of
    a :class:`StepResult`'s ``contact`` (and of the law's ``ContactProblem``) hold until the next
    step."""

    def __init__(self, model: RoverModel, terrain: Terrain, law: ContactLaw,
                 commands: Sequence[JointCommand] = (), h: float = 1e-3, gravity: float = 9.81,
                 baumgarte: float = 0.2, v_max: float = 1e3):
        # a private copy of the Pinocchio model: gravity is the simulator's, and the caller's
        # RoverModel stays constant (two simulators with different gravity may share it)
        model = dataclasses.replace(model, pin_model=pin.Model(model.pin_model))
        self.model, self.terrain, self.law = model, terrain, law
        self.h, self.gravity, self.baumgarte, self.v_max = float(h), float(gravity), baumgarte, v_max
        model.set_gravity(gravity)
        self.data: RoverData = model.create_data()
        self.contact = WheelContact(model, terrain)
        self._cd = self.contact.create_data()  # the contact workspace every step fills
        self.commands = tuple(commands)
        for cmd in self.commands:
            if cmd.kind not in KINDS:
                raise ValueError(f"commands.kind: unknown '{cmd.kind}' (one of {', '.join(KINDS)})")
            for j in cmd.joints:
                model.iv(j)  # KeyError names the joint
        pm = model.pin_model
        continuous = {pm.names[j] for j in range(1, pm.njoints) if pm.joints[j].nq == 2}
        # the joint rows A are constant; only their targets b(t) change
        rows = []
        for mm in model.mimics:
            row = np.zeros(model.nv)
            row[model.iv(mm.joint)] = 1.0
            row[model.iv(mm.mimicked)] -= mm.multiplier
            rows.append(row)
        self._mimic_idx = np.array([[model.iq(mm.joint), model.iq(mm.mimicked)] for mm in model.mimics],
                                   dtype=int).reshape(-1, 2)
        self._mimic_mult = np.array([mm.multiplier for mm in model.mimics])
        self._mimic_off = np.array([mm.offset for mm in model.mimics])
        self._row_names = [f"mimic:{mm.joint}" for mm in model.mimics]
        self._plan = []  # (command, v indices, q indices, continuous mask, row slice)
        for cmd in self.commands:
            ivs = np.array([model.iv(j) for j in cmd.joints], dtype=int)
            iqs = np.array([model.iq(j) for j in cmd.joints], dtype=int)
            cont = np.array([j in continuous for j in cmd.joints], dtype=bool)
            sl = slice(0, 0)
            if cmd.kind in ("velocity", "hold"):
                sl = slice(len(rows), len(rows) + len(ivs))
                for iv in ivs:
                    row = np.zeros(model.nv)
                    row[iv] = 1.0
                    rows.append(row)
                self._row_names += [f"{cmd.kind}:{j}" for j in cmd.joints]
            self._plan.append((cmd, ivs, iqs, cont, sl))
        self._A_J = np.array(rows).reshape(-1, model.nv)
        self._A_J_T = np.ascontiguousarray(self._A_J.T)
        self._nm = self._mimic_idx.shape[0]
        self._any_cont = {id(p[0]): bool(p[3].any()) for p in self._plan}
        # holds at a constant position on non-continuous joints (the usual steering holds) are
        # one vectorised row block: b = α (θ* − θ)/h; every other command keeps its own entry
        const_hold = [p for p in self._plan if p[0].kind == "hold" and len(p[0].value.times) == 1
                      and not p[3].any()]
        self._plan_loop = [p for p in self._plan if not any(p is c for c in const_hold)]
        self._hold_rows = np.concatenate([np.arange(p[4].start, p[4].stop) for p in const_hold]
                                         ).astype(int) if const_hold else None
        self._hold_iq = np.concatenate([p[2] for p in const_hold]) if const_hold else None
        self._hold_val = np.concatenate([np.full(len(p[2]), float(p[0].value.values[0]))
                                         for p in const_hold]) if const_hold else None
        if const_hold and np.array_equal(self._hold_rows, np.arange(self._hold_rows[0],
                                                                    self._hold_rows[-1] + 1)):
            self._hold_rows = slice(int(self._hold_rows[0]), int(self._hold_rows[-1]) + 1)
        self.nw = model.nw
        # wheel i's rows of A_w vanish outside the columns that support it (kernels: A_iᵀ G_i A_i)
        # (row i: the count, then the columns)
        sup_mask = self.contact._support > 0.0
        self._sup = np.zeros((self.nw, 1 + model.nv), dtype=np.int64)
        for i in range(self.nw):
            cols = np.flatnonzero(sup_mask[i])
            self._sup[i, 0] = cols.size
            self._sup[i, 1:1 + cols.size] = cols
        self._G0 = np.zeros((self.nw, 6, 6))
        self._build_actuation_plan()
        self.compiled = _jit.ENABLED  # the compiled step (rover_sim._kernels); False: NumPy path
        self.timing = None  # optional: a dict; step() then adds seconds per phase (benchmarks)

    def _build_actuation_plan(self):
        """The compiled actuation (``_kernels.actuate``): mimic rows, constant holds, speed servos
        and torques as rows of one integer and one float table; schedule-driven velocity and hold
        rows stay in Python (``_plan_rows``)."""
        ops, vals = [], []
        for k, (j, jm) in enumerate(self._mimic_idx):
            ops.append([K.OP_MIMIC, 0, j, jm, k, 0])
            vals.append([0.0, 0.0, self._mimic_mult[k], self._mimic_off[k]])
        if self._hold_rows is not None:
            rows = np.arange(self._A_J.shape[0])[self._hold_rows]
            for row, iq, val in zip(rows, self._hold_iq, self._hold_val):
                ops.append([K.OP_HOLD, 0, iq, 0, row, 0])
                vals.append([0.0, 0.0, 0.0, val])
        self._cmd_compiled, self._plan_rows = [], []
        for p in self._plan_loop:
            cmd, ivs = p[0], p[1]
            if cmd.kind not in ("speed", "torque"):
                self._plan_rows.append(p)
                continue
            c = len(self._cmd_compiled)
            self._cmd_compiled.append((cmd.value, cmd.kind == "speed"))
            for iv in ivs:
                ops.append([K.OP_SPEED if cmd.kind == "speed" else K.OP_TORQUE, iv, 0, 0, 0, c])
                vals.append([cmd.gain, cmd.limit, 0.0, 0.0])
        # Schedule holds its last value from its last knot on (Schedule.__call__)
        self._cmd_t_end = max((value.times[-1] for value, _ in self._cmd_compiled), default=-math.inf)
        self._cmd_val_end = np.array([float(value.values[-1]) for value, _ in self._cmd_compiled])
        self._cmd_val_end.flags.writeable = False
        self._ops = np.array(ops, dtype=np.int64).reshape(-1, 6)
        self._vals = np.array(vals, dtype=float).reshape(-1, 4)

    def _actuation_compiled(self, t: float, q: np.ndarray, v: np.ndarray):
        """:meth:`_actuation` through ``_kernels.actuate`` (same arithmetic)."""
        nv, h, alpha = self.model.nv, self.h, self.baumgarte
        th = t + h   # efforts act over [t, t+h]; velocity-level targets are for v_{k+1}, at t+h
        if t >= self._cmd_t_end:       # every schedule past its last knot: constant values
            cmd_val = self._cmd_val_end
        else:
            cmd_val = np.array([value(th) if speed else value(t) for value, speed in self._cmd_compiled])
        f, D, b_J = np.empty(nv), np.empty(nv), np.empty(self._A_J.shape[0])
        K.actuate(q, v, cmd_val, h, alpha, self._ops, self._vals, f, D, b_J)
        for cmd, ivs, iqs, cont, sl in self._plan_rows:
            if cmd.kind == "velocity":
                b_J[sl] = cmd.value(th)
            else:
                b_J[sl] = cmd.value.rate(t) + alpha * self._hold_error(cmd, iqs, cont, th, q) / h
        return f, D, self._A_J, b_J

    def _hold_error(self, cmd, iqs, cont, th, q):
        if self._any_cont[id(cmd)]:
            theta = np.where(cont, np.arctan2(q[iqs + cont], q[iqs]), q[iqs])
            err = cmd.value(th) - theta
            return np.where(cont, (err + np.pi) % (2 * np.pi) - np.pi, err)  # shortest way round
        return cmd.value(th) - q[iqs]

    @staticmethod
    def _eps(S: np.ndarray) -> float:
        d = np.abs(S.diagonal())
        return 1e-10 * max(float(d.sum()) / d.size, 1e-12)  # the mean, as np.mean computes it

    def initial_state(self):
        return self.law.initial_state(self.nw)

    # -------------------------------------------------------------------------- pieces
    def _actuation(self, t: float, q: np.ndarray, v: np.ndarray):
        """Explicit efforts f, implicit servo damping D (diag), joint rows A_J and targets b_J."""
        nv, h, alpha = self.model.nv, self.h, self.baumgarte
        f = np.zeros(nv)
        D = np.zeros(nv)
        b_J = np.empty(self._A_J.shape[0])
        nm = self._nm
        if nm:
            mi = self._mimic_idx
            phi = q[mi[:, 0]] - self._mimic_mult * q[mi[:, 1]] - self._mimic_off
            b_J[:nm] = -alpha * phi / h
        if self._hold_rows is not None:
            # value(t + h) − θ, then rate(t) + α err / h with rate 0 (Schedule.rate of a constant)
            b_J[self._hold_rows] = 0.0 + alpha * (self._hold_val - q[self._hold_iq]) / h
        for cmd, ivs, iqs, cont, sl in self._plan_loop:
            # efforts act over [t, t+h]; velocity-level targets are for v_{k+1}, i.e. at t+h
            kind = cmd.kind
            if kind == "torque":
                f[ivs] += cmd.value(t)
            elif kind == "speed":
                tau = cmd.gain * (cmd.value(t + h) - v[ivs])
                if cmd.limit == math.inf:        # |tau| >= inf never holds for a finite tau
                    f[ivs] += tau
                    D[ivs] += cmd.gain
                else:
                    sat = np.abs(tau) >= cmd.limit
                    f[ivs] += np.clip(tau, -cmd.limit, cmd.limit)   # = sign(τ)·limit where sat
                    D[ivs] += np.where(sat, 0.0, cmd.gain)
            elif kind == "velocity":
                b_J[sl] = cmd.value(t + h)
            else:  # hold
                b_J[sl] = cmd.value.rate(t) + alpha * self._hold_error(cmd, iqs, cont, t + h, q) / h
        return f, D, self._A_J, b_J

    def problem(self, cs: ContactState, t: float, dyn=None) -> ContactProblem:
        # the frozen dataclass's __init__ sets its 16 fields one object.__setattr__ at a time
        # (~2 µs); it has no __post_init__, so filling __dict__ in one call builds the same object
        p = object.__new__(ContactProblem)
        p.__dict__.update(
            h=self.h, t=t, r=self.contact.r, b=self.contact.b, z=cs.z, in_contact=cs.in_contact,
            u_c=cs.u_c, omega=cs.omega, v_x=cs.v_x, v_y=cs.v_y, v_z=cs.v_z, slip=cs.slip,
            slip_angle=cs.slip_angle, gravity=self.gravity, dyn=dyn, depth=cs.depth)
        return p

    # ---------------------------------------------------------------------------- step
    def step(self, q: np.ndarray, v: np.ndarray, t: float, state: Any) -> StepResult:
        """One linearly implicit step (module docstring).

        Structure used for speed (the results are those of the plain KKT solve up to round-off):
        M̃ is factored once per step (Cholesky when it is symmetric, LU otherwise) and every
        solve of the step reuses it; ``A_wᵀ G A_w`` is formed per wheel block, never as a
        6nw × 6nw block-diagonal matrix; the law-row active set (ideal rolling) builds the
        Schur complement of all candidate rows once and re-solves only its rows that are active;
        a law that asked for the Delassus operator gets its Δv from it (Δv = Δv_free + h P λ_w)
        instead of a second solve.  With ``self.timing`` a dict, the phases are timed into it
        (``dynamics``, ``contact``, ``law``, ``solve``; seconds, accumulated)."""
        if self.compiled:
            return self._step_compiled(q, v, t, state)
        clock = _NO_CLOCK if self.timing is None else _Laps(self.timing)
        h = self.h
        M_t, c = self.data.compute(q, v)
        clock.lap("dynamics")
        cs = self.contact.compute(self.data, v, q, self._cd)
        clock.lap("contact")
        f, D, A_J, b_J = self._actuation(t, q, v)
        M_t.flat[::M_t.shape[0] + 1] += h * D
        dyn = None
        if self.law.needs_dynamics:
            dyn = _Dynamics(self, M_t, h * (f - c), A_J, b_J, v, cs.A_w)
        problem = self.problem(cs, t, dyn)
        clock.lap("solve")
        out: LawOutput = self.law.evaluate(problem, state)
        clock.lap("law")
        if clock.on and dyn is not None and dyn._W is not None:
            clock.move("law", "solve", _time_delassus(dyn))  # the Delassus build is solve work
        dv, mu, lam_applied, u_next = self._kkt(M_t, c, f, A_J, b_J, v, cs, out, dyn)
        v_next = v + dv
        q_next = pin.integrate(self.model.pin_model, q, h * v_next)
        clock.lap("solve")
        state_next = self.law.advance(problem, state, u_next, lam_applied)
        clock.lap("law")
        tau = f - D * dv
        res = StepResult(q_next, v_next, state_next, cs, lam_applied, tau,
                         self._row_names, mu[:A_J.shape[0]] / h)
        clock.lap("solve", last=True)
        return res

    def _step_compiled(self, q: np.ndarray, v: np.ndarray, t: float, state: Any) -> StepResult:
        """:meth:`step` through the compiled kernels of :mod:`rover_sim._kernels` (same equations,
        same order of decisions; results equal to round-off)."""
        clock = _NO_CLOCK if self.timing is None else _Laps(self.timing)
        h, nw, nv = self.h, self.nw, self.model.nv
        pd = self.data.pin_data
        pm = self.model.pin_model
        # the three passes the step needs (1.6 µs less than computeAllTerms, which also
        # computes centre of mass, energies and their Jacobians)
        pin.computeJointJacobians(pm, pd, q)                   # FK and data.J (world)
        pin.crba(pm, pd, q)                                    # M, upper triangle
        pin.nonLinearEffects(pm, pd, q, v)                     # c(q, v)
        M, c = pd.M, pd.nle                                    # views: read before the next call
        clock.lap("dynamics")
        cs = self.contact.compute(self.data, v, q, self._cd)
        clock.lap("contact")
        f, D, A_J, b_J = self._actuation_compiled(t, q, v)
        dyn = _CompiledDynamics(M, c, f, D, h, cs.A_w, A_J, b_J, v) if self.law.needs_dynamics else None
        problem = self.problem(cs, t, dyn)
        clock.lap("solve")
        out: LawOutput = self.law.evaluate(problem, state)
        clock.lap("law")
        if clock.on and dyn is not None and dyn.built:
            clock.move("law", "solve", dyn.seconds())
        v_next, hv, tau, mu = np.empty(nv), np.empty(nv), np.empty(nv), np.empty(A_J.shape[0])
        u_next, lam_applied = np.empty((nw, 6)), np.empty((nw, 6))
        G, rows = out.G, out.rows
        use_G = G is not None
        G = G if use_G else self._G0
        if rows is None:
            Lr = dyn.Lr if dyn is not None else _NO_FACTOR
            status, vmax, power = K.kkt_plain(
                M, c, f, D, h, cs.A_w, cs.u_c, out.lam_w, G, use_G, self._sup, A_J, b_J, v, Lr,
                v_next, hv, mu, u_next, lam_applied, tau)
        else:
            status, vmax, power = K.kkt_rows(
                M, c, f, D, h, cs.A_w, cs.u_c, out.lam_w, G, use_G, self._sup, A_J, b_J, v,
                rows.mask, rows.target, rows.unilateral, v_next, hv, mu, np.empty((nw, 6)),
                u_next, lam_applied, tau)
        if status:
            raise np.linalg.LinAlgError("Singular matrix")
        q_next = pin.integrate(self.model.pin_model, q, hv)
        clock.lap("solve")
        state_next = self.law.advance(problem, state, u_next, lam_applied)
        clock.lap("law")
        res = StepResult(q_next, v_next, state_next, cs, lam_applied, tau, self._row_names, mu / h,
                         vmax, power)
        clock.lap("solve", last=True)
        return res

    def _kkt(self, M_t, c, f, A_J, b_J, v, cs: ContactState, out: LawOutput, dyn):
        """Δv, the impulses μ (joint rows first), the applied wheel wrench and u_{k+1}."""
        h, nw = self.h, self.nw
        A_w = cs.A_w
        nv = A_w.shape[1]
        lam_w = out.lam_w
        G = out.G
        nJ = A_J.shape[0]
        if G is not None:
            GA = (G @ A_w.reshape(nw, 6, nv)).reshape(6 * nw, nv)
            M_t -= h * (A_w.T @ GA)
            # a law's G is symmetric or not as a rule: wheel 0 decides most steps cheaply
            symmetric = bool((G[0] == G[0].T).all()) and bool((G == G.transpose(0, 2, 1)).all())
        else:
            symmetric = True
        rows = out.rows
        if rows is None and G is None and dyn is not None and dyn.P is not None:
            # the law already used the step's operator: Δv = Δv_free + P (h λ_w), exactly linear
            lam_h = h * lam_w.ravel()
            dv = dyn.dv_free + dyn.P @ lam_h
            mu = dyn.mu_free + dyn.mu_P @ lam_h
            u_next = (A_w @ (v + dv)).reshape(nw, 6)
            return dv, mu, lam_w.copy(), u_next
        r1 = h * (f - c + A_w.T @ lam_w.ravel())
        if dyn is not None and dyn.factor is not None and G is None:
            fac = dyn.factor
        else:
            fac = _Factor(M_t, symmetric)
        if rows is None:
            if nJ == 0:
                dv = fac.solve(r1)
                mu = np.zeros(0)
            else:
                X = fac.solve(np.concatenate([r1[:, None], self._A_J_T], axis=1))
                Xr, XA = X[:, 0], X[:, 1:]
                S = A_J @ XA
                S.flat[::nJ + 1] += self._eps(S)
                mu = _small_solve(S, b_J - A_J @ (v + Xr))
                dv = Xr + XA @ mu
            mu_w = None
        else:
            dv, mu, mu_w = self._solve_rows(fac, r1, A_J, b_J, A_w, v, rows)
        u_next = (A_w @ (v + dv)).reshape(nw, 6)
        lam_applied = lam_w.copy()
        if G is not None:
            lam_applied += (G @ (u_next - cs.u_c)[:, :, None])[:, :, 0]
        if mu_w is not None:
            lam_applied += mu_w / h
        return dv, mu, lam_applied, u_next

    def _solve_rows(self, fac: _Factor, r1, A_J, b_J, A_w, v, rows):
        """The KKT solve with the law's constraint rows and the unilateral active set.

        The Schur complement of every candidate row (joint rows, then the law's masked rows) is
        built once; each active-set pass solves only the sub-system of its active rows."""
        nw = self.nw
        nJ = A_J.shape[0]
        law_rows = rows.mask.copy()
        cand = np.flatnonzero(law_rows.ravel())            # candidate law rows, in row order
        A_c = np.concatenate([A_J, A_w[cand]], axis=0)
        b_c = np.concatenate([b_J, rows.target.ravel()[cand]])
        n_c = A_c.shape[0]
        mu_w = np.zeros(6 * nw)
        if n_c == 0:
            return fac.solve(r1), np.zeros(0), mu_w.reshape(nw, 6)
        X = fac.solve(np.concatenate([r1[:, None], A_c.T], axis=1))
        Xr, XA = X[:, 0], X[:, 1:]
        S_c = A_c @ XA
        g_c = b_c - A_c @ (v + Xr)
        uni = rows.unilateral
        active = np.ones(n_c, dtype=bool)
        for _ in range(nw + 1):
            if active.all():
                S, g, XA_s = S_c.copy(), g_c, XA
            else:
                idx = np.flatnonzero(active)
                S, g, XA_s = S_c[np.ix_(idx, idx)], g_c[idx], XA[:, idx]
            n_s = S.shape[0]
            if n_s:
                S.flat[::n_s + 1] += self._eps(S)
                mu = _small_solve(S, g)
                dv = Xr + XA_s @ mu
            else:
                mu, dv = np.zeros(0), Xr.copy()
            mu_w[:] = 0.0
            mu_w[cand[active[nJ:]]] = mu[nJ:]
            mw = mu_w.reshape(nw, 6)
            pulls = (uni & law_rows & (mw < 0.0)).any(axis=1)
            if not pulls.any():
                break
            law_rows[pulls] = False  # the wheel lifts off: release all its rows
            active[nJ:] = law_rows.ravel()[cand]
        return dv, mu, mu_w.reshape(nw, 6)

    def check(self, k: int, t: float, q: np.ndarray, v: np.ndarray,
              v_abs_max: float | None = None) -> None:
        """Raise :class:`SimulationDiverged` if (q, v) is not finite or a velocity exceeds
        ``v_max``.  ``v_abs_max``: max |v| when the step already computed it (NaN for a v that is
        not finite); q is then finite too — ``pin.integrate`` of a finite q by a finite h v."""
        if v_abs_max is not None:
            if v_abs_max <= self.v_max:  # the common case: nothing to report
                return
        elif np.abs(v).max() <= self.v_max and math.isfinite(q.sum()):
            return
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            raise SimulationDiverged(k, t, "state is not finite")
        vm = float(np.max(np.abs(v)))
        if vm > self.v_max:
            raise SimulationDiverged(k, t, f"a velocity reached {vm:.3g} (limit {self.v_max:g})")


class _NoClock:
    """The timing hook when it is off: every call is a no-op."""

    on = False

    def lap(self, phase: str, last: bool = False) -> None:
        pass


_NO_CLOCK = _NoClock()


class _Laps:
    """Adds the time since the previous lap to ``timing[phase]`` (seconds, accumulated)."""

    on = True

    def __init__(self, timing: dict):
        self.timing = timing
        self.t = time.perf_counter()

    def lap(self, phase: str, last: bool = False) -> None:
        now = time.perf_counter()
        self.timing[phase] = self.timing.get(phase, 0.0) + (now - self.t)
        self.t = now
        if last:
            self.timing["steps"] = self.timing.get("steps", 0) + 1

    def move(self, src: str, dst: str, seconds: float) -> None:
        self.timing[src] = self.timing.get(src, 0.0) - seconds
        self.timing[dst] = self.timing.get(dst, 0.0) + seconds
        self.t = time.perf_counter()  # the re-timing itself is not counted


def _time_delassus(dyn: "_Dynamics") -> float:
    """Seconds the lazy Delassus build took inside the law (re-run on a copy of its state)."""
    saved = (dyn.factor, dyn._W, dyn._u_free, dyn.dv_free, dyn.P, dyn.mu_free, dyn.mu_P)
    dyn.factor = None
    t0 = time.perf_counter()
    dyn._build()
    dt = time.perf_counter() - t0
    (dyn.factor, dyn._W, dyn._u_free, dyn.dv_free, dyn.P, dyn.mu_free, dyn.mu_P) = saved
    return dt
