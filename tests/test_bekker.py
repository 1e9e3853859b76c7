"""Bekker / Wong–Reece: kernel, closed forms, steady state and the dynamic law (contact_laws.bekker).

Independent checks: adaptive ``scipy.integrate.quad`` of the same integrands (the fixed
Gauss–Legendre rule) and ``quad`` + ``brentq`` (the steady-state solver), both from
tests/oracles/bekker_reference.py; Bekker's
closed forms for the static sinkage and the compaction resistance (with the size of their known
approximation), the time integral of the slip velocity (the shear displacement), finite
differences of the law's own output (its derivative G), and a damped drop in a one-degree-of-freedom
semi-implicit integrator written here (the damping ratio).
"""
from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import integrate, optimize, special

from contact_laws import get_law, make_law
from contact_laws.base import ContactProblem, ParameterError
from contact_laws.bekker import (BekkerLaw, _slip_derivatives, bekker_compaction_resistance,
                                 bekker_static_sinkage, rim_wrench, standstill_factor,
                                 steady_state, stress_distribution, wong_reece)
from contact_laws.kinematics import slip_angle, slip_ratio
from contact_laws.soil import PRESETS, get_soil

from .oracles.bekker_reference import steady_state_reference, wong_reece_reference

TOL = {
    # fixed Gauss–Legendre (default n_quad) vs adaptive quad, relative to the gross magnitude
    # ∫|terms| (a net that cancels, T in skid or F_t near zero pull, is judged on its terms)
    "quad_rel": 1e-3,
    "steady_rel": 1e-3,        # steady_state vs quad + brentq (sinkage, DP, torque, load)
    "steady_floor": 1e-2,      # … forces relative to max(|ref|, floor·W) (DP and T cross zero)
    "identity_rel": 1e-9,      # exact identities evaluated with quad (compaction resistance)
    "rounding_rel": 1e-12,     # the same arithmetic two ways (moment convention, node mirror;
    #                            the latter relative to the gross magnitude ∫|terms|)
    # small-sinkage expansions: |ratio − 1| ≤ coef · z0/D (first order in z0/D, D = 2r)
    "circle_coef": 0.5,        # exact circular arc vs Bekker's parabola
    "peak_shift_coef": 0.8,    # Wong–Reece (s = 0, c = 0) vs the peak-shift prediction
    #                            (the measured first-order coefficient is 0.3–0.62 on the presets)
    "G_rel": 1e-4,             # G vs central differences of lam_w, relative to the row's scale
    "fd_step": 1e-7,           # m/s, rad/s: finite-difference step on u_c
    "slip_jac_rel": 1e-6,      # analytic slip-ratio derivative vs central differences
    "drop_overshoot": 0.05,    # ζ = 1: a dropped wheel overshoots its rest sinkage by < 5 %
    "drop_overshoot_undamped": 0.5,   # ζ = 0: it must oscillate (> 50 %), else the test is blind
    "drop_settle_rel": 1e-3,   # … and comes to rest at the steady-state sinkage
    "standstill_jump_ratio": 0.15,  # largest F_t step on a 10× finer speed grid ÷ on the coarse one
    "power_W": 1e-6,           # W per N of wrench: slack on "the tangential wrench dissipates"
}

WHEELS = [(0.058, 0.05), (0.15, 0.10), (0.40, 0.25)]      # r, b [m]: K10-mini, rover, large
SINKAGES = [1e-3, 5e-3, 2e-2, 5e-2]                        # m
SLIPS = [-0.5, -0.2, 0.0, 0.2, 0.5, 0.9]


def problem_from_u(u_c, z, r, b, h=2e-3, in_contact=None, gravity=9.81):
    """A ContactProblem consistent with u_c (the kinematics of DESIGN §3 / rover_sim.contact)."""
    u_c = np.asarray(u_c, dtype=float)
    nw = u_c.shape[0]
    r = np.broadcast_to(np.asarray(r, dtype=float), (nw,)).copy()
    b = np.broadcast_to(np.asarray(b, dtype=float), (nw,)).copy()
    z = np.asarray(z, dtype=float)
    omega = u_c[:, 4].copy()
    v_x = u_c[:, 0] + r * omega
    v_y = u_c[:, 1] - r * u_c[:, 3]
    on = z > 0 if in_contact is None else np.asarray(in_contact, dtype=bool)
    return ContactProblem(h=h, t=0.0, r=r, b=b, z=z, in_contact=on, u_c=u_c, omega=omega, v_x=v_x,
                          v_y=v_y, v_z=u_c[:, 2].copy(), slip=slip_ratio(v_x, r * omega),
                          slip_angle=slip_angle(v_x, v_y), gravity=gravity, depth=z.copy())


def rolling_u(v_x, s_target, r, v_l=0.0, v_n=0.0, w_t=0.0):
    """u_c of wheels moving at v_x with driving slip s (ω from s = 1 − v/(rω))."""
    v_x = np.asarray(v_x, dtype=float)
    nw = v_x.size
    omega = v_x / (r * (1.0 - np.asarray(s_target, dtype=float)))
    u = np.zeros((nw, 6))
    u[:, 4] = omega
    u[:, 0] = v_x - r * omega
    u[:, 1] = v_l
    u[:, 2] = v_n
    u[:, 3] = w_t
    return u


def rel_err(a, ref, scale):
    return np.abs(np.asarray(a) - ref) / scale


# ---------------------------------------------------------------------------- the quadrature
@pytest.mark.parametrize("name", sorted(PRESETS))
def test_fixed_quadrature_matches_adaptive_quad(name):
    """Gauss–Legendre on each branch (default n_quad) against quad on the same integrands, over
    sinkages 1 mm–5 cm, slips −0.5…0.9, three wheels, with/without rebound, lateral + bulldozing."""
    soil = get_soil(name)
    if name == "dry_sand":  # one soil with the slip-dependent exponent on
        soil = dataclasses.replace(soil, n1=0.3)
    # every wheel and sinkage, each with two slips of the list in turn (all slips are covered per
    # wheel), rebound on every other case: 24 cases a soil keeps quad's cost reasonable
    cases, k = [], 0
    for (r, b) in WHEELS:
        for z in SINKAGES:
            for s in (SLIPS[k % 6], SLIPS[(k + 3) % 6]):
                cases.append((z, s, r, b, 0.3 * (k % 2)))
                k += 1
    z, s, r, b, rr = (np.array(c) for c in zip(*cases))
    beta = 0.2 * np.where(np.arange(len(z)) % 2 == 0, 1.0, -1.0)
    worst = 0.0
    for rear in (0.0, 0.3):
        sel = rr == rear
        fast = wong_reece(z[sel], s[sel], r[sel], b[sel], soil, beta=beta[sel], rear_ratio=rear,
                          lateral=True, bulldozing=True)
        for i, k in enumerate(np.flatnonzero(sel)):
            ref = wong_reece_reference(z[k], s[k], r[k], b[k], soil, beta=beta[k], rear_ratio=rear,
                                       lateral=True, bulldozing=True)
            for key in ("F_t", "F_n", "T", "F_l"):
                e = float(rel_err(fast[key][i], ref[key], ref["abs_" + key]))
                worst = max(worst, e)
                assert e <= TOL["quad_rel"], (name, key, z[k], s[k], r[k], rear, fast[key][i], ref[key])
    assert worst > 0.0   # the comparison did run on non-trivial numbers


def test_quadrature_converges_with_n_quad():
    """Error against quad falls as the rule is refined (the kink at θ_m is handled)."""
    soil = get_soil("clayey_soil")        # n = 0.5: the roughest end behaviour of σ
    ref = wong_reece_reference(0.03, 0.4, 0.15, 0.1, soil)
    errs = [abs(wong_reece(0.03, 0.4, 0.15, 0.1, soil, n_quad=nq)["F_n"][0] - ref["F_n"]) / ref["F_n"]
            for nq in (4, 8, 16, 32)]
    assert all(b < a for a, b in zip(errs, errs[1:])), errs
    assert errs[-1] < 1e-5


def test_kernel_is_the_split_gauss_legendre_rule_of_the_published_stresses():
    """The kernel's rear σ (mirrored front nodes) equals the published rear formula: Gauss–Legendre
    on [θ_r, θ_m] and [θ_m, θ_f] written here, of the σ, τ of stress_distribution, summed by
    rim_wrench, gives the kernel's resultants to rounding."""
    soil = dataclasses.replace(get_soil("lunar_nominal"), n1=0.2)
    z, s, r, b, nq = np.array([0.02, 0.004, 0.03]), np.array([0.3, -0.4, 0.8]), 0.15, 0.1, 8
    out = wong_reece(z, s, r, b, soil, rear_ratio=0.2, n_quad=nq)
    x, w = np.polynomial.legendre.leggauss(nq)
    u, w = 0.5 * (x + 1.0), 0.5 * w
    th_r, th_m, th_f = (out[k][:, None] for k in ("theta_r", "theta_m", "theta_f"))
    theta = np.concatenate((th_r + (th_m - th_r) * u, th_m + (th_f - th_m) * u), axis=1)
    weights = np.concatenate(((th_m - th_r) * w, (th_f - th_m) * w), axis=1)
    sigma, tau = stress_distribution(theta, z, s, r, soil, rear_ratio=0.2, b=b)
    gross = r * b * (weights * (np.abs(sigma) + np.abs(tau))).sum(axis=1)
    F_t, F_n, T = rim_wrench(theta, weights, sigma, tau, r, b)
    for a, key, scale in ((F_t, "F_t", gross), (F_n, "F_n", gross), (T, "T", r * gross)):
        assert np.all(np.abs(a - out[key]) <= TOL["rounding_rel"] * scale), key
    # σ is continuous at θ_m, zero at θ_f and θ_r, maximal at θ_m
    th = np.concatenate([th_r, th_m, th_f], axis=1)
    sig, _ = stress_distribution(th, z, s, r, soil, rear_ratio=0.2, b=b)
    assert np.all(sig[:, 0] == 0) and np.all(sig[:, 2] == 0) and np.all(sig[:, 1] >= sigma.max(axis=1))


def test_rim_wrench_accepts_shared_nodes():
    th = np.linspace(-0.1, 0.5, 7)
    w = np.full(7, 0.1)
    sigma = np.ones((3, 7)) * 1e4
    tau = np.zeros((3, 7))
    F_t, F_n, T = rim_wrench(th, w, sigma, tau, np.array([0.1, 0.2, 0.3]), 0.1)
    assert F_t.shape == F_n.shape == T.shape == (3,)
    assert np.allclose(F_n, np.array([0.1, 0.2, 0.3]) * 0.1 * 1e4 * 0.1 * np.cos(th).sum())
    assert np.all(T == 0)


def test_shear_displacement_is_the_time_integral_of_slip_velocity():
    """j(θ) = ∫ (rω − v cos θ') dt over the rim's time in contact, for driving and skid alike
    (DESIGN §3 slip; the textbook's (1 − s) holds for driving only)."""
    soil = get_soil("dry_sand")
    r, b, z = 0.15, 0.1, 0.02
    for v, omega in ((0.1, 1.0), (0.1, 0.5), (0.1, 0.9), (0.1, 0.3)):
        V = r * omega
        s = (V - v) / (V if abs(V) >= abs(v) else v)     # Wong's slip (DESIGN §3), unregularised
        theta_f = math.acos(1 - z / r)
        th = np.linspace(0.0, theta_f, 9)[1:-1]
        j_ref = np.array([integrate.quad(lambda t: (r * omega - v * math.cos(t)) / omega, t0, theta_f)[0]
                          for t0 in th])
        sigma, tau = stress_distribution(th, z, s, r, soil, b=b)
        tau_max = soil.cohesion + sigma * math.tan(soil.friction_angle)
        tau_ref = tau_max * np.sign(j_ref) * (1 - np.exp(-np.abs(j_ref) / soil.K))
        assert np.allclose(tau, tau_ref, rtol=1e-9, atol=1e-9 * tau_max.max()), (v, omega, s)


# --------------------------------------------------------------------------- closed forms
@pytest.mark.parametrize("name", sorted(PRESETS))
def test_compaction_resistance_is_the_horizontal_bekker_integral(name):
    """R_c = b (k_c/b + k_φ) z^(n+1)/(n+1) equals r b ∫₀^θf σ sin θ dθ of the front-only Bekker σ
    exactly (r sin θ dθ is the increment of depth), and the resultant of that σ is −R_c along t."""
    soil = get_soil(name)
    r, b = 0.2, 0.12
    k = soil.k_c / b + soil.k_phi
    for z in (0.002, 0.02, 0.08):
        th_f = math.acos(1 - z / r)
        sig = lambda t: k * r ** soil.n * max(math.cos(t) - math.cos(th_f), 0.0) ** soil.n  # noqa: E731
        horiz = r * b * integrate.quad(lambda t: sig(t) * math.sin(t), 0.0, th_f, epsrel=1e-13)[0]
        R_c = float(bekker_compaction_resistance(z, b, soil))
        assert abs(horiz - R_c) <= TOL["identity_rel"] * R_c
        x, w = np.polynomial.legendre.leggauss(400)
        th = 0.5 * th_f * (x + 1)
        sg = np.array([sig(t) for t in th])[None]
        F_t, F_n, T = rim_wrench(th, 0.5 * th_f * w, sg, np.zeros_like(sg), r, b)
        assert F_t[0] < 0 and abs(F_t[0] + R_c) <= 1e-4 * R_c and T[0] == 0


def _front_bekker_load(z, r, b, soil):
    """Vertical load of the front-only Bekker σ on the exact circular arc (quad)."""
    th_f = math.acos(1 - z / r)
    k = soil.k_c / b + soil.k_phi
    f = lambda t: k * r ** soil.n * max(math.cos(t) - math.cos(th_f), 0.0) ** soil.n * math.cos(t)  # noqa: E731
    return r * b * integrate.quad(f, 0.0, th_f, epsrel=1e-12)[0]


def _load_for(z0_over_D, r, b, soil):
    """The load whose Bekker closed-form sinkage is z0 = z0_over_D · 2r."""
    z0 = z0_over_D * 2 * r
    n = soil.n
    return z0 ** ((2 * n + 1) / 2) * (3 - n) * (soil.k_c + b * soil.k_phi) * math.sqrt(2 * r) / 3


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_static_sinkage_against_bekker_closed_form(name):
    """Bekker's z0 rests on two approximations, quantified here: (1) the arc as the parabola
    z0 − x²/D, first order in z0/D; (2) (1 − u²)^n ≈ 1 − n u², a fixed factor, exact for n = 1.
    With the exact ∫₀¹(1 − u²)^n du the parabola gives z_par; the exact circle (quad + brentq)
    must approach z_par as z0/D → 0, within circle_coef · z0/D."""
    soil = get_soil(name)
    r, b = 0.15, 0.1
    n = soil.n
    I_n = 0.5 * special.beta(0.5, n + 1)
    gaps = []
    for zD in (0.002, 0.01, 0.04):
        W = _load_for(zD, r, b, soil)
        z0 = float(bekker_static_sinkage(W, r, b, soil))
        assert math.isclose(z0, zD * 2 * r, rel_tol=1e-12)
        z_par = (W / ((soil.k_c + b * soil.k_phi) * math.sqrt(2 * r) * I_n)) ** (2 / (2 * n + 1))
        assert math.isclose(z_par / z0, ((3 - n) / (3 * I_n)) ** (2 / (2 * n + 1)), rel_tol=1e-12)
        if n == 1.0:
            assert math.isclose(z_par, z0, rel_tol=1e-12)   # the expansion is exact for n = 1
        z_c = optimize.brentq(lambda z: _front_bekker_load(z, r, b, soil) - W, 1e-9, r, xtol=1e-15)
        gap = z_c / z_par - 1
        assert 0 <= gap <= TOL["circle_coef"] * zD, (zD, gap)
        gaps.append(gap)
    assert gaps[0] < gaps[1] < gaps[2]


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_wong_reece_rest_sinkage_gap_to_bekker(name):
    """Wong–Reece at s = 0 sinks 10–35 % deeper than Bekker's z0.  Not the chord approximation
    (that is the few-% of the previous test) but the stress peak moved forward to θ_m = c1 θ_f:
    the rear branch squeezes the front profile onto [0, θ_m], so at small sinkage the arc carries
    ρ = ∫_{c1}^1 (1 − u²)^n du / ((1 − c1) ∫₀¹ (1 − u²)^n du) of Bekker's load, and
    z_WR → z_par ρ^(−2/(2n+1)) as z0/D → 0, to first order in z0/D (the circle) once the shear
    term is removed.  Shear: its frictional part is of higher order, its cohesive part carries a
    share ∝ (z0/D)^(2−n) (slow for snow, n = 1.6), so the prediction is checked with c = 0 and the
    real soil only has to sink less than that (shear helps carry the wheel)."""
    soil = get_soil(name)
    dry = dataclasses.replace(soil, cohesion=0.0)
    r, b, n, a = 0.15, 0.1, soil.n, soil.c1
    I_n = 0.5 * special.beta(0.5, n + 1)
    rho = integrate.quad(lambda u: (1 - u * u) ** n, a, 1)[0] / ((1 - a) * I_n)
    for zD in (0.001, 0.01):
        W = _load_for(zD, r, b, soil)
        z0 = float(bekker_static_sinkage(W, r, b, soil))
        z_par = (W / ((soil.k_c + b * soil.k_phi) * math.sqrt(2 * r) * I_n)) ** (2 / (2 * n + 1))
        z_pred = z_par * rho ** (-2 / (2 * n + 1))
        z_dry = steady_state(dry, r, b, W, [0.0])["sinkage_m"][0]
        assert 0.0 <= z_dry / z_pred - 1 <= TOL["peak_shift_coef"] * zD, (zD, z_dry / z_pred)
        z_wr = steady_state(soil, r, b, W, [0.0])["sinkage_m"][0]
        assert z_wr <= z_dry * (1 + 1e-9)
    assert 0.10 <= z_wr / z0 - 1 <= 0.35, z_wr / z0     # the size of the gap users will see


# ---------------------------------------------------------------------------- steady state
@pytest.mark.parametrize("name", sorted(PRESETS))
def test_steady_state_matches_quad_and_brentq(name):
    soil = get_soil(name)
    r, b, W = 0.15, 0.1, 100.0
    if not steady_state(soil, r, b, W, [0.0])["converged"][0]:
        W = 20.0                          # snow cannot carry 100 N on this wheel within z ≤ r
    slips = np.linspace(-0.5, 0.9, 6)
    fast = steady_state(soil, r, b, W, slips, beta=0.15, bulldozing=True)
    ref = steady_state_reference(soil, r, b, W, slips, beta=0.15, bulldozing=True)
    assert fast["converged"].all()
    assert np.all(rel_err(fast["sinkage_m"], ref["sinkage_m"], ref["sinkage_m"]) <= TOL["steady_rel"])
    floor = TOL["steady_floor"] * W
    for key, scale in (("drawbar_pull_N", floor), ("normal_load_N", floor),
                       ("lateral_force_N", floor), ("torque_Nm", floor * r)):
        e = rel_err(fast[key], ref[key], np.maximum(np.abs(ref[key]), scale))
        assert np.all(e <= TOL["steady_rel"]), (key, e)
    assert np.allclose(fast["normal_load_N"], W, rtol=1e-5)
    assert np.all(fast["lateral_force_N"] < 0)      # β > 0: the soil pushes towards −l


def test_steady_state_outputs():
    soil = get_soil("lunar_nominal")
    out = steady_state(soil, 0.15, 0.1, 80.0, [0.1, 0.5], n_theta=31)
    for key in ("slip", "sinkage_m", "drawbar_pull_N", "torque_Nm", "normal_load_N"):
        assert out[key].shape == (2,)
    assert out["theta"].shape == out["sigma"].shape == out["tau"].shape == (2, 31)
    assert np.allclose(out["theta"][:, -1], out["theta_f"]) and np.all(out["theta"][:, 0] == 0)
    # the distribution is the one integrated: its trapezoidal resultant is the load, coarsely
    F_t, F_n, T = rim_wrench(out["theta"], np.gradient(out["theta"], axis=1), out["sigma"],
                             out["tau"], 0.15, 0.1)
    assert np.allclose(F_n, 80.0, rtol=0.03)
    # a load the soil cannot carry within one radius of sinkage: NaN, not converged
    deep = steady_state(get_soil("snow"), 0.1, 0.05, 500.0, [0.0, 0.5])
    assert not deep["converged"].any() and np.isnan(deep["sinkage_m"]).all()
    ref = steady_state_reference(get_soil("snow"), 0.1, 0.05, 500.0, [0.0])
    assert np.isnan(ref["sinkage_m"]).all()


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_trends_with_slip_at_fixed_load(name):
    """Torque rises with slip over 0…0.8; sinkage rises (slip-sinkage) over 0.2…0.8 and ends above
    its s = 0 value; drawbar pull rises over 0…0.5 and stays well above its s = 0 value at 0.8.
    Wong–Reece drawbar pull may pass a maximum near s ≈ 0.6 on deeply sinking soils (the forward
    peak shift raises the compaction term faster than shear grows), and on Toyoura sand (small c2)
    the sinkage dips slightly below s ≈ 0.1 before rising, so those two are not asserted strictly
    over the whole range."""
    soil = get_soil(name)
    for (r, b, W) in ((0.15, 0.1, 100.0), (0.25, 0.15, 300.0)):
        s = np.linspace(0.0, 0.8, 17)
        out = steady_state(soil, r, b, W, s)
        if not out["converged"].all():
            assert name == "snow"
            continue
        z, dp, T = out["sinkage_m"], out["drawbar_pull_N"], out["torque_Nm"]
        assert np.all(np.diff(T) > 0)
        assert np.all(np.diff(z[s >= 0.2]) > 0) and z[-1] > z[0]
        assert np.all(np.diff(dp[s <= 0.5]) > 0)
        assert dp[-1] - dp[0] > 0.7 * (dp.max() - dp[0])
        assert dp[0] < 0 < T[0]           # a free-rolling wheel needs torque and is held back


# ------------------------------------------------------------------------------ the law
def law(**kw):
    return make_law("bekker", kw, get_soil(kw.pop("soil_name", "dry_sand")))


def test_registered_and_validated():
    assert get_law("bekker") is BekkerLaw
    assert BekkerLaw.uses_soil
    names = {p["name"] for p in BekkerLaw.parameters()}
    assert {"n_quad", "rear_ratio", "lateral", "bulldozing", "damping_ratio", "damping",
            "standstill_speed"} <= names
    for field, value in (("n_quad", 1), ("n_quad", 2.5), ("rear_ratio", 1.5), ("damping_ratio", -1.0),
                         ("damping", -5.0), ("standstill_speed", 0.0), ("lateral", "yes"),
                         ("bulldozing", 1)):
        with pytest.raises(ParameterError) as exc:
            make_law("bekker", {field: value}, get_soil("dry_sand"))
        assert exc.value.field == field
    with pytest.raises(ParameterError) as exc:
        make_law("bekker", {})
    assert exc.value.field == "soil"


def test_moment_convention_axle_feels_the_soil_torque():
    """torque = r F_t − M_l (what the integrator reports) equals the Wong–Reece T at z⁺, and the
    forces are the kernel's at the predicted sinkage z⁺ = z − h v_n."""
    L = law(lateral=False)
    r, b = 0.15, 0.1
    z = np.array([0.01, 0.02, 0.03, 0.015])
    u = rolling_u([0.05, 0.1, 0.2, 0.1], [0.1, 0.3, 0.6, -0.3], r, v_n=-0.01)
    p = problem_from_u(u, z, r, b)
    lam = L.evaluate(p, None).lam_w
    ref = wong_reece(z - p.h * u[:, 2], p.slip, r, b, L.soil, n_quad=L.n_quad)
    torque = r * lam[:, 0] - lam[:, 4]
    assert np.allclose(torque, ref["T"], rtol=TOL["rounding_rel"], atol=0)
    assert np.allclose(lam[:, 0], ref["F_t"], rtol=TOL["rounding_rel"], atol=0)
    assert np.all(lam[:, [3, 5]] == 0)


def test_reversing_the_wheel_mirrors_the_wrench():
    L = law()
    r, b, z = 0.15, 0.1, np.full(3, 0.02)
    u = rolling_u([0.1, 0.1, 0.1], [0.4, 0.05, -0.3], r, v_l=0.01)
    fwd = L.evaluate(problem_from_u(u, z, r, b), None).lam_w
    back = u.copy()
    back[:, [0, 4]] *= -1
    rev = L.evaluate(problem_from_u(back, z, r, b), None).lam_w
    assert np.allclose(rev[:, [0, 4]], -fwd[:, [0, 4]], rtol=1e-12)
    assert np.allclose(rev[:, [1, 2]], fwd[:, [1, 2]], rtol=1e-12)


def test_normal_force_never_pulls_and_no_force_off_ground():
    L = law(damping_ratio=1.0, damping=2000.0)
    r, b = 0.15, 0.1
    z = np.array([0.02, 0.02, 0.0, 0.02])
    u = rolling_u(np.full(4, 0.1), np.full(4, 0.2), r)
    u[:, 2] = [-0.05, 5.0, -0.1, 0.0]   # sinking; shooting up (damping > soil); touching; rest
    out = L.evaluate(problem_from_u(u, z, r, b, in_contact=[True, True, False, False]), None)
    assert np.all(out.lam_w[:, 2] >= 0.0)
    assert out.lam_w[1, 2] == 0.0 and np.all(out.G[1, 2] == 0.0)   # clipped: no derivative either
    assert np.all(out.lam_w[2:] == 0.0) and np.all(out.G[2:] == 0.0)
    assert out.lam_w[0, 2] > L.evaluate(problem_from_u(u[[3]], z[[0]], r, b), None).lam_w[0, 2]


def _fd_G(L, u, z, r, b, h=2e-3, step=TOL["fd_step"]):
    G = np.zeros((u.shape[0], 6, 6))
    for col in range(6):
        up, um = u.copy(), u.copy()
        up[:, col] += step
        um[:, col] -= step
        G[:, :, col] = (L.evaluate(problem_from_u(up, z, r, b, h=h), None).lam_w
                        - L.evaluate(problem_from_u(um, z, r, b, h=h), None).lam_w) / (2 * step)
    return G


@pytest.mark.parametrize("kw, speed", [
    (dict(), 0.1),                                        # moving: standstill factor 1
    (dict(bulldozing=True, soil_name="lunar_nominal"), 0.1),
    (dict(standstill_speed=0.5), 0.1),                    # inside the standstill blend
    (dict(rear_ratio=0.3, soil_name="clayey_soil", damping=500.0), 0.05),
])
def test_G_is_the_derivative_of_lam_w(kw, speed):
    """G = ∂lam_w/∂u_c against central differences of evaluate(), u_c → problem consistently;
    in particular G[:, 2, 2] = −(c_z + h ∂F_n/∂z)."""
    L = law(**kw)
    rng = np.random.default_rng(7)
    nw = 6
    r, b = rng.uniform(0.1, 0.25, nw), rng.uniform(0.06, 0.15, nw)
    z = rng.uniform(0.005, 0.04, nw)
    u = rolling_u(speed * rng.uniform(0.5, 1.5, nw), [0.5, 0.2, -0.3, 0.05, 0.8, -0.6], r,
                  v_l=rng.uniform(-0.02, 0.02, nw), v_n=rng.uniform(-0.02, 0.01, nw),
                  w_t=rng.uniform(-0.05, 0.05, nw))
    h = 2e-3
    out = L.evaluate(problem_from_u(u, z, r, b, h=h), None)
    G_fd = _fd_G(L, u, z, r, b, h=h)
    scale = np.abs(G_fd).max(axis=2, keepdims=True) + 1e-12
    assert np.all(np.abs(out.G - G_fd) <= TOL["G_rel"] * scale), np.abs(out.G - G_fd).max()
    # the normal entry, spelled out: damping + h × the soil's stiffness at z⁺
    z_p = z - h * u[:, 2]
    dz = 1e-7 * z_p
    s = problem_from_u(u, z, r, b).slip
    k_z = (wong_reece(z_p + dz, s, r, b, L.soil, n_quad=L.n_quad, rear_ratio=L.rear_ratio)["F_n"]
           - wong_reece(z_p - dz, s, r, b, L.soil, n_quad=L.n_quad, rear_ratio=L.rear_ratio)["F_n"]) / (2 * dz)
    c_z = L.damping_coefficient(z, r, b)
    assert np.allclose(out.G[:, 2, 2], -(c_z + h * k_z), rtol=1e-5)
    assert np.all(out.G[:, 2, 2] < 0)   # the vertical derivative damps (∂F_t/∂v_t may not: past
    #                                     the drawbar-pull peak, slip and pull fall together)


def _G_edge_states():
    """Regimes at the edges of the law, each away from the kinks of lam_w (the slip's branch switch
    |rω| = |v_x| and its clip, F_n = 0, z⁺ = 0, z = r, the ends of the standstill blend, the
    clip of θ_m/θ_f), where central differences are the derivative."""
    r = np.array([0.125, 0.125, 0.06, 0.25, 0.4, 0.125])
    z = np.array([0.02, 0.03, 0.004, 0.025, 0.05, 0.02])
    one = np.ones(6)
    yield "skid", {}, rolling_u(0.1 * one, [-0.05, -0.2, -0.4, -0.6, -0.8, -0.9], r, v_n=-0.003), r, z
    yield ("backwards, side slip, bulldozing", {"bulldozing": True},
           rolling_u(-0.15 * one, [0.3, -0.3, 0.1, 0.6, -0.6, 0.2], r, v_l=0.02), r, z)
    yield ("large slip angle, rebound", {"bulldozing": True, "rear_ratio": 0.4, "soil_name": "lete_sand"},
           rolling_u(0.1 * one, [0.2, 0.2, 0.2, -0.2, 0.5, 0.05], r,
                     v_l=0.1 * np.tan([1.4, -1.4, 0.8, -0.8, 1.2, 1.5])), r, z)
    yield ("rolling about t", {}, rolling_u(0.1 * one, [0.2] * 6, r, v_l=0.01,
                                            w_t=[0.5, -0.5, 1.0, -1.0, 0.1, 0.0]), r, z)
    yield ("creeping (inside the standstill blend)", {"standstill_speed": 0.005},
           rolling_u(np.array([1e-3, 2e-3, 3e-3, -2e-3, 4e-3, -1e-3]), [0.3, -0.3, 0.1, 0.5, -0.5, 0.2],
                     r, v_l=1e-4), r, z)
    yield ("n = n0 + n1 s, full rebound", {"rear_ratio": 1.0, "soil": {"name": "snow", "n1": 0.8}},
           rolling_u(0.1 * one, [0.3, -0.3, 0.1, 0.6, -0.6, 0.8], r, v_l=0.01, v_n=-0.002), r, z)
    yield ("peak ratio clipped", {"soil": {"name": "sandy_loam", "c1": 0.05, "c2": 0.3}},
           rolling_u(0.1 * one, [-0.4, -0.6, 0.3, -0.05, 0.6, -0.3], r, v_l=0.01), r, z)
    yield ("beyond z = r and very shallow", {"soil_name": "clayey_soil"},
           rolling_u(0.1 * one, [0.3, -0.3, 0.6, 0.1, 0.2, -0.2], r, v_n=-0.01), r,
           np.array([1.2, 1.5, 1e-3, 2e-4, 1e-4, 3e-3]) * r)


@pytest.mark.interp
@pytest.mark.parametrize("label, kw, u, r, z", list(_G_edge_states()),
                         ids=[c[0] for c in _G_edge_states()])
def test_G_is_the_derivative_of_lam_w_at_the_edges(label, kw, u, r, z):
    kw = dict(kw)
    soil_kw = kw.pop("soil", None)
    if soil_kw:
        soil_kw = dict(soil_kw)
        L = BekkerLaw(soil=dataclasses.replace(get_soil(soil_kw.pop("name")), **soil_kw), **kw)
    else:
        L = law(**kw)
    b = np.array([0.16, 0.16, 0.05, 0.15, 0.3, 0.16])
    out = L.evaluate(problem_from_u(u, z, r, b, h=1e-3), None)
    G_fd = _fd_G(L, u, z, r, b, h=1e-3)
    scale = np.abs(G_fd).max(axis=2, keepdims=True) + 1e-12
    err = np.abs(out.G - G_fd)
    assert np.all(err <= TOL["G_rel"] * scale), (label, np.unravel_index(np.argmax(err / scale), err.shape),
                                                 (err / scale).max())


def test_slip_jacobian_matches_kinematics():
    rng = np.random.default_rng(3)
    v = rng.uniform(-0.3, 0.3, 400)
    V = rng.uniform(-0.3, 0.3, 400)
    V[:100] = rng.uniform(-3e-3, 3e-3, 100)      # near standstill, where the regularisation acts
    v[:100] = rng.uniform(-3e-3, 3e-3, 100)
    s_v, s_sum, d = np.array([_slip_derivatives(vi, Vi) for vi, Vi in zip(v, V)]).T
    e = 1e-9
    fd_v = (slip_ratio(v + e, V) - slip_ratio(v - e, V)) / (2 * e)
    fd_V = (slip_ratio(v, V + e) - slip_ratio(v, V - e)) / (2 * e)
    s = slip_ratio(v, V)
    # away from the branch switch |V| = |v| and the clip at ±1 (kinks of s itself)
    ok = (np.abs(np.abs(V) - np.abs(v)) > 1e-6) & (np.abs(np.abs(s) - 1) > 1e-6)
    scale = np.maximum(np.abs(fd_v) + np.abs(fd_V), 1.0)
    assert np.all(np.abs(s_v - fd_v)[ok] <= TOL["slip_jac_rel"] * scale[ok])
    assert np.all(np.abs(s_sum - (fd_v + fd_V))[ok] <= TOL["slip_jac_rel"] * scale[ok])
    D = np.where(np.abs(V) >= np.abs(v), V, v)      # the larger speed sets the direction
    assert np.all(d == np.where(D >= 0, 1.0, -1.0))


def test_lateral_force_opposes_slip_angle_and_grows_with_it():
    soil = get_soil("toyoura_sand")
    beta = np.array([-0.6, -0.3, -0.1, -0.01, 0.0, 0.01, 0.1, 0.3, 0.6])
    for bull in (False, True):
        F_l = wong_reece(0.02, 0.3, 0.15, 0.1, soil, beta=beta, lateral=True, bulldozing=bull)["F_l"]
        assert F_l[4] == 0.0
        assert np.all(np.sign(F_l) == -np.sign(beta))
        assert np.allclose(F_l, -F_l[::-1], rtol=1e-12)
        assert np.all(np.diff(np.abs(F_l[4:])) > 0)
    # bulldozing adds to the side force, and the law carries F_l as lam_w[:, 1]
    a = wong_reece(0.02, 0.3, 0.15, 0.1, soil, beta=0.3, lateral=True)["F_l"]
    both = wong_reece(0.02, 0.3, 0.15, 0.1, soil, beta=0.3, lateral=True, bulldozing=True)["F_l"]
    assert both[0] < a[0] < 0
    L = law(soil_name="toyoura_sand")
    u = rolling_u([0.1, 0.1], [0.3, 0.3], 0.15, v_l=[0.02, -0.02])
    lam = L.evaluate(problem_from_u(u, np.full(2, 0.02), 0.15, 0.1), None).lam_w
    assert lam[0, 1] < 0 < lam[1, 1]


def test_standstill_factor_is_smooth_and_exactly_one_above_the_speed():
    v0 = 0.005
    q = np.linspace(0, 2 * v0, 2001)
    f, df = standstill_factor(q, v0)
    assert f[0] == 0 and np.all(f[q >= v0] == 1.0) and np.all(np.diff(f) >= 0)
    assert np.allclose(df[1:-1], np.gradient(f, q)[1:-1], rtol=1e-3, atol=1e-3 / v0)
    assert df[0] == 0 and np.all(df[q >= v0] == 0)       # C¹ at both ends (C² in fact)


def test_tangential_force_fades_continuously_at_standstill():
    """Seed 001: compaction resistance exists only when moving.  Driving a wheel ever slower at
    fixed slip, F_t and M_l go to 0 with the speed, with no jump anywhere (the slip is the kinematics'
    own regularised one); F_n does not fade."""
    L = law(standstill_speed=0.005)
    r, b, s = 0.15, 0.1, 0.6
    speeds = np.geomspace(1e-6, 0.05, 400)
    u = rolling_u(speeds, np.full(speeds.size, s), r)
    out = L.evaluate(problem_from_u(u, np.full(speeds.size, 0.02), r, b), None).lam_w
    F_t, M_l, F_n = out[:, 0], out[:, 4], out[:, 2]
    assert abs(F_t[-1]) > 1.0 and abs(M_l[-1]) > 0.1          # a wheel that pulls, at speed
    assert abs(F_t[0]) < 1e-6 * abs(F_t[-1]) and abs(M_l[0]) < 1e-6 * abs(M_l[-1])
    assert np.all(F_n > 0.5 * F_n[-1])
    # continuity: on a grid over [0, 2 v0] the largest step between neighbours shrinks with the
    # spacing (a jump would not); 10× finer grid → ≈ 10× smaller steps.  (The steps are not small
    # in absolute terms: the kinematics' slip regularisation, ε = 1 mm/s, makes F_t steep there.)
    jumps = []
    for N in (1001, 10001):
        v = np.linspace(0.0, 0.01, N)
        lam = L.evaluate(problem_from_u(rolling_u(v, np.full(N, s), r), np.full(N, 0.02), r, b),
                         None).lam_w
        jumps.append(max(np.abs(np.diff(lam[:, 0])).max(), np.abs(np.diff(lam[:, 4])).max() / r))
    assert jumps[1] < TOL["standstill_jump_ratio"] * jumps[0], jumps
    # above the standstill speed the factor is exactly 1: the kernel's value
    fast = wong_reece(0.02, problem_from_u(u[-1:], [0.02], r, b).slip, r, b, L.soil, n_quad=L.n_quad)
    assert math.isclose(F_t[-1], fast["F_t"][0], rel_tol=1e-12)


def _drop(zeta, soil_name="dry_sand", m=30.0, r=0.15, b=0.1, g=9.81, h=2e-3, T=1.5):
    """A wheel carrying m falls from touching the surface, vertical motion only, integrated with
    the project's linearly implicit step: (m − h G_nn) Δv = h (F_n − m g), z ← z − h v."""
    L = make_law("bekker", {"damping_ratio": zeta}, get_soil(soil_name))
    z, v, zs = 0.0, 0.0, []
    for _ in range(int(T / h)):
        u = np.zeros((1, 6))
        u[0, 2] = v
        out = L.evaluate(problem_from_u(u, np.array([z]), r, b, h=h, in_contact=[z > 0], gravity=g), None)
        v += h * (out.lam_w[0, 2] - m * g) / (m - h * out.G[0, 2, 2])
        z -= h * v
        zs.append(z)
    z_rest = steady_state(get_soil(soil_name), r, b, m * g, [0.0], gravity=g)["sinkage_m"][0]
    return max(zs) / z_rest - 1.0, zs[-1] / z_rest - 1.0


@pytest.mark.parametrize("soil_name, g", [("dry_sand", 9.81), ("lete_sand", 9.81), ("lunar_nominal", 1.62)])
def test_default_damping_settles_a_dropped_wheel(soil_name, g):
    """ζ = 1 (default): a 30 kg wheel load comes to rest at the steady-state sinkage without
    oscillating; ζ = 0 (no damping term) it overshoots by most of its rest sinkage."""
    overshoot, final = _drop(1.0, soil_name, g=g, T=1.5 if g > 5 else 4.0)
    assert overshoot < TOL["drop_overshoot"] and abs(final) < TOL["drop_settle_rel"]
    undamped, _ = _drop(0.0, soil_name, g=g, T=1.5 if g > 5 else 4.0)
    assert undamped > TOL["drop_overshoot_undamped"]


# ---------------------------------------------------------------------------- properties
@st.composite
def law_inputs(draw):
    nw = draw(st.integers(1, 6))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    r = rng.uniform(0.05, 0.5, nw)
    b = rng.uniform(0.03, 0.4, nw)
    z = rng.uniform(0.0, 1.2, nw) * r * draw(st.sampled_from([0.0, 0.05, 0.3, 1.0]))
    u = rng.normal(0.0, 1.0, (nw, 6)) * draw(st.sampled_from([0.0, 1e-5, 1e-2, 1.0, 5.0]))
    on = (z > 0) & (rng.random(nw) < 0.9)
    h = draw(st.sampled_from([1e-4, 1e-3, 2e-3, 1e-2]))
    params = {"lateral": draw(st.booleans()), "bulldozing": draw(st.booleans()),
              "rear_ratio": draw(st.sampled_from([0.0, 0.5])),
              "damping_ratio": draw(st.sampled_from([0.0, 1.0, 3.0]))}
    soil = get_soil(draw(st.sampled_from(sorted(PRESETS))))
    if draw(st.booleans()):
        soil = dataclasses.replace(soil, n1=0.5 * soil.n)
    return problem_from_u(u, z, r, b, h=h, in_contact=on), params, soil


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=law_inputs())
def test_law_outputs_are_finite_and_inputs_untouched(data):
    problem, params, soil = data
    L = BekkerLaw(soil=soil, **params)
    before = {k: copy.deepcopy(getattr(problem, k)) for k in problem.__dataclass_fields__}
    out = L.evaluate(problem, None)
    for k, v in before.items():
        now = getattr(problem, k)
        assert (np.array_equal(now, v) if isinstance(v, np.ndarray) else now == v), k
    nw = problem.nw
    assert out.lam_w.shape == (nw, 6) and out.G.shape == (nw, 6, 6)
    assert np.all(np.isfinite(out.lam_w)) and np.all(np.isfinite(out.G))
    assert np.all(out.lam_w[:, 2] >= 0.0)
    off = ~problem.in_contact
    assert np.all(out.lam_w[off] == 0.0) and np.all(out.G[off] == 0.0)
    assert np.all(out.lam_w[:, [3, 5]] == 0.0)
    assert all(np.all(np.isfinite(v)) for v in out.extras.values())
    # the side force opposes the rim point's sideways slip whatever the roll rate ω_t
    u = problem.u_c
    assert np.all(out.lam_w[:, 1] * u[:, 1] <= 0.0)
    # and the soil's tangential wrench never adds energy (it did not, before the compaction part
    # was oriented by the centre's travel, for a wheel spinning against its travel)
    P_T = out.lam_w[:, 0] * u[:, 0] + out.lam_w[:, 1] * u[:, 1] + out.lam_w[:, 4] * u[:, 4]
    assert np.all(P_T <= TOL["power_W"] * (1.0 + np.abs(out.lam_w).max())), P_T


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(z=st.floats(0.0, 0.2), s=st.floats(-1.0, 1.0), beta=st.floats(-1.4, 1.4),
       name=st.sampled_from(sorted(PRESETS)))
def test_kernel_is_finite_everywhere(z, s, beta, name):
    out = wong_reece(z, s, 0.2, 0.1, get_soil(name), beta=beta, lateral=True, bulldozing=True,
                     rear_ratio=0.4)
    assert all(np.all(np.isfinite(v)) for v in out.values())
    # (no sign asserted on the kernel's F_n: a locked wheel dragged over snow at shallow sinkage has
    #  cohesive shear on its front arc pulling it down, F_n < 0 in Wong–Reece; the law clips at 0)
