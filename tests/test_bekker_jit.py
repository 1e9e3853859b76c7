"""The compiled Bekker law against its NumPy reference (contact_laws.bekker, contact_laws._jit).

``BekkerLaw.evaluate`` runs :func:`contact_laws.bekker._bekker_law_kernel` when Numba is present
(``_jit.ENABLED``) and the vectorised ``_evaluate_numpy`` otherwise.  Both must give the same
wrench, G and extras up to round-off, for every option of the law and every kind of wheel state.
Without Numba (or with ``ROVER_SIM_JIT=0``) the same kernel runs as plain Python and is checked
the same way, on fewer examples.

What "round-off" means here.  lam_w and the extras are sums over the quadrature nodes accumulated
in another order: they agree to ~1e-15 of the wheel's largest wrench entry.  The columns of G that
come from the kernel's forward differences (∂/∂z with step dz ≈ 1e-6 z⁺, ∂/∂s with step 1e-6)
carry the round-off of the kernel values divided by the step, in both paths alike; where the
difference cancels (drawbar pull near its maximum over slip, M_l = r F_t − T in skid) or the
kernel's own rounding grows (shallow sinkage) that floor exceeds 1e-13 of the entry (on rocker–
bogie states it is ~1e-8 of the row; the vertical entry G[:, 2, 2] agrees to ~1e-11).  So G is
checked against

    |G_jit − G_numpy| ≤ G_rel · max|G row| + G_fd_eps · floor,

with ``floor`` the forward-difference round-off floor of :func:`fd_floor` (derived there, not
fitted: the measured ratio to it is ≤ 3.4e-16 over ~10 000 random wheels, about three units of
round-off, 1.1e-16).
"""
from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from contact_laws import _jit, bekker, make_law
from contact_laws.bekker import BekkerLaw, _kernel, _slip_jacobian, wong_reece
from contact_laws.kinematics import SLIP_EPS
from contact_laws.soil import PRESETS, get_soil

from .conftest import URDF
from .test_bekker import problem_from_u, rolling_u

TOL = {
    "lam_rel": 1e-13,       # lam_w, relative to the wheel's largest |lam_w| entry (plus
    #                         G_fd_eps × kernel_floor: shallow sinkage, below)
    "extras_rel": 1e-13,    # θ_f, θ_m, standstill factor, c_z, z⁺ (elementwise, relative)
    "G_rel": 1e-13,         # G, relative to the largest |G| entry of the row …
    "G_fd_eps": 1e-14,      # … plus this × fd_floor (round-off ε ≈ 1.1e-16, so 90 ε)
    "row_eps": 1e-14,       # one kernel row (compiled) vs _kernel: × gross magnitude (1 + θ_f⁻²)
    "near_ulp": 4.0,        # the small-increment identities vs libm, in ulps of the result (cos,
    #                         sin, expm1: ulp of max(|value|, |increment|); pow: of the value)
    "subnormal_ulps": 16,   # one kernel row: subnormal outputs (tan β ~ 1e-313), in units of the
    #                         smallest subnormal (measured 1)
}

COMPILED = _jit.ENABLED
N_RANDOM = 300 if COMPILED else 60      # hypothesis examples (plain Python is ~300× slower)


# ---------------------------------------------------------------------------- helpers
def both(L, p):
    """(compiled, NumPy) outputs of one law on one problem."""
    return L._evaluate_compiled(p), L._evaluate_numpy(p)


def kernel_floor(L, p):
    """(nw,) round-off scale of one kernel value, ε⁻¹ × its expected rounding: M (1 + θ_f⁻²).

    M = r b Σ w (|σ| + |τ|) (1 + r) + |F_l| is the gross rim load (the (1 + r) covers
    M_l = r F_t − T), and θ_f⁻² is there because σ comes from X = cos θ − cos θ_f ~ θ_f², whose
    absolute rounding ε is large relative to X at shallow sinkage.  Taken at z⁺ + dz (the larger
    of the sinkages the kernel sees, and non-zero at first touch)."""
    z_p = np.maximum(np.maximum(p.z, 0.0) - p.h * p.u_c[:, 2], 0.0)
    s = np.clip(p.slip, -1.0, 1.0)
    tb = p.u_c[:, 1] / np.sqrt(p.v_x ** 2 + SLIP_EPS ** 2)
    o = wong_reece(z_p + z_p * 1e-6 + 1e-12, s, p.r, p.b, L.soil, beta=np.arctan(tb),
                   n_quad=L.n_quad, rear_ratio=L.rear_ratio, lateral=L.lateral,
                   bulldozing=L.bulldozing, gravity=p.gravity, nodes=True)
    M = p.r * p.b * (o["weights"] * (np.abs(o["sigma"]) + np.abs(o["tau"]))).sum(axis=1)
    return (M * (1.0 + p.r) + np.abs(o["F_l"])) * (1.0 + o["theta_f"] ** -2.0)


def fd_floor(L, p):
    """(nw, 6, 6) round-off scale of G's entries that come from kernel values.

    A kernel value (F_tau, F_c, F_l, F_n, T at z⁺, z⁺ + dz or s + ds) is rounded by about
    ε · :func:`kernel_floor`.  G multiplies it by its sensitivity: |∂s/∂v_t| / ds (column v_t),
    |∂s/∂ω_l| / ds (ω_l), h / dz (v_n) for the differences, and the standstill factors' slope
    ≤ 1.875/v0 on each of F_tau, F_c, T (bounded by 4/v0 and 4r/v0) where the wheel is slow.
    """
    z_p = np.maximum(np.maximum(p.z, 0.0) - p.h * p.u_c[:, 2], 0.0)
    dz = z_p * 1e-6 + 1e-12
    M = kernel_floor(L, p)
    s_v, q, _ = _slip_jacobian(p.v_x, p.r * p.omega)
    v0 = L.standstill_speed
    F = np.zeros((p.nw, 6, 6))
    F[:, :, 0] = (M * (np.abs(s_v) / 1e-6 + 4.0 / v0))[:, None]
    F[:, :, 4] = (M * (np.abs(p.r * q) / 1e-6 + 4.0 * p.r / v0))[:, None]
    F[:, :, 2] = (M * p.h / dz)[:, None]
    return F


def assert_same(L, p, label=""):
    """The compiled and NumPy outputs agree within TOL; returns the worst relative figures."""
    A, B = both(L, p)
    assert A.lam_w.shape == B.lam_w.shape and A.G.shape == B.G.shape
    assert np.all(np.isfinite(A.lam_w)) and np.all(np.isfinite(A.G))
    lam_scale = np.abs(B.lam_w).max(axis=1, keepdims=True)
    e_lam = np.abs(A.lam_w - B.lam_w)
    lam_bound = TOL["lam_rel"] * lam_scale + TOL["G_fd_eps"] * kernel_floor(L, p)[:, None]
    assert np.all(e_lam <= lam_bound), (label, e_lam.max(), lam_scale.max())
    G_scale = np.abs(B.G).max(axis=2, keepdims=True)
    e_G = np.abs(A.G - B.G)
    bound = TOL["G_rel"] * G_scale + TOL["G_fd_eps"] * fd_floor(L, p)
    assert np.all(e_G <= bound), (label, np.unravel_index(np.argmax(e_G - bound), e_G.shape))
    # structural zeros stay exact: wheels off the ground, the rows and columns the law never
    # fills (M_t, M_n; ω_t, ω_n), a normal row clipped at F_n = 0
    off = ~np.asarray(p.in_contact, dtype=bool)
    assert np.all(A.lam_w[off] == 0.0) and np.all(A.G[off] == 0.0)
    assert np.all(A.lam_w[:, [3, 5]] == 0.0) and np.all(A.G[:, [3, 5]] == 0.0)
    assert np.all(A.G[:, :, [3, 5]] == 0.0)
    clipped = B.lam_w[:, 2] == 0.0
    assert np.all(A.G[clipped, 2] == 0.0) and np.all(A.lam_w[clipped, 2] == 0.0)
    assert set(A.extras) == set(B.extras)
    for key, val in B.extras.items():
        assert np.allclose(A.extras[key], val, rtol=TOL["extras_rel"], atol=0.0), (label, key)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel_lam = np.max(np.where(lam_scale > 0, e_lam / lam_scale, 0.0), initial=0.0)
        rel_G = np.max(np.where(G_scale > 0, e_G / G_scale, 0.0), initial=0.0)
    return rel_lam, rel_G


def law(soil_name="dry_sand", soil_kw=None, **kw):
    soil = get_soil(soil_name)
    if soil_kw:
        soil = dataclasses.replace(soil, **soil_kw)
    return BekkerLaw(soil=soil, **kw)


# ---------------------------------------------------------------------- the law, end to end
@st.composite
def law_cases(draw):
    """Random valid wheel states (every regime: off ground, first touch, shallow to beyond z = r,
    rest to fast, skid to spin, any slip angle) and random options of the law and soil."""
    nw = draw(st.integers(1, 6))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    r = rng.uniform(0.05, 0.5, nw)
    b = rng.uniform(0.03, 0.4, nw)
    z = rng.uniform(0.0, 1.2, nw) * r * draw(st.sampled_from([0.0, 1e-3, 0.05, 0.3, 1.0]))
    u = rng.normal(0.0, 1.0, (nw, 6)) * draw(st.sampled_from([0.0, 1e-5, 1e-3, 1e-2, 1.0, 5.0]))
    on = (z > 0) & (rng.random(nw) < 0.9)
    h = draw(st.sampled_from([1e-4, 1e-3, 2e-3, 1e-2]))
    g = draw(st.sampled_from([9.81, 3.711, 1.62]))
    soil = get_soil(draw(st.sampled_from(sorted(PRESETS))))
    if draw(st.booleans()):
        soil = dataclasses.replace(soil, n1=draw(st.sampled_from([-0.5, 0.5])) * soil.n)
    params = {"lateral": draw(st.booleans()), "bulldozing": draw(st.booleans()),
              "rear_ratio": draw(st.sampled_from([0.0, 0.3, 1.0])),
              "damping_ratio": draw(st.sampled_from([0.0, 1.0, 3.0])),
              "damping": draw(st.sampled_from([0.0, 500.0])),
              "standstill_speed": draw(st.sampled_from([0.005, 0.5])),
              "n_quad": draw(st.sampled_from([8, 8, 3, 16]))}
    return BekkerLaw(soil=soil, **params), problem_from_u(u, z, r, b, h=h, in_contact=on, gravity=g)


@settings(max_examples=N_RANDOM, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=law_cases())
def test_compiled_law_matches_numpy_on_random_states(case):
    L, p = case
    assert_same(L, p)


def _edge_problems():
    """Named wheel states at the edges of the law's regimes (6 wheels each, r, b varied)."""
    r = np.array([0.125, 0.125, 0.06, 0.25, 0.4, 0.125])
    z = np.array([0.02, 0.03, 0.004, 0.025, 0.05, 0.02])
    one = np.ones(6)
    yield "driving", rolling_u(0.1 * one, [0.05, 0.2, 0.4, 0.6, 0.8, 0.95], r, v_n=-0.003), z
    yield "skid", rolling_u(0.1 * one, [-0.05, -0.2, -0.4, -0.6, -0.8, -0.95], r, v_n=-0.003), z
    locked = np.zeros((6, 6))
    locked[:, 0] = [0.1, -0.1, 0.3, -0.3, 1.0, 0.02]            # ω = 0: s = −1, dragged
    yield "locked wheel (s = -1)", locked, z
    spin = np.zeros((6, 6))
    spin[:, 4] = [2.0, -2.0, 5.0, 0.5, 1.0, -1.0]                # v = 0: s = +1, digging
    spin[:, 0] = -r * spin[:, 4]
    yield "spinning in place (s = +1)", spin, z
    yield "at rest", np.zeros((6, 6)), z
    yield "creeping (inside the standstill blend)", \
        rolling_u(np.array([1e-4, 1e-3, 3e-3, -2e-3, 4.9e-3, 1e-6]), [0.3, -0.3, 0.0, 0.5, -0.5, 0.2], r), z
    mixed = rolling_u(np.array([0.2, 1e-3, 0.3, 2e-3, 0.1, 0.0]), [0.3, 0.3, -0.2, 0.1, 0.5, 0.0], r)
    yield "fast and slow wheels together", mixed, z
    yield "backwards", rolling_u(-0.15 * one, [0.3, -0.3, 0.0, 0.6, -0.6, 0.1], r, v_l=0.02), z
    big_beta = rolling_u(0.1 * one, [0.2, 0.2, 0.2, -0.2, 0.5, 0.0], r,
                         v_l=0.1 * np.tan([1.4, -1.4, 0.8, -0.8, 1.2, 1.5]))
    yield "large slip angle", big_beta, z
    sideways = np.zeros((6, 6))
    sideways[:, 1] = [0.1, -0.1, 0.5, -0.5, 0.02, 1.0]           # pure side slip, v_x = 0
    yield "sliding sideways", sideways, z
    roll = rolling_u(0.1 * one, [0.2] * 6, r, v_l=0.01, w_t=[0.5, -0.5, 1.0, -1.0, 0.1, 0.0])
    yield "rolling about t", roll, z
    up = rolling_u(0.1 * one, [0.3] * 6, r, v_n=[5.0, 0.5, 0.05, 2.0, 0.01, 0.1])
    yield "leaving the ground fast (F_n clipped)", up, z
    touch = rolling_u(0.1 * one, [0.3] * 6, r, v_n=[-1e-3, -0.1, -1.0, -1e-6, 0.0, -0.01])
    yield "first touch (z = 0)", touch, np.zeros(6)
    deep = rolling_u(0.1 * one, [0.3] * 6, r, v_n=-0.01)
    yield "beyond z = r (θ_f held at π/2)", deep, r * np.array([0.9, 1.0, 1.1, 1.5, 0.999, 2.0])
    shallow = rolling_u(0.1 * one, [0.3, -0.3, 0.6, 0.0, 0.1, -0.6], r)
    yield "very shallow", shallow, np.array([1e-7, 1e-6, 1e-5, 1e-4, 1e-9, 3e-6])


EDGE_LAWS = [
    ("defaults", {}, "dry_sand", None),
    ("lateral off", {"lateral": False}, "lunar_nominal", None),
    ("bulldozing only", {"lateral": False, "bulldozing": True}, "toyoura_sand", None),
    ("lateral + bulldozing, rebound", {"bulldozing": True, "rear_ratio": 0.4}, "lete_sand", None),
    ("n = n0 + n1 s", {"rear_ratio": 1.0}, "snow", {"n1": 0.8}),
    ("n = 0.5 (sqrt path), damping", {"damping": 800.0, "damping_ratio": 3.0}, "clayey_soil", None),
    ("peak ratio clipped", {"bulldozing": True}, "sandy_loam", {"c1": 0.05, "c2": 0.3}),
    ("n = 2 (square path), slow standstill", {"standstill_speed": 0.3}, "dry_sand", {"n": 2.0}),
]


@pytest.mark.parametrize("label, params, soil_name, soil_kw", EDGE_LAWS, ids=[c[0] for c in EDGE_LAWS])
def test_compiled_law_matches_numpy_at_the_edges(label, params, soil_name, soil_kw):
    L = law(soil_name, soil_kw, **params)
    r = np.array([0.125, 0.125, 0.06, 0.25, 0.4, 0.125])
    b = np.array([0.16, 0.16, 0.05, 0.15, 0.3, 0.16])
    for case, u, z in _edge_problems():
        for on in (np.ones(6, bool), np.array([True, False, True, False, True, True])):
            assert_same(L, problem_from_u(u, z, r, b, h=1e-3, in_contact=on), f"{label}: {case}")
    # out of contact with z > 0 (contact says no) and all wheels off: zeros, extras still filled
    u, z = next(_edge_problems())[1:]
    A, B = both(L, problem_from_u(u, z, r, b, in_contact=np.zeros(6, bool)))
    assert np.all(A.lam_w == 0.0) and np.all(A.G == 0.0)
    assert all(np.allclose(A.extras[k], B.extras[k], rtol=TOL["extras_rel"], atol=0.0) for k in B.extras)


def test_realistic_rocker_bogie_agreement():
    """Six rocker–bogie wheels (sizes from the URDF) in dry sand: the figures quoted in the report.
    Forces to round-off; the vertical stiffness entry G[:, 2, 2] (what the implicit step leans on)
    to 1e-9 relative; the whole G to 1e-6 of its row (drawbar pull near its slip maximum)."""
    from rover_sim.model import load_rover

    wheels = load_rover(URDF["rocker_bogie"]).wheels
    r = np.array([w.radius for w in wheels])
    b = np.array([w.width for w in wheels])
    rng = np.random.default_rng(11)
    worst = np.zeros(3)
    for _ in range(50):
        u = rolling_u(rng.uniform(0.05, 0.3, 6), rng.uniform(0.1, 0.5, 6), r,
                      v_l=rng.uniform(-0.02, 0.02, 6), v_n=rng.uniform(-0.01, 0.005, 6),
                      w_t=rng.uniform(-0.05, 0.05, 6))
        p = problem_from_u(u, rng.uniform(0.02, 0.03, 6), r, b, h=1e-3)
        for params in ({}, {"bulldozing": True, "rear_ratio": 0.3}):
            L = law(**params)
            rel_lam, rel_G = assert_same(L, p)
            A, B = both(L, p)
            e22 = np.max(np.abs(A.G[:, 2, 2] - B.G[:, 2, 2]) / np.abs(B.G[:, 2, 2]))
            worst = np.maximum(worst, (rel_lam, rel_G, e22))
    assert worst[0] <= TOL["lam_rel"] and worst[2] <= 1e-9 and worst[1] <= 1e-6, worst


# ------------------------------------------------------------------------ one kernel row
@settings(max_examples=N_RANDOM, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(z_over_r=st.sampled_from([0.0, 1e-6, 1e-3, 0.02, 0.1, 0.3, 0.99, 1.0, 1.3]),
       s=st.floats(-1.0, 1.0), tan_beta=st.floats(-5.0, 5.0), r=st.floats(0.05, 0.5),
       b=st.floats(0.03, 0.4), name=st.sampled_from(sorted(PRESETS)),
       n1=st.sampled_from([0.0, 0.4]), lateral=st.booleans(), bulldozing=st.booleans(),
       rear=st.sampled_from([0.0, 0.5]), nq=st.sampled_from([2, 8, 16]))
@example(z_over_r=0.99, s=0.8046524424417907, tan_beta=2.2250738585e-313, r=0.1619997556128817,
         b=0.25, name="lete_sand", n1=0.0, lateral=False, bulldozing=True, rear=0.5, nq=16)
def test_kernel_row_matches_numpy_kernel(z_over_r, s, tan_beta, r, b, name, n1, lateral,
                                         bulldozing, rear, nq):
    """One compiled row (base, then the two difference rows from its cache, then the same rows
    from libm) against ``_kernel(..., stacked=True)`` at the same (z, s)."""
    soil = get_soil(name)
    soil = dataclasses.replace(soil, n1=n1 * soil.n)
    L = BekkerLaw(soil=soil, n_quad=nq, rear_ratio=rear, lateral=lateral, bulldozing=bulldozing)
    R = L._rule
    z = z_over_r * r
    dz, ds = z * 1e-6 + 1e-12, math.copysign(1e-6, -s)
    rows = [(z, s), (z + dz, s), (z, s + ds)]
    ref = _kernel(*(np.array(a) for a in zip(*rows)), np.full(3, r), np.full(3, b),
                  np.full(3, tan_beta), R, lateral, bulldozing, 9.81, stacked=True)["K"]
    nodes = wong_reece(np.array(rows)[:, 0], np.array(rows)[:, 1], r, b, soil, n_quad=nq,
                       rear_ratio=rear, nodes=True)
    gross = r * b * (nodes["weights"] * (np.abs(nodes["sigma"]) + np.abs(nodes["tau"]))).sum(axis=1)
    cache, sig_f = np.empty((9, 2 * nq)), np.empty(nq)
    K = np.empty((3, 6))
    Klibm = np.empty((3, 6))
    args = (r, b, tan_beta, L._jit_tab, L._jit_prm, lateral, bulldozing, R.clip_ratio, 9.81)
    theta_f, a, n = bekker._wong_reece_row(z, s, *args, K[0], sig_f, cache, False, math.nan)
    for k in (1, 2):
        bekker._wong_reece_row(*rows[k], *args, K[k], sig_f, cache, True, n)
        bekker._wong_reece_row(*rows[k], *args, Klibm[k], sig_f, np.empty((9, 2 * nq)), False,
                               math.nan)
    Klibm[0] = K[0]
    assert math.isclose(theta_f, nodes["theta_f"][0], rel_tol=1e-15, abs_tol=0.0)
    for k in range(3):
        scale = np.maximum(np.abs(ref[:, k]), gross[k] * np.array([1, 1, 0, 1, r, 0]))
        with np.errstate(divide="ignore", invalid="ignore"):
            shallow = 1.0 + nodes["theta_f"][k] ** -2.0     # inf at θ_f = 0, where all is 0
            tol = TOL["row_eps"] * np.where(scale > 0.0, scale * shallow, 0.0)
        # a subnormal input (tan β = 2e-313, found by hypothesis) gives subnormal outputs, whose
        # relative precision is gone: allow a few units of the subnormal spacing (measured: 1)
        tol = np.maximum(tol, TOL["subnormal_ulps"] * np.finfo(float).smallest_subnormal)
        # ∂F_l/∂tan β (column 5) is used from the base row only; in the difference rows its
        # saturated nodes (1 + e_y = exp(−|j_y|/K_y) ≪ 1, from expm1) carry absolute, not relative,
        # rounding, so it is not compared there
        use = slice(None) if k == 0 else slice(0, 5)
        assert np.all((np.abs(K[k] - ref[:, k]) <= tol)[use]), (k, K[k], ref[:, k])
        assert np.all((np.abs(Klibm[k] - ref[:, k]) <= tol)[use]), (k, Klibm[k], ref[:, k])


def _ulps(x):
    return np.spacing(np.abs(np.asarray(x, dtype=float)))


def test_small_increment_identities_match_libm():
    """cos/sin by the addition theorem, expm1 by its shift rule and X^n by the binomial series
    (the difference rows' shortcuts) agree with libm to a few ulps over the increments they are
    used for, and hand over to libm beyond ``_NEAR``."""
    rng = np.random.default_rng(0)
    near = bekker._NEAR
    th0 = rng.uniform(0.0, math.pi / 2, 4000)
    d = np.concatenate((rng.uniform(-near, near, 2000), rng.uniform(-1e-6, 1e-6, 1000),
                        rng.uniform(-10 * near, 10 * near, 1000)))
    th = th0 + d
    for t, t0 in zip(th, th0):
        c, s_ = bekker._cos_sin_near(t, t0, math.cos(t0), math.sin(t0))
        assert abs(c - math.cos(t)) <= TOL["near_ulp"] * _ulps(max(abs(math.cos(t)), abs(t - t0)))
        assert abs(s_ - math.sin(t)) <= TOL["near_ulp"] * _ulps(max(abs(math.sin(t)), abs(t - t0)))
    x0 = -rng.uniform(0.0, 50.0, 4000) * rng.choice([1.0, 1e-3, 1e-8], 4000)
    for x, xo in zip(x0 + d, x0):
        e = bekker._expm1_near(x, xo, math.expm1(xo))
        assert abs(e - math.expm1(x)) <= TOL["near_ulp"] * _ulps(max(abs(math.expm1(x)), abs(x - xo)))
    for n in (1.1, 0.7, 1.6, 0.79, 3.7, 1.0, 0.5, 2.0):
        X0 = rng.uniform(1e-8, 1.0, 4000)
        X = X0 * (1.0 + d)
        for Xi, X0i in zip(X, X0):
            p = bekker._pow_near(Xi, X0i, bekker._pow_scalar(X0i, n), n)
            assert abs(p - Xi ** n) <= TOL["near_ulp"] * _ulps(Xi ** n), (n, Xi, X0i)
        assert bekker._pow_near(0.3, 0.0, 0.0, n) == bekker._pow_scalar(0.3, n)


# ------------------------------------------------------------------ dispatch, determinism
def test_evaluate_dispatches_on_jit_enabled(monkeypatch):
    L = law(bulldozing=True)
    r, b = 0.125, 0.16
    p = problem_from_u(rolling_u(0.1 * np.ones(6), np.linspace(-0.3, 0.6, 6), r, v_l=0.01),
                       np.linspace(0.01, 0.03, 6), r, b)
    A, B = both(L, p)
    monkeypatch.setattr(_jit, "ENABLED", True)
    C = L.evaluate(p, None)
    assert np.array_equal(C.lam_w, A.lam_w) and np.array_equal(C.G, A.G)
    monkeypatch.setattr(_jit, "ENABLED", False)
    D = L.evaluate(p, None)
    assert np.array_equal(D.lam_w, B.lam_w) and np.array_equal(D.G, B.G)
    assert not np.shares_memory(A.lam_w, C.lam_w) and not np.shares_memory(A.G, C.G)


def test_compiled_path_is_deterministic_and_leaves_inputs_alone():
    L = law(bulldozing=True, rear_ratio=0.3)
    rng = np.random.default_rng(4)
    r = rng.uniform(0.1, 0.3, 6)
    u = rolling_u(rng.uniform(0.05, 0.2, 6), rng.uniform(-0.5, 0.8, 6), r, v_l=0.02, v_n=-0.01)
    p = problem_from_u(u, rng.uniform(0.005, 0.05, 6), r, 0.15)
    before = {k: np.copy(getattr(p, k)) for k in ("r", "b", "z", "u_c", "slip", "v_x", "omega",
                                                   "in_contact")}
    A1, A2 = L._evaluate_compiled(p), L._evaluate_compiled(p)
    assert np.array_equal(A1.lam_w, A2.lam_w) and np.array_equal(A1.G, A2.G)
    assert all(np.array_equal(A1.extras[k], A2.extras[k]) for k in A1.extras)
    assert all(np.array_equal(getattr(p, k), v) for k, v in before.items())


def test_scalar_wheel_size_is_broadcast_like_numpy():
    L = law()
    u = rolling_u(0.1 * np.ones(3), [0.2, -0.2, 0.5], 0.15)
    base = problem_from_u(u, np.full(3, 0.02), 0.15, 0.1)
    p = dataclasses.replace(base, r=0.15, b=np.float64(0.1))
    assert_same(L, p)
    assert np.array_equal(L._evaluate_compiled(p).lam_w, L._evaluate_compiled(base).lam_w)


def test_any_array_layout_gives_the_same_result():
    """Views and Fortran order (as a contact module may hand over) compile to another
    specialisation of the kernel and give bit-identical results."""
    L = law(bulldozing=True)
    r = np.full(4, 0.125)
    u = rolling_u(0.1 * np.ones(4), [0.2, -0.2, 0.5, 0.0], r, v_l=0.01, v_n=-0.002)
    p = problem_from_u(u, np.full(4, 0.02), r, 0.16)
    q = dataclasses.replace(p, u_c=np.asfortranarray(p.u_c), omega=p.u_c[:, 4],
                            v_x=np.repeat(p.v_x, 2)[::2])
    A, B = L._evaluate_compiled(p), L._evaluate_compiled(q)
    assert np.array_equal(A.lam_w, B.lam_w) and np.array_equal(A.G, B.G)


def test_inconsistent_problem_arrays_raise_instead_of_reading_past_them():
    L = law()
    u = rolling_u(0.1 * np.ones(3), [0.2, -0.2, 0.5], 0.15)
    p = problem_from_u(u, np.full(3, 0.02), 0.15, 0.1)
    for bad in ({"u_c": u[:2]}, {"u_c": u[:, :5]}, {"slip": p.slip[:2]}, {"omega": p.omega[:1]},
                {"in_contact": p.in_contact[:2]}):
        with pytest.raises(ValueError):
            L._evaluate_compiled(dataclasses.replace(p, **bad))


@pytest.mark.skipif(not COMPILED, reason="Numba not available or ROVER_SIM_JIT=0")
def test_kernel_is_compiled_when_enabled():
    assert hasattr(bekker._bekker_law_kernel, "signatures")
    L = make_law("bekker", {}, get_soil("dry_sand"))
    u = rolling_u(0.1 * np.ones(2), [0.2, 0.3], 0.15)
    L.evaluate(problem_from_u(u, np.full(2, 0.02), 0.15, 0.1), None)
    assert bekker._bekker_law_kernel.signatures
    assert "numba" in sys.modules
