r"""Bekker pressure–sinkage with the Wong–Reece rim stresses: kernel, steady state, contact law.

Geometry (DESIGN §5).  θ is measured at the wheel centre from the downward vertical, positive
forward (towards the direction of travel).  For sinkage z of the lowest rim point, radius r and
width b:

    entry angle   θ_f = arccos(1 − z/r)            exit angle   θ_r = −rear_ratio · θ_f
    peak angle    θ_m = (c1 + c2 s) θ_f            (Wong & Reece 1967, J. Terramech. 4(1) 81–98)

with the ratio c1 + c2 s held in [0.01, 0.99] so that both branches below keep a length.

Normal stress (Bekker 1956 pressure–sinkage applied to the local depth r(cos θ − cos θ_f); the
rear branch is the front branch mapped onto [θ_r, θ_m], Wong & Reece 1967):

    σ(θ) = r^n (k_c/b + k_φ) (cos θ − cos θ_f)^n                                   θ_m ≤ θ ≤ θ_f
    σ(θ) = r^n (k_c/b + k_φ) (cos(θ_f − (θ − θ_r)(θ_f − θ_m)/(θ_m − θ_r)) − cos θ_f)^n   θ_r ≤ θ ≤ θ_m

with the optional slip-dependent exponent n = n0 + n1 s (``Soil.n1``; Ding et al. 2011).

Shear displacement of the soil at θ is the slip velocity v_j = rω − v cos θ integrated over the
time the rim takes from θ_f to θ (Wong & Reece 1967; Wong, Theory of Ground Vehicles, §4.3):

    j(θ) = r [(θ_f − θ) − ν (sin θ_f − sin θ)],       ν = v / (rω)

and ν follows from the slip definition of DESIGN §3: ν = 1 − s when driving (s ≥ 0, the textbook
form), ν = 1 / (1 + s) in skid (s < 0, where s = (rω − v)/v).  The textbook writes (1 − s) on both
sides; that is only the driving-slip kinematics (a locked wheel, s = −1, would then shear as if it
rolled at v = 2 rω).  The two agree to first order at s = 0 (ν and dν/ds are continuous).

Janosi–Hanamoto shear, odd in j so that a negative displacement (skid) gives a bounded negative
stress (the bare form 1 − exp(−j/K) diverges for j < 0):

    τ(θ) = (c + σ tan φ) · sign(j) · (1 − exp(−|j| / K))

Resultants on the wheel (DESIGN §5; F_t is the drawbar pull along t, F_n the vertical load the soil
carries, T the resistive torque the motor supplies):

    F_n = r b ∫ (σ cos θ + τ sin θ) dθ      F_t = r b ∫ (τ cos θ − σ sin θ) dθ      T = r² b ∫ τ dθ

Lateral shear with slip angle β (Ishigami, Miwa, Nagatani & Yoshida 2007, J. Field Robotics 24(3)
233–250, eqs. for j_y, τ_y), with the same ν as above:

    j_y(θ) = r ν (θ_f − θ) tan β,     τ_y = (c + σ tan φ) sign(j_y) (1 − exp(−|j_y|/K_y)),
    F_l = −r b ∫ τ_y dθ                  (opposes the lateral sliding of the wheel)

Side-wall bulldozing (Ishigami 2007 after Bekker 1960 / Hegedus): with h(θ) = r(cos θ − cos θ_f)
the depth of the rim point at θ, soil weight density γ = ρ g and the soil destructive angle
X_c = π/4 − φ/2,

    R_b(h) = D1 (c h + D2 γ h² / 2),   D1 = cot X_c + tan(X_c + φ),   D2 = cot X_c + cot² X_c / cot φ
    F_b = ∫_{θ_r}^{θ_f} R_b(h(θ)) (r − h(θ) cos θ) dθ,     F_l += −sign(β) · F_b

Ishigami applies F_b in full for any β ≠ 0, a jump at β = 0.  Here each angle's contribution is
mobilised like the lateral shear, by (1 − exp(−|j_y(θ)|/K_y)): passive earth pressure needs a
lateral displacement to build up, and the force becomes continuous in β (our choice, documented).

Numerics.  σ has a kink at θ_m and both branches have power-law end behaviour, so each branch
[θ_r, θ_m] and [θ_m, θ_f] gets its own fixed ``n_quad``-point Gauss–Legendre rule; with the same
rule on both branches the rear σ at node i equals the front σ at node n_quad−1−i (the rear formula
is the front one at the mirrored node), so σ is evaluated once.  The rule is checked against
adaptive ``scipy.integrate.quad`` of the same integrands (``tests/oracles/bekker_reference.py``):
with the default 8 points per branch the largest difference over all presets, sinkages 1 mm–5 cm,
slips −0.5…0.9, wheels r = 0.058–0.4 m, with and without rebound, lateral and bulldozing on, is
4.2e-4 of the gross magnitude ∫|terms| (T in skid, where τ changes sign, converges slowest).
Outside that grid the fixed rule converges more slowly, about as n_quad⁻³: deeper than r/2, in
harder skid (s < −0.5, where τ changes sign along the arc with a large ν) or sliding sideways
(|tan β| > 10, the lateral shear saturating in a thin layer behind θ_f), up to ~4.6 % with 8
points, 1 % with 16 and 0.24 % with 32 (worst case found: z⁺ = 0.99 r, s = −0.75;
tests/test_bekker_oracle.py).

Wheels moving backwards (rω and v negative) are the mirror image: the kernel works with |motion|
and :class:`BekkerLaw` orients the result (the slip ratio is invariant under reversal); the law
also fades the tangential force and torque at standstill (seed 001) — see its docstring.

Beyond z = r (θ_f = π/2, more than half the wheel buried) Wong–Reece has no meaning; θ_f is held
at π/2 there and the steady-state solver reports such a load as not carried.

Compiled path.  There is one implementation of the rim integrals, :func:`_wong_reece_row` (one
wheel, one quadrature node at a time), compiled by Numba through ``contact_laws._jit``.
:class:`BekkerLaw` calls it through :func:`_bekker_law_kernel`; :func:`wong_reece` and the
steady-state solver loop it over their rows (:func:`_wong_reece_rows`).  With ``ROVER_SIM_JIT=0``
the same functions run interpreted (slowly; for debugging).  The tests check them against oracles
written from the equations above (``tests/oracles/bekker_reference.py``: ``quad`` and ``brentq``).

Bekker's closed forms (Bekker 1956; Wong, op. cit. §4.2) for a towed rigid wheel whose contact arc
is approximated to second order in x (the circle by a parabola z(x) = z0 − x²/D, D = 2r) and
(1 − u²)^n by 1 − n u²:

    z0  = [3 W / ((3 − n)(k_c + b k_φ) √D)]^(2/(2n+1))        R_c = b (k_c/b + k_φ) z0^(n+1)/(n+1)

R_c is exact for the front-only Bekker σ (∫σ r sin θ dθ = ∫σ d(depth)); z0 is not (see the tests).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np
from scipy import special

from . import _jit
from .base import (MODE_EXPLICIT, SC_OMEGA, SC_SLIP, SC_VX, SC_Z, LawKernel, no_state_advance,
                   scalars)
from .base import (ContactLaw, ContactProblem, LawOutput, ParameterError, check_int, check_range,
                   param, register)
from .kinematics import SLIP_EPS
from .numerics import FD_ABS, FD_REL
from .soil import Soil, require_soil

__all__ = ["wong_reece", "stress_distribution", "rim_wrench", "steady_state",
           "bekker_static_sinkage", "bekker_compaction_resistance", "standstill_factor", "BekkerLaw",
           "STEADY_COLUMNS"]

# Guard on θ_m/θ_f = c1 + c2 s: keep the peak strictly inside the arc so both branches have length.
_RATIO_MIN, _RATIO_MAX = 0.01, 0.99
_SKID_MIN = 1e-6          # 1 + s floor in ν = 1/(1 + s): a locked wheel (s = −1) is fully sheared
N_QUAD_DEFAULT = 8        # GL points per branch for the dynamic law (≤ 4.2e-4 vs quad on the test grid)
N_QUAD_STEADY = 16        # per branch for the steady-state solver (≤ 5.4e-5 vs quad+brentq measured; tests allow 1e-3)
STEADY_COLUMNS = ("slip", "sinkage_m", "drawbar_pull_N", "torque_Nm", "normal_load_N")


@lru_cache(maxsize=64)
def _gauss_legendre_01(nq: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre nodes and weights mapped to [0, 1] (read-only, cached)."""
    x, w = np.polynomial.legendre.leggauss(nq)
    u, w = 0.5 * (x + 1.0), 0.5 * w
    u.flags.writeable = False
    w.flags.writeable = False
    return u, w


# slots of the constant vector ``prm`` the compiled kernels read: the soil's (filled by _rule), then
# the law's (filled per law in BekkerLaw.__post_init__, 0 for the bare Wong–Reece kernel)
_N0, _N1, _KC, _KPHI, _C, _TANPHI, _INVK, _INVKY, _C1, _C2, _D1, _D2, _RHO, _V0, _DAMP, _DCOEF = range(16)
_N_PRM = 16


class _Rule(NamedTuple):
    """What the kernel needs that does not change from step to step (soil, rule, exit angle)."""

    tab: np.ndarray      # (4, 2nq) P, Q, Wp, Wq: node angle / θ_f = P + a Q and node weight / θ_f =
    #                      Wp + a Wq with a = θ_m/θ_f (rear nodes, then front)
    prm: np.ndarray      # (_N_PRM,) the soil's slots _N0 … _RHO; the law's slots 0
    clip_ratio: bool     # c1 ± c2 can leave [_RATIO_MIN, _RATIO_MAX] for some s in [−1, 1]


@lru_cache(maxsize=64)
def _rule(soil: Soil, nq: int, rear_ratio: float) -> _Rule:
    u, w = _gauss_legendre_01(nq)
    rho_r = rear_ratio
    # rear branch θ ∈ [θ_r, θ_m] = θ_f [−ρ, a]: θ/θ_f = −ρ(1 − u) + a u, weight θ_f (a + ρ) w
    # front branch θ ∈ [θ_m, θ_f] = θ_f [a, 1]: θ/θ_f = u + a (1 − u),  weight θ_f (1 − a) w
    tab = np.stack((np.concatenate((-rho_r * (1.0 - u), u)), np.concatenate((u, 1.0 - u)),
                    np.concatenate((rho_r * w, w)), np.concatenate((w, -w))))
    phi = soil.friction_angle
    X_c = math.pi / 4 - phi / 2            # soil destructive angle
    cot_X = 1.0 / math.tan(X_c)
    D1 = cot_X + math.tan(X_c + phi)
    D2 = cot_X + cot_X * cot_X * math.tan(phi)   # cot² X_c / cot φ
    prm = np.zeros(_N_PRM)
    prm[[_N0, _N1, _KC, _KPHI, _C, _TANPHI, _INVK, _INVKY, _C1, _C2, _D1, _D2, _RHO]] = (
        soil.n, soil.n1, soil.k_c, soil.k_phi, soil.cohesion, math.tan(phi), 1.0 / soil.K,
        1.0 / soil.K_y, soil.c1, soil.c2, D1, D2, soil.density)
    clip = soil.c1 - abs(soil.c2) < _RATIO_MIN or soil.c1 + abs(soil.c2) > _RATIO_MAX
    # tab and prm stay writeable although cached (nothing writes them): Numba's dispatcher takes
    # read-only arrays more slowly
    return _Rule(tab, prm, clip)


def _shear(tau_max: np.ndarray, j: np.ndarray, K: float) -> np.ndarray:
    """Janosi–Hanamoto, odd in j: tau_max · sign(j) · (1 − exp(−|j|/K))."""
    # expm1(−|j|/K) ≤ 0 has magnitude 1 − exp(−|j|/K); copysign gives it the sign of j
    return tau_max * np.copysign(np.expm1(-np.abs(j) / K), j)


def _nu(s):
    """ν = v/(rω) from Wong's slip (DESIGN §3): 1 − s driving, 1/(1 + s) skid."""
    return (1.0 - np.maximum(s, 0.0)) / np.maximum(1.0 + np.minimum(s, 0.0), _SKID_MIN)


def _angles(z, s, r, c1, c2, rear_ratio):
    cos_f = np.clip(1.0 - z / r, 0.0, 1.0)      # θ_f ≤ π/2: beyond z = r Wong–Reece has no meaning
    theta_f = np.arccos(cos_f)
    theta_r = -rear_ratio * theta_f
    theta_m = np.clip(c1 + c2 * s, _RATIO_MIN, _RATIO_MAX) * theta_f
    return cos_f, theta_f, theta_m, theta_r

def rim_wrench(theta, weights, sigma, tau, r, b):
    """Resultants of rim stresses sampled at quadrature nodes.

    ``theta``, ``weights``: (nw, nq) or (nq,) [rad, rad]; ``sigma``, ``tau``: (nw, nq) [Pa];
    ``r``, ``b``: (nw,) or scalars [m].  Returns ``(F_t, F_n, T)`` each (nw,):

        F_t = r b Σ w (τ cos θ − σ sin θ),   F_n = r b Σ w (σ cos θ + τ sin θ),   T = r² b Σ w τ

    (θ from the downward vertical, positive forward; F_t along t, F_n along n, T the resistive
    torque about the axle, i.e. the soil moment on the wheel about l is −T).
    """
    sigma = np.asarray(sigma, dtype=float)
    tau = np.asarray(tau, dtype=float)
    theta = np.broadcast_to(np.asarray(theta, dtype=float), sigma.shape)
    weights = np.broadcast_to(np.asarray(weights, dtype=float), sigma.shape)
    r = np.asarray(r, dtype=float)
    b = np.asarray(b, dtype=float)
    cos_t, sin_t = np.cos(theta), np.sin(theta)
    ws, wt = weights * sigma, weights * tau
    rb = r * b
    F_t = rb * (np.vecdot(wt, cos_t) - np.vecdot(ws, sin_t))
    F_n = rb * (np.vecdot(ws, cos_t) + np.vecdot(wt, sin_t))
    T = rb * r * wt.sum(-1)
    return F_t, F_n, T


# ------------------------------------------------------------ compiled kernels (contact_laws._jit)
# One wheel and one quadrature node at a time, in loops that Numba compiles: as vectorised NumPy a
# six-wheel step was ~45 tiny calls, each costing more than its arithmetic.  IEEE arithmetic (no
# FMA, no fastmath), so a run is bit-identical from one process to the next.
#
# The law's two difference rows (z⁺ + dz, s) and (z⁺, s + ds) move every node angle θ, shear
# argument x and front-arc depth X by a relative 1e-6 or less.  Their transcendentals are taken
# from the base row's by exact identities with a short series for the small increment (|δ| ≤ _NEAR):
#     cos(θ₀ + δ), sin(θ₀ + δ) by the addition theorem, cos δ − 1 and sin δ to O(δ⁶), O(δ⁷)
#     expm1(x₀ + δ) = e₀ + (1 + e₀) expm1(δ),  e₀ = expm1(x₀), expm1(δ) to O(δ⁵)
#     X^n = X₀^n (1 + ε)^n,  ε = (X − X₀)/X₀, binomial series to O(ε⁵)
# (truncation ≤ 1e-18 relative: round-off level, and two thirds of the libm calls saved).  A node
# whose increment is larger, or whose base X is 0 (past θ_f by rounding, a wheel at first touch),
# calls libm; so does X^n of the slip row when n = n0 + n1 s changes with s.
_NEAR = 1e-4

# rows of the extras array the law kernel fills
_EXTRAS = ("theta_f", "theta_m", "standstill_factor", "damping_coefficient", "sinkage_predicted")
# rows of the per-node cache the base row leaves for the two difference rows
_TH, _CT, _ST, _X, _XN, _XJ, _EJ, _XY, _EY = range(9)


@_jit.njit(inline=True)
def _pow_scalar(x, n):
    """x ** n as NumPy computes ``array ** python_float`` (sqrt, square and identity fast paths)."""
    if n == 1.0:
        return x
    if n == 0.5:
        return math.sqrt(x)
    if n == 2.0:
        return x * x
    return x ** n


@_jit.njit(inline=True)
def _cos_sin_near(th, th0, c0, s0):
    """(cos th, sin th) from c0 = cos th0, s0 = sin th0 (addition theorem, δ = th − th0 small)."""
    d = th - th0
    if abs(d) > _NEAR:
        return math.cos(th), math.sin(th)
    d2 = d * d
    cm1 = -d2 * (0.5 - d2 * (1.0 / 24.0))               # cos δ − 1
    sd = d * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0)))
    return c0 + (c0 * cm1 - s0 * sd), s0 + (s0 * cm1 + c0 * sd)


@_jit.njit(inline=True)
def _expm1_near(x, x0, e0):
    """expm1(x) from e0 = expm1(x0): e0 + (1 + e0) expm1(x − x0)."""
    d = x - x0
    if abs(d) > _NEAR:
        return math.expm1(x)
    return e0 + (1.0 + e0) * (d * (1.0 + d * (0.5 + d * (1.0 / 6.0 + d * (1.0 / 24.0)))))


@_jit.njit(inline=True)
def _pow_near(X, X0, p0, n):
    """``_pow_scalar(X, n)`` from p0 = X0 ** n: p0 (1 + ε)^n, ε = (X − X0)/X0."""
    if n == 1.0 or n == 0.5 or n == 2.0 or X0 <= 0.0 or abs(X - X0) > _NEAR * X0:
        return _pow_scalar(X, n)
    e = (X - X0) / X0
    t = n * e * (1.0 + (n - 1.0) * 0.5 * e * (1.0 + (n - 2.0) * (1.0 / 3.0) * e *
                                              (1.0 + (n - 3.0) * 0.25 * e)))
    return p0 + p0 * t


@_jit.njit
def _wong_reece_row(z, s, r, b, tan_beta, tab, prm, lateral, bulldozing, clip_ratio, gravity, K,
                    sig_f, C, near, n_cache):
    """Wong–Reece resultants of one wheel on the split Gauss–Legendre rule (module docstring).

    K[:6] = (F_tau, F_c, F_l, F_n, T, ∂F_l/∂tan β) at sinkage z ≥ 0 [m], slip s in [−1, 1], wheel
    r, b [m] and lateral slip tan β; returns (θ_f, θ_m/θ_f, n).  F_tau = r b ∫τ cos θ dθ and
    F_c = r b ∫σ sin θ dθ are the shear and compaction parts of F_t = F_tau − F_c; F_l carries the
    lateral shear (``lateral``) and the bulldozing resistance (``bulldozing``), and F_l and its
    derivative are 0 with neither.  ``tab``, ``prm``, ``clip_ratio``: the :class:`_Rule`.

    ``near`` False: the base row; its node values go to the cache C (9, 2nq).  ``near`` True: a
    difference row, its transcendentals taken from C (see the section comment); X^n only when
    its exponent n equals ``n_cache``, the base row's.  The front nodes nq … 2nq−1 are visited
    first (σ kept in ``sig_f``), then the rear nodes nq−1 … 0: rear node k takes σ of its
    mirror, front node 2nq−1−k (GL nodes are symmetric on [0, 1], and the rear formula evaluates
    the front one at θ_f − u (θ_f − θ_m), the mirror of the front node u)."""
    nq = tab.shape[1] // 2
    cos_f = 1.0 - z / r
    if cos_f < 0.0:
        cos_f = 0.0                                      # θ_f ≤ π/2
    theta_f = math.acos(cos_f)
    a = prm[_C1] + prm[_C2] * s
    if clip_ratio:
        a = min(max(a, _RATIO_MIN), _RATIO_MAX)
    n1 = prm[_N1]
    n = prm[_N0] + n1 * s if n1 != 0.0 else prm[_N0]
    kk = (r ** n if n1 != 0.0 else _pow_scalar(r, n)) * (prm[_KC] / b + prm[_KPHI])
    pow_near = near and n == n_cache
    nu = 1.0 - s if s >= 0.0 else 1.0 / max(1.0 + s, _SKID_MIN)
    rnu = r * nu
    sin_f = math.sin(theta_f)
    lat = lateral or bulldozing
    a_y = abs(rnu * tan_beta) * -prm[_INVKY]
    bull_k = prm[_D2] * 0.5 * prm[_RHO] * gravity
    tan_phi, c, m_inv_K = prm[_TANPHI], prm[_C], -prm[_INVK]
    sc = ss = tc = ts = t1 = me = md = be = bd = 0.0
    for i in range(2 * nq):
        k = nq + i if i < nq else 2 * nq - 1 - i
        th = theta_f * (tab[0, k] + a * tab[1, k])
        w = theta_f * (tab[2, k] + a * tab[3, k])
        if near:
            ct, st = _cos_sin_near(th, C[_TH, k], C[_CT, k], C[_ST, k])
        else:
            ct, st = math.cos(th), math.sin(th)
            C[_TH, k], C[_CT, k], C[_ST, k] = th, ct, st
        if i < nq:
            X = ct - cos_f
            if X < 0.0:
                X = 0.0                                  # rounding at θ_f
            if pow_near:
                Xn = _pow_near(X, C[_X, k], C[_XN, k], n)
            else:
                Xn = X ** n if n1 != 0.0 else _pow_scalar(X, n)
            if not near:
                C[_X, k], C[_XN, k] = X, Xn
            sig = Xn * kk
            sig_f[i] = sig
        else:
            sig = sig_f[i - nq]                          # rear node k mirrors front node i − nq
        tau_max = sig * tan_phi + c
        dth = theta_f - th                               # θ_f − θ ≥ 0
        j = dth * r - rnu * (sin_f - st)                 # shear displacement, m
        xj = abs(j) * m_inv_K
        if near:
            ej = _expm1_near(xj, C[_XJ, k], C[_EJ, k])
        else:
            ej = math.expm1(xj)
            C[_XJ, k], C[_EJ, k] = xj, ej
        tau = math.copysign(ej, j) * tau_max             # Janosi–Hanamoto, odd in j
        sw, tw = sig * w, tau * w
        sc += sw * ct
        ss += sw * st
        tc += tw * ct
        ts += tw * st
        t1 += tw
        if lat:
            xy = dth * a_y
            if near:
                ey = _expm1_near(xy, C[_XY, k], C[_EY, k])
            else:
                ey = math.expm1(xy)                      # −(lateral mobilisation)
                C[_XY, k], C[_EY, k] = xy, ey
            e4 = (ey + 1.0) * dth
            mw = tau_max * w
            me += mw * ey
            md += mw * e4
            if bulldozing:
                hh = ct - cos_f
                if hh < 0.0:
                    hh = 0.0
                hh *= r                                  # depth of the rim point, m
                R_b = (hh * bull_k + c) * hh * prm[_D1]
                bw = R_b * (r - hh * ct) * w
                be += bw * ey
                bd += bw * e4
    rb = r * b
    K[0] = tc * rb
    K[1] = ss * rb
    K[3] = (sc + ts) * rb
    K[4] = t1 * rb * r
    K[2] = K[5] = 0.0
    if lat:
        if lateral and bulldozing:
            Il, Id = rb * me + be, rb * md + bd
        elif lateral:
            Il, Id = rb * me, rb * md
        else:
            Il, Id = be, bd
        K[2] = (1.0 if tan_beta > 0.0 else (-1.0 if tan_beta < 0.0 else 0.0)) * Il
        K[5] = abs(rnu) * -prm[_INVKY] * Id
    return theta_f, a, n


@_jit.njit
def _wong_reece_rows(z, s, r, b, tan_beta, tab, prm, lateral, bulldozing, clip_ratio, gravity,
                     out):
    """:func:`_wong_reece_row` for each i of the 1-D arrays z, s, r, b, tan_beta (m,): out (8, m)
    = F_tau, F_c, F_l, F_n, T, ∂F_l/∂tan β, θ_f, θ_m."""
    m = z.shape[0]
    if s.shape[0] != m or r.shape[0] != m or b.shape[0] != m or tan_beta.shape[0] != m or \
            out.shape[0] != 8 or out.shape[1] != m:
        raise ValueError("row arrays differ in length")
    K = np.empty(6)
    sig_f = np.empty(tab.shape[1] // 2)
    C = np.empty((9, tab.shape[1]))
    for i in range(m):
        theta_f, a, _ = _wong_reece_row(z[i], s[i], r[i], b[i], tan_beta[i], tab, prm, lateral,
                                        bulldozing, clip_ratio, gravity, K, sig_f, C, False,
                                        math.nan)
        for k in range(6):
            out[k, i] = K[k]
        out[6, i] = theta_f
        out[7, i] = a * theta_f


def _rows(R: _Rule, z, s, r, b, tan_beta, lateral: bool, bulldozing: bool,
          gravity: float) -> np.ndarray:
    """:func:`_wong_reece_rows` on arrays of one shape (z ≥ 0, s in [−1, 1]): (8, m), m = z.size."""
    # copies: a broadcast view, which ascontiguousarray may hand back, is not for Numba to take
    flat = [np.array(a, dtype=float).reshape(-1) for a in (z, s, r, b, tan_beta)]
    out = np.empty((8, flat[0].size))
    _wong_reece_rows(*flat, R.tab, R.prm, bool(lateral), bool(bulldozing), R.clip_ratio,
                     float(gravity), out)
    return out


# ------------------------------------------------------------------------------- Wong–Reece
def wong_reece(z, s, r, b, soil: Soil, beta=0.0, n_quad: int = N_QUAD_DEFAULT,
               rear_ratio: float = 0.0, lateral: bool = False, bulldozing: bool = False,
               gravity: float = 9.81) -> dict[str, np.ndarray]:
    """Wong–Reece wheel forces for arrays of wheels (module docstring for the equations).

    ``z`` [m] sinkage (negative counts as 0), ``s`` [-] slip ratio (clipped to [−1, 1]), ``r``,
    ``b`` [m], ``beta`` [rad] slip angle, broadcast together (at least 1-D); ``gravity`` [m/s²]
    only weighs the soil for bulldozing.  Returns a dict of arrays of that shape: ``F_t`` drawbar
    pull [N] with its shear and compaction parts ``F_tau``, ``F_c`` (F_t = F_tau − F_c), ``F_l``
    lateral force [N] (0 unless ``lateral`` or ``bulldozing``), ``F_n`` vertical load carried [N],
    ``T`` resistive torque [N·m], and the angles ``theta_f``, ``theta_m``, ``theta_r`` [rad].
    Each wheel is one call of :func:`_wong_reece_row`, the kernel the dynamic law runs.
    """
    z, s, r, b, beta = np.broadcast_arrays(*(np.atleast_1d(np.asarray(a, dtype=float))
                                             for a in (z, s, r, b, beta)))
    R = _rule(soil, _check_kernel_args(n_quad, rear_ratio), float(rear_ratio))
    K = _rows(R, np.maximum(z, 0.0), np.clip(s, -1.0, 1.0), r, b, np.tan(beta), lateral,
              bulldozing, gravity).reshape((8,) + z.shape)
    return {"F_t": K[0] - K[1], "F_tau": K[0], "F_c": K[1], "F_l": K[2], "F_n": K[3], "T": K[4],
            "theta_f": K[6], "theta_m": K[7], "theta_r": -float(rear_ratio) * K[6]}


def _check_kernel_args(n_quad, rear_ratio) -> int:
    """Checks both; returns n_quad as an int."""
    n_quad = check_int("n_quad", n_quad, 2, 512)
    check_range("rear_ratio", rear_ratio, 0.0, 1.0)
    return n_quad


def stress_distribution(theta, z, s, r, soil: Soil, rear_ratio: float = 0.0, *, b):
    """σ(θ), τ(θ) [Pa] of Wong–Reece at angles ``theta`` [rad] (0 outside [θ_r, θ_f]).

    ``theta``: (nq,) or (nw, nq); ``z``, ``s``, ``r``, ``b``: scalars or (nw,).  ``b`` (keyword) is
    needed because the pressure modulus is k_c/b + k_φ.
    """
    theta = np.asarray(theta, dtype=float)
    z, s, r, b = (np.asarray(a, dtype=float)[..., None] for a in (z, s, r, b))
    s = np.clip(s, -1.0, 1.0)
    cos_f, theta_f, theta_m, theta_r = _angles(np.maximum(z, 0.0), s, r, soil.c1, soil.c2, rear_ratio)
    n = soil.n + soil.n1 * s
    kk = r ** n * (soil.k_c / b + soil.k_phi)
    c, tan_phi, K = soil.cohesion, math.tan(soil.friction_angle), soil.K
    front = theta >= theta_m
    with np.errstate(invalid="ignore", divide="ignore"):
        theta_eq = np.where(front, theta,
                            theta_f - (theta - theta_r) * (theta_f - theta_m) / (theta_m - theta_r))
    inside = (theta >= theta_r) & (theta <= theta_f) & (theta_f > 0.0)
    sigma = np.where(inside, kk * np.maximum(np.cos(theta_eq) - cos_f, 0.0) ** n, 0.0)
    sin_f = np.sqrt(1.0 - cos_f * cos_f)
    j = r * ((theta_f - theta) - _nu(s) * (sin_f - np.sin(theta)))
    tau = np.where(inside, _shear(c + sigma * tan_phi, j, K), 0.0)
    return sigma, tau

# ------------------------------------------------------------------------------- steady state
def steady_state(soil: Soil, r: float, b: float, W: float, slips, n_quad: int = N_QUAD_STEADY,
                 rear_ratio: float = 0.0, beta: float = 0.0, lateral: bool = True,
                 bulldozing: bool = False, gravity: float = 9.81, n_theta: int = 61,
                 rtol: float = 1e-6, max_iter: int = 60) -> dict[str, np.ndarray]:
    """Steady single wheel: for each slip find the sinkage that carries the load, F_n(z, s) = W.

    All slips are solved at once: a safeguarded Newton iteration on g(u) = ln F_n(e^u) − ln W
    (u = ln z; F_n is close to a power of z, so g is nearly linear), started from Bekker's z0, with
    a bracket [u_lo, u_hi] kept per slip and a bisection whenever Newton leaves it.  The slope is a
    forward difference evaluated in the same kernel call (:func:`_wong_reece_rows`).  A slip is
    converged when |ln F_n − ln W| ≤ ``rtol`` (1 ppm of the load; the sinkage is then within
    ≈ rtol/(n + ½)).

    Returns (ns,) arrays ``slip, sinkage_m, drawbar_pull_N, torque_Nm, normal_load_N,
    lateral_force_N, theta_f, theta_m, theta_r, converged`` and (ns, n_theta) distributions
    ``theta, sigma, tau`` on a uniform grid over [θ_r, θ_f].  A load the soil cannot carry within
    z ≤ r gives NaN rows with ``converged`` False.
    """
    slips = np.clip(np.atleast_1d(np.asarray(slips, dtype=float)), -1.0, 1.0)
    check_range("r", r, 0.0, lo_open=True)
    check_range("b", b, 0.0, lo_open=True)
    check_range("W", W, 0.0, lo_open=True)
    R = _rule(soil, _check_kernel_args(n_quad, rear_ratio), float(rear_ratio))
    ns = slips.size
    log_W = math.log(W)
    lat = bool(lateral or bulldozing) and beta != 0.0
    # iteration rows: z and z·e^du (slope) for every slip; the first pass adds z = r (can the soil
    # carry W at all within Wong–Reece's range?)
    rr, bb = np.full(3 * ns, float(r)), np.full(3 * ns, float(b))
    ss = np.concatenate((slips, slips, slips))
    tbs = np.full(3 * ns, math.tan(beta) if lat else 0.0)
    z0 = min(max(bekker_static_sinkage(W, r, b, soil), 1e-6 * r), 0.5 * r) if soil.n < 3 else 0.1 * r
    u = np.full(ns, math.log(z0))
    u_lo = np.full(ns, math.log(1e-9 * r))
    u_hi = np.full(ns, math.log(r))
    du_fd = 1e-7
    opts = (lat and lateral, lat and bulldozing, gravity)
    K = _rows(R, np.exp(np.concatenate((u, u + du_fd, u_hi))), ss, rr, bb, tbs, *opts)
    carried = K[3, 2 * ns:] >= W
    m = 2 * ns
    for _ in range(max_iter):
        lnF = np.log(np.maximum(K[3, :m], 1e-300))
        g = lnF[:ns] - log_W
        ok = (np.abs(g) <= rtol) | ~carried
        if ok.all():
            break
        u_lo = np.where(g < 0.0, u, u_lo)
        u_hi = np.where(g > 0.0, u, u_hi)
        slope = (lnF[ns:] - lnF[:ns]) * (1.0 / du_fd)
        u_new = u - g / np.where(slope > 0.0, slope, np.inf)      # slope ≤ 0: no Newton step
        # Newton inside the bracket, else bisection (u itself is an end of the bracket now, so a
        # zero step, from slope ≤ 0, bisects); converged slips stay put
        u = np.where(ok, u, np.where((u_new > u_lo) & (u_new < u_hi), u_new, 0.5 * (u_lo + u_hi)))
        K = _rows(R, np.exp(np.concatenate((u, u + du_fd))), ss[:m], rr[:m], bb[:m], tbs[:m], *opts)
    ok &= carried
    z = np.where(ok, np.exp(u), np.nan)
    F_tau, F_c, F_l, F_n, T, _, theta_f, theta_m = K[:, :ns]
    theta_r = -float(rear_ratio) * theta_f
    theta = theta_r[:, None] + (theta_f - theta_r)[:, None] * np.linspace(0, 1, n_theta)
    sigma, tau = stress_distribution(theta, np.where(ok, z, 0.0), slips, float(r), soil, rear_ratio,
                                     b=float(b))
    nan = np.where(ok, 1.0, np.nan)
    return {"slip": slips, "sinkage_m": z, "drawbar_pull_N": (F_tau - F_c) * nan,
            "torque_Nm": T * nan, "normal_load_N": F_n * nan, "lateral_force_N": F_l * nan,
            "theta_f": theta_f * nan, "theta_m": theta_m * nan, "theta_r": theta_r * nan,
            "theta": theta * nan[:, None], "sigma": sigma * nan[:, None], "tau": tau * nan[:, None],
            "converged": ok}


# ---------------------------------------------------------------------------- Bekker closed form
def bekker_static_sinkage(W, r, b, soil: Soil):
    """Bekker's rigid-wheel sinkage z0 = [3W/((3 − n)(k_c + b k_φ)√D)]^(2/(2n+1)), D = 2r [m].

    Valid for n < 3 (the expansion behind it); uses the soil's base exponent n.
    """
    n = soil.n
    if n >= 3.0:
        raise ParameterError("n", f"Bekker's closed-form sinkage needs n < 3, got {n!r}")
    W, r, b = (np.asarray(a, dtype=float) for a in (W, r, b))
    return (3.0 * W / ((3.0 - n) * (soil.k_c + b * soil.k_phi) * np.sqrt(2.0 * r))) ** (2.0 / (2.0 * n + 1.0))


def bekker_compaction_resistance(z, b, soil: Soil):
    """Bekker's compaction resistance R_c = b (k_c/b + k_φ) z^(n+1)/(n+1) [N] at sinkage z [m]."""
    z, b = np.asarray(z, dtype=float), np.asarray(b, dtype=float)
    n = soil.n
    return b * (soil.k_c / b + soil.k_phi) * np.maximum(z, 0.0) ** (n + 1.0) / (n + 1.0)


# ------------------------------------------------------------------- standstill, slip derivatives
@_jit.njit(inline=True)
def _standstill_scalar(speed, v0):
    """C² smootherstep of x = |speed|/v0: 0 at rest, exactly 1 for |speed| ≥ v0; and its slope.

    f(x) = 10x³ − 15x⁴ + 6x⁵ on [0, 1]; returns (f, df/d|speed|)."""
    x = min(abs(speed) / v0, 1.0)
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x)), 30.0 * x * x * (1.0 - x) * (1.0 - x) / v0


@_jit.njit
def _standstill_many(speed, v0, f, df):
    for i in range(speed.shape[0]):
        f[i], df[i] = _standstill_scalar(speed[i], v0)


def standstill_factor(speed, v0: float):
    """The law's standstill factor of each ``speed`` [m/s] (any shape) and its derivative: (f, df).

    C² smootherstep of x = |speed|/v0: f = 10x³ − 15x⁴ + 6x⁵ on [0, 1], 0 at rest and exactly 1
    for |speed| ≥ v0; df = df/d|speed| (:func:`_standstill_scalar`, what the law kernel runs)."""
    speed = np.asarray(speed, dtype=float)
    flat = np.array(speed).reshape(-1)
    f, df = np.empty(flat.size), np.empty(flat.size)
    _standstill_many(flat, float(v0), f, df)
    return f.reshape(speed.shape), df.reshape(speed.shape)


@_jit.njit
def _slip_derivatives(v, V):
    """Derivatives of :func:`contact_laws.kinematics.slip_ratio` s(v, V = rω), and its direction.

    s = (V − v) D / (D² + ε²), D = V when |V| ≥ |v| (driving) else v (skid).  With
    q = (V − v)(ε² − D²)/(D² + ε²)²:  ∂s/∂V + ∂s/∂v = q, ∂s/∂v = q·[skid] − D/(D² + ε²); both 0
    where s is clipped at ±1.  Returns (∂s/∂v, ∂s/∂V + ∂s/∂v, sign of D) — the last is the
    direction of motion (+1 forwards, −1 backwards)."""
    eps2 = SLIP_EPS * SLIP_EPS
    drive = abs(V) >= abs(v)
    D = V if drive else v
    inv = 1.0 / (D * D + eps2)
    ni = (V - v) * inv
    live = 1.0 if abs(ni * D) < 1.0 else 0.0            # not clipped at ±1
    q = ni * (eps2 - D * D) * inv * live
    s_v = (0.0 if drive else q) - (D * inv) * live
    return s_v, q, math.copysign(1.0, D)


@_jit.njit(inline=True)
def _law_rows(Kd, a_tau, a_c, r, O):
    """F_t = a_tau F_tau + a_c F_c, F_l, F_n, M_l = r F_t − a_tau T for the value, ∂/∂z and ∂/∂s
    rows of Kd (3, 5) into O (3, 4)."""
    for m in range(3):
        O[m, 0] = Kd[m, 0] * a_tau + Kd[m, 1] * a_c
        O[m, 1] = Kd[m, 2]
        O[m, 2] = Kd[m, 3]
        O[m, 3] = O[m, 0] * r - Kd[m, 4] * a_tau


@_jit.njit
def _bekker_law_kernel(h, gravity, r, b, z, u_c, slip, v_x, omega, on, tab, prm, lateral,
                       bulldozing, clip_ratio, lam, G, ext):
    """:meth:`BekkerLaw.evaluate` (its docstring has the equations): lam (nw, 6), G (nw, 6, 6) and
    the extras rows ext (5, nw) of ``_EXTRAS``, all written, wheel by wheel."""
    nw = z.shape[0]
    # no bounds checks below: check the shapes once (the arrays may differ in layout)
    if r.shape[0] != nw or b.shape[0] != nw or slip.shape[0] != nw or v_x.shape[0] != nw or \
            omega.shape[0] != nw or on.shape[0] != nw:
        raise ValueError("per-wheel arrays of the ContactProblem differ in length")
    if u_c.shape[0] != nw or u_c.shape[1] != 6:
        raise ValueError("u_c must be (nw, 6)")
    eps2 = SLIP_EPS * SLIP_EPS
    v0 = prm[_V0]
    c_zk = prm[_DCOEF] / math.sqrt(max(gravity, 1e-12))
    K = np.empty((3, 6))            # kernel rows (z⁺, s), (z⁺ + dz, s), (z⁺, s + ds)
    Kd = np.empty((3, 5))           # F_tau, F_c, F_l, F_n, T and their ∂/∂z, ∂/∂s
    O = np.empty((3, 4))            # F_t, F_l, F_n, M_l and their ∂/∂z, ∂/∂s
    sig_f = np.empty(tab.shape[1] // 2)
    C = np.empty((9, tab.shape[1]))
    for i in range(nw):
        lam[i, :] = 0.0
        G[i, :, :] = 0.0
        ri, bi = r[i], b[i]
        zi = max(z[i], 0.0)
        v_n = u_c[i, 2]
        s = max(min(slip[i], 1.0), -1.0)
        vx = v_x[i]
        Dl = math.sqrt(vx * vx + eps2)                   # |v_x| regularised as in slip_angle
        tb = u_c[i, 1] / Dl                              # tan β_C of the rim point
        V = ri * omega[i]
        z_p = max(zi - h * v_n, 0.0)                     # predicted end-of-step sinkage
        c_z = prm[_DAMP] + c_zk * math.sqrt(ri) * (prm[_KC] + bi * prm[_KPHI]) * \
            _pow_scalar(zi, prm[_N0])                    # damping_coefficient
        s_v, q, d = _slip_derivatives(vx, V)             # ∂s/∂v, ∂s/∂V + ∂s/∂v, direction
        # standstill factors and their derivatives (exactly 1 and 0 at or above v0)
        speed = math.sqrt(vx * vx + V * V)
        f, df = _standstill_scalar(speed, v0)
        gx, dg = _standstill_scalar(vx, v0)
        a_tau = d * f
        a_c = -math.copysign(1.0, vx) * gx
        df_q = df / max(speed, 1e-300)
        at_vt, at_wl = d * df_q * vx, d * df_q * ri * (vx + V)
        ac_vt = -dg
        ac_wl = ac_vt * ri
        ext[2, i], ext[3, i], ext[4, i] = abs(a_tau), c_z, z_p
        if not on[i]:
            theta_f = math.acos(max(1.0 - z_p / ri, 0.0))
            a = prm[_C1] + prm[_C2] * s
            if clip_ratio:
                a = min(max(a, _RATIO_MIN), _RATIO_MAX)
            ext[0, i], ext[1, i] = theta_f, a * theta_f
            continue
        dz = z_p * FD_REL + FD_ABS
        ds = math.copysign(FD_REL, -s)                   # step into [−1, 1]
        theta_f, a, n = _wong_reece_row(z_p, s, ri, bi, tb, tab, prm, lateral, bulldozing,
                                        clip_ratio, gravity, K[0], sig_f, C, False, math.nan)
        _wong_reece_row(z_p + dz, s, ri, bi, tb, tab, prm, lateral, bulldozing, clip_ratio,
                        gravity, K[1], sig_f, C, True, n)
        _wong_reece_row(z_p, s + ds, ri, bi, tb, tab, prm, lateral, bulldozing, clip_ratio,
                        gravity, K[2], sig_f, C, True, n)
        ext[0, i], ext[1, i] = theta_f, a * theta_f
        for k in range(5):
            Kd[0, k] = K[0, k]
            Kd[1, k] = (K[1, k] - K[0, k]) / dz
            Kd[2, k] = (K[2, k] - K[0, k]) / ds
        _law_rows(Kd, a_tau, a_c, ri, O)
        # ∂(F_t, F_l, F_n, M_l)/∂u_c into G rows 0, 1, 2, 4; columns 0 v_t, 1 v_l, 2 v_n, 4 ω_l
        # (v_x = v_t + r ω_l and V = r ω_l: ∂s/∂v_t = s_v, ∂s/∂ω_l = r q; ∂z⁺/∂v_n = −h)
        for k in range(4):
            row = 4 if k == 3 else k
            G[i, row, 0] = O[2, k] * s_v
            G[i, row, 4] = O[2, k] * (ri * q)
            G[i, row, 2] = O[1, k] * -h
        G[i, 2, 2] -= c_z
        F_tau, F_c, T0 = Kd[0, 0], Kd[0, 1], Kd[0, 4]
        dFt_vt = F_tau * at_vt + F_c * ac_vt             # through the standstill factors
        dFt_wl = F_tau * at_wl + F_c * ac_wl
        G[i, 0, 0] += dFt_vt
        G[i, 0, 4] += dFt_wl
        G[i, 4, 0] += ri * dFt_vt - T0 * at_vt
        G[i, 4, 4] += ri * dFt_wl - T0 * at_wl
        if lateral or bulldozing:
            dFl_dtb = K[0, 5] / Dl                       # ∂tan β_C/∂v_l = 1/D
            G[i, 1, 1] = dFl_dtb
            b_vx = dFl_dtb * (-tb * vx / Dl)             # ∂F_l/∂v_x through β_C
            G[i, 1, 0] += b_vx
            G[i, 1, 4] += b_vx * ri
        F_n = O[0, 2] - c_z * v_n
        if F_n > 0.0:
            lam[i, 2] = F_n
        else:                                            # a clipped normal force has no derivative
            G[i, 2, :] = 0.0
        lam[i, 0], lam[i, 1], lam[i, 4] = O[0, 0], O[0, 1], O[0, 3]

# ------------------------------------------------------------------------------------ the law
@register("bekker")
@dataclass(frozen=True)
class BekkerLaw(ContactLaw):
    r"""Bekker/Wong–Reece soil law for dynamics (DESIGN §5.4).

    Forces.  Per wheel in contact, with the slip ratio s of the problem, the Wong–Reece kernel
    (:func:`_wong_reece_row`, what :func:`wong_reece` returns) is evaluated at the predicted
    end-of-step sinkage ``z⁺ = max(z − h v_n, 0)``
    (v_n < 0 when sinking).  This is the linearly implicit (Baraff–Witkin) form: the force the
    step applies, ``λ_w + G Δu_c``, is then the force at the end-of-step sinkage to first order,
    and ``G`` below is the derivative of what is returned (analytic in the kinematics, a forward
    difference of the kernel in z and s: see "Derivative").  The wheel sinks until the soil
    carries it; there is no load balance inside.  With F_t = F_tau − F_c split into the shear
    thrust F_tau = r b ∫τ cos θ dθ and the compaction resistance F_c = r b ∫σ sin θ dθ:

        F_t   = d f F_tau − sign(v_x) g F_c
        lam_w = [F_t,  F_l,  max(F_n − c_z v_n, 0),  0,  r F_t − d f T,  0]

    ``M_l = r F_t − T_axle`` with T_axle = d f T, so that the axle feels exactly the soil torque
    (DESIGN §3: the integrator's torque r F_t − M_l is d f T).  ``d = ±1`` is the direction of the
    larger of v_x and rω (the slip's own denominator): the shear pattern follows the spin and is
    mirrored for a wheel running backwards.  The compaction resistance opposes the travel of the
    centre, sign(v_x): the same as −d for ordinary driving or braking, and the right sign when the
    wheel spins against its travel (slip clipped at 1), where the spin-oriented pattern would push
    along the motion.  The two standstill factors (C² smootherstep, 0 at rest, exactly 1 at or
    above ``standstill_speed``) are f of the speed sqrt(v_x² + (rω)²) on the shear part and the
    soil torque, and g of |v_x| on the compaction part (seed 001: compaction resistance only
    exists when moving).  Without them the s = 0 rolling resistance and torque of Wong–Reece
    would push a parked wheel, and F_t would jump between forward and backward motion.  With the
    factors the tangential power F_t v_t + F_l v_l + M_l ω_l = F_t v_x − d f T ω + F_l v_l stays
    ≤ 0 (the soil dissipates) also through reversal (property test over random states).
    Consequence: with no stiction, a rover parked on a slope creeps at a fraction of
    ``standstill_speed`` (use the ``coulomb`` law to park).

    Damping (seed 001: Bekker is quasi-static and needs a vertical damping term in dynamics):
    ``F_n = max(F_n,soil(z⁺) − c_z v_n, 0)`` with ``c_z = damping + 2 ζ sqrt(k W / g)``, where
    W(z) is the closed-form small-sinkage, zero-slip Wong–Reece load at the start-of-step sinkage z
    and k = dW/dz (:meth:`damping_coefficient`): ζ is the damping ratio of the wheel's vertical
    mode when it carries the mass W/g.  Because k W ∝ z^(2n), the damping force grows like z^n·v
    (Hunt–Crossley form): it vanishes at first touch, so a wheel neither jumps on impact nor
    sticks when it leaves, and it adapts to any soil, load and gravity.  ζ = 1 (default): a
    dropped wheel settles at the steady-state sinkage without oscillation (tests: a 30 kg wheel
    load on dry sand; with ζ = 0 it overshoots by ≈ 75 %).  ``damping`` adds seed 001's constant
    N·s/m term (default 0).  The closed form keeps c_z a function of the start-of-step z alone,
    which u_c does not change: G needs no term for it beyond −c_z on the normal row.

    Lateral slip.  The lateral shear and bulldozing use the slip angle of the rim point C,
    tan β_C = v_l / sqrt(v_x² + ε²) with v_l = u_c row 1 (ε as in the kinematics): Ishigami's
    tan β = v_y/|v_x| of the wheel centre when the wheel does not roll about t (his setting).  With
    a roll rate ω_t the rim point slides sideways at v_y + r ω_t, and that is what shears the soil;
    with the centre's β the side force could push along the rim's motion (positive work).

    Derivative G = ∂lam_w/∂u_c (rows/cols 0 v_t, 1 v_l, 2 v_n, 3 ω_t, 4 ω_l).  u_c enters through
    z⁺ (∂z⁺/∂v_n = −h), the slip s(v_x, rω) with v_x = v_t + r ω_l, the lateral slip tan β_C, the
    standstill factors and the damping.  ∂/∂z and ∂/∂s of the kernel are forward differences
    (steps dz = 1e-6 z⁺ + 1e-12 m and ds = 1e-6 towards the inside of [−1, 1]), two more kernel
    rows right after the forces' (the rule is fixed, so the discrete integrals are smooth in z and s);
    ∂F_l/∂tan β is analytic in the kernel; the kinematic derivatives (slip ratio, β_C, the
    smootherstep factors) are analytic.  So G[:, 2, 2] = −(c_z + h ∂F_n/∂z), and the F_t, F_l,
    F_n and M_l rows carry their slip, lateral-slip and sinkage derivatives (tests: G equals
    central differences of lam_w to 1e-4).  G is zero for a wheel out of contact and on the
    normal row where F_n is clipped at 0.  Past the drawbar-pull maximum (s ≈ 0.6 on deeply
    sinking soils) ∂F_t/∂v_t is positive: pull falls with slip there; that is the model, not an
    error of G.
    """

    soil: Soil = param(None, "", "soil parameters (from the scenario)")
    n_quad: int = param(N_QUAD_DEFAULT, "-", "Gauss–Legendre points per branch of the contact arc")
    rear_ratio: float = param(0.0, "-", "exit angle θ_r = −rear_ratio·θ_f (rebound), 0..1")
    lateral: bool = param(True, "-", "lateral shear with slip angle (Ishigami 2007)")
    bulldozing: bool = param(False, "-", "side-wall bulldozing with slip angle (Ishigami 2007)")
    damping_ratio: float = param(1.0, "-", "vertical damping ratio ζ of the wheel on the soil: "
                                           "c_z = 2ζ sqrt(k W/g), W(z) the zero-slip load")
    damping: float = param(0.0, "N·s/m", "constant vertical damping added per wheel (seed 001)")
    standstill_speed: float = param(0.005, "m/s",
                                    "below this speed (of the wheel, and of its centre for the "
                                    "compaction part) F_t and the soil torque fade smoothly to 0")

    uses_soil = True
    dissipative = True
    unilateral = True

    def __post_init__(self):
        require_soil(self.soil)
        object.__setattr__(self, "n_quad", _check_kernel_args(self.n_quad, self.rear_ratio))
        for name in ("lateral", "bulldozing"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ParameterError(name, f"must be true or false, got {getattr(self, name)!r}")
        check_range("damping_ratio", self.damping_ratio, 0.0, 100.0)
        check_range("damping", self.damping, 0.0)
        check_range("standstill_speed", self.standstill_speed, 0.0, 10.0, lo_open=True)
        # derived constants, not parameters (not dataclass fields: excluded from eq/hash/repr)
        object.__setattr__(self, "_rule", _rule(self.soil, self.n_quad, float(self.rear_ratio)))
        n, a = self.soil.n, min(max(self.soil.c1, _RATIO_MIN), _RATIO_MAX)
        # I_n = ∫₀¹ (1 − u²)^n du (Bekker's front arc), ρ = Wong–Reece/Bekker load at s = 0 for
        # small sinkage (peak at θ_m = c1 θ_f): ρ = ∫_a^1 (1 − u²)^n du / ((1 − a) I_n)
        I_n = 0.5 * special.beta(0.5, n + 1.0)
        rho = (1.0 - special.betainc(0.5, n + 1.0, a * a)) / (1.0 - a)
        object.__setattr__(self, "_damp_coef",
                           2.0 * self.damping_ratio * rho * I_n * math.sqrt(2.0 * (n + 0.5)))
        prm = self._rule.prm.copy()          # the soil's slots, and this law's
        prm[_V0], prm[_DAMP], prm[_DCOEF] = self.standstill_speed, self.damping, self._damp_coef
        object.__setattr__(self, "_jit_tab", self._rule.tab)
        object.__setattr__(self, "_jit_prm", prm)
        flags = [float(bool(self.lateral)), float(bool(self.bulldozing)), float(self._rule.clip_ratio)]
        object.__setattr__(self, "_kernel", LawKernel(
            bekker_evaluate, no_state_advance, MODE_EXPLICIT,
            np.concatenate([self._jit_prm, flags]), self._jit_tab))

    def steady_state(self, r: float, b: float, W: float, slips, gravity: float = 9.81):
        """:func:`steady_state` with this law's soil and options (``rover-sim wheel`` asks a law
        for this method: the optional steady-state hook of :class:`~contact_laws.base.ContactLaw`)."""
        return steady_state(self.soil, r, b, W, slips, rear_ratio=self.rear_ratio,
                            lateral=self.lateral, bulldozing=self.bulldozing, gravity=gravity)

    def damping_coefficient(self, z, r, b, gravity: float = 9.81):
        """c_z [N·s/m] per wheel at sinkage z [m]: ``damping + 2ζ sqrt(k W / g)``.

        W(z) = ρ (k_c + b k_φ) √(2r) I_n z^(n+1/2) is the load a Wong–Reece wheel carries at zero
        slip and small sinkage: Bekker's parabolic front arc (I_n = ∫₀¹(1 − u²)^n du) times
        ρ = ∫_{c1}^1 (1 − u²)^n du / ((1 − c1) I_n), the share left when the stress peak sits at
        θ_m = c1 θ_f (the rear branch is the front one squeezed onto [0, θ_m]).  k = dW/dz, so
        c_z = damping + 2ζ ρ I_n √(2r (n + 1/2)/g) (k_c + b k_φ) z^n.  A closed form on purpose:
        it depends on the start-of-step z only (so G needs no derivative of it) and costs nothing.
        """
        z = np.maximum(np.asarray(z, dtype=float), 0.0)
        soil = self.soil
        return self.damping + (self._damp_coef / math.sqrt(max(gravity, 1e-12))) * np.sqrt(r) * \
            (soil.k_c + b * soil.k_phi) * z ** soil.n

    def kernel(self) -> LawKernel:
        """The compiled kernel (:class:`~contact_laws.base.LawKernel`): stateless, explicit with G."""
        return self._kernel

    def evaluate(self, problem: ContactProblem, state: Any) -> LawOutput:
        nw = problem.nw
        sc = scalars(problem)
        r = np.ascontiguousarray(np.broadcast_to(np.asarray(problem.r, dtype=float), (nw,)))
        b = np.ascontiguousarray(np.broadcast_to(np.asarray(problem.b, dtype=float), (nw,)))
        lam = np.empty((nw, 6))
        G = np.empty((nw, 6, 6))
        ext = np.empty((5, nw))
        _bekker_law_kernel(float(problem.h), float(problem.gravity), r, b, sc[SC_Z],
                           np.ascontiguousarray(problem.u_c, dtype=float), sc[SC_SLIP], sc[SC_VX],
                           sc[SC_OMEGA], np.ascontiguousarray(problem.in_contact, dtype=np.bool_),
                           self._jit_tab, self._jit_prm, self.lateral, self.bulldozing,
                           self._rule.clip_ratio, lam, G, ext)
        return LawOutput(lam_w=lam, G=G, extras=dict(zip(_EXTRAS, ext)))


@_jit.njit
def bekker_evaluate(h, g, prm, tab, r, b, sc, inc, u_c, W, u_free, st, st_next, lam, G, mask, target, uni):
    """``LawKernel.evaluate`` (contact_laws.base) of :class:`BekkerLaw`: :func:`_bekker_law_kernel`
    on the step's arrays; the three switches follow the kernel's parameters in ``prm``."""
    ext = np.empty((5, sc.shape[1]))
    _bekker_law_kernel(h, g, r, b, sc[SC_Z], u_c, sc[SC_SLIP], sc[SC_VX], sc[SC_OMEGA], inc, tab,
                       prm, prm[_N_PRM] != 0.0, prm[_N_PRM + 1] != 0.0, prm[_N_PRM + 2] != 0.0,
                       lam, G, ext)
    return 0
