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
The modes {stick, slide, separate} are found by an active-set iteration, each iteration one
dense linear solve for all wheels, warm-started from the last step's modes and slip directions
(law state); should it cycle, projected Gauss–Seidel finishes the step.
The normal force in the solve is implicit: ``F_n = k_n (z − h v_n⁺) − d_n v_n⁺``.

Compiled path (``contact_laws._jit``): each law's ``evaluate``/``advance`` calls a loop kernel
compiled by Numba (the ``_*_kernel`` functions at the end of this module); the NumPy methods
``evaluate_numpy``/``advance_numpy`` are the reference, and what runs when ``_jit.ENABLED`` is
false.  ``ideal_rolling`` and ``visco_elastic`` do the same scalar operations (identical
results); ``coulomb`` runs the same active set, linear systems and Gauss–Seidel fallback, its
dense solve Gaussian elimination with partial pivoting (LAPACK ``gesv``'s algorithm), so the
forces differ by round-off only (≈ 1e-13 relative) and the modes chosen are the same
(``tests/test_simple_jit.py``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import _jit
from ._linalg import lu as _lu, lu_solve as _lu_solve
from .base import (ConstraintRows, ContactLaw, ContactProblem, LawOutput, as_floats, check_int,
                   check_range, param, register)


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
        if not _jit.ENABLED:
            return self.evaluate_numpy(problem, state)
        depth = problem.depth if problem.depth is not None else problem.z
        lam, mask, target, unilateral = _ideal_rolling_kernel(depth, problem.h, self.baumgarte,
                                                              self.margin)
        return LawOutput(lam_w=lam, rows=ConstraintRows(mask, target, unilateral))

    def evaluate_numpy(self, problem: ContactProblem, state) -> LawOutput:
        """:meth:`evaluate` in NumPy (the reference of ``_ideal_rolling_kernel``)."""
        nw = problem.nw
        depth = problem.depth if problem.depth is not None else problem.z
        engaged = depth > -self.margin
        mask = np.zeros((nw, 6), dtype=bool)
        mask[:, :3] = engaged[:, None]
        target = np.zeros((nw, 6))
        target[:, 2] = np.where(engaged, self.baumgarte * np.maximum(depth, 0.0) / problem.h, 0.0)
        unilateral = np.zeros((nw, 6), dtype=bool)
        unilateral[:, 2] = True
        return LawOutput(lam_w=np.zeros((nw, 6)), rows=ConstraintRows(mask, target, unilateral))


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

    def evaluate(self, problem: ContactProblem, state) -> LawOutput:
        if not _jit.ENABLED:
            return self.evaluate_numpy(problem, state)
        lam, G, ok = _visco_elastic_kernel(problem.z, problem.u_c, problem.in_contact, state,
                                           problem.h, self.k_t, self.k_l, self.k_n, self.d_t,
                                           self.d_l, self.d_n)
        if not ok:
            _raise(_BAD_SHAPE)
        return LawOutput(lam_w=lam, G=G)

    def evaluate_numpy(self, problem: ContactProblem, state) -> LawOutput:
        """:meth:`evaluate` in NumPy (the reference of ``_visco_elastic_kernel``)."""
        nw, h, u = problem.nw, problem.h, problem.u_c
        on = problem.in_contact
        k_T = np.array([self.k_t, self.k_l])
        d_T = np.array([self.d_t, self.d_l])
        lam = np.zeros((nw, 6))
        G = np.zeros((nw, 6, 6))
        F_n = self.k_n * problem.z - self.d_n * u[:, 2]
        push = on & (F_n > 0.0)
        lam[:, 2] = np.where(push, F_n, 0.0)
        G[:, 2, 2] = np.where(push, -(self.d_n + h * self.k_n), 0.0)
        F_T = -k_T * state - d_T * u[:, :2]
        lam[:, :2] = np.where(on[:, None], F_T, 0.0)
        G[:, 0, 0] = np.where(on, -(self.d_t + h * self.k_t), 0.0)
        G[:, 1, 1] = np.where(on, -(self.d_l + h * self.k_l), 0.0)
        return LawOutput(lam_w=lam, G=G)

    def advance(self, problem, state, u_next, lam_applied):
        if not _jit.ENABLED:
            return self.advance_numpy(problem, state, u_next, lam_applied)
        delta, ok = _visco_elastic_advance_kernel(state, u_next, problem.in_contact, problem.h)
        if not ok:
            _raise(_BAD_SHAPE)
        return delta

    def advance_numpy(self, problem, state, u_next, lam_applied):
        """:meth:`advance` in NumPy (the reference of ``_visco_elastic_advance_kernel``)."""
        delta = state + problem.h * u_next[:, :2]
        return np.where(problem.in_contact[:, None], delta, 0.0)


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

    def _eps(self, h: float) -> float:
        return 1.0 / (h * self.k_t + self.d_t)

    def advance(self, problem, state, u_next, lam_applied):
        if not _jit.ENABLED:
            return self.advance_numpy(problem, state, u_next, lam_applied)
        delta, s_dir, ok = _coulomb_advance_kernel(state.delta, u_next, lam_applied,
                                                   problem.in_contact, problem.h, self.mu, self.k_t)
        if not ok:
            _raise(_BAD_SHAPE)
        return CoulombState(delta, s_dir)

    def advance_numpy(self, problem, state, u_next, lam_applied):
        """:meth:`advance` in NumPy (the reference of ``_coulomb_advance_kernel``)."""
        F_T = lam_applied[:, :2]
        # stick: the anchor stretches by h u_T; slide: it sits where the spring gives the cone force
        stuck = np.linalg.norm(F_T, axis=1) < self.mu * lam_applied[:, 2] * (1 - 1e-9)
        delta = np.where(stuck[:, None], state.delta + problem.h * u_next[:, :2], -F_T / self.k_t)
        on = problem.in_contact[:, None]
        u_T = u_next[:, :2]
        norm_u = np.linalg.norm(u_T, axis=1, keepdims=True)
        slide = ~stuck[:, None] & on & (norm_u > 1e-14)
        s_dir = np.where(slide, u_T / np.maximum(norm_u, 1e-300), 0.0)
        return CoulombState(np.where(on, delta, 0.0), s_dir)

    def evaluate(self, problem: ContactProblem, state) -> LawOutput:
        if not _jit.ENABLED:
            return self.evaluate_numpy(problem, state)
        in_contact = problem.in_contact
        if not _any_true(in_contact):  # as the NumPy path: no Delassus build when nothing touches
            return LawOutput(lam_w=np.zeros((problem.nw, 6)))
        dyn = problem.dyn
        lam, n_solves = _coulomb_evaluate_kernel(
            dyn.delassus(FORCE_ROWS), dyn.u_free(), problem.z, in_contact, state.delta, state.s_dir,
            problem.h, self.mu, self.k_n, self.d_n, self.k_t, self.d_t, self.max_iter,
            self.slip_tol, self.direction_tol)
        if n_solves < 0:
            _raise(n_solves)
        return LawOutput(lam_w=lam)

    def evaluate_numpy(self, problem: ContactProblem, state) -> LawOutput:
        """:meth:`evaluate` in NumPy (the reference of ``_coulomb_evaluate_kernel``)."""
        nw = problem.nw
        lam = np.zeros((nw, 6))
        if not problem.in_contact.any():
            return LawOutput(lam_w=lam)
        x, active, _, _, _ = self.active_set_numpy(problem, state)
        lam[:, :3] = np.where(active[:, None], x, 0.0)
        return LawOutput(lam_w=lam)

    def active_set_numpy(self, problem: ContactProblem, state):
        """The active-set iteration of :meth:`evaluate_numpy`, with what it decided:
        ``(x, active, mode, n_solves, fell_back)`` — forces (nw, 3), wheels in contact at the
        end, modes (0 stick, 1 slide) of the last iteration, linear solves made, and whether
        Gauss–Seidel finished the step (then ``active`` is ``in_contact`` and ``mode`` is the
        last iteration's).  Needs at least one wheel in contact."""
        nw, h = problem.nw, problem.h
        active = problem.in_contact.copy()
        W = problem.dyn.delassus(FORCE_ROWS).reshape(nw, 3, nw, 3)
        u0 = problem.dyn.u_free()[:, :3]
        z = problem.z
        s_dir = state.s_dir.copy()            # unit slip direction of sliding wheels
        mode = (np.any(s_dir != 0.0, axis=1) & active).astype(int)  # 0 stick, 1 slide
        delta = state.delta
        x = np.zeros((nw, 3))
        n_solves, fell_back = 0, False
        for _ in range(self.max_iter):
            x = self._solve(W, u0, z, h, active, mode, s_dir, delta)
            n_solves += 1
            u = u0 + h * np.einsum("iajb,jb->ia", W, x)
            changed = False
            F_T = x[:, :2]
            F_n = x[:, 2]
            sep = active & (F_n < 0.0)
            if sep.any():
                active = active & ~sep
                changed = True
                continue
            cone = self.mu * F_n
            norm_F = np.linalg.norm(F_T, axis=1)
            to_slide = active & (mode == 0) & (norm_F > cone * (1 + 1e-12) + 1e-12)
            u_T = u[:, :2]
            norm_u = np.linalg.norm(u_T, axis=1)
            # at the stick–slip boundary a sliding wheel's slip is ~0 and its direction is noise:
            # below slip_tol the force on the cone is accepted as it is (no flip-flop)
            moving = norm_u > self.slip_tol
            reverse = active & (mode == 1) & moving & (np.einsum("ia,ia->i", u_T, s_dir) < 0.0)
            new_dir = np.where(norm_u[:, None] > 1e-14, u_T / np.maximum(norm_u, 1e-300)[:, None], s_dir)
            turning = (active & (mode == 1) & ~reverse & moving
                       & (np.linalg.norm(new_dir - s_dir, axis=1) > self.direction_tol))
            if to_slide.any():
                s_dir[to_slide] = -F_T[to_slide] / norm_F[to_slide, None]
                mode[to_slide] = 1
                changed = True
            if reverse.any():
                mode[reverse] = 0
                changed = True
            if turning.any():
                # half a step towards the new direction: the plain fixed point can orbit when a
                # sliding wheel is coupled to sticking ones through W
                mid = s_dir[turning] + new_dir[turning]
                norm_mid = np.linalg.norm(mid, axis=1, keepdims=True)
                s_dir[turning] = np.where(norm_mid > 1e-9, mid / np.maximum(norm_mid, 1e-300),
                                          new_dir[turning])
                changed = True
            if not changed:
                break
        else:  # the active set cycled: finish with projected Gauss–Seidel from where it got to
            x, _ = self._pgs(W, u0, z, h, problem.in_contact, x, delta)
            active = problem.in_contact
            fell_back = True
        return x, active, mode, n_solves, fell_back

    def active_set_compiled(self, problem: ContactProblem, state):
        """:meth:`active_set_numpy` through the compiled kernel (same tuple; for the tests)."""
        dyn = problem.dyn
        x, active, mode, n_solves, fell_back = _coulomb_active_set_kernel(
            dyn.delassus(FORCE_ROWS), dyn.u_free(), problem.z, problem.in_contact, state.delta, state.s_dir,
            problem.h, self.mu, self.k_n, self.d_n, self.k_t, self.d_t, self.max_iter,
            self.slip_tol, self.direction_tol)
        if n_solves < 0:
            _raise(n_solves)
        return x, active, mode, n_solves, fell_back

    def _pgs(self, W, u0, z, h, active, x, delta, sweeps=PGS_SWEEPS, tol=PGS_TOL):
        """Block projected Gauss–Seidel over wheels: each wheel's (F_t, F_l, F_n) solves its own
        row with the others frozen, normal first, then the tangential force projected on the
        cone.  Slow (a Python loop) but always inside the cone; only used when the active set
        does not settle.  Stops after the first sweep that changes no force by more than
        ``tol`` times the largest, or after ``sweeps``; returns the forces and the sweeps run."""
        x = np.where(active[:, None], x, 0.0)
        hW = h * W
        cn = self.d_n + h * self.k_n
        eps = self._eps(h)
        for k in range(1, sweeps + 1):
            x_prev = x.copy()
            for i in np.flatnonzero(active):
                u = u0[i] + np.einsum("ajb,jb->a", hW[i], x)
                Wii = hW[i, :, i, :]
                u_n_rest = u[2] - Wii[2, 2] * x[i, 2] - Wii[2, :2] @ x[i, :2]
                x[i, 2] = max(0.0, (self.k_n * z[i] - cn * u_n_rest) / (1.0 + cn * Wii[2, 2]))
                u = u0[i] + np.einsum("ajb,jb->a", hW[i], x)
                F_T = x[i, :2] - np.linalg.solve(Wii[:2, :2] + eps * np.eye(2),
                                                 u[:2] + eps * (x[i, :2] + self.k_t * delta[i]))
                nF, lim = np.linalg.norm(F_T), self.mu * x[i, 2]
                x[i, :2] = F_T if nF <= lim else F_T * (lim / nF)
            if np.max(np.abs(x - x_prev)) <= tol * np.max(np.abs(x)):
                break
        return x, k

    def _solve(self, W, u0, z, h, active, mode, s_dir, delta):
        """One linear solve for (F_t, F_l, F_n) of all wheels given their modes."""
        nw = z.shape[0]
        n = 3 * nw
        Wf = h * W.reshape(n, n)
        K = np.zeros((n, n))
        rhs = np.zeros(n)
        cn = self.d_n + h * self.k_n
        eps = self._eps(h)
        for i in range(nw):
            r0 = 3 * i
            if not active[i]:
                K[r0:r0 + 3, r0:r0 + 3] = np.eye(3)   # λ_i = 0
                continue
            # normal: F_n + (d + h k) u_n = k z  with u_n = u0_n + h W_n· λ
            K[r0 + 2] = cn * Wf[r0 + 2]
            K[r0 + 2, r0 + 2] += 1.0
            rhs[r0 + 2] = self.k_n * z[i] - cn * u0[i, 2]
            if mode[i] == 0:        # stick: u_T + ε F_T = −ε k_t δ
                K[r0:r0 + 2] = Wf[r0:r0 + 2]
                K[r0, r0] += eps
                K[r0 + 1, r0 + 1] += eps
                rhs[r0:r0 + 2] = -u0[i, :2] - eps * self.k_t * delta[i]
            else:                   # slide: F_T + μ F_n ŝ = 0
                K[r0:r0 + 2, r0:r0 + 2] = np.eye(2)
                K[r0:r0 + 2, r0 + 2] = self.mu * s_dir[i]
        return np.linalg.solve(K, rhs).reshape(nw, 3)


@register("null")
@dataclass(frozen=True)
class Null(ContactLaw):
    """No contact forces at all (free flight; for tests of the dynamics alone)."""

    def evaluate(self, problem: ContactProblem, state) -> LawOutput:
        return LawOutput(lam_w=np.zeros((problem.nw, 6)))


# --------------------------------------------------------------------- compiled kernels (Numba)
# Loop-level twins of the NumPy methods above (module docstring): scalar arithmetic in the same
# order where it matters, work arrays allocated once per call, status codes instead of raising.

@_jit.njit
def _ideal_rolling_kernel(depth, h, baumgarte, margin):
    """``IdealRolling.evaluate_numpy``: lam_w (zero) and the rows' mask, target, unilateral."""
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
    """``ViscoElastic.evaluate_numpy``: lam_w (nw, 6), G (nw, 6, 6), and False if the
    shapes do not fit (the kernels read without bounds checks)."""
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
    """``ViscoElastic.advance_numpy``: δ + h u_T in contact, 0 off the ground (m); and False
    if the shapes do not fit."""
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
    """Fills ``K λ = rhs`` for (F_t, F_l, F_n) of all wheels given their modes; mirrors
    ``Coulomb._solve`` (``Wf = h W`` on the translational rows, 3 nw × 3 nw)."""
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
    """In place on x (nw, 3): block projected Gauss–Seidel; mirrors ``Coulomb._pgs``
    (``Wf = h W`` on the translational rows, 3 nw × 3 nw, as its ``hW``; the same stopping
    rule, NaN included: a NaN change never stops it).  Returns the sweeps run, −1 if a wheel's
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
        x_prev[:, :] = x
        for i in range(nw):
            if not in_contact[i]:
                continue
            r = 3 * i
            u_n = 0.0
            for j in range(nw):
                for b in range(3):
                    u_n += Wf[r + 2, 3 * j + b] * x[j, b]
            u_n = u_free[i, 2] + u_n
            W22, W20, W21 = Wf[r + 2, r + 2], Wf[r + 2, r], Wf[r + 2, r + 1]
            u_n_rest = u_n - W22 * x[i, 2] - (W20 * x[i, 0] + W21 * x[i, 1])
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
                if d > d_max or d != d:     # a NaN sticks, as in np.max
                    d_max = d
                if m > x_max or m != m:
                    x_max = m
        if d_max <= tol * x_max:
            break
    return k


@_jit.njit
def _coulomb_iterate(W, u_free, z, in_contact, delta, s_dir, h, mu, k_n, d_n, k_t, d_t,
                     max_iter, slip_tol, direction_tol, x, active, mode):
    """The active set of ``Coulomb.active_set_numpy``: fills x (nw, 3), active, mode (in place;
    s_dir is the caller's work copy of the state's slip directions, updated) and returns
    ``(n_solves, fell_back)``; ``n_solves = −1`` for a singular system."""
    nw = z.shape[0]
    n = 3 * nw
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
                if norm_F > mu * x[i, 2] * (1 + 1e-12) + 1e-12:    # leaves the cone: slide
                    s_dir[i, 0] = -F_t / norm_F
                    s_dir[i, 1] = -F_l / norm_F
                    mode[i] = 1
                    changed = True
                continue
            ut, ul = u_T[i, 0], u_T[i, 1]
            norm_u = np.sqrt(ut * ut + ul * ul)
            if not norm_u > slip_tol:             # at the stick–slip boundary: accepted
                continue
            if ut * s_dir[i, 0] + ul * s_dir[i, 1] < 0.0:       # slip reversed: stick
                mode[i] = 0
                changed = True
                continue
            if norm_u > 1e-14:
                nd0, nd1 = ut / max(norm_u, 1e-300), ul / max(norm_u, 1e-300)
            else:
                nd0, nd1 = s_dir[i, 0], s_dir[i, 1]
            d0, d1 = nd0 - s_dir[i, 0], nd1 - s_dir[i, 1]
            if np.sqrt(d0 * d0 + d1 * d1) > direction_tol:     # turning: half a step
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
    """``Coulomb.active_set_numpy``'s ``(x, active, mode, n_solves, fell_back)``
    (``n_solves`` −1: singular system, −2: shapes that do not fit)."""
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
    """``Coulomb.evaluate_numpy``'s lam_w (nw, 6) with at least one wheel in contact, and the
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
    """``Coulomb.advance_numpy``: the new anchor deflection δ and slip direction ŝ (nw, 2),
    and False if the shapes do not fit."""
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
        stuck = np.sqrt(F_t * F_t + F_l * F_l) < mu * lam_applied[i, 2] * (1 - 1e-9)
        ut, ul = u_next[i, 0], u_next[i, 1]
        if stuck:       # the anchor stretches by h u_T
            delta_new[i, 0] = delta[i, 0] + h * ut
            delta_new[i, 1] = delta[i, 1] + h * ul
        else:           # it sits where the spring gives the cone force
            delta_new[i, 0] = -F_t / k_t
            delta_new[i, 1] = -F_l / k_t
            norm_u = np.sqrt(ut * ut + ul * ul)
            if norm_u > 1e-14:
                s_dir[i, 0] = ut / max(norm_u, 1e-300)
                s_dir[i, 1] = ul / max(norm_u, 1e-300)
    return delta_new, s_dir, True
