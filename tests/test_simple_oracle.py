"""The simple laws (``contact_laws/simple.py``) against oracles written from their equations.

Each oracle is plain NumPy / SciPy from the module docstring of ``simple.py``, slow and readable on
purpose, and never calls the law's kernels or helpers:

- ``ideal_rolling``: the rows and targets from the definition (t, l, n rows of an engaged wheel,
  Baumgarte target ``α z / h`` on the unilateral n row), and the sinkage decaying by ``1 − α``;
- ``visco_elastic``: the spring–damper force of each direction, the state update ``δ + h u_T``
  (reset off the ground), and ``G = ∂λ/∂u`` against central differences of the end-of-step force;
- ``coulomb``: the answer checked against the conditions of the velocity-level problem, with
  ``u⁺ = u_free + h W λ`` (``check_coulomb``): the implicit visco-elastic normal force, zero only
  where that would pull, ‖F_T‖ ≤ μ F_n, stick ⇒ the anchored stick rows, slide ⇒ on the cone
  against the slip (after a Gauss–Seidel fallback: its own stick force scaled onto the cone), on
  recorded runs and random problems; against independent solves: all wheels sticking (a dense
  ``numpy.linalg.solve``), frictionless (the normal LCP by enumeration), one wheel (every mode
  enumerated, slide directions by ``brentq``), the stick–slide hysteresis of one wheel in closed
  form; the state update ``advance``;
- regression cases of the kernels (Gauss–Seidel stopping rule and NaN, shape checks, no Delassus
  build off the ground, one compilation for integer parameters).

``@pytest.mark.interp`` tests also run with ``ROVER_SIM_JIT=0`` (the same kernels interpreted),
with fewer random cases.
"""
from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from scipy.optimize import brentq

from contact_laws import _jit, make_law
from contact_laws import simple as S
from contact_laws._linalg import lu, lu_solve
from contact_laws.base import ContactProblem
from rover_sim.testing import FrozenDynamics, record_law

from .conftest import SCENARIOS

TOL = {
    # residuals of the equations solved, relative to the sum of the sizes of their terms: the
    # kernel's dense LU solve leaves ~1e-13 (the rows mix N and m/s, up to 1e4 apart)
    "normal_rel": 1e-10,      # |F_n − (k_n (z − h u_n⁺) − d_n u_n⁺)|
    "stick_rel": 1e-10,       # |u_T⁺ + ε F_T + ε k_t δ|
    "cone_rel": 1e-9,         # ‖F_T‖ vs μ F_n: the kernel moves a wheel to slide above
    #                           μ F_n (1 + 1e-12) + 1e-12 N; ×1000 for the solve's round-off
    "cone_abs": 1e-13,        # × max |λ|: μ = 0 gives F_T ~ 1e-14 F_n, not 0
    "slide_cos": 1e-11,       # 1 − cos(−F_T, u_T⁺) of sliding wheels: ŝ settles to
    #                           direction_tol = 1e-6 rad, 1 − cos = θ²/2 = 5e-13
    "separate_rel": 1e-9,     # implicit normal force of a separated wheel ≤ this × its terms
    "dense_rel": 1e-9,        # kernel vs an independent dense solve, × max |λ| (both round-off;
    #                           conditioning of K up to ~1e4 on these problems)
    "slide_dir": 1e-5,        # a sliding wheel vs the enumerated solution, × μ F_n: ŝ settles to
    #                           direction_tol = 1e-6 rad (measured ≤ 9.5e-7), brentq to 1e-14 rad
    "pgs_rel": 1e-14,         # Gauss–Seidel stopped by PGS_TOL (1e-13 per sweep) vs all sweeps
    #                           (measured ≤ 1.6e-15 on the skid turn's fallback steps)
    "fd_rel": 1e-6,           # central differences of a piecewise-linear force: round-off of
    #                           (f(u+η) − f(u−η)) / 2η with η = 1e-6 m/s and forces ~1e3 N
    "flop_rel": 1e-15,        # the visco-elastic, ideal-rolling and advance formulas: a few
    #                           flops each, IEEE arithmetic (no fastmath): an ulp or two at most
    "baumgarte_rel": 1e-14,   # (1 − α)^k z after k = 5 steps of z − h (α z / h)
    "lu_rel": 1e-10,          # _linalg.lu vs numpy.linalg.solve on random (cond ≲ 1e4) systems
}

#: random problems per case: fewer when the kernels run interpreted (~100× slower)
N_RANDOM = 40 if _jit.ENABLED else 12


# --------------------------------------------------------------------------------- inputs
class NoDynamics:
    """Fails the test if a law asks for the step's dynamics."""

    def delassus(self, rows=None):
        raise AssertionError("Delassus operator requested")

    u_free = delassus


def record(scenario: str, law: str, seconds: float, every: int):
    from rover_sim.scenario import build, load_scenario

    r = build(load_scenario(SCENARIOS / scenario, law=law))
    return record_law(r.sim, r.q0, r.v0, seconds, every)


@pytest.fixture(scope="module")
def recorded():
    """Coulomb problems of real runs: rocker–bogie settling and driving off (six wheels
    sticking), and the four-wheel skid turn (stick and slide, active-set cycles ending in
    Gauss–Seidel)."""
    return {"rocker_bogie": record("rocker_bogie_flat_sand.toml", "coulomb", 2.0, 10),
            "four_wheel_skid": record("four_wheel_skid_turn.toml", "coulomb", 3.0, 5)}


def problem(W, u_free, z, in_contact, u_c=None, h=1e-3, depth=None):
    nw = z.shape[0]
    u_c = u_free.copy() if u_c is None else u_c
    zero = np.zeros(nw)
    return ContactProblem(h=h, t=0.0, r=np.full(nw, 0.15), b=np.full(nw, 0.1), z=z,
                          in_contact=in_contact, u_c=u_c, omega=zero, v_x=u_c[:, 0],
                          v_y=u_c[:, 1], v_z=u_c[:, 2], slip=zero, slip_angle=zero,
                          dyn=FrozenDynamics(W, u_free), depth=depth)


def random_W(rng, nw):
    """A made-up Delassus operator J M⁻¹ Jᵀ (6 nw, SPD or semi-definite), strongly coupled."""
    nv = 6 * nw + 4
    B = rng.normal(size=(nv, nv))
    J = rng.normal(size=(6 * nw, nv)) * rng.uniform(0.05, 1.0)
    W = J @ np.linalg.inv(B @ B.T / nv + np.eye(nv) * 5.0) @ J.T
    return 0.5 * (W + W.T)


def random_problem(rng, nw, h=1e-3, scale=1.0, contact_p=0.8, warm=False):
    """Random wheels on made-up dynamics, with a random coulomb state (``warm``: some wheels slid
    last step)."""
    depth = np.where(rng.random(nw) < contact_p, rng.uniform(0.0, 0.01, nw),
                     -rng.uniform(0, 0.05, nw))
    u_c = rng.normal(0.0, 0.5, (nw, 6)) * scale
    u_free = u_c + rng.normal(0.0, 0.05, (nw, 6)) * scale
    p = problem(random_W(rng, nw), u_free, np.maximum(depth, 0.0), depth > 0, u_c, h, depth)
    delta = rng.normal(0.0, 1e-4, (nw, 2)) * (depth > 0)[:, None]
    s_dir = np.zeros((nw, 2))
    if warm:
        ang = rng.uniform(-np.pi, np.pi, nw)
        slid = (rng.random(nw) < 0.5) & (depth > 0)
        s_dir[slid] = np.stack([np.cos(ang), np.sin(ang)], axis=1)[slid]
    return p, S.CoulombState(delta, s_dir)


def rigid_body_problem(v_t, v_l, v_n=0.0, z=0.003, in_contact=None, h=1e-3, mass=20.0):
    """Wheels of one rigid body of ``mass`` kg (W couples them), each with its own spin inertia
    on v_t, and free contact velocity (v_t, v_l, v_n) per wheel: standstill, skid, driving..."""
    v_t, v_l = np.atleast_1d(np.asarray(v_t, float)), np.atleast_1d(np.asarray(v_l, float))
    nw = v_t.size
    in_contact = np.ones(nw, bool) if in_contact is None else np.asarray(in_contact)
    u_c = np.zeros((nw, 6))
    u_c[:, 0], u_c[:, 1], u_c[:, 2] = v_t, v_l, v_n
    J = np.zeros((6 * nw, 3 + nw))
    for i in range(nw):
        J[6 * i:6 * i + 3, :3] = np.eye(3)
        J[6 * i, 3 + i] = -0.15
    W = J @ np.diag([1 / mass] * 3 + [1 / 0.05] * nw) @ J.T
    return problem(W, u_c.copy(), np.where(in_contact, z, 0.0), in_contact, h=h,
                   depth=np.where(in_contact, z, -0.01))


# ------------------------------------------------------------------------ coulomb: the oracle
def end_velocity(p, lam):
    """u⁺ = u_free + h W λ, with the full (6 nw) operator; and the size of its terms."""
    W, u0 = p.dyn.delassus(), p.dyn.u_free()
    u = u0 + p.h * (W @ lam.ravel()).reshape(p.nw, 6)
    size = np.abs(u0) + p.h * (np.abs(W) @ np.abs(lam.ravel())).reshape(p.nw, 6)
    return u, size


def check_coulomb(law, p, state, lam, fell_back=False, complementarity=True):
    """Asserts that λ solves coulomb's step problem (module docstring of ``simple.py``), wheel by
    wheel and whichever mode it is in; returns each wheel's mode ("off", "separated", "stick",
    "slide").  ``fell_back``: Gauss–Seidel finished the step, whose wheels on the cone carry the
    projection of their own stick force instead of sliding against u_T⁺."""
    h, mu = p.h, law.mu
    eps = 1.0 / (h * law.k_t + law.d_t)
    cn = law.d_n + h * law.k_n
    u, u_size = end_velocity(p, lam)
    W = p.dyn.delassus()
    slack = TOL["cone_abs"] * max(np.abs(lam).max(), 1.0)
    assert lam.shape == (p.nw, 6) and np.all(lam[:, 3:] == 0.0), "coulomb gives forces only"
    modes = []
    for i in range(p.nw):
        F_T, F_n, d = lam[i, :2], lam[i, 2], state.delta[i]
        if not p.in_contact[i]:
            assert np.all(lam[i] == 0.0), f"wheel {i} off the ground carries a force"
            modes.append("off")
            continue
        fn_implicit = law.k_n * (p.z[i] - h * u[i, 2]) - law.d_n * u[i, 2]
        fn_size = law.k_n * p.z[i] + cn * u_size[i, 2]
        assert F_n >= 0.0, f"wheel {i} pulls"
        if F_n == 0.0:
            assert np.all(F_T == 0.0), f"separated wheel {i} has friction"
            if complementarity:  # zero force only where the spring–damper would pull
                assert fn_implicit <= TOL["separate_rel"] * max(fn_size, 1.0), \
                    f"separated wheel {i} penetrates: implicit F_n = {fn_implicit}"
            modes.append("separated")
            continue
        assert abs(F_n - fn_implicit) <= TOL["normal_rel"] * max(F_n + fn_size, 1.0), \
            f"wheel {i}: normal force {F_n} is not the implicit spring–damper {fn_implicit}"
        nF, lim = np.linalg.norm(F_T), mu * F_n
        assert nF <= lim * (1 + TOL["cone_rel"]) + slack, f"wheel {i} outside the cone"
        stick_res = u[i, :2] + eps * F_T + eps * law.k_t * d
        stick_size = u_size[i, :2] + eps * np.abs(F_T) + eps * law.k_t * np.abs(d)
        if np.all(np.abs(stick_res) <= TOL["stick_rel"] * np.maximum(stick_size, 1e-3)):
            modes.append("stick")
            continue
        assert abs(nF - lim) <= TOL["cone_rel"] * lim + slack, \
            f"wheel {i} neither sticks (residual {stick_res}) nor is on the cone"
        modes.append("slide")
        if lim == 0.0:
            continue
        if fell_back:
            # its own stick force with the others frozen, y, scaled onto the cone
            A = h * W[6 * i:6 * i + 2, 6 * i:6 * i + 2] + eps * np.eye(2)
            y = F_T - np.linalg.solve(A, stick_res)
            assert np.linalg.norm(y) >= lim * (1 - TOL["cone_rel"])
            assert 1.0 - F_T @ y / (nF * np.linalg.norm(y)) <= TOL["slide_cos"]
            continue
        nu = np.linalg.norm(u[i, :2])
        if nu > law.slip_tol:  # below it: at the stick–slip boundary, any direction on the cone
            cos = -F_T @ u[i, :2] / (nF * nu)
            assert 1.0 - cos <= TOL["slide_cos"], f"wheel {i} does not slide against its slip"
    return modes


def solve_all_stick(law, p, state):
    """Every wheel in contact sticking: the rows ``u_T⁺ + ε F_T = −ε k_t δ`` and
    ``F_n + (d_n + h k_n) u_n⁺ = k_n z`` with ``u⁺ = u_free + h W λ``, one dense solve."""
    nw, h = p.nw, p.h
    rows = [6 * i + a for i in range(nw) for a in range(3)]
    W = p.dyn.delassus()[np.ix_(rows, rows)]
    u0 = p.dyn.u_free()[:, :3].ravel()
    eps = 1.0 / (h * law.k_t + law.d_t)
    cn = law.d_n + h * law.k_n
    c_u = np.tile([1.0, 1.0, cn], nw)            # coefficient of u⁺ in each row
    c_lam = np.tile([eps, eps, 1.0], nw)         # ... and of λ
    rhs = np.column_stack([-eps * law.k_t * state.delta, law.k_n * p.z]).ravel()
    lam = np.linalg.solve(c_u[:, None] * h * W + np.diag(c_lam), rhs - c_u * u0)
    out = np.zeros((nw, 6))
    out[:, :3] = lam.reshape(nw, 3)
    return out


def solve_normal_lcp(law, p):
    """Frictionless: F_n = max(0, k_n (z − h u_n⁺) − d_n u_n⁺) for every wheel in contact, an
    LCP with the P-matrix I + (d_n + h k_n) h W_nn; every support tried, the unique solution."""
    nw, h = p.nw, p.h
    n_rows = [6 * i + 2 for i in range(nw)]
    Wnn = p.dyn.delassus()[np.ix_(n_rows, n_rows)]
    cn = law.d_n + h * law.k_n
    q = law.k_n * p.z - cn * p.dyn.u_free()[:, 2]
    on = np.flatnonzero(p.in_contact)
    found = []
    for k in range(on.size + 1):
        for A in map(list, itertools.combinations(on, k)):
            F = np.zeros(nw)
            if A:
                F[A] = np.linalg.solve(np.eye(k) + cn * h * Wnn[np.ix_(A, A)], q[A])
            pull = q - cn * h * Wnn @ F                 # implicit force at this solution
            rest = [i for i in on if i not in A]
            if np.all(F[A] >= 0.0) and np.all(pull[rest] <= 1e-9 * (1 + np.abs(q[rest]))):
                found.append(F)
    assert len(found) == 1, f"{len(found)} solutions of a P-matrix LCP"
    lam = np.zeros((nw, 6))
    lam[:, 2] = found[0]
    return lam


def solve_one_wheel(law, p, state):
    """One wheel, every mode: the separated, stick and slide solutions of the step problem that
    satisfy their conditions.  Slide: ``F_T = −μ F_n ŝ(θ)`` with F_n from the normal row, and θ a
    root of ``ŝ(θ) × u_T⁺(θ) = 0`` with ``ŝ · u_T⁺ > 0`` (a fine grid, then ``brentq``)."""
    h, mu, W, u0 = p.h, law.mu, p.dyn.delassus()[:3, :3], p.dyn.u_free()[0, :3]
    cn = law.d_n + h * law.k_n
    q = law.k_n * p.z[0] - cn * u0[2]
    sols = {}
    if q <= 0.0:                                   # the spring–damper would pull at λ = 0
        sols["separated"] = [np.zeros(3)]
    stick = solve_all_stick(law, p, state)[0, :3]
    if stick[2] > 0.0 and np.linalg.norm(stick[:2]) <= mu * stick[2]:
        sols["stick"] = [stick]

    def slide(theta):  # θ a scalar or an array
        s = np.array([np.cos(theta), np.sin(theta)])
        # F_n + cn (u0_n + h (W_nT F_T + W_nn F_n)) = q + cn u0_n, F_T = −μ F_n s
        F_n = q / (1.0 + cn * h * (W[2, 2] - mu * (W[2, :2] @ s)))
        lam = np.array([-mu * F_n * s[0], -mu * F_n * s[1], F_n])
        u_T = u0[:2, None] * np.ones_like(F_n) + h * W[:2] @ lam.reshape(3, -1)
        return lam, s, u_T.reshape(s.shape)

    def cross(theta):
        _, s, u_T = slide(theta)
        return s[0] * u_T[1] - s[1] * u_T[0]

    grid = np.linspace(-np.pi, np.pi, 7201)
    c = cross(grid)
    sols["slide"] = []
    if mu > 0.0:
        for a, b, ca, cb in zip(grid[:-1], grid[1:], c[:-1], c[1:]):
            if ca == 0.0 or ca * cb < 0.0:
                theta = a if ca == 0.0 else brentq(cross, a, b, xtol=1e-14)
                lam, s, u_T = slide(theta)
                if lam[2] > 0.0 and s @ u_T > 0.0:
                    sols["slide"].append(lam)
    return sols


# ----------------------------------------------------------------------- coulomb: the tests
@pytest.mark.parametrize("run", ["rocker_bogie", "four_wheel_skid"])
def test_coulomb_recorded_runs_solve_the_step_problem(recorded, run):
    law = make_law("coulomb")
    seen = {"stick": 0, "slide": 0, "fallback": 0, "max_solves": 0}
    for p, state, u_next, lam_applied in recorded[run]:
        if not p.in_contact.any():
            assert np.all(law.evaluate(dataclasses.replace(p, dyn=NoDynamics()), state).lam_w == 0)
            continue
        lam = law.evaluate(p, state).lam_w
        _, _, _, n_solves, fell_back = law.active_set(p, state)
        modes = check_coulomb(law, p, state, lam, fell_back)
        check_coulomb_advance(law, p, state, u_next, lam_applied)
        seen["stick"] += modes.count("stick")
        seen["slide"] += modes.count("slide")
        seen["fallback"] += fell_back
        seen["max_solves"] = max(seen["max_solves"], n_solves)
    assert seen["stick"] > 0
    if run == "four_wheel_skid":  # the run goes through every branch of the active set
        assert seen["slide"] > 0 and seen["max_solves"] > 2 and seen["fallback"] > 0, seen


PARAMS = [
    {},
    {"mu": 0.0},                      # frictionless: every wheel slides
    {"mu": 2.0},                      # mostly stick
    {"d_t": 50.0, "k_t": 1e4},        # soft, damped anchor
    {"max_iter": 1},                  # Gauss–Seidel finishes nearly every step
    {"max_iter": 2, "slip_tol": 0.0, "direction_tol": 1e-9},
    {"d_n": 0.0, "k_n": 1e6},
]


@pytest.mark.interp
@pytest.mark.parametrize("params", PARAMS,
                         ids=lambda d: ",".join(f"{k}={v}" for k, v in d.items()) or "default")
def test_coulomb_random_problems_solve_the_step_problem(params):
    """Made-up dynamics in every regime (sizes, step sizes, speeds, warm and cold states).
    Separation is checked by ``test_coulomb_separated_wheels_do_not_penetrate``."""
    law = make_law("coulomb", params)
    n_checked = 0
    for seed in range(N_RANDOM):
        rng = np.random.default_rng(seed)
        p, state = random_problem(rng, int(rng.integers(1, 7)), h=rng.choice([2.5e-4, 1e-3, 5e-3]),
                                  scale=rng.choice([0.0, 1e-4, 1.0, 5.0]), warm=seed % 2 == 1)
        if not p.in_contact.any():
            lam = law.evaluate(dataclasses.replace(p, dyn=NoDynamics()), state).lam_w
            assert np.array_equal(lam, np.zeros((p.nw, 6)))
            continue
        lam = law.evaluate(p, state).lam_w
        fell_back = law.active_set(p, state)[4]
        check_coulomb(law, p, state, lam, fell_back, complementarity=False)
        n_checked += 1
    assert n_checked >= N_RANDOM // 2


@pytest.mark.interp
def test_coulomb_all_stick_is_the_dense_solve():
    """Where every wheel's stick force lies in the cone and pushes, a cold start sticks them all
    ("a wheel sticks when the force that holds it lies in the cone"): the forces are those of one
    dense solve of the stick and normal rows."""
    law = make_law("coulomb", {"mu": 5.0})
    n_checked = 0
    for seed in range(N_RANDOM):
        rng = np.random.default_rng(seed)
        p, state = random_problem(rng, int(rng.integers(1, 7)), scale=1e-3, contact_p=1.0)
        p = dataclasses.replace(p, z=p.z + 0.002)
        ref = solve_all_stick(law, p, state)
        F_T, F_n = ref[:, :2], ref[:, 2]
        if np.any(F_n <= 0.0) or np.any(np.linalg.norm(F_T, axis=1) > 0.99 * law.mu * F_n):
            continue  # some wheel would slide or separate: not this test's case
        lam = law.evaluate(p, state).lam_w
        assert np.abs(lam - ref).max() <= TOL["dense_rel"] * np.abs(ref).max()
        n_checked += 1
    assert n_checked >= N_RANDOM // 4, n_checked


@pytest.mark.interp
@pytest.mark.parametrize("kind", ["rigid_body", "one_wheel"])
def test_coulomb_frictionless_is_the_normal_lcp(kind):
    """μ = 0: no tangential force, and the normal forces the unique solution of the implicit
    spring–damper's LCP (wheels sinking and lifting at different speeds)."""
    law = make_law("coulomb", {"mu": 0.0})
    for seed in range(N_RANDOM):
        rng = np.random.default_rng(seed)
        if kind == "rigid_body":
            nw = int(rng.integers(2, 7))
            p = rigid_body_problem(rng.normal(0, 0.3, nw), rng.normal(0, 0.3, nw),
                                   rng.normal(0, 0.05, nw), z=0.0)
            p = dataclasses.replace(p, z=rng.uniform(0, 0.003, nw))
        else:
            p, _ = random_problem(rng, 1, scale=rng.choice([1e-2, 1.0]), contact_p=1.0)
        state = law.initial_state(p.nw)
        lam = law.evaluate(p, state).lam_w
        ref = solve_normal_lcp(law, p)
        assert np.abs(lam[:, :2]).max() <= TOL["cone_abs"] * max(np.abs(ref).max(), 1.0)
        assert np.abs(lam[:, 2] - ref[:, 2]).max() <= TOL["dense_rel"] * max(np.abs(ref).max(), 1.0)


@pytest.mark.interp
@pytest.mark.parametrize("mu", [0.1, 0.6, 2.0])
def test_coulomb_one_wheel_against_every_mode(mu):
    """One wheel on made-up dynamics, cold start (no slip last step), an anchor deflection the
    cone can hold (‖k_t δ‖ ≤ μ F_n / 2, as a previous step leaves it): the answer is the stick
    solution when that lies in the cone, else one of the slide solutions, else separation.
    Where none exists (the anchor's pull reverses every slip) or the active set cycles,
    Gauss–Seidel's answer is checked by ``check_coulomb``."""
    law = make_law("coulomb", {"mu": mu})
    count = {"stick": 0, "slide": 0, "separated": 0, "fell_back": 0}
    for seed in range(2 * N_RANDOM):
        rng = np.random.default_rng(seed)
        p, _ = random_problem(rng, 1, scale=rng.choice([1e-3, 0.1, 1.0]), contact_p=1.0)
        ang = rng.uniform(-np.pi, np.pi)
        delta = (np.array([[np.cos(ang), np.sin(ang)]]) * rng.uniform(0.0, 0.5)
                 * mu * law.k_n * p.z[0] / law.k_t)
        state = S.CoulombState(delta, np.zeros((1, 2)))
        sols = solve_one_wheel(law, p, state)
        lam = law.evaluate(p, state).lam_w
        if law.active_set(p, state)[4]:
            check_coulomb(law, p, state, lam, fell_back=True)
            count["fell_back"] += 1
            continue
        lam = lam[0, :3]
        if "stick" in sols:
            expect, tol = "stick", TOL["dense_rel"] * max(np.abs(lam).max(), 1.0)
        elif sols["slide"]:
            expect, tol = "slide", TOL["slide_dir"] * mu * lam[2]
        else:
            expect, tol = "separated", 0.0
        assert sols.get(expect), f"seed {seed}: the active set settled where nothing solves"
        err = min(np.abs(lam - c).max() for c in sols[expect])
        assert err <= tol, (seed, expect, lam, sols[expect])
        count[expect] += 1
    assert count["fell_back"] <= N_RANDOM // 4, count
    if _jit.ENABLED:
        assert min(count["stick"], count["slide"], count["separated"]) > 0, count


@pytest.mark.interp
@pytest.mark.parametrize("where", [0.5, 1.5, "between", 0.95, 1.05])
def test_coulomb_stick_slide_hysteresis_closed_form(where):
    """One wheel, W = w I, δ = 0, free slip u along t: F_n = k_n z / (1 + c_n h w); stick gives
    F_t = −u / (h w + ε), valid for u ≤ (h w + ε) μ F_n; slide F_t = −μ F_n, valid for
    u > h w μ F_n.  Where both are valid a cold wheel sticks and one that slid keeps sliding."""
    law = make_law("coulomb")
    h, w, z = 1e-3, 0.05, 0.002
    eps, cn = 1.0 / (h * law.k_t + law.d_t), law.d_n + h * law.k_n
    F_n = law.k_n * z / (1.0 + cn * h * w)
    lo, hi = h * w * law.mu * F_n, (h * w + eps) * law.mu * F_n
    u = {0.5: 0.5 * lo, 1.5: 1.5 * lo, "between": 0.5 * (lo + hi), 0.95: 0.95 * hi,
         1.05: 1.05 * hi}[where]
    u_free = np.zeros((1, 6))
    u_free[0, 0] = u
    p = problem(np.eye(6) * w, u_free, np.array([z]), np.array([True]))
    for warm in (False, True):
        state = S.CoulombState(np.zeros((1, 2)), np.array([[1.0 if warm else 0.0, 0.0]]))
        lam = law.evaluate(p, state).lam_w[0]
        slides = u > hi or (warm and u > lo)
        F_t = -law.mu * F_n if slides else -u / (h * w + eps)
        np.testing.assert_allclose(lam[:3], [F_t, 0.0, F_n], rtol=TOL["dense_rel"],
                                   atol=TOL["dense_rel"] * F_n)


@pytest.mark.interp
def test_coulomb_separated_wheels_do_not_penetrate():
    """A wheel in contact with zero normal force is one whose spring–damper would pull at the end
    of the step (the unilateral normal row's complementarity), also when the others, strongly
    coupled to it, changed after it was dropped."""
    for params in ({}, {"mu": 0.0}):
        law = make_law("coulomb", params)
        for seed in range(5 * N_RANDOM):
            rng = np.random.default_rng(seed)
            p, state = random_problem(rng, int(rng.integers(2, 7)), scale=1.0)
            if p.in_contact.any():
                check_coulomb(law, p, state, law.evaluate(p, state).lam_w,
                              law.active_set(p, state)[4])


@pytest.mark.interp
@pytest.mark.parametrize("case,v_t,v_l,expect", [
    ("standstill", [0.0] * 4, [0.0] * 4, "stick"),
    ("rolling", [1e-4, -1e-4, 2e-5, 0.0], [0.0] * 4, "stick"),
    ("skid", [0.4, 0.5, 0.45, 0.6], [0.0] * 4, "slide"),          # s < 0: rim slower than ground
    ("driving", [-0.5, -0.45, -0.6, -0.55], [0.0] * 4, "slide"),  # s > 0: rim faster
    ("large_slip_angle", [0.05, 0.05, 0.04, 0.06], [0.5, 0.6, 0.55, 0.5], "slide"),
    ("mixed", [0.0, 0.5, -0.3, 0.0], [0.0, 0.0, 0.2, 0.7], None),
])
@pytest.mark.parametrize("off", [None, [True, False, True, True]])
def test_coulomb_rigid_body_cases(case, v_t, v_l, expect, off):
    """Four wheels of one sinking body: the modes physics expects, cold and warm started."""
    law = make_law("coulomb")
    p = rigid_body_problem(v_t, v_l, v_n=-0.01, in_contact=off)
    nw = p.nw
    for s_dir in (np.zeros((nw, 2)), np.tile([1.0, 0.0], (nw, 1)) * p.in_contact[:, None]):
        state = S.CoulombState(np.zeros((nw, 2)), s_dir)
        lam = law.evaluate(p, state).lam_w
        assert not law.active_set(p, state)[4]
        modes = check_coulomb(law, p, state, lam)
        if expect is not None:
            assert all(m == expect for m, on in zip(modes, p.in_contact) if on), modes
        check_coulomb_advance(law, p, state, end_velocity(p, lam)[0], lam)


def check_coulomb_advance(law, p, state, u_next, lam):
    """``advance``: a wheel inside the cone stuck, its anchor stretched by h u_T; one on the cone
    slid, its anchor where the spring gives the force (δ = −F_T / k_t) and ŝ its unit slip; off
    the ground everything resets."""
    new = law.advance(p, state, u_next, lam)
    for i in range(p.nw):
        F_T, F_n, u_T = lam[i, :2], lam[i, 2], u_next[i, :2]
        if not p.in_contact[i]:
            assert np.all(new.delta[i] == 0.0) and np.all(new.s_dir[i] == 0.0)
        elif np.linalg.norm(F_T) < law.mu * F_n * (1 - 1e-9):
            np.testing.assert_allclose(new.delta[i], state.delta[i] + p.h * u_T,
                                       rtol=TOL["flop_rel"], atol=0.0)
            assert np.all(new.s_dir[i] == 0.0)
        else:
            np.testing.assert_allclose(new.delta[i], -F_T / law.k_t, rtol=TOL["flop_rel"], atol=0.0)
            if np.linalg.norm(u_T) > 1e-12:
                np.testing.assert_allclose(new.s_dir[i], u_T / np.linalg.norm(u_T),
                                           rtol=TOL["flop_rel"], atol=TOL["flop_rel"])


@pytest.mark.interp
def test_coulomb_advance_random():
    law = make_law("coulomb")
    for seed in range(N_RANDOM):
        rng = np.random.default_rng(seed)
        p, state = random_problem(rng, 5, contact_p=0.7)
        lam = np.zeros((5, 6))
        lam[:, 2] = rng.uniform(0.0, 100.0, 5)
        ang = rng.uniform(-np.pi, np.pi, 5)
        # inside, on (as the solver leaves it) and just over the cone
        lam[:, :2] = (law.mu * lam[:, 2] * rng.choice([0.3, 1.0, 1.0 + 1e-12], 5))[:, None] \
            * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        check_coulomb_advance(law, p, state, p.u_c + rng.normal(0, 0.01, p.u_c.shape), lam)


# --------------------------------------------------------------- coulomb: kernel regressions
def test_coulomb_gauss_seidel_stops_when_converged(recorded):
    """The fallback stops after the first sweep that moves no force by more than PGS_TOL of the
    largest; on the skid turn's fallback steps that is well before PGS_SWEEPS, and the forces are
    those of running every sweep (no stopping rule) to TOL['pgs_rel']."""
    law = make_law("coulomb")
    used = []
    for p, state, _, _ in recorded["four_wheel_skid"]:
        if not p.in_contact.any() or not law.active_set(p, state)[4]:
            continue
        nw = p.nw
        hW = p.h * p.dyn.delassus(S.FORCE_ROWS)
        args = (hW, p.dyn.u_free(), p.z, p.in_contact, state.delta, p.h, law.mu, law.k_n,
                law.d_n, law.k_t, law.d_t)
        x, x_all = np.zeros((nw, 3)), np.zeros((nw, 3))
        k = S._coulomb_pgs(*args, x, S.PGS_SWEEPS, S.PGS_TOL)
        k_all = S._coulomb_pgs(*args, x_all, S.PGS_SWEEPS, -1.0)
        assert k_all == S.PGS_SWEEPS
        assert np.max(np.abs(x - x_all)) <= TOL["pgs_rel"] * np.max(np.abs(x_all))
        used.append(k)
    assert used and max(used) < S.PGS_SWEEPS // 4, used


@pytest.mark.interp
def test_coulomb_gauss_seidel_runs_on_through_nan():
    """A NaN force never converges: the stopping rule must not read NaN as a small change."""
    rng = np.random.default_rng(3)
    law = make_law("coulomb")
    nw, h = 2, 1e-3
    J = rng.normal(size=(3 * nw, 3 * nw))
    u_free = rng.normal(size=(nw, 6))
    u_free[0, 0] = np.nan                 # a NaN slip velocity: F_t, F_l NaN (F_n ≥ 0 clips NaN)
    x = np.zeros((nw, 3))
    k = S._coulomb_pgs(h * (J @ J.T + np.eye(3 * nw)), u_free, np.full(nw, 1e-3),
                       np.ones(nw, bool), np.zeros((nw, 2)), h, law.mu, law.k_n, law.d_n,
                       law.k_t, law.d_t, x, 7, S.PGS_TOL)
    assert np.isnan(x).any() and k == 7


@pytest.mark.interp
def test_coulomb_no_contact_builds_no_dynamics():
    law = make_law("coulomb")
    p = rigid_body_problem([0.1, 0.0], [0.0, 0.1], in_contact=[False, False])
    p = dataclasses.replace(p, dyn=NoDynamics())
    state = law.initial_state(2)
    assert np.array_equal(law.evaluate(p, state).lam_w, np.zeros((2, 6)))
    new = law.advance(p, state, p.u_c, np.zeros((2, 6)))
    assert not new.delta.any() and not new.s_dir.any()


def test_coulomb_deterministic(recorded):
    law = make_law("coulomb")
    for p, state, _, _ in recorded["four_wheel_skid"][::10]:
        if p.in_contact.any():
            assert np.array_equal(law.evaluate(p, state).lam_w, law.evaluate(p, state).lam_w)


@pytest.mark.interp
def test_lu_solve_matches_numpy_and_flags_singular():
    """The LU coulomb solves its system with (contact_laws._linalg, shared with the integrator)."""
    rng = np.random.default_rng(3)
    for n in (1, 3, 12, 18):
        K = rng.normal(size=(n, n))
        rhs = rng.normal(size=n)
        x = rhs.copy()
        F, piv = K.copy(), np.empty(n, dtype=np.int64)
        assert lu(F, piv)
        lu_solve(F, piv, x.reshape(n, 1))
        ref = np.linalg.solve(K, rhs)
        assert np.abs(x - ref).max() <= TOL["lu_rel"] * np.abs(ref).max()
    assert not lu(np.ones((4, 4)), np.empty(4, dtype=np.int64))


@pytest.mark.interp
def test_laws_always_call_their_kernels(monkeypatch):
    """One implementation: with ROVER_SIM_JIT=0 (``_jit.ENABLED`` false) the same kernels run."""
    rng = np.random.default_rng(7)
    p, state = random_problem(rng, 4, contact_p=1.0)
    monkeypatch.setattr(_jit, "ENABLED", False)
    calls = []

    def spy(name):
        kernel = getattr(S, name)
        monkeypatch.setattr(S, name, lambda *a: calls.append(name) or kernel(*a))

    for name in ("_coulomb_evaluate_kernel", "_coulomb_advance_kernel", "_visco_elastic_kernel",
                 "_visco_elastic_advance_kernel", "_ideal_rolling_kernel"):
        spy(name)
    law = make_law("coulomb")
    law.advance(p, state, p.u_c, law.evaluate(p, state).lam_w)
    visco = make_law("visco_elastic")
    visco.advance(p, np.zeros((4, 2)), p.u_c, visco.evaluate(p, np.zeros((4, 2))).lam_w)
    make_law("ideal_rolling").evaluate(p, None)
    assert len(set(calls)) == 5, calls


@pytest.mark.skipif(not _jit.ENABLED, reason="compilation only (Numba and ROVER_SIM_JIT≠0)")
def test_integer_parameters_reuse_the_compiled_kernels():
    """``k_n = 100000`` from a TOML file is stored as a float: no second compilation."""
    rng = np.random.default_rng(11)
    p, state = random_problem(rng, 3, contact_p=1.0)
    cases = [("coulomb", {"mu": 1, "k_n": 100000, "d_t": 0}, state, S._coulomb_evaluate_kernel),
             ("visco_elastic", {"k_n": 100000, "d_t": 0}, np.zeros((3, 2)),
              S._visco_elastic_kernel),
             ("ideal_rolling", {"baumgarte": 1, "margin": 0}, None, S._ideal_rolling_kernel)]
    for name, params, st_, kernel in cases:
        make_law(name).evaluate(p, st_)          # the float version, compiled or from the cache
        n_sig = len(kernel.signatures)
        law = make_law(name, params)
        assert all(type(getattr(law, k)) is float for k in params)
        lam = law.evaluate(p, st_).lam_w
        assert len(kernel.signatures) == n_sig
        ref = make_law(name, {k: float(v) for k, v in params.items()}).evaluate(p, st_).lam_w
        assert np.array_equal(lam, ref)


@pytest.mark.interp
def test_inconsistent_shapes_raise():
    """The kernels read without bounds checks: they check the shapes once and refuse."""
    rng = np.random.default_rng(5)
    p, state = random_problem(rng, 3, contact_p=1.0)
    law = make_law("coulomb")
    bad_states = [S.CoulombState(np.zeros((2, 2)), state.s_dir),
                  S.CoulombState(state.delta, np.zeros((4, 2)))]
    bad_dyn = [FrozenDynamics(p.dyn.delassus()[:12, :12], p.dyn.u_free()),
               FrozenDynamics(p.dyn.delassus(), p.dyn.u_free()[:2])]
    for bad_p, bad_s in [(p, s) for s in bad_states] + [(dataclasses.replace(p, dyn=d), state)
                                                        for d in bad_dyn]:
        with pytest.raises(ValueError, match="inconsistent shapes"):
            law.evaluate(bad_p, bad_s)
        with pytest.raises(ValueError, match="inconsistent shapes"):
            law.active_set(bad_p, bad_s)
    with pytest.raises(ValueError, match="inconsistent shapes"):
        law.advance(p, state, p.u_c[:2], np.zeros((3, 6)))
    with pytest.raises(ValueError, match="inconsistent shapes"):
        law.advance(p, state, p.u_c, np.zeros((3, 2)))
    visco = make_law("visco_elastic")
    with pytest.raises(ValueError, match="inconsistent shapes"):
        visco.evaluate(p, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="inconsistent shapes"):
        visco.advance(p, np.zeros((3, 2)), p.u_c[:1], None)


# ---------------------------------------------------------------------------- visco_elastic
def visco_forces(law, z, u, on, delta):
    """F_t = −k_t δ_t − d_t v_t, F_l = −k_l δ_l − d_l v_l, F_n = max(0, k_n z − d_n v_n) on the
    ground, nothing off it."""
    lam = np.zeros((z.size, 6))
    for i in range(z.size):
        if on[i]:
            lam[i, 0] = -law.k_t * delta[i, 0] - law.d_t * u[i, 0]
            lam[i, 1] = -law.k_l * delta[i, 1] - law.d_l * u[i, 1]
            lam[i, 2] = max(0.0, law.k_n * z[i] - law.d_n * u[i, 2])
    return lam


def visco_cases(rng, n):
    """Random wheels, some off the ground, some with the normal spring–damper pulling."""
    for _ in range(n):
        nw = int(rng.integers(1, 7))
        scale = rng.choice([0.0, 1e-4, 1.0, 10.0])
        u = rng.normal(0.0, 0.5, (nw, 6)) * scale
        z = np.maximum(rng.uniform(-0.005, 0.01, nw), 0.0)
        p = problem(np.eye(6 * nw), u, z, z > 0.0, h=rng.choice([2.5e-4, 1e-3, 2e-2]))
        yield p, rng.normal(0.0, 1e-3, (nw, 2)) * (scale > 0)


VISCO_PARAMS = [{}, {"d_t": 0.0, "d_l": 0.0, "d_n": 0.0},
                {"k_t": 1.0, "k_l": 3e6, "k_n": 5e6, "d_n": 1e5},
                {"k_t": 3e4, "k_l": 7e5, "d_t": 10.0, "d_l": 900.0}]
VISCO_IDS = ["default", "undamped", "stiff", "anisotropic"]


@pytest.mark.interp
@pytest.mark.parametrize("params", VISCO_PARAMS, ids=VISCO_IDS)
def test_visco_elastic_forces_and_state(params):
    law = make_law("visco_elastic", params)
    rng = np.random.default_rng(1)
    for p, delta in visco_cases(rng, N_RANDOM):
        out = law.evaluate(p, delta)
        np.testing.assert_allclose(out.lam_w, visco_forces(law, p.z, p.u_c, p.in_contact, delta),
                                   rtol=TOL["flop_rel"], atol=0.0)
        u_next = p.u_c + rng.normal(0.0, 0.01, p.u_c.shape)
        expect = np.where(p.in_contact[:, None], delta + p.h * u_next[:, :2], 0.0)
        np.testing.assert_allclose(law.advance(p, delta, u_next, out.lam_w), expect,
                                   rtol=TOL["flop_rel"], atol=0.0)


@pytest.mark.interp
@pytest.mark.parametrize("params", VISCO_PARAMS, ids=VISCO_IDS)
def test_visco_elastic_G_is_the_derivative_of_the_end_of_step_force(params):
    """G = ∂λ/∂u of the force at the end of the step, δ + h u and z − h u_n (central
    differences through the law's own ``advance`` and ``evaluate``), away from the normal kink."""
    law = make_law("visco_elastic", params)
    rng = np.random.default_rng(2)
    eta = 1e-6
    n_checked = 0
    for p, delta in visco_cases(rng, N_RANDOM):
        G = law.evaluate(p, delta).G
        assert G.shape == (p.nw, 6, 6)

        def end_force(u):
            end = dataclasses.replace(p, u_c=u, z=p.z - p.h * u[:, 2])
            return law.evaluate(end, law.advance(p, delta, u, None)).lam_w

        fn_start = law.k_n * p.z - law.d_n * p.u_c[:, 2]
        fn_end = law.k_n * (p.z - p.h * p.u_c[:, 2]) - law.d_n * p.u_c[:, 2]
        kink = (law.d_n + p.h * law.k_n) * eta * 10
        if np.any((np.abs(fn_start) < kink) | (np.abs(fn_end) < kink)
                  | (np.sign(fn_start) != np.sign(fn_end)) & p.in_contact):
            continue
        for a in range(6):
            du = np.zeros_like(p.u_c)
            du[:, a] = eta
            fd = (end_force(p.u_c + du) - end_force(p.u_c - du)) / (2 * eta)
            scale = max(np.abs(G).max(), 1.0)
            assert np.abs(fd - G[:, :, a]).max() <= TOL["fd_rel"] * scale, (a, fd, G[:, :, a])
        n_checked += 1
    assert n_checked >= N_RANDOM // 4


def test_visco_elastic_recorded_run_is_the_formula():
    law = make_law("visco_elastic")
    for p, delta, u_next, lam_applied in record("rocker_bogie_flat_sand.toml", "visco_elastic",
                                                0.6, 20):
        out = law.evaluate(p, delta)
        np.testing.assert_allclose(out.lam_w, visco_forces(law, p.z, p.u_c, p.in_contact, delta),
                                   rtol=TOL["flop_rel"], atol=0.0)
        expect = np.where(p.in_contact[:, None], delta + p.h * u_next[:, :2], 0.0)
        np.testing.assert_allclose(law.advance(p, delta, u_next, lam_applied), expect,
                                   rtol=TOL["flop_rel"], atol=0.0)


# ---------------------------------------------------------------------------- ideal_rolling
def ideal_rolling_rows(law, depth, h):
    """A wheel closer than ``margin`` to the surface is engaged: its t, l, n rows are
    constrained, v_t → 0, v_l → 0, v_n → α max(depth, 0) / h; the n row may only push."""
    nw = depth.size
    mask, target = np.zeros((nw, 6), bool), np.zeros((nw, 6))
    unilateral = np.zeros((nw, 6), bool)
    unilateral[:, 2] = True
    for i in range(nw):
        if -depth[i] < law.margin:
            mask[i, :3] = True
            target[i, 2] = law.baumgarte * max(depth[i], 0.0) / h
    return mask, target, unilateral


@pytest.mark.interp
@pytest.mark.parametrize("params", [{}, {"baumgarte": 0.0, "margin": 0.0},
                                    {"baumgarte": 1.0, "margin": 0.02}],
                         ids=["default", "no_margin", "wide_margin"])
def test_ideal_rolling_rows_from_the_definition(params):
    law = make_law("ideal_rolling", params)
    rng = np.random.default_rng(4)
    for _ in range(N_RANDOM):
        nw, h = int(rng.integers(1, 7)), rng.choice([2.5e-4, 1e-3, 2e-2])
        depth = np.where(rng.random(nw) < 0.6, rng.uniform(0.0, 0.01, nw),
                         -rng.uniform(0, 0.05, nw))
        depth[rng.random(nw) < 0.3] = -1e-4 * rng.random()    # near the margin, on both sides
        depth[rng.random(nw) < 0.2] = 0.0
        depth[rng.random(nw) < 0.1] = -law.margin               # exactly at it: not engaged
        for with_depth in (True, False):
            p = problem(np.eye(6 * nw), np.zeros((nw, 6)), np.maximum(depth, 0.0), depth > 0,
                        h=h, depth=depth if with_depth else None)
            out = law.evaluate(p, None)
            mask, target, unilateral = ideal_rolling_rows(law, depth if with_depth else p.z, h)
            assert np.array_equal(out.lam_w, np.zeros((nw, 6))) and out.G is None
            assert np.array_equal(out.rows.mask, mask)
            np.testing.assert_allclose(out.rows.target, target, rtol=TOL["flop_rel"],
                                       atol=0.0)
            assert np.array_equal(out.rows.unilateral, unilateral)


@pytest.mark.interp
def test_ideal_rolling_baumgarte_removes_a_fraction_of_the_sinkage():
    """Meeting its target, a wheel's sinkage goes z → z − h v_n = (1 − α) z per step."""
    law = make_law("ideal_rolling", {"baumgarte": 0.3})
    h, z = 1e-3, np.array([0.01, 0.002, 0.0])
    for _ in range(5):
        p = problem(np.eye(18), np.zeros((3, 6)), z, z > 0.0, h=h, depth=z)
        z_next = z - h * law.evaluate(p, None).rows.target[:, 2]
        np.testing.assert_allclose(z_next, 0.7 * z, rtol=TOL["baumgarte_rel"], atol=0.0)
        z = z_next


@pytest.mark.interp
def test_null_law_gives_nothing():
    p = problem(np.eye(12), np.ones((2, 6)), np.full(2, 0.01), np.ones(2, bool))
    out = make_law("null").evaluate(p, None)
    assert np.array_equal(out.lam_w, np.zeros((2, 6))) and out.G is None and out.rows is None
