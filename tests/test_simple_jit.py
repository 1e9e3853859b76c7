"""The compiled simple laws (``contact_laws/simple.py`` kernels) against their NumPy reference.

- ``coulomb``: on contact problems recorded from real runs (rocker–bogie on flat sand, the
  four-wheel skid turn: stick, slide, many active-set iterations, Gauss–Seidel fallbacks) and on
  random made-up dynamics with every parameter regime, the compiled active set makes the same
  discrete choices (wheels in contact, stick/slide modes, number of solves, fallback) and gives
  the same forces to round-off; the answer satisfies the conditions it solves (implicit normal
  spring–damper, stick anchor, slide against the slip, inside the cone);
- ``visco_elastic`` and ``ideal_rolling``: element by element the same outputs;
- edge cases: wheels off the ground (no Delassus build at all), standstill, skid, driving, large
  slip angle; ``_jit.ENABLED = False`` selects the NumPy path.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from contact_laws import _jit, make_law
from contact_laws import simple as S
from contact_laws.base import ContactProblem
from contact_laws.kinematics import slip_angle, slip_ratio
from rover_sim.testing import FrozenDynamics, record_law

from .conftest import SCENARIOS

TOL = {
    "lam_rel": 1e-12,        # coulomb forces: |compiled − NumPy| / max |λ| (solve round-off)
    "state_rel": 1e-12,      # coulomb advance: δ, ŝ relative to their largest entry
    "elementwise_rel": 1e-15,  # visco_elastic, ideal_rolling: same scalar operations
    # residuals of the rows solved, relative to the sum of their terms' sizes (the NumPy answer's
    # own stick residual reaches 1.3e-12 on the rocker–bogie: the rows mix N and m/s scales)
    "stick_rel": 1e-10,      # stick rows: |u_T + ε F_T + ε k_t δ|
    "normal_rel": 1e-10,     # |F_n − (k_n (z − h u_n) − d_n u_n)|
    "pgs_rel": 1e-14,        # Gauss–Seidel stopped by PGS_TOL (1e-13 per sweep) vs all sweeps
    #                          (measured ≤ 1.6e-15 on the skid turn's 16 fallback steps)
    "slide_cos": 1e-11,      # 1 − cos(−F_T, u_T) of sliding wheels (direction_tol 1e-6 rad)
    "cone_rel": 1e-9,        # ‖F_T‖ ≤ μ F_n (1 + tol) + 1e-12 + round-off of the solve:
    "cone_roundoff": 1e-13,  # × max |λ| (μ = 0: a slide row's F_T = 0 comes out at ~1e-14 F_n)
}

pytestmark = pytest.mark.skipif(not _jit.ENABLED,
                                reason="Numba is not available or ROVER_SIM_JIT=0")


# --------------------------------------------------------------------------------- inputs
class NoDynamics:
    """Fails the test if a law asks for the step's dynamics."""

    def delassus(self, rows=None):
        raise AssertionError("Delassus operator requested")

    u_free = delassus


def record(scenario: str, law: str, seconds: float, every: int):
    from rover_sim.scenario import build, load_scenario

    sim, q, v = build(load_scenario(SCENARIOS / scenario, law=law))
    return record_law(sim, q, v, seconds, every)


@pytest.fixture(scope="module")
def recorded():
    """Coulomb problems: rocker–bogie settling and driving off (six wheels sticking), and the
    four-wheel skid turn (stick and slide, active-set cycles ending in Gauss–Seidel)."""
    return {"rocker_bogie": record("rocker_bogie_flat_sand.toml", "coulomb", 2.0, 10),
            "four_wheel_skid": record("four_wheel_skid_turn.toml", "coulomb", 3.0, 5)}


def random_problem(rng, nw, h=1e-3, scale=1.0, contact_p=0.8, warm=False):
    """Random wheels on made-up dynamics W = J M⁻¹ Jᵀ, with a random Coulomb state."""
    r = rng.uniform(0.08, 0.4, nw)
    b = rng.uniform(0.05, 0.3, nw)
    depth = np.where(rng.random(nw) < contact_p, rng.uniform(0.0, 0.01, nw),
                     -rng.uniform(0, 0.05, nw))
    z = np.maximum(depth, 0.0)
    u_c = rng.normal(0.0, 0.5, (nw, 6)) * scale
    omega = u_c[:, 4]
    v_x = u_c[:, 0] + r * omega
    nv = 6 * nw + 4
    B = rng.normal(size=(nv, nv))
    J = rng.normal(size=(6 * nw, nv)) * rng.uniform(0.05, 1.0)
    W = J @ np.linalg.inv(B @ B.T / nv + np.eye(nv) * 5.0) @ J.T
    W = 0.5 * (W + W.T)
    u_free = u_c + rng.normal(0.0, 0.05, (nw, 6)) * scale
    p = ContactProblem(h=h, t=0.0, r=r, b=b, z=z, in_contact=depth > 0, u_c=u_c, omega=omega,
                       v_x=v_x, v_y=u_c[:, 1], v_z=u_c[:, 2], slip=slip_ratio(v_x, r * omega),
                       slip_angle=slip_angle(v_x, u_c[:, 1]), dyn=FrozenDynamics(W, u_free),
                       depth=depth)
    delta = rng.normal(0.0, 1e-4, (nw, 2)) * (depth > 0)[:, None]
    s_dir = np.zeros((nw, 2))
    if warm:  # some wheels slid last step
        ang = rng.uniform(-np.pi, np.pi, nw)
        slid = (rng.random(nw) < 0.5) & (depth > 0)
        s_dir[slid] = np.stack([np.cos(ang), np.sin(ang)], axis=1)[slid]
    return p, S.CoulombState(delta, s_dir)


def kinematic_problem(v_t, v_l, v_n=0.0, z=0.003, in_contact=None, h=1e-3, mass=20.0):
    """Wheels of one rigid body of ``mass`` kg (W couples them) with free contact velocity
    (v_t, v_l, v_n) per wheel: standstill, skid, driving, side slip."""
    v_t, v_l = np.atleast_1d(np.asarray(v_t, float)), np.atleast_1d(np.asarray(v_l, float))
    nw = v_t.size
    in_contact = np.ones(nw, bool) if in_contact is None else np.asarray(in_contact)
    r = np.full(nw, 0.15)
    u_c = np.zeros((nw, 6))
    u_c[:, 0], u_c[:, 1], u_c[:, 2] = v_t, v_l, v_n
    # translational rows of nw wheels on one body, plus each wheel's own spin inertia on v_t
    J = np.zeros((6 * nw, 3 + nw))
    for i in range(nw):
        J[6 * i:6 * i + 3, :3] = np.eye(3)
        J[6 * i, 3 + i] = -r[i]
    M_inv = np.diag([1 / mass] * 3 + [1 / 0.05] * nw)
    W = J @ M_inv @ J.T
    omega = np.full(nw, 1.0)
    v_x = u_c[:, 0] + r * omega
    p = ContactProblem(h=h, t=0.0, r=r, b=np.full(nw, 0.1), z=np.where(in_contact, z, 0.0),
                       in_contact=in_contact, u_c=u_c, omega=omega, v_x=v_x, v_y=u_c[:, 1],
                       v_z=u_c[:, 2], slip=slip_ratio(v_x, r * omega),
                       slip_angle=slip_angle(v_x, u_c[:, 1]), dyn=FrozenDynamics(W, u_c.copy()),
                       depth=np.where(in_contact, z, -0.01))
    return p


# ------------------------------------------------------------------------------ comparing
def assert_same_coulomb(law, p, state):
    """Same discrete choices and the same forces to round-off; returns the compiled answer."""
    _, act0, mode0, ns0, fb0 = law.active_set_numpy(p, state)
    x1, act1, mode1, ns1, fb1 = law.active_set_compiled(p, state)
    assert (ns1, fb1) == (ns0, fb0), "active set took a different number of solves"
    assert np.array_equal(act1, act0) and np.array_equal(mode1, mode0), "different modes"
    lam0, lam1 = law.evaluate_numpy(p, state).lam_w, law.evaluate(p, state).lam_w
    scale = max(np.abs(lam0).max(), 1e-300)
    assert np.abs(lam1 - lam0).max() <= TOL["lam_rel"] * scale
    assert np.all(lam1[:, 3:] == 0.0) and np.all(lam1[~p.in_contact] == 0.0)
    return x1, act1, mode1, ns1, fb1, lam1


def assert_same_advance(law, p, state, u_next, lam_applied):
    a = law.advance_numpy(p, state, u_next, lam_applied)
    b = law.advance(p, state, u_next, lam_applied)
    for x, y in zip(a, b):
        assert np.abs(x - y).max() <= TOL["state_rel"] * max(np.abs(x).max(), 1e-300)


def assert_conditions(law, p, state, act, mode, fell_back, lam):
    """The compiled answer solves what the law says it solves (module docstring of simple.py)."""
    nw, h = p.nw, p.h
    u = p.dyn.u_free() + h * (p.dyn.delassus() @ lam.ravel()).reshape(nw, 6)
    # size of the terms summed into u: residuals are round-off relative to it
    u_size = (np.abs(p.dyn.u_free())
              + h * (np.abs(p.dyn.delassus()) @ np.abs(lam.ravel())).reshape(nw, 6))
    F_T, F_n = lam[:, :2], lam[:, 2]
    assert np.all(F_n >= 0.0)
    slack = 1e-12 + TOL["cone_roundoff"] * np.abs(lam).max()
    assert np.all(np.linalg.norm(F_T, axis=1) <= law.mu * F_n * (1 + TOL["cone_rel"]) + slack)
    if fell_back:
        return
    eps = 1.0 / (h * law.k_t + law.d_t)
    for i in np.flatnonzero(act):
        fn = law.k_n * (p.z[i] - h * u[i, 2]) - law.d_n * u[i, 2]
        size = F_n[i] + law.k_n * p.z[i] + (law.d_n + h * law.k_n) * u_size[i, 2]
        assert abs(F_n[i] - fn) <= TOL["normal_rel"] * max(size, 1.0)
        if mode[i] == 0:
            res = u[i, :2] + eps * F_T[i] + eps * law.k_t * state.delta[i]
            size = u_size[i, :2] + eps * np.abs(F_T[i]) + eps * law.k_t * np.abs(state.delta[i])
            assert np.all(np.abs(res) <= TOL["stick_rel"] * np.maximum(size, 1e-3))
        else:
            assert abs(np.linalg.norm(F_T[i]) - law.mu * F_n[i]) <= 1e-12 * law.mu * F_n[i] + slack
            nu = np.linalg.norm(u[i, :2])
            if nu > law.slip_tol and law.mu * F_n[i] > 0.0:
                cos = -F_T[i] @ u[i, :2] / (np.linalg.norm(F_T[i]) * nu)
                assert 1.0 - cos <= TOL["slide_cos"]


# ---------------------------------------------------------------------------------- tests
@pytest.mark.parametrize("run", ["rocker_bogie", "four_wheel_skid"])
def test_coulomb_recorded_runs(recorded, run):
    law = make_law("coulomb")
    stats = {"solves": [], "fallback": 0, "slide": 0, "stick": 0}
    for p, state, u_next, lam_applied in recorded[run]:
        if not p.in_contact.any():
            assert np.all(law.evaluate(dataclasses.replace(p, dyn=NoDynamics()), state).lam_w == 0)
            continue
        _, act, mode, ns, fb, lam = assert_same_coulomb(law, p, state)
        assert_conditions(law, p, state, act, mode, fb, lam)
        assert_same_advance(law, p, state, u_next, lam_applied)
        stats["solves"].append(ns)
        stats["fallback"] += fb
        stats["slide"] += int(np.sum(act & (mode == 1)))
        stats["stick"] += int(np.sum(act & (mode == 0)))
    assert stats["stick"] > 0
    if run == "four_wheel_skid":  # the run exercises every branch of the active set
        assert stats["slide"] > 0 and max(stats["solves"]) > 2 and stats["fallback"] > 0


def test_coulomb_gauss_seidel_stops_when_converged(recorded):
    """The fallback stops after the first sweep that moves no force by more than PGS_TOL of the
    largest; on the skid turn's fallback steps that is well before PGS_SWEEPS, and the forces are
    those of running every sweep (no stopping rule) to TOL['pgs_rel']."""
    law = make_law("coulomb")
    used = []
    for p, state, _, _ in recorded["four_wheel_skid"]:
        if not p.in_contact.any() or not law.active_set_numpy(p, state)[4]:
            continue
        nw = p.nw
        W = p.dyn.delassus(S.FORCE_ROWS).reshape(nw, 3, nw, 3)
        u0 = p.dyn.u_free()[:, :3]
        x0 = np.zeros((nw, 3))
        x, k = law._pgs(W, u0, p.z, p.h, p.in_contact, x0, state.delta)
        x_all, k_all = law._pgs(W, u0, p.z, p.h, p.in_contact, x0, state.delta, tol=-1.0)
        assert k_all == S.PGS_SWEEPS
        assert np.max(np.abs(x - x_all)) <= TOL["pgs_rel"] * np.max(np.abs(x_all))
        # the compiled kernel: same sweeps, same forces
        x_c = x0.copy()
        k_c = S._coulomb_pgs(p.h * W.reshape(3 * nw, 3 * nw), p.dyn.u_free(), p.z, p.in_contact,
                             state.delta, p.h, law.mu, law.k_n, law.d_n, law.k_t, law.d_t, x_c,
                             S.PGS_SWEEPS, S.PGS_TOL)
        assert k_c == k and np.max(np.abs(x_c - x)) <= TOL["lam_rel"] * np.max(np.abs(x))
        used.append(k)
    assert used and max(used) < S.PGS_SWEEPS // 4, used


def test_coulomb_gauss_seidel_runs_on_through_nan_in_both_paths():
    """A NaN force never converges: both stopping rules run every sweep (np.max propagates NaN;
    the kernel must too)."""
    rng = np.random.default_rng(3)
    law = make_law("coulomb")
    nw, h = 2, 1e-3
    J = rng.normal(size=(3 * nw, 3 * nw))
    Wf = h * (J @ J.T + np.eye(3 * nw))
    u_free = rng.normal(size=(nw, 6))
    u_free[0, 0] = np.nan                 # a NaN slip velocity: F_t, F_l NaN (F_n ≥ 0 clips NaN)
    z, on, delta = np.full(nw, 1e-3), np.ones(nw, bool), np.zeros((nw, 2))
    x, k = law._pgs(Wf.reshape(nw, 3, nw, 3) / h, u_free[:, :3], z, h, on, np.zeros((nw, 3)),
                    delta, sweeps=7)
    x_c = np.zeros((nw, 3))
    k_c = S._coulomb_pgs(Wf, u_free, z, on, delta, h, law.mu, law.k_n, law.d_n, law.k_t, law.d_t,
                         x_c, 7, S.PGS_TOL)
    assert np.isnan(x).any() and np.isnan(x_c).any()
    assert k == k_c == 7


@pytest.mark.parametrize("params", [
    {},
    {"mu": 0.0},                      # frictionless: every wheel slides
    {"mu": 2.0},                      # mostly stick
    {"d_t": 50.0, "k_t": 1e4},        # soft, damped anchor
    {"max_iter": 1},                  # Gauss–Seidel finishes nearly every step
    {"max_iter": 2, "slip_tol": 0.0, "direction_tol": 1e-9},
    {"d_n": 0.0, "k_n": 1e6},
], ids=lambda d: ",".join(f"{k}={v}" for k, v in d.items()) or "default")
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), nw=st.integers(1, 6),
       scale=st.sampled_from([0.0, 1e-4, 1.0, 5.0]), h=st.sampled_from([2.5e-4, 1e-3, 5e-3]),
       warm=st.booleans())
def test_coulomb_random(params, seed, nw, scale, h, warm):
    law = make_law("coulomb", params)
    rng = np.random.default_rng(seed)
    p, state = random_problem(rng, nw, h=h, scale=scale, warm=warm)
    if not p.in_contact.any():
        lam = law.evaluate(dataclasses.replace(p, dyn=NoDynamics()), state).lam_w
        assert np.array_equal(lam, np.zeros((nw, 6)))
        return
    _, act, mode, _, fb, lam = assert_same_coulomb(law, p, state)
    assert_conditions(law, p, state, act, mode, fb, lam)
    u_next = p.u_c + rng.normal(0, 0.01, p.u_c.shape)
    assert_same_advance(law, p, state, u_next, lam)
    assert_same_advance(law, p, state, u_next, lam * rng.uniform(0.5, 1.5, (nw, 1)))


@pytest.mark.parametrize("case,v_t,v_l,expect", [
    ("standstill", [0.0] * 4, [0.0] * 4, "stick"),
    ("rolling", [1e-4, -1e-4, 2e-5, 0.0], [0.0] * 4, "stick"),
    ("skid", [0.4, 0.5, 0.45, 0.6], [0.0] * 4, "slide"),          # s < 0: rim slower than ground
    ("driving", [-0.5, -0.45, -0.6, -0.55], [0.0] * 4, "slide"),  # s > 0: rim faster
    ("large_slip_angle", [0.05, 0.05, 0.04, 0.06], [0.5, 0.6, 0.55, 0.5], "slide"),
    ("mixed", [0.0, 0.5, -0.3, 0.0], [0.0, 0.0, 0.2, 0.7], None),
])
@pytest.mark.parametrize("off", [None, [True, False, True, True]])
def test_coulomb_edge_cases(case, v_t, v_l, expect, off):
    law = make_law("coulomb")
    p = kinematic_problem(v_t, v_l, v_n=-0.01, in_contact=off)
    nw = p.nw
    for s_dir in (np.zeros((nw, 2)), np.tile([1.0, 0.0], (nw, 1)) * p.in_contact[:, None]):
        state = S.CoulombState(np.zeros((nw, 2)), s_dir)
        _, act, mode, _, fb, lam = assert_same_coulomb(law, p, state)
        assert_conditions(law, p, state, act, mode, fb, lam)
        assert not fb
        if expect is not None:
            assert np.all(mode[act] == (0 if expect == "stick" else 1)), mode
        u_next = p.dyn.u_free() + p.h * (p.dyn.delassus() @ lam.ravel()).reshape(nw, 6)
        assert_same_advance(law, p, state, u_next, lam)


def test_coulomb_no_contact_builds_no_dynamics():
    law = make_law("coulomb")
    p = kinematic_problem([0.1, 0.0], [0.0, 0.1], in_contact=[False, False])
    p = dataclasses.replace(p, dyn=NoDynamics())
    state = law.initial_state(2)
    assert np.array_equal(law.evaluate(p, state).lam_w, np.zeros((2, 6)))
    new = law.advance(p, state, p.u_c, np.zeros((2, 6)))
    ref = law.advance_numpy(p, state, p.u_c, np.zeros((2, 6)))
    assert all(np.array_equal(a, b) and not a.any() for a, b in zip(new, ref))


def test_coulomb_deterministic(recorded):
    law = make_law("coulomb")
    for p, state, _, _ in recorded["four_wheel_skid"][::10]:
        if p.in_contact.any():
            assert np.array_equal(law.evaluate(p, state).lam_w, law.evaluate(p, state).lam_w)


def test_lu_solve_matches_numpy_and_flags_singular():
    """The LU coulomb solves its system with (contact_laws._linalg, shared with the integrator)."""
    rng = np.random.default_rng(3)
    for n in (1, 3, 12, 18):
        K = rng.normal(size=(n, n))
        rhs = rng.normal(size=n)
        x = rhs.copy()
        F, piv = K.copy(), np.empty(n, dtype=np.int64)
        assert S._lu(F, piv)
        S._lu_solve(F, piv, x.reshape(n, 1))
        ref = np.linalg.solve(K, rhs)
        assert np.abs(x - ref).max() <= 1e-10 * np.abs(ref).max()
    K = np.ones((4, 4))
    assert not S._lu(K, np.empty(4, dtype=np.int64))


def test_disabled_flag_selects_numpy(monkeypatch):
    rng = np.random.default_rng(7)
    p, state = random_problem(rng, 4, contact_p=1.0)
    law = make_law("coulomb")
    monkeypatch.setattr(_jit, "ENABLED", False)
    calls = []
    monkeypatch.setattr(S, "_coulomb_evaluate_kernel", lambda *a: calls.append(a))
    monkeypatch.setattr(S, "_coulomb_advance_kernel", lambda *a: calls.append(a))
    monkeypatch.setattr(S, "_visco_elastic_kernel", lambda *a: calls.append(a))
    monkeypatch.setattr(S, "_ideal_rolling_kernel", lambda *a: calls.append(a))
    lam = law.evaluate(p, state).lam_w
    assert np.array_equal(lam, law.evaluate_numpy(p, state).lam_w)
    law.advance(p, state, p.u_c, lam)
    make_law("visco_elastic").evaluate(p, np.zeros((4, 2)))
    make_law("ideal_rolling").evaluate(p, None)
    assert not calls


def assert_elementwise(a, b):
    assert a.dtype == b.dtype and a.shape == b.shape
    if a.dtype == bool:
        assert np.array_equal(a, b)
    else:
        np.testing.assert_allclose(b, a, rtol=TOL["elementwise_rel"], atol=0.0)


@pytest.mark.parametrize("params", [{}, {"d_t": 0.0, "d_l": 0.0, "d_n": 0.0},
                                    {"k_t": 1.0, "k_l": 3e6, "k_n": 5e6, "d_n": 1e5}],
                         ids=["default", "undamped", "stiff"])
@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), nw=st.integers(1, 6),
       scale=st.sampled_from([0.0, 1e-4, 1.0, 10.0]), h=st.sampled_from([2.5e-4, 1e-3, 2e-2]))
def test_visco_elastic_random(params, seed, nw, scale, h):
    law = make_law("visco_elastic", params)
    rng = np.random.default_rng(seed)
    p, _ = random_problem(rng, nw, h=h, scale=scale, contact_p=0.7)
    state = rng.normal(0.0, 1e-3, (nw, 2)) * (scale > 0)
    a, b = law.evaluate_numpy(p, state), law.evaluate(p, state)
    assert_elementwise(a.lam_w, b.lam_w)
    assert_elementwise(a.G, b.G)
    u_next = p.u_c + rng.normal(0, 0.01, p.u_c.shape)
    assert_elementwise(law.advance_numpy(p, state, u_next, a.lam_w),
                       law.advance(p, state, u_next, a.lam_w))


@pytest.mark.parametrize("params", [{}, {"baumgarte": 0.0, "margin": 0.0},
                                    {"baumgarte": 1.0, "margin": 0.02}],
                         ids=["default", "no_margin", "wide_margin"])
@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), nw=st.integers(1, 6), with_depth=st.booleans(),
       h=st.sampled_from([2.5e-4, 1e-3, 2e-2]))
def test_ideal_rolling_random(params, seed, nw, with_depth, h):
    law = make_law("ideal_rolling", params)
    rng = np.random.default_rng(seed)
    p, _ = random_problem(rng, nw, h=h, contact_p=0.6)
    depth = p.depth.copy()
    depth[rng.random(nw) < 0.3] = -1e-4 * rng.random()    # near the margin, on both sides
    depth[rng.random(nw) < 0.2] = 0.0
    p = dataclasses.replace(p, depth=depth if with_depth else None)
    a, b = law.evaluate_numpy(p, None), law.evaluate(p, None)
    assert_elementwise(a.lam_w, b.lam_w)
    for name in ("mask", "target", "unilateral"):
        assert_elementwise(getattr(a.rows, name), getattr(b.rows, name))


@pytest.mark.parametrize("law_name", ["visco_elastic", "ideal_rolling"])
@pytest.mark.parametrize("case,v_t,v_l", [
    ("standstill", [0.0] * 3, [0.0] * 3), ("skid", [0.4, 0.5, 0.3], [0.0] * 3),
    ("driving", [-0.3, -0.2, -0.1], [0.0] * 3), ("large_slip_angle", [0.01] * 3, [0.5, -0.6, 0.7]),
])
def test_visco_and_rolling_edge_cases(law_name, case, v_t, v_l):
    law = make_law(law_name)
    p = kinematic_problem(v_t, v_l, v_n=0.02, in_contact=[True, False, True])
    state = law.initial_state(p.nw)
    if state is not None:
        state = state + 1e-4
    a, b = law.evaluate_numpy(p, state), law.evaluate(p, state)
    assert_elementwise(a.lam_w, b.lam_w)
    if law_name == "visco_elastic":
        assert_elementwise(a.G, b.G)
        assert_elementwise(law.advance_numpy(p, state, p.u_c, a.lam_w),
                           law.advance(p, state, p.u_c, a.lam_w))
        assert np.all(b.lam_w[1] == 0.0) and np.all(b.G[1] == 0.0)
    else:
        for name in ("mask", "target", "unilateral"):
            assert_elementwise(getattr(a.rows, name), getattr(b.rows, name))


@pytest.mark.parametrize("law_name", ["visco_elastic", "ideal_rolling"])
def test_recorded_visco_and_rolling(law_name):
    law = make_law(law_name)
    for p, state, u_next, lam_applied in record("rocker_bogie_flat_sand.toml", law_name, 0.6, 20):
        a, b = law.evaluate_numpy(p, state), law.evaluate(p, state)
        assert_elementwise(a.lam_w, b.lam_w)
        if a.G is not None:
            assert_elementwise(a.G, b.G)
            assert_elementwise(law.advance_numpy(p, state, u_next, lam_applied),
                               law.advance(p, state, u_next, lam_applied))
        else:
            for name in ("mask", "target", "unilateral"):
                assert_elementwise(getattr(a.rows, name), getattr(b.rows, name))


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
        ref = law.evaluate_numpy(p, st_).lam_w
        assert np.abs(lam - ref).max() <= TOL["lam_rel"] * max(np.abs(ref).max(), 1e-300)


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
            law.active_set_compiled(bad_p, bad_s)
    with pytest.raises(ValueError, match="inconsistent shapes"):
        law.advance(p, state, p.u_c[:2], np.zeros((3, 6)))
    with pytest.raises(ValueError, match="inconsistent shapes"):
        law.advance(p, state, p.u_c, np.zeros((3, 2)))
    visco = make_law("visco_elastic")
    with pytest.raises(ValueError, match="inconsistent shapes"):
        visco.evaluate(p, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="inconsistent shapes"):
        visco.advance(p, np.zeros((3, 2)), p.u_c[:1], None)
