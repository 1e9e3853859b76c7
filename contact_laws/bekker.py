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

Features (issue 15).  Each has a switch or parameter whose default is the textbook model above
(bit for bit: tests/test_terramechanics_features.py), and each is written once, in the row kernel
:func:`_wong_reece_row`; the scipy-quad oracle (tests/oracles/bekker_reference.py) has each
integrand written out from the equations below.

* Slip–sinkage on both sides (Ding, Gao, Deng & Tao 2011, J. Terramechanics 48(1) 27–45: n grows
  with slip; separate drive and skid exponents as the CMU 3d-terramechanics model fits them):

      n = n0 + n1 s  (s ≥ 0),     n = n0 + n2 |s|  (s < 0),     plus  n_β |sin β|

  ``Soil.n1``, ``Soil.n2`` (None: n2 = −n1, the single line n0 + n1 s of before) and
  ``Soil.n_beta`` (0: off).  n_β |sin β| is this project's form of "sinkage grows with slip
  angle" (the CMU data: 14 → 23 → 37 mm at β = 0, 30, 60°): a larger n lowers σ at the same
  depth (depths < 1 m), as the slip term does; the side-wall bulldozing of soil out of the rut is
  the mechanism (Ishigami 2007), n_β its one-parameter stand-in, to be fitted.
* Skid shear reversal (Wong & Reece 1967, J. Terramech. 4(2) 7–25, part II, braked wheels):
  in skid (ν = v/(rω) > 1) the slip velocity r_s ω − v cos θ of the rim is positive in front of
  the transition angle θ_t, cos θ_t = r_s/(r ν), and negative behind it; the soil is sheared
  forwards, then unloaded and sheared backwards.  With ``skid_reversal`` the displacement
  restarts where the slip velocity changes sign, and the soil unloads from the stress it had
  reached towards the opposite strength (Masing's rule on Janosi–Hanamoto; our choice: counting
  j from zero at θ_t as Wong & Reece do makes τ jump there, which a fixed rule integrates at
  O(1/n_quad): 11 % at 8 points, measured):

      j_r(θ) = r_s (θ_s − θ) − r ν (sin θ_s − sin θ),   θ_s = θ_t for |θ| < θ_t, −θ_t below
      τ = τ_max,x [m_t + (∓1 − m_t)(1 − exp(−|j_r|/K))],   m_t the mobilisation reached at θ_s

  (in front of θ_t it is the textbook j; a driven wheel never reverses, nor does a locked one,
  θ_t = π/2 ≥ θ_f).  τ is continuous with a kink at θ_t inside a branch of the fixed rule.  The
  lateral shear behind θ_t is the planar one also with ``combined_slip``.  The peak-stress angle
  stays at (c1 + c2 s) θ_f (Wong & Reece II put it at θ_t; not done).
* Front bulldozing (``front_bulldozing``): the soil pushed ahead of a sinking or locked wheel
  resists with the passive earth pressure of the side-wall term over the wheel width at the
  sinkage z, R_f = b D1 (c z + D2 γ z²/2) (Bekker 1960 / Hegedus, in Ishigami 2007's notation),
  added to the compaction part F_c (opposes the travel, faded at standstill with it).
* Combined slip (``combined_slip``, with ``lateral``; Ishigami 2007, and the CMU model): one
  mobilisation along the local shear displacement (j, j_y) instead of each component in full,

      ρ = sqrt((j/K)² + (j_y/K_y)²),   τ = τ_max,x (1 − e^{−ρ}) j/|j⃗|,   τ_y = τ_max (1 − e^{−ρ}) j_y/|j⃗|

  so the resultant shear at a rim point never exceeds the strength.  The direction is that of
  the accumulated displacement (the slip velocity integrated along the rim's path; with a
  uniform slip-velocity direction the two agree).  At β = 0 it is the planar law bit for bit.
  ∂F_l/∂tan β stays analytic; F_t, F_n and T now depend on β too, and the law takes their
  derivative by a fourth kernel row (tan β + 1e-6 (1 + |tan β|)).
* Grousers (``grouser_height`` h_g [m], ``grouser_count`` N_g; Irani, Bauer & Warkentin 2011,
  J. Terramechanics 48(4) 307–318 model grousers by added soil-mechanics terms; this is the
  time-averaged form, not their dynamic oscillation): the soil is sheared at the tip circle,
  r_s = r + h_g (Wong, Theory of Ground Vehicles, §4: the shearing surface of a lugged wheel
  passes through the lug tips), so j(θ) = r_s(θ_f − θ) − rν(sin θ_f − sin θ) and the shear
  resultants carry r_s b and r_s² b; and each grouser in the soil pushes a wedge with the Rankine
  passive thrust of a wall of height h_g whose top is at depth h(θ) (Terzaghi 1943),
  P = b [K_p γ h_g (h + h_g/2) + 2 c √K_p h_g], K_p = tan²(45° + φ/2), spread over the arc at
  N_g/(2π) per radian and mobilised by the same 1 − e^{−|j|/K}:

      τ_max,x(θ) = c + σ tan φ + N_g P(θ) / (2π r_s b)

  (the lateral strength keeps c + σ tan φ).  h_g = 0 or N_g = 0 is the smooth wheel bit for bit.
* Shear displacement as law state (``shear_state``, :class:`BekkerLaw` only: "Holding" in its
  docstring): the row kernel also returns the strength integrals H_x = r_s b ∫τ_max,x cos θ dθ,
  H_y = r b ∫τ_max dθ, H_T = r_s² b ∫τ_max,x dθ that a uniformly sheared patch mobilises.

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
from .base import MODE_EXPLICIT, SC_OMEGA, SC_SLIP, SC_VX, SC_Z, SC_ZR, SC_ZU, LawKernel, scalars
from .base import (ContactLaw, ContactProblem, LawOutput, ParameterError, check_int, check_range,
                   param, register)
from .kinematics import SLIP_EPS
from .numerics import FD_ABS, FD_REL
from ._linalg import gauss_legendre_01
from .soil import Soil, earth_pressure, require_soil

__all__ = ["wong_reece", "stress_distribution", "rim_wrench", "steady_state",
           "bekker_static_sinkage", "bekker_compaction_resistance", "standstill_factor", "BekkerLaw",
           "STEADY_COLUMNS"]

# Guard on θ_m/θ_f = c1 + c2 s: keep the peak strictly inside the arc so both branches have length.
_RATIO_MIN, _RATIO_MAX = 0.01, 0.99
_SKID_MIN = 1e-6          # 1 + s floor in ν = 1/(1 + s): a locked wheel (s = −1) is fully sheared
N_QUAD_DEFAULT = 8        # GL points per branch for the dynamic law (≤ 4.2e-4 vs quad on the test grid)
N_QUAD_STEADY = 16        # per branch for the steady-state solver (≤ 5.4e-5 vs quad+brentq measured; tests allow 1e-3)
STEADY_COLUMNS = ("slip", "sinkage_m", "drawbar_pull_N", "torque_Nm", "normal_load_N")


# slots of the constant vector ``prm`` the compiled kernels read: the soil's (filled by _rule), then
# the law's (filled per law in BekkerLaw.__post_init__, 0 for the bare Wong–Reece kernel)
_N0, _N1, _KC, _KPHI, _C, _TANPHI, _INVK, _INVKY, _C1, _C2, _D1, _D2, _RHO, _V0, _DAMP, _DCOEF = range(16)
# issue-15 features: soil slots (_N2, _NB, _KP, filled by _rule) and feature slots (_features: 0 =
# off, today's law): grouser height and count/(2π), and the switches
_N2, _NB, _KP, _HG, _GT, _REV, _COMB, _FBULL, _HOLD, _ZETA, _WCOEF = range(16, 27)
# repetitive loading (terrain with memory): k_u = k_0 + A_u z_u, soil slots filled by _rule
_K0U, _AU = 27, 28
_N_PRM = 29


class _Rule(NamedTuple):
    """What the kernel needs that does not change from step to step (soil, rule, exit angle)."""

    tab: np.ndarray      # (4, 2nq) P, Q, Wp, Wq: node angle / θ_f = P + a Q and node weight / θ_f =
    #                      Wp + a Wq with a = θ_m/θ_f (rear nodes, then front)
    prm: np.ndarray      # (_N_PRM,) the soil's slots _N0 … _RHO; the law's slots 0
    clip_ratio: bool     # c1 ± c2 can leave [_RATIO_MIN, _RATIO_MAX] for some s in [−1, 1]


@lru_cache(maxsize=64)
def _rule(soil: Soil, nq: int, rear_ratio: float) -> _Rule:
    u, w = gauss_legendre_01(nq)
    rho_r = rear_ratio
    # rear branch θ ∈ [θ_r, θ_m] = θ_f [−ρ, a]: θ/θ_f = −ρ(1 − u) + a u, weight θ_f (a + ρ) w
    # front branch θ ∈ [θ_m, θ_f] = θ_f [a, 1]: θ/θ_f = u + a (1 − u),  weight θ_f (1 − a) w
    tab = np.stack((np.concatenate((-rho_r * (1.0 - u), u)), np.concatenate((u, 1.0 - u)),
                    np.concatenate((rho_r * w, w)), np.concatenate((w, -w))))
    phi = soil.friction_angle
    D1, D2, K_p = earth_pressure(phi)
    prm = np.zeros(_N_PRM)
    prm[[_N0, _N1, _KC, _KPHI, _C, _TANPHI, _INVK, _INVKY, _C1, _C2, _D1, _D2, _RHO]] = (
        soil.n, soil.n1, soil.k_c, soil.k_phi, soil.cohesion, math.tan(phi), 1.0 / soil.K,
        1.0 / soil.K_y, soil.c1, soil.c2, D1, D2, soil.density)
    # skid exponent: n = n0 + n2 |s| for s < 0; n2 = None is today's single line n0 + n1 s
    prm[_N2] = -soil.n1 if soil.n2 is None else soil.n2
    prm[_NB] = soil.n_beta
    prm[_KP] = K_p                                           # Rankine passive coefficient
    prm[_K0U], prm[_AU] = soil.unload_k0, soil.unload_A_u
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
def _reloading(D, z_u, kv, n, k_u):
    """σ of soil pressed before to z_u at depth D below the undisturbed surface: Wong's reloading
    line p_u − k_u (z_u − D) up to p_u = kv z_uⁿ, the virgin curve kv Dⁿ beyond (≥ 0)."""
    if D > z_u:
        return kv * D ** n
    p = kv * z_u ** n - k_u * (z_u - D)
    return p if p > 0.0 else 0.0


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
                    sig_f, C, near, n_cache, z_r, z_u):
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
    the front one at θ_f − u (θ_f − θ_m), the mirror of the front node u).

    ``z_r, z_u`` [m]: the terrain's history ahead (module docstring, "Repetitive loading"); both 0
    on virgin soil, which is then the textbook law bit for bit."""
    nq = tab.shape[1] // 2
    cos_f = 1.0 - z / r
    if cos_f < 0.0:
        cos_f = 0.0                                      # θ_f ≤ π/2
    theta_f = math.acos(cos_f)
    a = prm[_C1] + prm[_C2] * s
    if clip_ratio:
        a = min(max(a, _RATIO_MIN), _RATIO_MAX)
    n1, n2, nb = prm[_N1], prm[_N2], prm[_NB]
    nvar = n1 != 0.0 or n2 != 0.0 or nb != 0.0           # n varies with s or β
    n = prm[_N0]
    if nvar:
        n = n + (n1 * s if s >= 0.0 else n2 * -s)        # drive / skid slip–sinkage (Ding 2011)
        if nb != 0.0:
            n += nb * abs(tan_beta) / math.sqrt(1.0 + tan_beta * tan_beta)   # + n_β |sin β|
    kv = prm[_KC] / b + prm[_KPHI]
    kk = (r ** n if nvar else _pow_scalar(r, n)) * kv
    k_u = prm[_K0U] + prm[_AU] * z_u                     # Wong's unloading/reloading stiffness
    pow_near = near and n == n_cache
    nu = 1.0 - s if s >= 0.0 else 1.0 / max(1.0 + s, _SKID_MIN)
    rnu = r * nu
    sin_f = math.sin(theta_f)
    lat = lateral or bulldozing
    a_y = abs(rnu * tan_beta) * -prm[_INVKY]
    bull_k = prm[_D2] * 0.5 * prm[_RHO] * gravity
    tan_phi, c, m_inv_K = prm[_TANPHI], prm[_C], -prm[_INVK]
    # grousers: shear at the tip circle r_s = r + h_g and a passive (Rankine) thrust per grouser
    h_g, g_t = prm[_HG], prm[_GT]
    grouser = h_g > 0.0 and g_t > 0.0
    r_s = r + h_g if grouser else r
    if grouser:
        kp = prm[_KP]
        g_c = g_t * h_g * (2.0 * c * math.sqrt(kp)) / r_s     # cohesion part, Pa
        g_g = g_t * h_g * kp * prm[_RHO] * gravity / r_s      # weight part per m of depth, Pa/m
    else:
        g_c = g_g = 0.0
    # skid shear reversal (Wong & Reece 1967 II): the slip velocity r_s ω − v cos θ changes sign
    # at ±θ_t, cos θ_t = r_s/(r ν); the displacement restarts there
    rev = prm[_REV] != 0.0 and s < 0.0 and rnu > r_s
    theta_t = math.acos(r_s / rnu) if rev else 0.0
    if theta_t >= theta_f:
        rev = False
    sin_t = math.sin(theta_t)
    comb = prm[_COMB] != 0.0 and lateral and tan_beta != 0.0
    m_t = m_t2 = 0.0
    if rev:   # the mobilisation where the slip velocity reverses, at θ_t and at −θ_t
        j_t = (theta_f - theta_t) * r_s - rnu * (sin_f - sin_t)
        m_t = math.copysign(-math.expm1(-abs(j_t) * prm[_INVK]), j_t)
        if comb:              # the combined law's longitudinal mobilisation at θ_t
            jy_t = (theta_f - theta_t) * rnu * tan_beta
            m_t = -math.expm1(-math.sqrt((j_t * prm[_INVK]) ** 2 + (jy_t * prm[_INVKY]) ** 2)) * \
                j_t / math.sqrt(j_t * j_t + jy_t * jy_t)
        j_t2 = 2.0 * (theta_t * r_s - rnu * sin_t)
        m_t2 = m_t + (-1.0 - m_t) * -math.expm1(-abs(j_t2) * prm[_INVK])
    sgn_b = 1.0 if tan_beta > 0.0 else -1.0
    # n_β: ∂n/∂tan β = n_β sign(β) (1 + tan²β)^(−3/2), and ∂σ/∂n = σ ln(r X) (σ ∝ (r X)^n)
    dn = 0.0
    if nb != 0.0 and tan_beta != 0.0 and not near:      # (difference rows need no ∂/∂tan β)
        q_b = 1.0 + tan_beta * tan_beta
        dn = nb * sgn_b / (q_b * math.sqrt(q_b))
    log_r = math.log(r) if dn != 0.0 else 0.0
    dsc = dss = dme = 0.0
    hold = prm[_HOLD] != 0.0
    inv_K2, inv_Ky2 = prm[_INVK] * prm[_INVK], prm[_INVKY] * prm[_INVKY]
    sc = ss = tc = ts = t1 = me = md = be = bd = 0.0
    hx = hy = ht = 0.0
    dtc = dts = dt1 = 0.0                                # combined slip: ∂(τ cos, τ sin, τ)/∂tan β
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
                Xn = X ** n if nvar else _pow_scalar(X, n)
            if not near:
                C[_X, k], C[_XN, k] = X, Xn
            sig = Xn * kk
            dsig = sig * (math.log(X) + log_r) * dn if (dn != 0.0 and X > 0.0) else 0.0
            if z_u > 0.0:
                s_h = _reloading(r * X + z_r, z_u, kv, n, k_u)
                if s_h > sig:                            # (∂/∂tan β through n: not carried here)
                    sig, dsig = s_h, 0.0
            sig_f[i] = sig
            sig_f[nq + i] = dsig
        else:
            sig = sig_f[i - nq]                          # rear node k mirrors front node i − nq
            dsig = sig_f[i]
        dtm = dsig * tan_phi                             # ∂τ_max/∂tan β through n_β
        tau_max = sig * tan_phi + c
        tau_xm = tau_max
        if grouser:
            hh = ct - cos_f
            if hh < 0.0:
                hh = 0.0
            tau_xm = tau_max + g_c + g_g * (r * hh + 0.5 * h_g)
        dth = theta_f - th                               # θ_f − θ ≥ 0
        j = dth * r_s - rnu * (sin_f - st)               # shear displacement, m
        revnode = rev and th < theta_t
        if revnode:
            # behind θ_t: unloading from the mobilisation reached, towards the opposite strength
            # (Masing), with the displacement counted from where the slip velocity reversed
            if th >= -theta_t:
                jr = (theta_t - th) * r_s - rnu * (sin_t - st)          # ≤ 0
                mob = m_t + (-1.0 - m_t) * -math.expm1(-abs(jr) * prm[_INVK])
            else:
                jr = (-theta_t - th) * r_s - rnu * (-sin_t - st)        # ≥ 0
                mob = m_t2 + (1.0 - m_t2) * -math.expm1(-abs(jr) * prm[_INVK])
            tau = mob * tau_xm
            dtau_n = mob * dtm
            if not near:      # a consistent pair for a difference row whose node is not behind θ_t
                C[_XJ, k], C[_EJ, k] = 0.0, 0.0
        elif comb:
            jy = dth * rnu * tan_beta                    # Ishigami's j_y, signed
            jx_k, jy_k = j * prm[_INVK], jy * prm[_INVKY]
            rho_j = math.sqrt(jx_k * jx_k + jy_k * jy_k)
            J = math.sqrt(j * j + jy * jy)
            if near:                                     # the cache slots of the planar law
                ej = _expm1_near(-rho_j, C[_XJ, k], C[_EJ, k])
            else:
                ej = math.expm1(-rho_j)                  # −(mobilisation)
                C[_XJ, k], C[_EJ, k] = -rho_j, ej
            tau = tau_y = dty = dtx = dtau_n = 0.0
            if J > 0.0:
                tau = -ej * tau_xm * j / J
                tau_y = -ej * tau_max * jy / J
                if not near:                             # ∂/∂tan β: the base row only
                    dtau_n = -ej * (j / J) * dtm
                    md += -ej * (jy / J) * dtm * w
                    ep_r = (ej + 1.0) * (jy * inv_Ky2 / rho_j) / J  # e^{−ρ} ∂ρ/∂j_y / |j|
                    J3 = J * J * J
                    dj = dth * rnu                                  # ∂j_y/∂tan β
                    dty = tau_max * (ep_r * jy - ej * (j * j) / J3) * dj
                    dtx = tau_xm * (ep_r * j + ej * (j * jy) / J3) * dj
            me += tau_y * w
            md += dty * w
            dtx *= w
            dtc += dtx * ct
            dts += dtx * st
            dt1 += dtx
        else:
            xj = abs(j) * m_inv_K
            if near:
                ej = _expm1_near(xj, C[_XJ, k], C[_EJ, k])
            else:
                ej = math.expm1(xj)
                C[_XJ, k], C[_EJ, k] = xj, ej
            tau = math.copysign(ej, j) * tau_xm          # Janosi–Hanamoto, odd in j
            dtau_n = math.copysign(ej, j) * dtm
        if dn != 0.0:
            dtw, dsw = dtau_n * w, dsig * w
            dtc += dtw * ct
            dts += dtw * st
            dt1 += dtw
            dsc += dsw * ct
            dss += dsw * st
        sw, tw = sig * w, tau * w
        sc += sw * ct
        ss += sw * st
        tc += tw * ct
        ts += tw * st
        t1 += tw
        if hold:
            hx += tau_xm * w * ct
            hy += tau_max * w
            ht += tau_xm * w
        if lat and (not comb or bulldozing or revnode):
            xy = dth * a_y
            if near:
                ey = _expm1_near(xy, C[_XY, k], C[_EY, k])
            else:
                ey = math.expm1(xy)                      # −(lateral mobilisation)
                C[_XY, k], C[_EY, k] = xy, ey
            e4 = (ey + 1.0) * dth
            if not comb:
                mw = tau_max * w
                me += mw * ey
                md += mw * e4
                dme += dtm * w * ey
            elif revnode:                                # planar τ_y there, in combined's sums
                mw = tau_max * w
                me += -sgn_b * mw * ey
                md += mw * e4 * rnu * prm[_INVKY] - sgn_b * dtm * w * ey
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
    rsb = r_s * b
    K[0] = tc * rsb
    K[1] = ss * rb
    if prm[_FBULL] != 0.0:                               # front bulldozing, b R_b(z), opposes travel
        K[1] += b * prm[_D1] * (c * z + bull_k * z * z)
    K[3] = (sc + ts) * rb if not grouser else sc * rb + ts * rsb
    K[4] = t1 * rsb * r_s
    K[2] = K[5] = 0.0
    if lat:
        sgn = 1.0 if tan_beta > 0.0 else (-1.0 if tan_beta < 0.0 else 0.0)
        if comb:
            Il, Id = -rb * me, -rb * md                  # F_l = −r b ∫τ_y dθ, and ∂/∂tan β
            if bulldozing:
                Il += sgn * be
                Id += abs(rnu) * -prm[_INVKY] * bd
        else:
            if lateral and bulldozing:
                Il, Id = rb * me + be, rb * md + bd
            elif lateral:
                Il, Id = rb * me, rb * md
            else:
                Il, Id = be, bd
            Il = sgn * Il
            Id = abs(rnu) * -prm[_INVKY] * Id
            if lateral and dn != 0.0:
                Id += sgn * rb * dme
        K[2] = Il
        K[5] = Id
    K[6] = hx * rsb                                      # hold: r_s b ∫τ_max,x cos θ dθ
    K[7] = hy * rb                                       #       r b ∫τ_max dθ (lateral)
    K[8] = ht * rsb * r_s                                #       r_s² b ∫τ_max,x dθ
    K[9] = dtc * rsb                                     # combined slip, n_β: ∂F_tau/∂tan β,
    K[10] = dsc * rb + dts * rsb                         #   ∂F_n/∂tan β,
    K[11] = dt1 * rsb * r_s                              #   ∂T/∂tan β,
    K[12] = dss * rb                                     #   ∂F_c/∂tan β
    return theta_f, a, n


@_jit.njit(inline=True)
def _row_kind(m):
    """(False, True) for ``near`` of :func:`_wong_reece_row`, computed from m ≥ 0 rather than
    written as literals: Numba compiles a callee once per literal value of a bool argument, and the
    row kernel is among the costliest functions of the first run (5.4 s of compile, measured)."""
    return m < 0, m >= 0


@_jit.njit
def _wong_reece_rows(z, s, r, b, tan_beta, tab, prm, lateral, bulldozing, clip_ratio, gravity,
                     out, z_r, z_u):
    """:func:`_wong_reece_row` for each i of the 1-D arrays z, s, r, b, tan_beta (m,): out (11, m)
    = F_tau, F_c, F_l, F_n, T, ∂F_l/∂tan β, θ_f, θ_m and the hold sums H_x, H_y, H_T."""
    m = z.shape[0]
    if s.shape[0] != m or r.shape[0] != m or b.shape[0] != m or tan_beta.shape[0] != m or \
            out.shape[0] != 11 or out.shape[1] != m:
        raise ValueError("row arrays differ in length")
    K = np.empty(13)
    sig_f = np.empty(tab.shape[1])
    C = np.empty((9, tab.shape[1]))
    base, _ = _row_kind(m)
    for i in range(m):
        theta_f, a, _ = _wong_reece_row(z[i], s[i], r[i], b[i], tan_beta[i], tab, prm, lateral,
                                        bulldozing, clip_ratio, gravity, K, sig_f, C, base,
                                        math.nan, z_r[i], z_u[i])
        for k in range(6):
            out[k, i] = K[k]
        out[6, i] = theta_f
        out[7, i] = a * theta_f
        for k in range(6, 9):
            out[k + 2, i] = K[k]


def _rows(R: _Rule, z, s, r, b, tan_beta, lateral: bool, bulldozing: bool,
          gravity: float, prm: np.ndarray | None = None, z_r=None, z_u=None) -> np.ndarray:
    """:func:`_wong_reece_rows` on arrays of one shape (z ≥ 0, s in [−1, 1]): (11, m), m = z.size.
    ``prm``: the rule's constants with the feature slots set (:func:`_features`), or R.prm."""
    # copies: a broadcast view, which ascontiguousarray may hand back, is not for Numba to take
    flat = [np.array(a, dtype=float).reshape(-1) for a in (z, s, r, b, tan_beta)]
    out = np.empty((11, flat[0].size))
    zero = np.zeros(flat[0].size) if z_r is None or z_u is None else None
    hist = [zero if a is None else np.array(np.broadcast_to(a, np.shape(z)), dtype=float).reshape(-1)
            for a in (z_r, z_u)]
    _wong_reece_rows(*flat, R.tab, R.prm if prm is None else prm, bool(lateral), bool(bulldozing),
                     R.clip_ratio, float(gravity), out, *hist)
    return out


FEATURES = ("skid_reversal", "combined_slip", "front_bulldozing", "grouser_height",
            "grouser_count")


def _features(R: _Rule, skid_reversal: bool = False, combined_slip: bool = False,
              front_bulldozing: bool = False, grouser_height: float = 0.0, grouser_count: int = 0,
              shear_state: bool = False) -> np.ndarray:
    """The rule's constants with the issue-15 feature slots set (checked; all off: R.prm)."""
    for name, v in (("skid_reversal", skid_reversal), ("combined_slip", combined_slip),
                    ("front_bulldozing", front_bulldozing), ("shear_state", shear_state)):
        if not isinstance(v, (bool, np.bool_)):
            raise ParameterError(name, f"must be true or false, got {v!r}")
    check_range("grouser_height", grouser_height, 0.0, 1.0)
    count = check_int("grouser_count", grouser_count, 0, 1000)
    if not (skid_reversal or combined_slip or front_bulldozing or shear_state or
            (grouser_height > 0.0 and count > 0)):
        return R.prm
    prm = R.prm.copy()
    prm[_HG] = float(grouser_height) if count > 0 else 0.0
    prm[_GT] = count / (2.0 * math.pi) if grouser_height > 0.0 else 0.0
    prm[_REV], prm[_COMB] = float(bool(skid_reversal)), float(bool(combined_slip))
    prm[_FBULL], prm[_HOLD] = float(bool(front_bulldozing)), float(bool(shear_state))
    return prm


# ------------------------------------------------------------------------------- Wong–Reece
def wong_reece(z, s, r, b, soil: Soil, beta=0.0, n_quad: int = N_QUAD_DEFAULT,
               rear_ratio: float = 0.0, lateral: bool = False, bulldozing: bool = False,
               gravity: float = 9.81, *, skid_reversal: bool = False, combined_slip: bool = False,
               front_bulldozing: bool = False, grouser_height: float = 0.0,
               grouser_count: int = 0) -> dict[str, np.ndarray]:
    """Wong–Reece wheel forces for arrays of wheels (module docstring for the equations).

    ``z`` [m] sinkage (negative counts as 0), ``s`` [-] slip ratio (clipped to [−1, 1]), ``r``,
    ``b`` [m], ``beta`` [rad] slip angle, broadcast together (at least 1-D); ``gravity`` [m/s²]
    only weighs the soil for bulldozing.  Returns a dict of arrays of that shape: ``F_t`` drawbar
    pull [N] with its shear and compaction parts ``F_tau``, ``F_c`` (F_t = F_tau − F_c), ``F_l``
    lateral force [N] (0 unless ``lateral`` or ``bulldozing``), ``F_n`` vertical load carried [N],
    ``T`` resistive torque [N·m], and the angles ``theta_f``, ``theta_m``, ``theta_r`` [rad].
    Each wheel is one call of :func:`_wong_reece_row`, the kernel the dynamic law runs.  The
    keyword-only switches are the issue-15 features (module docstring, "Features"); all off (the
    defaults) is the textbook model above.
    """
    z, s, r, b, beta = np.broadcast_arrays(*(np.atleast_1d(np.asarray(a, dtype=float))
                                             for a in (z, s, r, b, beta)))
    R = _rule(soil, _check_kernel_args(n_quad, rear_ratio), float(rear_ratio))
    prm = _features(R, skid_reversal, combined_slip, front_bulldozing, grouser_height, grouser_count)
    K = _rows(R, np.maximum(z, 0.0), np.clip(s, -1.0, 1.0), r, b, np.tan(beta), lateral,
              bulldozing, gravity, prm).reshape((11,) + z.shape)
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
    n2 = -soil.n1 if soil.n2 is None else soil.n2
    n = soil.n + np.where(s >= 0.0, soil.n1 * s, n2 * -s)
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
                 rtol: float = 1e-6, max_iter: int = 60, *, skid_reversal: bool = False,
                 combined_slip: bool = False, front_bulldozing: bool = False,
                 grouser_height: float = 0.0, grouser_count: int = 0) -> dict[str, np.ndarray]:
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

    Features (keyword-only, all off by default: the textbook model): ``skid_reversal``,
    ``combined_slip``, ``front_bulldozing``, ``grouser_height`` [m] with ``grouser_count``; the
    soil's ``n1``, ``n2`` (skid exponent) and ``n_beta`` (exponent growth with slip angle) act
    through ``soil``.  With a slip angle ``beta`` the sinkage is solved with β in the kernel (F_n
    depends on β through ``n_beta`` and ``combined_slip``).
    """
    slips = np.clip(np.atleast_1d(np.asarray(slips, dtype=float)), -1.0, 1.0)
    check_range("r", r, 0.0, lo_open=True)
    check_range("b", b, 0.0, lo_open=True)
    check_range("W", W, 0.0, lo_open=True)
    R = _rule(soil, _check_kernel_args(n_quad, rear_ratio), float(rear_ratio))
    ns = slips.size
    log_W = math.log(W)
    lat = bool(lateral or bulldozing) and beta != 0.0
    prm = _features(R, skid_reversal, combined_slip, front_bulldozing, grouser_height, grouser_count)
    # iteration rows: z and z·e^du (slope) for every slip; the first pass adds z = r (can the soil
    # carry W at all within Wong–Reece's range?)
    rr, bb = np.full(3 * ns, float(r)), np.full(3 * ns, float(b))
    ss = np.concatenate((slips, slips, slips))
    beta_in = lat or (soil.n_beta != 0.0 and beta != 0.0)   # n_β: F_n depends on β too
    tbs = np.full(3 * ns, math.tan(beta) if beta_in else 0.0)
    z0 = min(max(bekker_static_sinkage(W, r, b, soil), 1e-6 * r), 0.5 * r) if soil.n < 3 else 0.1 * r
    u = np.full(ns, math.log(z0))
    u_lo = np.full(ns, math.log(1e-9 * r))
    u_hi = np.full(ns, math.log(r))
    du_fd = 1e-7
    opts = (lat and lateral, lat and bulldozing, gravity, prm)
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
    F_tau, F_c, F_l, F_n, T, _, theta_f, theta_m = K[:8, :ns]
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
                       bulldozing, clip_ratio, lam, G, ext, st, z_r, z_u):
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
    hold = prm[_HOLD] != 0.0
    if hold and st.shape[0] != 2 * nw:
        raise ValueError("bekker shear_state: the state must hold 2 entries per wheel")
    # F_t, F_n, T depend on tan β too with combined slip or n_β: analytic in the base row
    comb = prm[_COMB] != 0.0 and lateral
    tb_dep = comb or prm[_NB] != 0.0
    # rows (z⁺, s), (z⁺ + dz, s), (z⁺, s + ds); with shear_state they carry the hold strength too
    K = np.empty((3, 13))
    Kd = np.empty((3, 5))           # F_tau, F_c, F_l, F_n, T and their ∂/∂z, ∂/∂s
    O = np.empty((3, 4))            # F_t, F_l, F_n, M_l and their ∂/∂z, ∂/∂s
    sig_f = np.empty(tab.shape[1])         # σ and ∂σ/∂tan β (n_β) of the front nodes
    C = np.empty((9, tab.shape[1]))
    base, diff = _row_kind(nw)
    for i in range(nw):
        lam[i, :] = 0.0
        G[i, :, :] = 0.0
        ri, bi = r[i], b[i]
        zi = max(z[i], 0.0)
        zr_i, zu_i = z_r[i], z_u[i]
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
        s_vt, s_wl = s_v, ri * q                         # ∂s/∂v_t, ∂s/∂ω_l of the slip used
        if hold:
            # with the shear state the rolling law sees the slip faded like its shear, s f: at
            # creep speeds the regularised slip swings from 0 to −1 within mm/s, and with it
            # θ_m and σ, so the load on a stopping wheel would jump
            s_vt = f * s_v + s * df_q * vx
            s_wl = f * ri * q + s * df_q * ri * (vx + V)
            s = f * s
        dz = z_p * FD_REL + FD_ABS
        ds = math.copysign(FD_REL, -s)                   # step into [−1, 1]
        theta_f, a, n = _wong_reece_row(z_p, s, ri, bi, tb, tab, prm, lateral, bulldozing,
                                        clip_ratio, gravity, K[0], sig_f, C, base, math.nan, zr_i,
                                        zu_i)
        _wong_reece_row(z_p + dz, s, ri, bi, tb, tab, prm, lateral, bulldozing, clip_ratio,
                        gravity, K[1], sig_f, C, diff, n, zr_i, zu_i)
        _wong_reece_row(z_p, s + ds, ri, bi, tb, tab, prm, lateral, bulldozing, clip_ratio,
                        gravity, K[2], sig_f, C, diff, n, zr_i, zu_i)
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
            G[i, row, 0] = O[2, k] * s_vt
            G[i, row, 4] = O[2, k] * s_wl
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
        if tb_dep:
            # analytic in the base row (combined slip, n_β)
            d_tau, d_c, d_Fn, d_T = K[0, 9], K[0, 12], K[0, 10], K[0, 11]
            d_Ft = d_tau * a_tau + d_c * a_c
            d_Ml = d_Ft * ri - d_T * a_tau
            for row in (0, 2, 4):
                dv = (d_Ft if row == 0 else (d_Fn if row == 2 else d_Ml)) / Dl
                G[i, row, 1] += dv
                bx = dv * (-tb * vx / Dl)
                G[i, row, 0] += bx
                G[i, row, 4] += bx * ri
        F_l = O[0, 1]
        if hold and f < 1.0:
            # the strength a stopped wheel holds with is that of the σ the rolling law has, at
            # the faded slip s f (rows 0, 1, 2 already carry it and its z and s differences);
            # the raw slip of a wheel at rest, the regularisation's, would act as a steep dashpot
            F_l = _hold_rows(h, gravity, prm, K, dz, ds, s_vt, s_wl, st[2 * i], st[2 * i + 1],
                             u_c[i, 0], u_c[i, 1], f, df_q * vx, df_q * ri * (vx + V), ri, bi, zi,
                             O, G[i])
        F_n = O[0, 2] - c_z * v_n
        if F_n > 0.0:
            lam[i, 2] = F_n
        else:                                            # a clipped normal force has no derivative
            G[i, 2, :] = 0.0
        lam[i, 0], lam[i, 1], lam[i, 4] = O[0, 0], F_l, O[0, 3]


@_jit.njit(inline=True)
def _hold_gain(jx, jy, inv_K, inv_Ky):
    """g = m(ρ) j/|j| with m = 1 − exp(−ρ), ρ = sqrt((j_x/K)² + (j_y/K_y)²), and ∂g/∂j (2×2)."""
    ax, ay = jx * inv_K, jy * inv_Ky
    rho = math.sqrt(ax * ax + ay * ay)
    J = math.sqrt(jx * jx + jy * jy)
    if J == 0.0:
        return 0.0, 0.0, inv_K, 0.0, 0.0, inv_Ky
    m = -math.expm1(-rho)
    e = 1.0 - m
    ux, uy = jx / J, jy / J
    J3 = J * J * J
    d_rho_x, d_rho_y = jx * inv_K * inv_K / rho, jy * inv_Ky * inv_Ky / rho
    gx, gy = m * ux, m * uy
    return (gx, gy, e * d_rho_x * ux + m * jy * jy / J3, e * d_rho_y * ux - m * jx * jy / J3,
            e * d_rho_x * uy - m * jx * jy / J3, e * d_rho_y * uy + m * jx * jx / J3)


@_jit.njit
def _hold_rows(h, gravity, prm, K, dz, ds, s_vt, s_wl, jx0, jy0, v_t, v_l, f, f_vt, f_wl, r, b,
               z, O, Gi):
    """Shear-displacement state (law docstring, "Holding"): blend the rolling forces of O (F_t,
    F_l, M_l, already in O[0] and Gi) with the hold forces of the patch displacement j⁺ = j +
    h (−v_t, v_l), weight 1 − f; adds their derivatives to Gi; returns the blended F_l.  K rows
    0, 1, 2: the hold strength integrals at (z⁺, s), (z⁺ + dz, s), (z⁺, s + ds), s the faded slip
    the rolling law used, whose derivatives are s_vt, s_wl."""
    inv_K, inv_Ky = prm[_INVK], prm[_INVKY]
    w = 1.0 - f
    # end-of-step displacement, linearised: the patch takes the share w of the rim's motion (the
    # rolling law carries the rest; bekker_advance)
    jx, jy = jx0 - h * w * v_t, jy0 + h * w * v_l
    gx, gy, gxx, gxy, gyx, gyy = _hold_gain(jx, jy, inv_K, inv_Ky)
    Ax, Ay, AT = K[0, 6], K[0, 7], K[0, 8]
    # the strength integrals move with z⁺ (∂z⁺/∂v_n = −h) and with the slip s (∂s/∂v_t, ∂s/∂ω_l)
    ax_z, ay_z, at_z = (K[1, 6] - Ax) / dz, (K[1, 7] - Ay) / dz, (K[1, 8] - AT) / dz
    ax_s, ay_s, at_s = (K[2, 6] - Ax) / ds, (K[2, 7] - Ay) / ds, (K[2, 8] - AT) / ds
    # damping of the patch spring, c = 2ζ sqrt(k m): k its tangent stiffness at the start-of-step
    # j, m = W(z)/g with W(z) the closed-form zero-slip load at the start-of-step z (as c_z): both
    # independent of u_c, so that G needs only −c
    _, _, kxx, _, _, kyy = _hold_gain(jx0, jy0, inv_K, inv_Ky)
    W = prm[_WCOEF] * math.sqrt(2.0 * r) * (prm[_KC] + b * prm[_KPHI]) * z ** (prm[_N0] + 0.5)
    m_w = W / max(gravity, 1e-12)
    zeta = prm[_ZETA]
    c_x = 2.0 * zeta * math.sqrt(max(Ax * kxx, 0.0) * m_w)
    c_y = 2.0 * zeta * math.sqrt(max(Ay * kyy, 0.0) * m_w)
    Hx = Ax * gx - c_x * v_t                             # hold F_t
    Hy = -Ay * gy - c_y * v_l                            # hold F_l
    HT = AT * gx                                         # hold soil torque
    F_t0, F_l0, M_l0 = O[0, 0], O[0, 1], O[0, 3]
    # rolling part times f: F_t, M_l rows already carry f through a_tau except their compaction
    # part, which has its own factor g of |v_x|: only the shear part moves to the hold, so the
    # blend is F_t = F_t,roll + w H_x, T = T_roll + w H_T (F_tau already faded by f)
    # ∂j⁺/∂(v_t, v_l, ω_l), w = 1 − f(v_t, ω_l) included
    jx_vt, jx_wl = -h * w + h * v_t * f_vt, h * v_t * f_wl
    jy_vt, jy_vl, jy_wl = -h * v_l * f_vt, h * w, -h * v_l * f_wl
    dHx_vt = Ax * (gxx * jx_vt + gxy * jy_vt) - c_x
    dHx_vl = Ax * gxy * jy_vl
    dHx_wl = Ax * (gxx * jx_wl + gxy * jy_wl)
    dHy_vt = -Ay * (gyx * jx_vt + gyy * jy_vt)
    dHy_vl = -Ay * gyy * jy_vl - c_y
    dHy_wl = -Ay * (gyx * jx_wl + gyy * jy_wl)
    dHT_vt = AT * (gxx * jx_vt + gxy * jy_vt)
    dHT_vl = AT * gxy * jy_vl
    dHT_wl = AT * (gxx * jx_wl + gxy * jy_wl)
    # ∂H/∂A, the damping's c ∝ sqrt(A) included
    hx_a = gx - (0.5 * c_x * v_t / Ax if Ax > 0.0 else 0.0)
    hy_a = -gy - (0.5 * c_y * v_l / Ay if Ay > 0.0 else 0.0)
    dHx_vn, dHy_vn, dHT_vn = -h * hx_a * ax_z, -h * hy_a * ay_z, -h * gx * at_z
    dHx_vt += hx_a * ax_s * s_vt
    dHx_wl += hx_a * ax_s * s_wl
    dHy_vt += hy_a * ay_s * s_vt
    dHy_wl += hy_a * ay_s * s_wl
    dHT_vt += gx * at_s * s_vt
    dHT_wl += gx * at_s * s_wl
    O[0, 0] = F_t0 + w * Hx
    O[0, 3] = M_l0 + r * w * Hx - w * HT
    Gi[0, 0] += w * dHx_vt - Hx * f_vt
    Gi[0, 1] += w * dHx_vl
    Gi[0, 2] += w * dHx_vn
    Gi[0, 4] += w * dHx_wl - Hx * f_wl
    Gi[4, 0] += r * (w * dHx_vt - Hx * f_vt) - (w * dHT_vt - HT * f_vt)
    Gi[4, 1] += r * w * dHx_vl - w * dHT_vl
    Gi[4, 2] += r * w * dHx_vn - w * dHT_vn
    Gi[4, 4] += r * (w * dHx_wl - Hx * f_wl) - (w * dHT_wl - HT * f_wl)
    # lateral: F_l = f F_l,roll + w H_y
    for c in range(6):
        Gi[1, c] *= f
    Gi[1, 0] += F_l0 * f_vt + w * dHy_vt - Hy * f_vt
    Gi[1, 1] += w * dHy_vl
    Gi[1, 2] += w * dHy_vn
    Gi[1, 4] += F_l0 * f_wl + w * dHy_wl - Hy * f_wl
    return f * F_l0 + w * Hy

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

    Holding (``shear_state``; issue 15).  Janosi–Hanamoto on the slip *ratio* cannot hold a
    stopped wheel: at rest s is the regularisation's and the standstill factor fades the shear, so
    a parked rover creeps.  With the shear state the law keeps, per wheel, the shear displacement
    of its contact patch j = (j_t, j_l) [m] (as Chrono's SCM keeps one per node; here one per
    wheel), integrated from the share 1 − f of the rim point's velocity that the rolling law
    does not carry (else both would carry one load, and the patch spring, loaded while the
    wheel crept, would kick the rover back when f drops) and renewed as the wheel travels
    (:func:`bekker_advance`):

        j_t ← (j_t − h (1−f) v_t) / (1 + h R),   j_l ← (j_l + h (1−f) v_l) / (1 + h R),
        R = |v_x|/L + |v_l|/b

    (L = max(r sin θ_f, 0.01 r) the contact length; a wheel out of contact starts from 0).  The
    patch resists with the same Janosi–Hanamoto law on the strength integrals of the rim
    (module docstring, Features: H_x, H_y, H_T of the σ the rolling law has, at the faded slip
    s f, so they come with the force row and its z and s differences at no extra kernel row; the
    raw slip of a wheel at rest is the regularisation's) and one elliptic mobilisation m = 1 − exp(−sqrt((j_t/K)² + (j_l/K_y)²))
    along j, at the linearly implicit j⁺ = j + h(1 − f)(−v_t, v_l), with a damper c = 2ζ sqrt(k W/g)
    (k the patch's tangent stiffness at the start-of-step j, W(z) the closed-form load of the
    vertical damping, ζ = ``shear_damping_ratio``):

        F_t += (1 − f) (H_x m j_t/|j| − c_t v_t),   T_axle += (1 − f) H_T m j_t/|j|,
        F_l  = f F_l,roll + (1 − f) (−H_y m j_l/|j| − c_l v_l)

    f the standstill factor of the wheel's speed: the rolling law above ``standstill_speed``, the
    patch spring at rest; and the rolling law then takes the slip faded as its shear, s f (at creep
    speeds the regularised slip swings from 0 to −1 within mm/s, and with it θ_m and σ: the load
    on a stopping wheel jumped and rocked a held rocker–bogie down the slope; measured).  So a
    stopped wheel holds any tangential load below m(L/K) H_x — the soil's strength over the patch
    — and slides at the strength beyond it (tests/test_parking.py: the rocker–bogie held on 20°
    of dry sand settles and then does not move; on 34° it slides).  The patch is renewed as the
    wheel travels, so with the default ``standstill_speed`` of 5 mm/s the hold builds only while
    the wheel creeps at ≈ 2 mm/s and settling takes tens of seconds; 0.02–0.05 m/s settles it in
    4–8 s (wheels that drive turn at rω ≫ that, where f = 1).  The spring returns what it stores:
    with ``shear_state`` the tangential power is not ≤ 0 at every instant (elastic soil).
    Off (the default), the state is empty and the law is today's.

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
    skid_reversal: bool = param(False, "-", "skid: shear restarts where the slip velocity "
                                            "reverses, θ_t (Wong & Reece 1967 part II)")
    combined_slip: bool = param(False, "-", "shear along the local shear displacement (j_x, j_y), "
                                            "one mobilisation for both (Ishigami 2007; CMU model)")
    front_bulldozing: bool = param(False, "-", "front bulldozing resistance b·R_b(z) of a sinking "
                                               "or locked wheel")
    grouser_height: float = param(0.0, "m", "grouser height h_g (0: smooth wheel)")
    grouser_count: int = param(0, "-", "number of grousers around the rim (0: smooth wheel)")
    shear_state: bool = param(False, "-", "shear displacement of the contact patch as law state: "
                                          "a stopped wheel holds up to the soil's strength")
    shear_damping_ratio: float = param(1.0, "-", "damping ratio ζ of the patch spring (shear_state): "
                                                 "c = 2ζ sqrt(k W/g)")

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
        check_range("shear_damping_ratio", self.shear_damping_ratio, 0.0, 100.0)
        check_range("standstill_speed", self.standstill_speed, 0.0, 10.0, lo_open=True)
        object.__setattr__(self, "grouser_height", float(self.grouser_height)
                           if isinstance(self.grouser_height, (int, float, np.integer, np.floating))
                           and not isinstance(self.grouser_height, bool) else self.grouser_height)
        # derived constants, not parameters (not dataclass fields: excluded from eq/hash/repr)
        object.__setattr__(self, "_rule", _rule(self.soil, self.n_quad, float(self.rear_ratio)))
        n, a = self.soil.n, min(max(self.soil.c1, _RATIO_MIN), _RATIO_MAX)
        # I_n = ∫₀¹ (1 − u²)^n du (Bekker's front arc), ρ = Wong–Reece/Bekker load at s = 0 for
        # small sinkage (peak at θ_m = c1 θ_f): ρ = ∫_a^1 (1 − u²)^n du / ((1 − a) I_n)
        I_n = 0.5 * special.beta(0.5, n + 1.0)
        rho = (1.0 - special.betainc(0.5, n + 1.0, a * a)) / (1.0 - a)
        object.__setattr__(self, "_damp_coef",
                           2.0 * self.damping_ratio * rho * I_n * math.sqrt(2.0 * (n + 0.5)))
        prm = _features(self._rule, **self.features(), shear_state=self.shear_state).copy()
        object.__setattr__(self, "grouser_count", check_int("grouser_count", self.grouser_count, 0))
        prm[_V0], prm[_DAMP], prm[_DCOEF] = self.standstill_speed, self.damping, self._damp_coef
        prm[_ZETA], prm[_WCOEF] = self.shear_damping_ratio, rho * I_n
        object.__setattr__(self, "_jit_tab", self._rule.tab)
        object.__setattr__(self, "_jit_prm", prm)
        flags = [float(bool(self.lateral)), float(bool(self.bulldozing)), float(self._rule.clip_ratio)]
        object.__setattr__(self, "_kernel", LawKernel(
            bekker_evaluate, bekker_advance, MODE_EXPLICIT,
            np.concatenate([self._jit_prm, flags]), self._jit_tab, 2 if self.shear_state else 0))

    def features(self) -> dict[str, Any]:
        """The issue-15 feature switches of this law, as :func:`steady_state` takes them."""
        return {k: getattr(self, k) for k in FEATURES}

    def steady_state(self, r: float, b: float, W: float, slips, gravity: float = 9.81, **kw):
        """:func:`steady_state` with this law's soil and options (``rover-sim wheel`` asks a law
        for this method: the optional steady-state hook of :class:`~contact_laws.base.ContactLaw`).
        ``kw`` (``beta``, a feature ...) overrides the law's own."""
        opts = dict(rear_ratio=self.rear_ratio, lateral=self.lateral, bulldozing=self.bulldozing,
                    gravity=gravity, **self.features())
        opts.update(kw)
        return steady_state(self.soil, r, b, W, slips, **opts)

    # -------------------------------------------------------------- state (shear_state only)
    def initial_state(self, nw: int):
        """The patch shear displacements (nw, 2) [m] (j_t, j_l), zero: only with shear_state."""
        return np.zeros((int(nw), 2)) if self.shear_state else None

    def pack_state(self, state, nw: int) -> np.ndarray:
        if not self.shear_state:
            return np.zeros(0)
        return np.array(state, dtype=float).reshape(2 * nw)

    def unpack_state(self, st, nw: int):
        if not self.shear_state:
            return None
        return np.array(st, dtype=float).reshape(nw, 2)

    def advance(self, problem: ContactProblem, state: Any, u_next: np.ndarray,
                lam_applied: np.ndarray) -> Any:
        if not self.shear_state:
            return state
        nw = problem.nw
        sc = scalars(problem)
        r = np.ascontiguousarray(np.broadcast_to(np.asarray(problem.r, dtype=float), (nw,)))
        st = self.pack_state(state, nw)
        st_next = np.empty_like(st)
        b = np.ascontiguousarray(np.broadcast_to(np.asarray(problem.b, dtype=float), (nw,)))
        bekker_advance(float(problem.h), self._kernel.prm, self._jit_tab, r, b, sc,
                       np.ascontiguousarray(problem.in_contact, dtype=np.bool_),
                       np.ascontiguousarray(problem.u_c, dtype=float),
                       np.ascontiguousarray(u_next, dtype=float),
                       np.ascontiguousarray(lam_applied, dtype=float), st, st_next)
        return st_next.reshape(nw, 2)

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
                           self._rule.clip_ratio, lam, G, ext, self.pack_state(state, nw)
                           if self.shear_state else _NO_STATE, sc[SC_ZR], sc[SC_ZU])
        return LawOutput(lam_w=lam, G=G, extras=dict(zip(_EXTRAS, ext)))


@_jit.njit
def bekker_evaluate(h, g, prm, tab, r, b, sc, inc, u_c, W, u_free, st, st_next, lam, G, mask, target, uni):
    """``LawKernel.evaluate`` (contact_laws.base) of :class:`BekkerLaw`: :func:`_bekker_law_kernel`
    on the step's arrays; the three switches follow the kernel's parameters in ``prm``."""
    ext = np.empty((5, sc.shape[1]))
    _bekker_law_kernel(h, g, r, b, sc[SC_Z], u_c, sc[SC_SLIP], sc[SC_VX], sc[SC_OMEGA], inc, tab,
                       prm, prm[_N_PRM] != 0.0, prm[_N_PRM + 1] != 0.0, prm[_N_PRM + 2] != 0.0,
                       lam, G, ext, st, sc[SC_ZR], sc[SC_ZU])
    return 0


_NO_STATE = np.zeros(0)


@_jit.njit
def bekker_advance(h, prm, tab, r, b, sc, inc, u_c, u_next, lam_applied, st, st_next):
    """``LawKernel.advance`` of :class:`BekkerLaw`: the patch shear displacement (shear_state),

        j_t ← (j_t − h w v_t⁺) / (1 + h R),   j_l ← (j_l + h w v_l⁺) / (1 + h R),
        R = |v_x⁺| / L + |v_l⁺| / b,   L = max(r sin θ_f, 0.01 r),   w = 1 − f⁺

    (v⁺ of the rim point at the end of the step, f⁺ the standstill factor of the wheel's speed
    then: the patch is sheared by the share of the motion the rolling law does not carry; R
    renews the soil under the patch as the wheel travels a contact length; a wheel out of
    contact starts again from 0).  Without shear_state
    the state is empty and nothing happens."""
    if prm[_HOLD] == 0.0:
        return 0
    nw = sc.shape[1]
    for i in range(nw):
        if not inc[i]:
            st_next[2 * i] = 0.0
            st_next[2 * i + 1] = 0.0
            continue
        ri = r[i]
        cos_f = min(max(1.0 - max(sc[SC_Z, i], 0.0) / ri, 0.0), 1.0)
        L = max(ri * math.sqrt(1.0 - cos_f * cos_f), 0.01 * ri)
        v_t, v_l = u_next[i, 0], u_next[i, 1]
        V = ri * u_next[i, 4]
        v_x = v_t + V
        R = abs(v_x) / L + abs(v_l) / max(b[i], 1e-9)
        # the patch takes the share 1 − f of the motion: f of it the rolling law carries
        w = 1.0 - _standstill_scalar(math.sqrt(v_x * v_x + V * V), prm[_V0])[0]
        st_next[2 * i] = (st[2 * i] - h * w * v_t) / (1.0 + h * R)
        st_next[2 * i + 1] = (st[2 * i + 1] + h * w * v_l) / (1.0 + h * R)
    return 0
