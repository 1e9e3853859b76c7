"""Three rigid-ground laws of seed 001: ideal rolling, visco-elastic, visco-elastic + Coulomb.

All work per wheel in the contact frame C = (t, l, n) (DESIGN §3) on the rows
``u_c = [v_t, v_l, v_n, ...]`` and give forces only (moments zero).

``ideal_rolling`` (seed 001, eq. 2): the translational rows of every wheel in contact are
constraints ``A_w v = 0`` — no slip, no penetration.  The normal row is unilateral (a wheel may
lift off: the integrator releases a wheel whose normal multiplier would pull) and carries a
Baumgarte term on the sinkage, ``v_n → α z / h``, so that penetration decays by a factor
``(1 − α)`` per step instead of drifting.

``visco_elastic``: independent spring–dampers in t, l and n.  With ``δ`` the tangential spring
deflections (law state, integrated from the rim-point slip velocity and reset when the wheel
leaves the ground) and ``z`` the sinkage,

    F_t = −k_t δ_t − d_t v_t,    F_l = −k_l δ_l − d_l v_l,    F_n = max(0, k_n z − d_n v_n)

and, because ``δ_{k+1} = δ_k + h v`` and ``z_{k+1} = z_k − h v_n``, the law's derivative for the
linearly implicit step is ``G = −diag(d_t + h k_t, d_l + h k_l, d_n + h k_n)`` (normal entry
zero where the normal force is clipped).  At rest on flat ground ``z = m_i g / k_n`` for a wheel
carrying ``m_i g``.

``coulomb``: the same visco-elastic normal force, and Coulomb friction in t and l,
``‖F_T‖ ≤ μ F_n`` with maximal dissipation: a wheel sticks when the force that holds it lies in
the cone, and otherwise slides with ``F_T = −μ F_n u_T/‖u_T‖``.  This is solved at the velocity
level inside the step with the step's Delassus operator ``W`` (``u_next = u_free + h W λ``).  A
sticking wheel is held at its stick point by a stiff tangential anchor (the Dahl / elasto-plastic
friction idea, e.g. Dupont et al. 2002), taken implicitly:

    stick:   F_T = −k_t (δ + h u_T⁺) − d_t u_T⁺    ⇔   u_T⁺ + ε F_T = −ε k_t δ,   ε = 1/(h k_t + d_t)
    slide:   F_T = −μ F_n ŝ,  ŝ = u_T⁺/‖u_T⁺‖,     and the anchor follows: δ = −F_T / k_t

with ``δ`` the anchor deflection (law state).  A sticking wheel therefore does not creep at all:
its position is held to within the static deflection ``‖F_T‖/k_t`` (0.1 mm at 100 N with the
default k_t), and the force is continuous through zero slip velocity (whatever holds the wheel,
bounded by the cone).  The anchor also makes the stick rows of six wheels on one rigid chassis
well-posed (without it they are redundant and the split of the holding force is arbitrary).
The normal force in the solve is implicit, ``F_n = max(0, k_n (z − h v_n⁺) − d_n v_n⁺)``: a
wheel separates (λ = 0) exactly when its spring–damper would pull at the end of the step.
The modes {stick, slide, separate} are found by an active-set iteration, each iteration one
dense linear solve for all wheels, warm-started from the last step's modes and slip directions
(law state); should it cycle, projected Gauss–Seidel finishes the step (its wheels on the cone
carry their own stick force scaled onto the cone, rather than sliding exactly against u_T⁺).
Stick and slide can both solve a step: for one wheel with ``W_TT = w I`` and δ = 0, stick holds
for ``‖u_free,T‖ ≤ (h w + ε) μ F_n`` and slide for ``‖u_free,T‖ > h w μ F_n``.  The warm start
decides between them, so a wheel keeps sliding until its slip reverses and keeps sticking until
its holding force leaves the cone (the presliding hysteresis of the Dahl model).

Implementation (``contact_laws._jit``): each law's ``evaluate``/``advance`` is one loop kernel
(the ``_*_kernel`` functions at the end of this module) compiled by Numba; with
``ROVER_SIM_JIT=0`` the same kernels run interpreted, for debugging.  ``coulomb``'s dense solve
is Gaussian elimination with partial pivoting (LAPACK ``gesv``'s algorithm, ``_linalg``).
``tests/test_simple_oracle.py`` checks the kernels against the equations above.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import _jit
from ._linalg import copy1, copy2, copy3, lu as _lu, lu_solve as _lu_solve
from .numerics import CONE_EXIT_REL, CONE_STICK_MARGIN, SLIP_DIR_MIN
from .base import (MODE_DYNAMICS, MODE_EXPLICIT, MODE_ROWS, SC_DEPTH, SC_Z, ConstraintRows,
                   ContactLaw, ContactProblem, LawKernel, LawOutput, as_floats, check_int,
                   check_range, no_state_advance, param, register)


@register("ideal_rolling")
@dataclass(frozen=True)
class IdealRolling(ContactLaw):
    baumgarte: float = param(0.2, "-", "fraction of the sinkage removed per step (0..1)")
    margin: float = param(1e-4, "m", "a wheel closer than this to the surface is engaged")
    dissipative = True

    def __post_init__(self):
        check_range("baumgarte", self.baumgarte, 0.0, 1.0)
        check_range("margin", self.margin, 0.0)
        as_floats(self, ("baumgarte", "margin"))

    def evaluate(self, problem: ContactProblem, state) -> LawOutput:
        depth = problem.depth if problem.depth is not None else problem.z
        lam, mask, target, unilateral = _ideal_rolling_kernel(depth, problem.h, self.baumgarte,
                                                              self.margin)
        return LawOutput(lam_w=lam, rows=ConstraintRows(mask, target, unilateral))

    def kernel(self) -> LawKernel:
        return _ideal_rolling_kernel_spec(self)

@register("visco_elastic")
@dataclass(frozen=True)
class ViscoElastic(ContactLaw):
    k_t: float = param(2.0e5, "N/m", "longitudinal stiffness")
    k_l: float = param(2.0e5, "N/m", "transverse stiffness")
    k_n: float = param(1.0e5, "N/m", "normal stiffness")
    d_t: float = param(2.0e3, "N·s/m", "longitudinal damping")
    d_l: float = param(2.0e3, "N·s/m", "transverse damping")
    d_n: float = param(2.0e3, "N·s/m", "normal damping")
    dissipative = False  # the tangential springs give back what they stored

    def __post_init__(self):
        for name in ("k_t", "k_l", "k_n"):
            check_range(name, getattr(self, name), 0.0, lo_open=True)
        for name in ("d_t", "d_l", "d_n"):
            check_range(name, getattr(self, name), 0.0)
        as_floats(self, ("k_t", "k_l", "k_n", "d_t", "d_l", "d_n"))

    def initial_state(self, nw: int):
        return np.zeros((nw, 2))  # m, tangential deflections δ_t, δ_l

    def kernel(self) -> LawKernel:
        return _visco_elastic_kernel_spec(self)

    def pack_state(self, state, nw: int) -> np.ndarray:
        return np.ascontiguousarray(state, dtype=float).ravel().copy()

    def unpack_state(self, st, nw: int):
        return np.asarray(st, dtype=float).reshape(nw, 2).copy()

    def evaluate(self, problem: ContactProblem, state) -> LawOutput:
        lam, G, ok = _visco_elastic_kernel(problem.z, problem.u_c, problem.in_contact, state,
                                           problem.h, self.k_t, self.k_l, self.k_n, self.d_t,
                                           self.d_l, self.d_n)
        if not ok:
            _raise(_BAD_SHAPE)
        return LawOutput(lam_w=lam, G=G)

    def advance(self, problem, state, u_next, lam_applied):
        delta, ok = _visco_elastic_advance_kernel(state, u_next, problem.in_contact, problem.h)
        if not ok:
            _raise(_BAD_SHAPE)
        return delta

FORCE_ROWS = (0, 1, 2)  # the wrench components coulomb acts on: its Delassus rows (DynamicsOperator)
# Gauss–Seidel fallback: at most PGS_SWEEPS sweeps, stopping after one that changes no force by
# more than PGS_TOL × the largest.  On the recorded skid turn's fallback steps a sweep shrinks the
# change ≈ 30×: 1e-12 after 9 sweeps from zero, round-off (≤ 2e-16) after 11–12.
PGS_SWEEPS, PGS_TOL = 200, 1e-13


class CoulombState(NamedTuple):
    delta: np.ndarray   # (nw, 2) m, stick-anchor deflection
    s_dir: np.ndarray   # (nw, 2) unit slip direction of the wheels that slid last step, else 0


@register("coulomb")
@dataclass(frozen=True)
class Coulomb(ContactLaw):
    mu: float = param(0.6, "-", "Coulomb friction coefficient ‖F_T‖ ≤ μ F_n")
    k_n: float = param(1.0e5, "N/m", "normal stiffness")
    d_n: float = param(2.0e3, "N·s/m", "normal damping")
    k_t: float = param(1.0e6, "N/m", "stiffness of the stick anchor (static deflection F/k_t)")
    d_t: float = param(0.0, "N·s/m", "damping of the stick anchor")
    max_iter: int = param(30, "-", "active-set iterations per step")
    slip_tol: float = param(1e-6, "m/s", "a sliding wheel slower than this is at the stick–slip "
                            "boundary: its slip direction is not iterated further")
    direction_tol: float = param(1e-6, "rad", "a sliding wheel's slip direction is settled when it "
                                 "turns less than this between iterations (force error μF_n·tol)")
    needs_dynamics = True

    def __post_init__(self):
        check_range("mu", self.mu, 0.0)
        check_range("k_n", self.k_n, 0.0, lo_open=True)
        check_range("d_n", self.d_n, 0.0)
        object.__setattr__(self, "max_iter", check_int("max_iter", self.max_iter, 1))
        check_range("direction_tol", self.direction_tol, 0.0, lo_open=True)
        check_range("slip_tol", self.slip_tol, 0.0)
        check_range("k_t", self.k_t, 0.0, lo_open=True)
        check_range("d_t", self.d_t, 0.0)
        as_floats(self, ("mu", "k_n", "d_n", "k_t", "d_t", "slip_tol", "direction_tol"))

    def initial_state(self, nw: int):
        # anchor deflection δ [m]; and the last step's slip direction of sliding wheels (zero for
        # sticking ones), which warm-starts the active set: modes rarely change between steps
        return CoulombState(np.zeros((nw, 2)), np.zeros((nw, 2)))

    def kernel(self) -> LawKernel:
        return _coulomb_kernel_spec(self)

    def pack_state(self, state: CoulombState, nw: int) -> np.ndarray:
        return np.concatenate([np.asarray(state.delta, dtype=float).ravel(),
                               np.asarray(state.s_dir, dtype=float).ravel()])

    def unpack_state(self, st, nw: int) -> CoulombState:
        st = np.asarray(st, dtype=float)
        return CoulombState(st[:2 * nw].reshape(nw, 2).copy(), st[2 * nw:].reshape(nw, 2).copy())

    def advance(self, problem, state, u_next, lam_applied):
        delta, s_dir, ok = _coulomb_advance_kernel(state.delta, u_next, lam_applied,
                                                   problem.in_contact, problem.h, self.mu, self.k_t)
        if not ok:
            _raise(_BAD_SHAPE)
        return CoulombState(delta, s_dir)

    def evaluate(self, problem: ContactProblem, state) -> LawOutput:
        in_contact = problem.in_contact
        if not _any_true(in_contact):  # nothing touches: no Delassus build (the integrator's cost)
            return LawOutput(lam_w=np.zeros((problem.nw, 6)))
        dyn = problem.dyn
        lam, n_solves = _coulomb_evaluate_kernel(
            dyn.delassus(FORCE_ROWS), dyn.u_free(), problem.z, in_contact, state.delta, state.s_dir,
            problem.h, self.mu, self.k_n, self.d_n, self.k_t, self.d_t, self.max_iter,
            self.slip_tol, self.direction_tol)
        if n_solves < 0:
            _raise(n_solves)
        return LawOutput(lam_w=lam)

    def active_set(self, problem: ContactProblem, state):
        """What :meth:`evaluate`'s active set decided (for tests and benchmarks):
        ``(x, active, mode, n_solves, fell_back)`` — forces (nw, 3), wheels in contact at the
        end, modes (0 stick, 1 slide) of the last iteration, linear solves made, and whether
        Gauss–Seidel finished the step (then ``active`` is ``in_contact``).  Needs at least one
        wheel in contact."""
        dyn = problem.dyn
        x, active, mode, n_solves, fell_back = _coulomb_active_set_kernel(
            dyn.delassus(FORCE_ROWS), dyn.u_free(), problem.z, problem.in_contact, state.delta,
            state.s_dir, problem.h, self.mu, self.k_n, self.d_n, self.k_t, self.d_t,
            self.max_iter, self.slip_tol, self.direction_tol)
        if n_solves < 0:
            _raise(n_solves)
        return x, active, mode, n_solves, fell_back


@register("null")
@dataclass(frozen=True)
class Null(ContactLaw):
    """No contact forces at all (free flight; for tests of the dynamics alone)."""

    def evaluate(self, problem: ContactProblem, state) -> LawOutput:
        return LawOutput(lam_w=np.zeros((problem.nw, 6)))


# ------------------------------------------------------------------------------------ kernels
# Loops over wheels (compiled by Numba, or interpreted with ROVER_SIM_JIT=0): work arrays
# allocated once per call, status codes instead of raising (Numba cannot raise NumPy's errors).

@_jit.njit
def _ideal_rolling_kernel(depth, h, baumgarte, margin):
    """``IdealRolling.evaluate``: lam_w (zero) and the rows' mask, target, unilateral — the
    t, l, n rows of a wheel with ``depth > −margin`` are constrained, ``v_n → α max(z, 0) / h``,
    the n row unilateral."""
    nw = depth.shape[0]
    lam = np.zeros((nw, 6))
    mask = np.zeros((nw, 6), dtype=np.bool_)
    target = np.zeros((nw, 6))
    unilateral = np.zeros((nw, 6), dtype=np.bool_)
    for i in range(nw):
        unilateral[i, 2] = True
        if depth[i] > -margin:              # engaged: no slip, Baumgarte on the sinkage
            mask[i, 0] = mask[i, 1] = mask[i, 2] = True
            target[i, 2] = baumgarte * max(depth[i], 0.0) / h
    return lam, mask, target, unilateral


@_jit.njit
def _visco_elastic_kernel(z, u_c, in_contact, delta, h, k_t, k_l, k_n, d_t, d_l, d_n):
    """``ViscoElastic.evaluate``: lam_w (nw, 6) and G (nw, 6, 6) of the module docstring (zero
    off the ground), and False if the shapes do not fit (the kernels read without bounds
    checks)."""
    nw = z.shape[0]
    lam = np.zeros((nw, 6))
    G = np.zeros((nw, 6, 6))
    if not (in_contact.shape[0] == nw and _rows(u_c, nw, 3) and _rows(delta, nw, 2)):
        return lam, G, False
    for i in range(nw):
        if not in_contact[i]:
            continue
        F_n = k_n * z[i] - d_n * u_c[i, 2]
        if F_n > 0.0:                       # pushes: the normal spring–damper is on
            lam[i, 2] = F_n
            G[i, 2, 2] = -(d_n + h * k_n)
        lam[i, 0] = -k_t * delta[i, 0] - d_t * u_c[i, 0]
        lam[i, 1] = -k_l * delta[i, 1] - d_l * u_c[i, 1]
        G[i, 0, 0] = -(d_t + h * k_t)
        G[i, 1, 1] = -(d_l + h * k_l)
    return lam, G, True


@_jit.njit
def _visco_elastic_advance_kernel(delta, u_next, in_contact, h):
    """``ViscoElastic.advance``: δ + h u_T in contact, 0 off the ground (m); and False if the
    shapes do not fit."""
    nw = delta.shape[0]
    out = np.zeros((nw, 2))
    if not (in_contact.shape[0] == nw and _rows(delta, nw, 2) and _rows(u_next, nw, 2)):
        return out, False
    for i in range(nw):
        if in_contact[i]:
            out[i, 0] = delta[i, 0] + h * u_next[i, 0]
            out[i, 1] = delta[i, 1] + h * u_next[i, 1]
    return out, True


_SINGULAR, _BAD_SHAPE = -1, -2   # kernel status codes


def _raise(status: int):
    if status == _SINGULAR:
        raise np.linalg.LinAlgError("Singular matrix")
    raise ValueError("contact law: per-wheel arrays of inconsistent shapes")


@_jit.njit
def _rows(a, nw, cols):
    """a (2-D) has nw rows and at least cols columns."""
    return a.shape[0] == nw and a.shape[1] >= cols


@_jit.njit
def _coulomb_shapes_ok(W, u_free, z, in_contact, delta, s_dir):
    nw = z.shape[0]
    return (in_contact.shape[0] == nw and W.shape[0] == 3 * nw and W.shape[1] == 3 * nw
            and _rows(u_free, nw, 3) and _rows(delta, nw, 2) and _rows(s_dir, nw, 2))


@_jit.njit
def _any_true(b):
    """``b.any()`` for a bool vector, in a third of its call time."""
    for v in b:
        if v:
            return True
    return False


@_jit.njit
def _coulomb_system(Wf, u_free, z, active, mode, s_dir, delta, h, mu, k_n, d_n, k_t, d_t, K, rhs):
    """Fills ``K λ = rhs`` for (F_t, F_l, F_n) of all wheels given their modes (``Wf = h W`` on
    the translational rows, 3 nw × 3 nw, so that ``u⁺ = u_free + Wf λ``):

        separated:  λ_i = 0
        in contact: F_n + c_n u_n⁺ = k_n z,   c_n = d_n + h k_n   (implicit normal force)
        stick:      u_T⁺ + ε F_T = −ε k_t δ
        slide:      F_T + μ F_n ŝ = 0
    """
    nw = z.shape[0]
    n = 3 * nw
    cn = d_n + h * k_n
    eps = 1.0 / (h * k_t + d_t)
    K[:, :] = 0.0
    rhs[:] = 0.0
    for i in range(nw):
        r0 = 3 * i
        if not active[i]:                       # λ_i = 0
            for a in range(3):
                K[r0 + a, r0 + a] = 1.0
            continue
        for c in range(n):                      # normal: F_n + cn u_n = k_n z
            K[r0 + 2, c] = cn * Wf[r0 + 2, c]
        K[r0 + 2, r0 + 2] += 1.0
        rhs[r0 + 2] = k_n * z[i] - cn * u_free[i, 2]
        if mode[i] == 0:                        # stick: u_T + ε F_T = −ε k_t δ
            for a in range(2):
                for c in range(n):
                    K[r0 + a, c] = Wf[r0 + a, c]
                K[r0 + a, r0 + a] += eps
                rhs[r0 + a] = -u_free[i, a] - eps * k_t * delta[i, a]
        else:                                   # slide: F_T + μ F_n ŝ = 0
            for a in range(2):
                K[r0 + a, r0 + a] = 1.0
                K[r0 + a, r0 + 2] = mu * s_dir[i, a]


@_jit.njit
def _coulomb_pgs(Wf, u_free, z, in_contact, delta, h, mu, k_n, d_n, k_t, d_t, x, sweeps, tol):
    """In place on x (nw, 3): block projected Gauss–Seidel over the wheels in contact
    (``Wf = h W`` on the translational rows, 3 nw × 3 nw).  Each wheel solves its own rows with
    the others frozen: first ``F_n = max(0, k_n z − c_n u_n⁺)``, then the stick rows
    ``u_T⁺ + ε F_T = −ε k_t δ`` (2 × 2), the tangential force scaled back onto the cone
    ``‖F_T‖ ≤ μ F_n``.  Always inside the cone; only used when the active set does not settle.
    Stops after the first sweep that changes no force by more than ``tol`` times the largest (a
    NaN change never stops it), or after ``sweeps``.  Returns the sweeps run, −1 if a wheel's
    2 × 2 tangential block is singular."""
    nw = z.shape[0]
    cn = d_n + h * k_n
    eps = 1.0 / (h * k_t + d_t)
    for i in range(nw):
        if not in_contact[i]:
            x[i, :] = 0.0
    x_prev = np.empty_like(x)
    k = 0
    for k in range(1, sweeps + 1):
        copy2(x_prev, x)
        for i in range(nw):
            if not in_contact[i]:
                continue
            r = 3 * i
            u_n = 0.0
            for j in range(nw):
                for b in range(3):
                    u_n += Wf[r + 2, 3 * j + b] * x[j, b]
            u_n = u_free[i, 2] + u_n
            # u_n⁺ = u_n_rest + W22 F_n, the wheel's own F_T included in u_n_rest (it moves u_n)
            W22 = Wf[r + 2, r + 2]
            u_n_rest = u_n - W22 * x[i, 2]
            F_n = (k_n * z[i] - cn * u_n_rest) / (1.0 + cn * W22)
            x[i, 2] = F_n if F_n > 0.0 else 0.0          # Python's max(0.0, F_n)
            u_t = 0.0
            u_l = 0.0
            for j in range(nw):
                for b in range(3):
                    u_t += Wf[r, 3 * j + b] * x[j, b]
                    u_l += Wf[r + 1, 3 * j + b] * x[j, b]
            u_t = u_free[i, 0] + u_t
            u_l = u_free[i, 1] + u_l
            # (W_TT + ε I) y = u_T + ε (F_T + k_t δ), 2 × 2 with partial pivoting
            a00, a01 = Wf[r, r] + eps, Wf[r, r + 1]
            a10, a11 = Wf[r + 1, r], Wf[r + 1, r + 1] + eps
            b0 = u_t + eps * (x[i, 0] + k_t * delta[i, 0])
            b1 = u_l + eps * (x[i, 1] + k_t * delta[i, 1])
            if abs(a10) > abs(a00):
                a00, a01, a10, a11 = a10, a11, a00, a01
                b0, b1 = b1, b0
            if a00 == 0.0:
                return -1
            m = a10 / a00
            a11 -= m * a01
            if a11 == 0.0:
                return -1
            y1 = (b1 - m * b0) / a11
            y0 = (b0 - a01 * y1) / a00
            F_t = x[i, 0] - y0
            F_l = x[i, 1] - y1
            nF = np.sqrt(F_t * F_t + F_l * F_l)
            lim = mu * x[i, 2]
            if nF <= lim:
                x[i, 0], x[i, 1] = F_t, F_l
            else:
                x[i, 0], x[i, 1] = F_t * (lim / nF), F_l * (lim / nF)
        d_max = x_max = 0.0
        for i in range(nw):
            for a in range(3):
                d, m = abs(x[i, a] - x_prev[i, a]), abs(x[i, a])
                if d > d_max or d != d:     # a NaN sticks: a NaN force never converges
                    d_max = d
                if m > x_max or m != m:
                    x_max = m
        if d_max <= tol * x_max:
            break
    return k


@_jit.njit
def _coulomb_iterate(W, u_free, z, in_contact, delta, s_dir, h, mu, k_n, d_n, k_t, d_t,
                     max_iter, slip_tol, direction_tol, x, active, mode):
    """The active set of ``Coulomb.evaluate``: fills x (nw, 3), active, mode (in place; s_dir
    is the caller's work copy of the state's slip directions, updated) and returns
    ``(n_solves, fell_back)``; ``n_solves = −1`` for a singular system.

    Starts from the wheels in contact, sliding those that slid last step (``s_dir ≠ 0``) and
    sticking the others; each iteration solves :func:`_coulomb_system` and then drops the wheels
    whose normal force pulls, or else takes back a dropped wheel whose spring–damper would push,
    or else moves a sticking wheel whose force leaves the cone to slide
    (against that force), a sliding wheel whose slip reversed to stick, and turns a sliding
    wheel's ŝ towards its new slip direction.  Stops when nothing changed; after ``max_iter``
    iterations Gauss–Seidel (:func:`_coulomb_pgs`) finishes from where it got to."""
    nw = z.shape[0]
    n = 3 * nw
    cn = d_n + h * k_n
    Wf = np.empty((n, n))                       # h W on the translational rows
    for i in range(nw):
        for a in range(3):
            for j in range(nw):
                for b in range(3):
                    Wf[3 * i + a, 3 * j + b] = h * W[3 * i + a, 3 * j + b]
    K = np.empty((n, n))
    rhs = np.empty(n)
    piv = np.empty(n, dtype=np.int64)
    u_T = np.empty((nw, 2))
    for i in range(nw):
        active[i] = in_contact[i]
        mode[i] = 1 if active[i] and (s_dir[i, 0] != 0.0 or s_dir[i, 1] != 0.0) else 0
    x[:, :] = 0.0
    n_solves = 0
    for _ in range(max_iter):
        _coulomb_system(Wf, u_free, z, active, mode, s_dir, delta, h, mu, k_n, d_n, k_t, d_t,
                        K, rhs)
        if not _lu(K, piv):                     # np.linalg.solve's algorithm (getrf + getrs)
            return -1, False
        _lu_solve(K, piv, rhs.reshape(n, 1))
        n_solves += 1
        for i in range(nw):
            for a in range(3):
                x[i, a] = rhs[3 * i + a]
        sep = False
        for i in range(nw):
            if active[i] and x[i, 2] < 0.0:
                sep = True
        if sep:
            for i in range(nw):
                if active[i] and x[i, 2] < 0.0:
                    active[i] = False
            continue
        # a wheel dropped earlier that the others now press into the ground (its spring–damper
        # would push at u_n⁺) comes back: dropping alone can end with a penetrating free wheel
        back = False
        for i in range(nw):
            if in_contact[i] and not active[i]:
                acc = 0.0
                for j in range(nw):
                    for b in range(3):
                        acc += W[3 * i + 2, 3 * j + b] * x[j, b]
                u_n = u_free[i, 2] + h * acc
                if k_n * z[i] - cn * u_n > CONE_EXIT_REL * (k_n * z[i] + cn * abs(u_n)):
                    active[i] = True
                    back = True
        if back:
            continue
        for i in range(nw):                     # u_T = u_free + h W λ
            for a in range(2):
                acc = 0.0
                for j in range(nw):
                    for b in range(3):
                        acc += W[3 * i + a, 3 * j + b] * x[j, b]
                u_T[i, a] = u_free[i, a] + h * acc
        changed = False
        for i in range(nw):
            if not active[i]:
                continue
            F_t, F_l = x[i, 0], x[i, 1]
            norm_F = np.sqrt(F_t * F_t + F_l * F_l)
            if mode[i] == 0:
                if norm_F > mu * x[i, 2] * (1 + CONE_EXIT_REL) + CONE_EXIT_REL:    # leaves the cone
                    s_dir[i, 0] = -F_t / norm_F
                    s_dir[i, 1] = -F_l / norm_F
                    mode[i] = 1
                    changed = True
                continue
            ut, ul = u_T[i, 0], u_T[i, 1]
            norm_u = np.sqrt(ut * ut + ul * ul)
            # at the stick–slip boundary a sliding wheel's slip is ~0 and its direction is noise:
            # below slip_tol the force on the cone is accepted as it is (no flip-flop)
            if not norm_u > slip_tol:
                continue
            if ut * s_dir[i, 0] + ul * s_dir[i, 1] < 0.0:       # slip reversed: stick
                mode[i] = 0
                changed = True
                continue
            if norm_u > SLIP_DIR_MIN:
                nd0, nd1 = ut / max(norm_u, 1e-300), ul / max(norm_u, 1e-300)
            else:
                nd0, nd1 = s_dir[i, 0], s_dir[i, 1]
            d0, d1 = nd0 - s_dir[i, 0], nd1 - s_dir[i, 1]
            # turning: half a step towards the new direction, as the plain fixed point can
            # orbit when a sliding wheel is coupled to sticking ones through W
            if np.sqrt(d0 * d0 + d1 * d1) > direction_tol:
                m0, m1 = s_dir[i, 0] + nd0, s_dir[i, 1] + nd1
                norm_mid = np.sqrt(m0 * m0 + m1 * m1)
                if norm_mid > 1e-9:
                    s_dir[i, 0] = m0 / max(norm_mid, 1e-300)
                    s_dir[i, 1] = m1 / max(norm_mid, 1e-300)
                else:
                    s_dir[i, 0], s_dir[i, 1] = nd0, nd1
                changed = True
        if not changed:
            return n_solves, False
    if _coulomb_pgs(Wf, u_free, z, in_contact, delta, h, mu, k_n, d_n, k_t, d_t, x,
                    PGS_SWEEPS, PGS_TOL) < 0:
        return -1, True
    for i in range(nw):
        active[i] = in_contact[i]
    return n_solves, True


@_jit.njit
def _coulomb_active_set_kernel(W, u_free, z, in_contact, delta, s_dir, h, mu, k_n, d_n, k_t,
                               d_t, max_iter, slip_tol, direction_tol):
    """``Coulomb.active_set``'s ``(x, active, mode, n_solves, fell_back)`` (``n_solves`` −1:
    singular system, −2: shapes that do not fit)."""
    nw = z.shape[0]
    x = np.empty((nw, 3))
    active = np.empty(nw, dtype=np.bool_)
    mode = np.empty(nw, dtype=np.int64)
    if not _coulomb_shapes_ok(W, u_free, z, in_contact, delta, s_dir):
        return x, active, mode, -2, False
    n_solves, fell_back = _coulomb_iterate(W, u_free, z, in_contact, delta, s_dir.copy(), h, mu,
                                           k_n, d_n, k_t, d_t, max_iter, slip_tol,
                                           direction_tol, x, active, mode)
    return x, active, mode, n_solves, fell_back


@_jit.njit
def _coulomb_evaluate_kernel(W, u_free, z, in_contact, delta, s_dir, h, mu, k_n, d_n, k_t, d_t,
                             max_iter, slip_tol, direction_tol):
    """``Coulomb.evaluate``'s lam_w (nw, 6) with at least one wheel in contact, and the
    number of linear solves (as :func:`_coulomb_active_set_kernel`)."""
    x, active, _, n_solves, _ = _coulomb_active_set_kernel(
        W, u_free, z, in_contact, delta, s_dir, h, mu, k_n, d_n, k_t, d_t, max_iter, slip_tol,
        direction_tol)
    lam = np.zeros((z.shape[0], 6))
    if n_solves == -2:
        return lam, n_solves
    for i in range(z.shape[0]):
        if active[i]:
            for a in range(3):
                lam[i, a] = x[i, a]
    return lam, n_solves


@_jit.njit
def _coulomb_advance_kernel(delta, u_next, lam_applied, in_contact, h, mu, k_t):
    """``Coulomb.advance``: the new anchor deflection δ and slip direction ŝ (nw, 2), and
    False if the shapes do not fit.  A wheel inside the cone stuck: ``δ ← δ + h u_T``; one on
    it slid: ``δ = −F_T / k_t`` and ``ŝ = u_T/‖u_T‖``; off the ground both are 0."""
    nw = delta.shape[0]
    delta_new = np.zeros((nw, 2))
    s_dir = np.zeros((nw, 2))
    if not (in_contact.shape[0] == nw and _rows(delta, nw, 2) and _rows(u_next, nw, 2)
            and _rows(lam_applied, nw, 3)):
        return delta_new, s_dir, False
    for i in range(nw):
        if not in_contact[i]:
            continue
        F_t, F_l = lam_applied[i, 0], lam_applied[i, 1]
        stuck = np.sqrt(F_t * F_t + F_l * F_l) < mu * lam_applied[i, 2] * (1 - CONE_STICK_MARGIN)
        ut, ul = u_next[i, 0], u_next[i, 1]
        if stuck:       # the anchor stretches by h u_T
            delta_new[i, 0] = delta[i, 0] + h * ut
            delta_new[i, 1] = delta[i, 1] + h * ul
        else:           # it sits where the spring gives the cone force
            delta_new[i, 0] = -F_t / k_t
            delta_new[i, 1] = -F_l / k_t
            norm_u = np.sqrt(ut * ut + ul * ul)
            if norm_u > SLIP_DIR_MIN:
                s_dir[i, 0] = ut / max(norm_u, 1e-300)
                s_dir[i, 1] = ul / max(norm_u, 1e-300)
    return delta_new, s_dir, True


# ------------------------------------------------------------------ LawKernel adapters (base.py)
# The uniform signatures the simulator's fused step calls (contact_laws.base.LawKernel): each
# wraps the kernels above, so the law's Python API and the fused step run the same code.

@_jit.njit
def ideal_rolling_evaluate(h, g, prm, tab, r, b, sc, inc, u_c, W, u_free, st, st_next, lam, G, mask,
                           target, uni):
    lam_, mask_, target_, uni_ = _ideal_rolling_kernel(sc[SC_DEPTH], h, prm[0], prm[1])
    copy2(lam, lam_)
    copy2(mask, mask_)
    copy2(target, target_)
    copy2(uni, uni_)
    G[:, :, :] = 0.0
    return 0


@_jit.njit
def visco_elastic_evaluate(h, g, prm, tab, r, b, sc, inc, u_c, W, u_free, st, st_next, lam, G, mask,
                           target, uni):
    nw = sc.shape[1]
    lam_, G_, ok = _visco_elastic_kernel(sc[SC_Z], u_c, inc, st.reshape(nw, 2), h, prm[0], prm[1],
                                         prm[2], prm[3], prm[4], prm[5])
    copy2(lam, lam_)
    copy3(G, G_)
    return 0 if ok else -_BAD_SHAPE


@_jit.njit
def visco_elastic_advance(h, prm, tab, r, b, sc, inc, u_c, u_next, lam_applied, st, st_next):
    nw = sc.shape[1]
    delta, ok = _visco_elastic_advance_kernel(st.reshape(nw, 2), u_next, inc, h)
    copy1(st_next, delta.ravel())
    return 0 if ok else -_BAD_SHAPE


@_jit.njit
def coulomb_evaluate(h, g, prm, tab, r, b, sc, inc, u_c, W, u_free, st, st_next, lam, G, mask, target,
                     uni):
    nw = sc.shape[1]
    G[:, :, :] = 0.0
    if not _any_true(inc):
        lam[:, :] = 0.0
        return 0
    lam_, n_solves = _coulomb_evaluate_kernel(
        W, u_free, sc[SC_Z], inc, st[:2 * nw].reshape(nw, 2), st[2 * nw:].reshape(nw, 2), h,
        prm[0], prm[1], prm[2], prm[3], prm[4], int(prm[5]), prm[6], prm[7])
    copy2(lam, lam_)
    return -n_solves if n_solves < 0 else 0


@_jit.njit
def coulomb_advance(h, prm, tab, r, b, sc, inc, u_c, u_next, lam_applied, st, st_next):
    nw = sc.shape[1]
    delta, s_dir, ok = _coulomb_advance_kernel(st[:2 * nw].reshape(nw, 2), u_next, lam_applied,
                                               inc, h, prm[0], prm[3])
    copy1(st_next[:2 * nw], delta.ravel())
    copy1(st_next[2 * nw:], s_dir.ravel())
    return 0 if ok else -_BAD_SHAPE


_NO_TAB = np.zeros((1, 1))


def _ideal_rolling_kernel_spec(law) -> LawKernel:
    return LawKernel(ideal_rolling_evaluate, no_state_advance, MODE_ROWS,
                     np.array([law.baumgarte, law.margin]), _NO_TAB)


def _visco_elastic_kernel_spec(law) -> LawKernel:
    return LawKernel(visco_elastic_evaluate, visco_elastic_advance, MODE_EXPLICIT,
                     np.array([law.k_t, law.k_l, law.k_n, law.d_t, law.d_l, law.d_n]), _NO_TAB, 2)


def _coulomb_kernel_spec(law) -> LawKernel:
    return LawKernel(coulomb_evaluate, coulomb_advance, MODE_DYNAMICS,
                     np.array([law.mu, law.k_n, law.d_n, law.k_t, law.d_t, float(law.max_iter),
                               law.slip_tol, law.direction_tol]), _NO_TAB, 4, FORCE_ROWS)
