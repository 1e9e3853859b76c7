"""BekkerLaw and its Wong–Reece kernel against oracles written from the equations.

The law has one implementation, the kernels of ``contact_laws.bekker`` that Numba compiles
(:func:`~contact_laws.bekker._bekker_law_kernel` around :func:`~contact_laws.bekker._wong_reece_row`;
``wong_reece`` and ``steady_state`` loop the same row kernel).  With ``ROVER_SIM_JIT=0`` the same
functions run interpreted; the tests marked ``interp`` are cheap enough to run that way too.

The oracles (``tests/oracles/bekker_reference.py``) are scalar Python and ``scipy.integrate.quad``
written from the docstrings: the module's Wong–Reece equations, and BekkerLaw's (predicted sinkage
z⁺ = z − h v_n, tan β of the rim point, the orientation d and the standstill factors f, g, the
damping c_z = damping + 2ζ sqrt(k W/g) from the closed-form load W(z) with its shape integrals by
quad).  The kernel integrates on a fixed Gauss–Legendre rule, so lam_w differs from the oracle by
the quadrature error, judged against the gross magnitude ∫|terms| of each entry (where terms
cancel, T in skid or F_t near zero pull, the net is no scale).

G (∂lam_w/∂u_c) is checked against central differences of ``evaluate`` in tests/test_bekker.py.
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
from contact_laws.bekker import BekkerLaw, wong_reece
from contact_laws.soil import PRESETS, get_soil

from .oracles.bekker_reference import bekker_law_reference, wong_reece_reference
from .test_bekker import problem_from_u, rolling_u

TOL = {
    # GL rule (n_quad ≥ 8 per branch) vs adaptive quad, relative to the entry's gross magnitude,
    # where z⁺ ≤ r/2, s ≥ −0.5 and |tan β| ≤ 10: the module docstring's 4.2e-4 on its grid; here
    # measured ≤ 5.6e-4 (GL-8; 9.6e-5 GL-16) over 800 random cases
    "quad_rel": 1e-3,
    # … deeper, in harder skid or sliding sideways: τ changes sign along the arc with a large
    # ν = 1/(1 + s), or the lateral shear saturates within a thin layer behind θ_f, and the fixed
    # rule converges slowly (≈ n_quad⁻³); worst measured: 4.6e-2 with GL-8 and 1.0e-2 with GL-16
    # (z⁺ = 0.99 r, s = −0.75, azimi_2013, r = 0.5 m: a hypothesis draw), 2.4e-3 with GL-32
    "quad_rel_hard": 6e-2,       # GL-8 (the law's default)
    "quad_rel_hard_16": 1.5e-2,  # GL-16
    # … plus an absolute floor for subnormal outputs (tan β ~ 1e-313, found by hypothesis in the
    # compiled-vs-NumPy tests this file replaces): their relative precision is gone; in units of
    # the smallest subnormal
    "subnormal_ulps": 16,
    # extras: θ_f, θ_m, z⁺ and the standstill factor are the same few operations written twice;
    # c_z's shape integrals are quad's (epsrel 1e-13) against the law's Beta functions
    "extras_rel": 1e-12,
    # the small-increment identities of the difference rows vs libm, in ulps of the result (cos,
    # sin, expm1: ulp of max(|value|, |increment|); pow: of the value)
    "near_ulp": 4.0,
}

INTERP = not _jit.ENABLED
N_RANDOM = 25 if INTERP else 120       # hypothesis examples (each runs quad on every wheel)


def law(soil_name="dry_sand", soil_kw=None, **kw):
    soil = get_soil(soil_name)
    if soil_kw:
        soil = dataclasses.replace(soil, **soil_kw)
    return BekkerLaw(soil=soil, **kw)


def quad_tol(z_over_r, s, tan_beta, n_quad=8):
    """The relative quadrature tolerance of each wheel (TOL: quad_rel, or quad_rel_hard for the
    rule's n_quad)."""
    easy = (np.asarray(z_over_r) <= 0.5) & (np.asarray(s) >= -0.5) & (np.abs(tan_beta) <= 10.0)
    hard = TOL["quad_rel_hard_16"] if n_quad >= 16 else TOL["quad_rel_hard"]
    return np.where(easy, TOL["quad_rel"], hard)


def assert_matches_oracle(L, p, label=""):
    """lam_w and the extras of L.evaluate(p) against the oracle; returns the worst error ratio."""
    out = L.evaluate(p, None)
    ref = bekker_law_reference(L, p)
    assert out.lam_w.shape == (p.nw, 6) and out.G.shape == (p.nw, 6, 6)
    err = np.abs(out.lam_w - ref["lam_w"])
    rel = quad_tol(ref["sinkage_predicted"] / p.r, p.slip, ref["tan_beta"])[:, None]
    tol = rel * ref["scale"] + TOL["subnormal_ulps"] * np.finfo(float).smallest_subnormal
    assert np.all(err <= tol), (label, np.unravel_index(np.argmax(err - tol), err.shape),
                                out.lam_w, ref["lam_w"])
    for key in ("theta_f", "theta_m", "standstill_factor", "damping_coefficient",
                "sinkage_predicted"):
        assert np.allclose(out.extras[key], ref[key], rtol=TOL["extras_rel"], atol=0.0), (label, key)
    with np.errstate(divide="ignore", invalid="ignore"):
        return float(np.max(np.where(ref["scale"] > 0, err / ref["scale"], 0.0), initial=0.0))


# ---------------------------------------------------------------------- the law, end to end
def _case(nw, seed, z_scale, u_scale, h, g, soil_name, n1, params):
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.05, 0.5, nw)
    b = rng.uniform(0.03, 0.4, nw)
    z = rng.uniform(0.0, 1.2, nw) * r * z_scale
    u = rng.normal(0.0, 1.0, (nw, 6)) * u_scale
    on = (z > 0) & (rng.random(nw) < 0.9)
    soil = get_soil(soil_name)
    soil = dataclasses.replace(soil, n1=n1 * soil.n)
    return BekkerLaw(soil=soil, **params), problem_from_u(u, z, r, b, h=h, in_contact=on, gravity=g)


@st.composite
def law_cases(draw):
    """Random valid wheel states (every regime: off ground, first touch, shallow to beyond z = r,
    rest to fast, skid to spin, any slip angle) and random options of the law and soil."""
    params = {"lateral": draw(st.booleans()), "bulldozing": draw(st.booleans()),
              "rear_ratio": draw(st.sampled_from([0.0, 0.3, 1.0])),
              "damping_ratio": draw(st.sampled_from([0.0, 1.0, 3.0])),
              "damping": draw(st.sampled_from([0.0, 500.0])),
              "standstill_speed": draw(st.sampled_from([0.005, 0.5])),
              "n_quad": draw(st.sampled_from([8, 8, 16]))}
    return _case(draw(st.integers(1, 6)), draw(st.integers(0, 2**31 - 1)),
                 draw(st.sampled_from([0.0, 1e-3, 0.05, 0.3, 1.0])),
                 draw(st.sampled_from([0.0, 1e-5, 1e-3, 1e-2, 1.0, 5.0])),
                 draw(st.sampled_from([1e-4, 1e-3, 2e-3, 1e-2])),
                 draw(st.sampled_from([9.81, 3.711, 1.62])),
                 draw(st.sampled_from(sorted(PRESETS))),
                 draw(st.sampled_from([0.0, 0.0, -0.5, 0.5])), params)


def _subnormal_side_slip():
    """The state of the subnormal-tan β bug (lete_sand, z = 0.99 r, bulldozing only, rebound)."""
    L = law("lete_sand", lateral=False, bulldozing=True, rear_ratio=0.5, n_quad=16)
    r = 0.1619997556128817
    u = rolling_u([0.1], [0.8046524424417907], r, v_l=2.2250738585e-313 * 0.1)
    return L, problem_from_u(u, [0.99 * r], r, 0.25)


@pytest.mark.interp
@settings(max_examples=N_RANDOM, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=law_cases())
@example(case=_subnormal_side_slip())
def test_law_matches_oracle_on_random_states(case):
    L, p = case
    assert_matches_oracle(L, p)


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


@pytest.mark.interp
@pytest.mark.parametrize("label, params, soil_name, soil_kw", EDGE_LAWS, ids=[c[0] for c in EDGE_LAWS])
def test_law_matches_oracle_at_the_edges(label, params, soil_name, soil_kw):
    L = law(soil_name, soil_kw, **params)
    r = np.array([0.125, 0.125, 0.06, 0.25, 0.4, 0.125])
    b = np.array([0.16, 0.16, 0.05, 0.15, 0.3, 0.16])
    on = np.array([True, True, True, False, True, True])   # one wheel out of contact with z > 0
    for case, u, z in _edge_problems():
        assert_matches_oracle(L, problem_from_u(u, z, r, b, h=1e-3, in_contact=on), f"{label}: {case}")


# ------------------------------------------------------------------ the bare Wong–Reece kernel
@pytest.mark.interp
@settings(max_examples=2 * N_RANDOM, deadline=None, suppress_health_check=[HealthCheck.too_slow],
          derandomize=True)
@given(z_over_r=st.sampled_from([0.0, 1e-6, 1e-3, 0.02, 0.1, 0.3, 0.99, 1.0, 1.3]),
       s=st.floats(-1.0, 1.0), beta=st.floats(-1.4, 1.4), r=st.floats(0.05, 0.5),
       b=st.floats(0.03, 0.4), name=st.sampled_from(sorted(PRESETS)),
       n1=st.sampled_from([0.0, 0.4, -0.4]), lateral=st.booleans(), bulldozing=st.booleans(),
       rear=st.sampled_from([0.0, 0.5]), nq=st.sampled_from([8, 16]))
@example(z_over_r=0.99, s=0.8046524424417907, beta=2.2250738585e-313, r=0.1619997556128817,
         b=0.25, name="lete_sand", n1=0.0, lateral=False, bulldozing=True, rear=0.5, nq=16)
@example(z_over_r=0.99, s=-0.75, beta=0.0, r=0.5, b=0.25, name="azimi_2013", n1=0.0,
         lateral=False, bulldozing=False, rear=0.0, nq=8)   # the worst case found so far
def test_wong_reece_matches_oracle(z_over_r, s, beta, r, b, name, n1, lateral, bulldozing, rear, nq):
    """``wong_reece`` (the law's row kernel over wheels) against quad of the same equations."""
    soil = get_soil(name)
    soil = dataclasses.replace(soil, n1=n1 * soil.n)
    z = z_over_r * r
    out = wong_reece(z, s, r, b, soil, beta=beta, n_quad=nq, rear_ratio=rear, lateral=lateral,
                     bulldozing=bulldozing)
    ref = wong_reece_reference(z, s, r, b, soil, beta=beta, rear_ratio=rear, lateral=lateral,
                               bulldozing=bulldozing)
    floor = TOL["subnormal_ulps"] * np.finfo(float).smallest_subnormal
    rel = float(quad_tol(z_over_r, s, math.tan(beta), nq))
    for key in ("F_t", "F_tau", "F_c", "F_n", "T", "F_l"):
        assert abs(out[key][0] - ref[key]) <= rel * ref["abs_" + key] + floor, \
            (key, out[key][0], ref[key])
    for key in ("theta_f", "theta_m", "theta_r"):
        assert math.isclose(out[key][0], ref[key], rel_tol=TOL["extras_rel"], abs_tol=0.0), key


def test_fixed_rule_converges_in_hard_skid_at_depth():
    """Where the 8-point rule is worst (z⁺ = 0.99 r, s = −0.75), doubling the points shrinks the
    error against quad, and 32 points bring it under quad_rel's 1e-3 × 3."""
    soil, r, b = get_soil("azimi_2013"), 0.5, 0.25
    ref = wong_reece_reference(0.99 * r, -0.75, r, b, soil, lateral=False, bulldozing=False)
    err = []
    for nq in (8, 16, 32):
        out = wong_reece(0.99 * r, -0.75, r, b, soil, n_quad=nq, lateral=False, bulldozing=False)
        err.append(max(abs(out[k][0] - ref[k]) / ref["abs_" + k] for k in ("F_t", "F_n", "T")))
    assert err[0] > err[1] > err[2]
    assert err[2] <= 3 * TOL["quad_rel"]


# ------------------------------------------------------------ pieces of the difference rows
def _ulps(x):
    return np.spacing(np.abs(np.asarray(x, dtype=float)))


@pytest.mark.interp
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


# ------------------------------------------------------------- the kernel's interface
@pytest.mark.interp
def test_evaluate_always_runs_the_kernel(monkeypatch):
    """No second path: with or without compilation evaluate calls the law kernel."""
    L = law(bulldozing=True)
    p = problem_from_u(rolling_u(0.1 * np.ones(3), [0.2, -0.2, 0.5], 0.15), np.full(3, 0.02), 0.15, 0.1)
    calls = []
    kernel = bekker._bekker_law_kernel
    monkeypatch.setattr(bekker, "_bekker_law_kernel", lambda *a: calls.append(1) or kernel(*a))
    for enabled in (True, False):
        monkeypatch.setattr(_jit, "ENABLED", enabled)
        L.evaluate(p, None)
    assert len(calls) == 2


@pytest.mark.interp
def test_kernel_is_deterministic_and_leaves_inputs_alone():
    L = law(bulldozing=True, rear_ratio=0.3)
    rng = np.random.default_rng(4)
    r = rng.uniform(0.1, 0.3, 6)
    u = rolling_u(rng.uniform(0.05, 0.2, 6), rng.uniform(-0.5, 0.8, 6), r, v_l=0.02, v_n=-0.01)
    p = problem_from_u(u, rng.uniform(0.005, 0.05, 6), r, 0.15)
    before = {k: np.copy(getattr(p, k)) for k in ("r", "b", "z", "u_c", "slip", "v_x", "omega",
                                                   "in_contact")}
    A1, A2 = L.evaluate(p, None), L.evaluate(p, None)
    assert np.array_equal(A1.lam_w, A2.lam_w) and np.array_equal(A1.G, A2.G)
    assert all(np.array_equal(A1.extras[k], A2.extras[k]) for k in A1.extras)
    assert all(np.array_equal(getattr(p, k), v) for k, v in before.items())
    assert not np.shares_memory(A1.lam_w, A2.lam_w) and not np.shares_memory(A1.G, A2.G)


@pytest.mark.interp
def test_scalar_wheel_size_and_any_array_layout_give_the_same_result():
    """Scalar r, b are broadcast; views and Fortran order (as a contact module may hand over)
    compile to another specialisation of the kernel and give bit-identical results."""
    L = law(bulldozing=True)
    r = np.full(4, 0.125)
    u = rolling_u(0.1 * np.ones(4), [0.2, -0.2, 0.5, 0.0], r, v_l=0.01, v_n=-0.002)
    p = problem_from_u(u, np.full(4, 0.02), r, 0.16)
    A = L.evaluate(p, None)
    for q in (dataclasses.replace(p, r=0.125, b=np.float64(0.16)),
              dataclasses.replace(p, u_c=np.asfortranarray(p.u_c), omega=p.u_c[:, 4],
                                  v_x=np.repeat(p.v_x, 2)[::2])):
        B = L.evaluate(q, None)
        assert np.array_equal(A.lam_w, B.lam_w) and np.array_equal(A.G, B.G)


@pytest.mark.interp
def test_inconsistent_problem_arrays_raise_instead_of_reading_past_them():
    L = law()
    u = rolling_u(0.1 * np.ones(3), [0.2, -0.2, 0.5], 0.15)
    p = problem_from_u(u, np.full(3, 0.02), 0.15, 0.1)
    for bad in ({"u_c": u[:2]}, {"u_c": u[:, :5]}, {"slip": p.slip[:2]}, {"omega": p.omega[:1]},
                {"in_contact": p.in_contact[:2]}):
        with pytest.raises(ValueError):
            L.evaluate(dataclasses.replace(p, **bad), None)


@pytest.mark.skipif(INTERP, reason="Numba not available or ROVER_SIM_JIT=0")
def test_kernels_are_compiled_when_enabled():
    L = make_law("bekker", {}, get_soil("dry_sand"))
    u = rolling_u(0.1 * np.ones(2), [0.2, 0.3], 0.15)
    L.evaluate(problem_from_u(u, np.full(2, 0.02), 0.15, 0.1), None)
    wong_reece(0.02, 0.2, 0.15, 0.1, L.soil)
    assert bekker._bekker_law_kernel.signatures and bekker._wong_reece_rows.signatures
    assert "numba" in sys.modules
